"""Task registry: snake_case task name -> Task class (one small module per task)."""

from __future__ import annotations

from ..base_env import Task
from .lift_ball import CoordinatedLiftBall
from .lift_drawer import LiftDrawer
from .lift_tray import CoordinatedLiftTray
from .push_block import PushBlock
from .push_box import CoordinatedPushBox
from .push_buttons import DualPushButtons
from .straighten_rope import BimanualStraightenRope

TASKS: dict[str, type[Task]] = {
    t.name: t
    for t in (
        CoordinatedLiftBall,
        CoordinatedLiftTray,
        CoordinatedPushBox,
        DualPushButtons,
        BimanualStraightenRope,
        LiftDrawer,
        PushBlock,
    )
}


def gym_name(task: str) -> str:
    """``coordinated_lift_ball`` -> ``CoordinatedLiftBall-v0`` (the id under ``gym_dcoda/``)."""
    return "".join(p.capitalize() for p in task.split("_")) + "-v0"


def get_task(name: str) -> type[Task]:
    if name not in TASKS:
        raise ValueError(f"Unknown task {name!r}. Available tasks: {', '.join(sorted(TASKS))}")
    return TASKS[name]
