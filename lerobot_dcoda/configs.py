"""Configuration dataclasses, one per CLI verb (parsed with draccus, as in LeRobot)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class RecordConfig:
    """``lerobot-dcoda record``: scripted-expert demonstrations from the simulator as a LeRobotDataset."""

    # Task name (see `lerobot-dcoda info --tasks`).
    task: str = "coordinated_lift_ball"
    num_episodes: int = 50
    repo_id: str = "local/dcoda_lift_ball"
    # Dataset directory; default: $HF_LEROBOT_HOME/<repo_id>. Must not exist unless --resume/--overwrite.
    root: str | None = None
    # Episode i of a fresh run uses seed `seed + attempt`; evaluation should use disjoint seeds.
    seed: int = 0
    wrist_size: int = 128
    front_size: int = 128
    # Wrist depth maps (LeRobot depth features); D-CODA's geometry-aware synthesis uses them.
    depth: bool = True
    # Store cameras as MP4 (LeRobot default) rather than per-frame PNGs.
    video: bool = True
    # Also record simulator ground truth (contacts, camera poses, physics state) under `sim.*`.
    sim_ground_truth: bool = True
    # Keep episodes whose expert failed (default: successful episodes only).
    keep_failed: bool = False
    # Give up after this many attempts per requested episode.
    max_attempts_per_episode: float = 2.0
    resume: bool = False
    overwrite: bool = False


@dataclass
class InfoConfig:
    """``lerobot-dcoda info``: what a dataset holds, or which tasks / rigs exist."""

    repo_id: str | None = None
    root: str | None = None
    # List the simulator's tasks instead of describing a dataset.
    tasks: bool = False


@dataclass
class EvalConfig:
    """``lerobot-dcoda eval``: run a trained LeRobot policy in the simulator through ``lerobot-eval``.

    Any other ``--x.y=value`` flag is passed to ``lerobot-eval`` unchanged.
    """

    # A LeRobot checkpoint directory (…/checkpoints/last/pretrained_model).
    policy_path: str | None = None
    task: str = "coordinated_lift_ball"
    n_episodes: int = 50
    batch_size: int = 1
    device: str = "cpu"
    # Evaluation seeds start here; `record` starts at 0, so keep this above the recorded attempts.
    seed: int = 100000
    wrist_size: int = 128
    front_size: int = 128
    output_dir: str = "outputs/eval"
