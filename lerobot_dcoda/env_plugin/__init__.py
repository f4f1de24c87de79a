"""LeRobot plugin entry: importing this package registers ``--env.type=dcoda``.

LeRobot only auto-discovers distributions named ``lerobot_env_*``; for this one pass
``--env.discover_packages_path=lerobot_dcoda.env_plugin`` to ``lerobot-eval`` /
``lerobot-train`` (``lerobot-dcoda eval`` does it for you).
"""

from .configuration_dcoda import DcodaEnvConfig

__all__ = ["DcodaEnvConfig"]
