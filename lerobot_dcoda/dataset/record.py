"""Record scripted-expert episodes from gym_dcoda into a LeRobot v3 dataset."""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..configs import RecordConfig
from .reader import AUTO_FEATURES, has_episode_index
from .sim_features import frame_from_env, sim_features
from .writer import write_episode_dataset, write_json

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


def record_staging_dir(root: Path) -> Path:
    """The hidden sibling where a recording keeps its finished episodes until the dataset is assembled."""
    return root.parent / f".{root.name}.dcoda-record-partial"


def _save_episode(frames: list[dict], ep_dir: Path, cfg: RecordConfig, fps: int, features: dict) -> None:
    """One finished one-episode dataset per kept episode.

    LeRobot buffers episode metadata and keeps its parquet writer open until ``finalize``, so a recording
    killed mid-run (SIGKILL, OOM, a session's end) loses every episode of one long-lived dataset. Finished
    one-episode datasets survive anything; ``aggregate_datasets`` joins them at the end by stream copy.
    """
    partial = ep_dir.with_name(ep_dir.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    write_episode_dataset(
        partial, cfg.repo_id, frames, fps=fps, features=features, robot_type="dcoda_bimanual_ur5e", use_videos=cfg.video
    )
    os.replace(partial, ep_dir)  # the commit point of this episode


def _check_resumable(root: Path, cfg: RecordConfig, features: dict) -> dict:
    """The record metadata of a finished dataset that ``--resume`` is to extend, after checking it matches."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    if not (root / RECORD_META).is_file():
        raise ValueError(f"{root} was not recorded by `lerobot-dcoda record` (no {RECORD_META}); cannot resume it.")
    if not has_episode_index(root):
        raise ValueError(
            f"{root} has no finalized episodes (a recording killed before it saved them, by a version that did not "
            "yet commit episodes one by one): there is nothing to resume. Pass --overwrite to record it afresh."
        )
    meta = json.loads((root / RECORD_META).read_text())
    if meta["config"]["task"] != cfg.task:
        raise ValueError(f"{root} holds task {meta['config']['task']!r}, not {cfg.task!r}; cannot resume it.")
    have = LeRobotDatasetMetadata(cfg.repo_id, root=root).features
    if have.keys() != features.keys() | AUTO_FEATURES:
        raise ValueError(f"{root} was recorded with other features (depth / sim truth flags); cannot resume it.")
    return meta


def record(cfg: RecordConfig) -> Path:
    """Write (or extend, with ``resume``) a dataset of ``cfg.num_episodes`` expert demonstrations.

    Kept episodes are committed one by one under a hidden staging folder and joined into the dataset at the
    end, so an interrupted run keeps every finished episode and ``--resume`` continues it to its target.
    """
    from lerobot.datasets.aggregate import aggregate_datasets

    import gym_dcoda

    task_cls = gym_dcoda.get_task(cfg.task)  # unknown task -> ValueError listing the tasks
    root = Path(cfg.root) if cfg.root else default_root(cfg.repo_id)
    stage = record_staging_dir(root)
    state_file = stage / "record.json"
    if cfg.resume and cfg.overwrite:
        raise ValueError("--resume and --overwrite exclude each other: resume appends, overwrite starts afresh.")
    if (stage / "replaced").is_dir() and not root.exists():  # killed between the two renames of the swap
        os.replace(stage / "replaced", root)
    interrupted = state_file.is_file()
    if interrupted and (root / RECORD_META).is_file():
        done = json.loads((root / RECORD_META).read_text())["episodes"]
        if done == json.loads(state_file.read_text())["episodes"]:  # killed after the swap, while cleaning up
            state_file.unlink()
            shutil.rmtree(stage)
            interrupted = False
    if interrupted and not (cfg.resume or cfg.overwrite):
        raise OutputExistsError(
            f"An interrupted recording for {root} is in {stage}. Pass --resume to continue it, --overwrite to "
            "discard it and start afresh, or choose another --root / --repo-id."
        )
    if root.exists() and not (cfg.resume or cfg.overwrite):
        raise OutputExistsError(
            f"Output dataset directory {root} already exists. Pass --resume to append episodes to it, "
            "--overwrite to replace it, or choose another --root / --repo-id."
        )
    if cfg.overwrite:
        shutil.rmtree(root, ignore_errors=True)
        shutil.rmtree(stage, ignore_errors=True)
        interrupted = False

    env = gym_dcoda.make_env(cfg.task, wrist_size=cfg.wrist_size, front_size=cfg.front_size, depth=cfg.depth)
    sim_dim = len(env.sim_state()) if cfg.sim_ground_truth else None
    features = sim_features(
        list(gym_dcoda.rig.STATE_NAMES), cfg.wrist_size, cfg.front_size, cfg.depth, cfg.video, sim_dim
    )
    episodes_dir = stage / "episodes"
    if interrupted:
        state = json.loads(state_file.read_text())
        if state["config"]["task"] != cfg.task or state["feature_keys"] != sorted(features):
            raise ValueError(
                f"The interrupted recording in {stage} was made with task {state['config']['task']!r} and other "
                "flags (task / depth / sim truth / camera sizes); resume it with the same flags, or pass "
                "--overwrite to discard it."
            )
        if state["base_episodes"] and not root.exists():
            raise ValueError(f"The interrupted recording in {stage} extends {root}, which is gone; pass --overwrite.")
        staged = len(state["episodes"]) - state["base_episodes"]
        for d in episodes_dir.glob("*"):  # committed after the last state write, or half written: redo them
            if not d.name.isdigit() or int(d.name) >= staged:
                shutil.rmtree(d)
        print(f"Resuming the interrupted recording in {stage}: {staged} of {state['target']} episodes kept.")
    else:
        base = _check_resumable(root, cfg, features) if root.exists() else {"config": asdict(cfg), "episodes": []}
        base.setdefault("attempts", [])
        n_base = len(base["episodes"])
        state = {
            **base,
            "base_episodes": n_base,
            "target": cfg.num_episodes,  # episodes this run adds
            "feature_keys": sorted(features),
            # a resumed dataset continues after its last seed, so no demonstration is recorded twice
            "first_seed": max([a["seed"] for a in base["attempts"]], default=cfg.seed - 1) + 1,
            "run_attempts": 0,
        }
        shutil.rmtree(stage, ignore_errors=True)
        episodes_dir.mkdir(parents=True)
        write_json(state_file, state)

    n_base, todo = state["base_episodes"], state["target"]
    kept = len(state["episodes"]) - n_base
    attempts = state["run_attempts"]
    max_attempts = int(np.ceil(cfg.max_attempts_per_episode * todo)) + 2
    t0 = time.perf_counter()
    bar = tqdm(total=todo, initial=kept, desc=f"record {cfg.task}", unit="ep")
    try:
        while kept < todo and attempts < max_attempts:
            seed = state["first_seed"] + attempts
            frames, success = run_episode(env, seed, task_cls.description, cfg.depth, cfg.sim_ground_truth)
            if success or cfg.keep_failed:
                _save_episode(frames, episodes_dir / f"{kept:06d}", cfg, env.control_hz, features)
                state["episodes"].append({"episode_index": n_base + kept, "seed": seed, "success": success})
                kept += 1
                bar.update(1)
            attempts += 1
            state["attempts"].append({"seed": seed, "success": success, "frames": len(frames)})
            state["run_attempts"] = attempts
            write_json(state_file, state)  # the commit point of this attempt
            bar.set_postfix(
                attempts=attempts,
                success_rate=f"{sum(a['success'] for a in state['attempts']) / len(state['attempts']):.2f}",
            )
    finally:
        bar.close()
        rig = env.rig_description()
        env.close()

    if kept:
        final = stage / "final"
        shutil.rmtree(final, ignore_errors=True)  # a crash during assembly leaves only derivable files
        roots = ([root] if n_base else []) + [episodes_dir / f"{k:06d}" for k in range(kept)]
        aggregate_datasets(repo_ids=[cfg.repo_id] * len(roots), aggr_repo_id=cfg.repo_id, roots=roots, aggr_root=final)
        meta = {"config": state["config"], "episodes": state["episodes"], "attempts": state["attempts"]}
        write_json(final / RECORD_META, meta)
        write_json(final / RIG_META, rig)
        if root.exists():
            os.replace(root, stage / "replaced")
        os.replace(final, root)
    state_file.unlink()  # first, so a cleanup cut short leaves nothing that looks resumable
    shutil.rmtree(stage)
    if kept < todo:
        where = f"the saved ones are in {root}" if kept else "nothing was saved"
        raise RuntimeError(
            f"Only {kept}/{todo} successful episodes after {attempts} attempts; {where} "
            "(use --resume to add more, or --keep_failed to keep failures)."
        )
    print(f"Recorded {kept} episodes of {cfg.task} in {time.perf_counter() - t0:.0f} s -> {root}")
    return root
