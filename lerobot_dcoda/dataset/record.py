"""Record scripted-expert episodes from gym_dcoda into a LeRobot v3 dataset."""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..configs import RecordConfig
from .sim_features import frame_from_env, sim_features

RECORD_META = "meta/dcoda_record.json"
RIG_META = "meta/dcoda_rig.json"


class OutputExistsError(FileExistsError):
    pass


def default_root(repo_id: str) -> Path:
    from lerobot.utils.constants import HF_LEROBOT_HOME

    return Path(HF_LEROBOT_HOME) / repo_id


def run_episode(env, seed: int, task_text: str, depth: bool, sim_truth: bool) -> tuple[list[dict], bool]:
    """Roll out the expert once; frames pair each observation with the action taken from it."""
    obs, _ = env.reset(seed=seed)
    expert = env.task.make_expert(env)
    frames, success = [], False
    for _ in range(env.task.max_episode_steps):
        action = expert.act()
        frames.append(frame_from_env(env, obs, action, task_text, depth, sim_truth))
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            success = bool(info["is_success"])
            break
    return frames, success


def record(cfg: RecordConfig) -> Path:
    """Write (or extend, with ``resume``) a dataset of ``cfg.num_episodes`` expert demonstrations."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    import gym_dcoda

    task_cls = gym_dcoda.get_task(cfg.task)  # unknown task -> ValueError listing the tasks
    root = Path(cfg.root) if cfg.root else default_root(cfg.repo_id)
    if cfg.resume and cfg.overwrite:
        raise ValueError("--resume and --overwrite exclude each other: resume appends, overwrite starts afresh.")
    if root.exists() and not (cfg.resume or cfg.overwrite):
        raise OutputExistsError(
            f"Output dataset directory {root} already exists. Pass --resume to append episodes to it, "
            "--overwrite to replace it, or choose another --root / --repo-id."
        )
    if root.exists() and cfg.overwrite:
        shutil.rmtree(root)

    env = gym_dcoda.make_env(cfg.task, wrist_size=cfg.wrist_size, front_size=cfg.front_size, depth=cfg.depth)
    sim_dim = len(env.sim_state()) if cfg.sim_ground_truth else None
    features = sim_features(
        list(gym_dcoda.rig.STATE_NAMES), cfg.wrist_size, cfg.front_size, cfg.depth, cfg.video, sim_dim
    )
    resuming = cfg.resume and root.exists()
    if resuming:
        meta = json.loads((root / RECORD_META).read_text())
        if meta["config"]["task"] != cfg.task:
            raise ValueError(f"{root} holds task {meta['config']['task']!r}, not {cfg.task!r}; cannot resume it.")
        dataset = LeRobotDataset.resume(cfg.repo_id, root=root)
        if dataset.meta.features.keys() != features.keys() | {
            "timestamp",
            "frame_index",
            "episode_index",
            "index",
            "task_index",
        }:
            raise ValueError(f"{root} was recorded with other features (depth / sim truth flags); cannot resume it.")
    else:
        meta = {"config": asdict(cfg), "episodes": [], "attempts": []}
        dataset = LeRobotDataset.create(
            cfg.repo_id,
            fps=env.control_hz,
            features=features,
            root=root,
            robot_type="dcoda_bimanual_ur5e",
            use_videos=cfg.video,
        )
        (root / RIG_META).write_text(json.dumps(env.rig_description(), indent=2))
    next_seed = max([a["seed"] for a in meta["attempts"]], default=cfg.seed - 1) + 1
    todo = cfg.num_episodes
    max_attempts = int(np.ceil(cfg.max_attempts_per_episode * cfg.num_episodes)) + 2
    t0, attempts, kept = time.perf_counter(), 0, 0
    bar = tqdm(total=todo, desc=f"record {cfg.task}", unit="ep")
    try:
        while kept < todo and attempts < max_attempts:
            seed = next_seed + attempts
            attempts += 1
            frames, success = run_episode(env, seed, task_cls.description, cfg.depth, cfg.sim_ground_truth)
            meta["attempts"].append({"seed": seed, "success": success, "frames": len(frames)})
            if success or cfg.keep_failed:
                for f in frames:
                    dataset.add_frame(f)
                dataset.save_episode()
                meta["episodes"].append(
                    {"episode_index": dataset.meta.total_episodes - 1, "seed": seed, "success": success}
                )
                kept += 1
                bar.update(1)
            bar.set_postfix(
                attempts=attempts,
                success_rate=f"{sum(a['success'] for a in meta['attempts']) / len(meta['attempts']):.2f}",
            )
            (root / RECORD_META).write_text(json.dumps(meta, indent=2))
    finally:
        bar.close()
        dataset.finalize()
        env.close()
    if kept < todo:
        raise RuntimeError(
            f"Only {kept}/{todo} successful episodes after {attempts} attempts; the saved ones are in {root} "
            "(use --resume to add more, or --keep_failed to keep failures)."
        )
    print(f"Recorded {kept} episodes of {cfg.task} in {time.perf_counter() - t0:.0f} s -> {root}")
    return root
