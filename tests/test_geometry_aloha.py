"""The bundled ALOHA (ViperX 300s) profile: FK against gym-aloha's MuJoCo model, IK round trip.

The model file comes from the ``gym-aloha`` package (``pip install --no-deps gym-aloha``), which is not a
dependency (it pins mujoco < 3.9): CI checks the profile's validity only; the FK/IK check against
gym-aloha's MuJoCo model is ``tools/check_aloha_profile.py``, run by hand where gym-aloha is installed.
"""

from __future__ import annotations

import importlib.util

import pytest

from lerobot_dcoda.robots.profile import ProfileError, load_profile

NAME = "aloha_viperx_gym_sim"
HAVE_GYM_ALOHA = importlib.util.find_spec("gym_aloha") is not None


def test_aloha_profile_is_valid_and_not_auto_matched() -> None:
    prof = load_profile(NAME)
    assert prof.state_dim == 14 and [a.name for a in prof.arms] == ["left", "right"]
    assert prof.arm("right").state_indices == [7, 8, 9, 10, 11, 12]
    assert prof.robot_types == []  # sim camera mounts: a real "aloha" dataset must not pick it silently
    if not HAVE_GYM_ALOHA:
        with pytest.raises(ProfileError, match="gym_aloha"):
            prof.resolve_model_path(prof.arms[0])
