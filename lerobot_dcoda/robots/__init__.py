"""Robot descriptions and geometry: profiles, the pose convention, batched FK/IK (issue 3 items 1-3)."""

from .profile import ArmProfile, CameraProfile, ProfileError, RobotProfile, bundled_profiles, load_profile

__all__ = ["ArmProfile", "CameraProfile", "ProfileError", "RobotProfile", "bundled_profiles", "load_profile"]
