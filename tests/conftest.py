"""Shared fixtures: small real datasets recorded by the simulator itself (no downloads)."""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from lerobot_dcoda.configs import RecordConfig  # noqa: E402


@pytest.fixture(scope="session")
def lift_ball_dataset(tmp_path_factory):
    """Two recorded lift-ball episodes with depth and simulator ground truth (images as video)."""
    from lerobot_dcoda.dataset.record import record

    root = tmp_path_factory.mktemp("datasets") / "lift_ball"
    cfg = RecordConfig(task="coordinated_lift_ball", num_episodes=2, repo_id="local/test_lift_ball", root=str(root))
    record(cfg)
    return cfg
