"""gym_dcoda: bimanual UR5e + Robotiq 2F-85 MuJoCo environments for D-CODA.

Every task registers as ``gym_dcoda/<TaskName>-v0``; LeRobot imports this package by
name (``gym_<env.type>``) when ``lerobot-eval --env.type=dcoda`` runs.
"""

from __future__ import annotations

# isort: off
from . import gl  # noqa: F401  (first: picks MUJOCO_GL before any submodule imports mujoco)

# isort: on
from gymnasium.envs.registration import register

from .base_env import CONTACT_TRUTH
from .tasks import TASKS, get_task, gym_name

__all__ = ["CONTACT_TRUTH", "TASKS", "get_task", "gym_name", "make_env"]


def make_env(task: str, **kwargs):
    """The gymnasium entry point: ``task`` is the snake_case name (``coordinated_lift_ball``)."""
    from .base_env import BimanualUR5eEnv

    return BimanualUR5eEnv(get_task(task)(), **kwargs)


for _name, _cls in TASKS.items():
    register(
        id=f"gym_dcoda/{gym_name(_name)}",
        entry_point="gym_dcoda:make_env",
        max_episode_steps=_cls.max_episode_steps,
        kwargs={"task": _name},
    )
