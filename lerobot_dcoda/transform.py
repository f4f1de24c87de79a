"""The end-to-end D-CODA transform: source dataset in, augmented dataset out (paper §III).

Data flows one way, one episode at a time: decoded episode -> wrist-camera poses (FK) -> contact
decomposition -> perturbation sampling + IK relabelling -> synthesis of both wrist views ->
twin episode (every k-th state replaced) -> writer. The CLI (``lerobot-dcoda augment``) and the
Python API (``DCodaTransform(cfg)(...)``) both call :meth:`DCodaTransform.run`.
"""

from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from .configs import AugmentConfig


def _fill_nonfinite(x: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Copy the nearest earlier finite row over non-finite rows (only so FK/IK can run; never augmented)."""
    if not bad.any():
        return x
    out = x.copy()
    good = np.flatnonzero(~bad)
    if not len(good):
        raise ValueError("every frame of the episode has a NaN/inf state or action; nothing to augment")
    for t in np.flatnonzero(bad):
        prev = good[good < t]
        out[t] = x[prev[-1] if len(prev) else good[0]]
    return out


class DCodaTransform:
    """The D-CODA transform for users' own training scripts.

    >>> from lerobot_dcoda.configs import AugmentConfig
    >>> from lerobot_dcoda.transform import DCodaTransform
    >>> augmented = DCodaTransform(AugmentConfig(output_root="outputs/aug"))(source_dataset)  # -> LeRobotDataset

    ``run()`` does the same from ``cfg.repo_id`` / ``cfg.root`` and returns the writer's result and counts.
    """

    def __init__(self, cfg: AugmentConfig) -> None:
        if cfg.k < 1:
            raise ValueError(f"--k must be >= 1 (replace every k-th state), got {cfg.k}")
        self.cfg = cfg
        os.environ.setdefault("HF_HUB_OFFLINE", "1")

    def __call__(self, dataset=None):
        """Augment a local ``LeRobotDataset`` (or ``cfg.repo_id``) and return the augmented ``LeRobotDataset``."""
        from dataclasses import replace

        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        if dataset is not None:
            self.cfg = replace(self.cfg, repo_id=dataset.repo_id, root=str(dataset.root))
        result, _ = self.run()
        return LeRobotDataset(result.repo_id, root=result.root)

    # ------------------------------------------------------------------ set-up
    def _open(self):
        from .dataset.conventions import LayoutOverrides
        from .dataset.reader import open_source

        c = self.cfg
        overrides = LayoutOverrides(
            left_wrist_key=c.left_wrist_key,
            right_wrist_key=c.right_wrist_key,
            left_state_indices=c.left_state_indices,
            right_state_indices=c.right_state_indices,
        )
        return open_source(c.repo_id, c.root, overrides=overrides, episodes=c.episodes)

    def output_repo_id(self) -> str:
        return self.cfg.output_repo_id or f"{self.cfg.repo_id}_dcoda"

    def output_root(self) -> Path:
        if self.cfg.output_root:
            return Path(self.cfg.output_root)
        from lerobot.utils.constants import HF_LEROBOT_HOME

        return Path(HF_LEROBOT_HOME) / self.output_repo_id()

    def run(self):
        from .contacts import get_method
        from .contacts.base import ContactInputs
        from .dataset.writer import write_augmented
        from .perturb.config import PerturbConfig
        from .robots.kinematics import BimanualKinematics
        from .robots.profile import profile_for_robot_type
        from .synthesis import make_synthesizer

        c = self.cfg
        if not c.repo_id:
            raise ValueError("--repo-id is required (the source LeRobot dataset)")
        source = self._open()
        profile = profile_for_robot_type(source.robot_type, override=c.robot_profile)
        kin = BimanualKinematics(profile)
        synth = make_synthesizer(c.synthesizer)
        if synth.needs_depth and not source.layout.has_depth:
            raise ValueError(
                f"synthesizer {c.synthesizer!r} needs wrist depth, but {c.repo_id} has none; "
                "use --synthesizer identity (or the learned dcoda model)."
            )
        perturb = PerturbConfig(seed=c.seed, replace_every=c.k, rotation_bound=c.rotation_bound)
        perturb.validate()
        contact = get_method(c.contact_method)
        # Gripper masks (image methods) are calibrated on the first episodes, then detection streams.
        calib = [
            ContactInputs.from_episode(source.read_episode(i), fps=float(source.fps))
            for i in source.episode_indices[:3]
        ]
        contact.fit(calib)
        env = self._sim_env(source) if synth.needs_sim else None
        state = {"contact_frames": 0, "frames": 0, "augmented": 0, "infeasible": 0, "skipped_nonfinite": 0}

        def augment_episode(ep):
            return self._augment_episode(ep, source, profile, kin, synth, perturb, contact, env, state)

        result = write_augmented(
            source,
            self.output_root(),
            self.output_repo_id(),
            augment_episode,
            config={"augment": asdict(c), "perturb": asdict(perturb), "profile": profile.name},
            model={"id": c.synthesizer if synth.evals_per_pair == 0 else c.model, "synthesizer": c.synthesizer},
            augmented_only=c.augmented_only,
            resume=c.resume,
            overwrite=c.overwrite,
        )
        if c.push_to_hub:
            from .dataset.hub import push_dataset

            push_dataset(self.output_root(), self.output_repo_id(), private=c.private)
        return result, state

    def _sim_env(self, source):
        import json

        import gym_dcoda

        rec = Path(source.root) / "meta" / "dcoda_record.json"
        if not rec.exists():
            raise ValueError("the oracle synthesizer re-renders in gym_dcoda: only datasets recorded by it qualify")
        task = json.loads(rec.read_text())["config"]["task"]
        h = source.features[source.layout.left_wrist_key]["shape"][0]
        return gym_dcoda.make_env(task, wrist_size=h, front_size=h, depth=True)

    # ------------------------------------------------------------- per episode
    def _augment_episode(self, ep, source, profile, kin, synth, perturb, contact, env, stats):
        from .contacts.base import ContactInputs
        from .dataset.writer import AugmentedEpisode
        from .perturb.relabel import relabel_episode
        from .synthesis import SynthesisBatch, sim_context_from_relabel
        from .synthesis.masks import episode_gripper_masks

        layout = source.layout
        n = len(ep)
        bad = np.zeros(n, dtype=bool)
        bad[list(ep.nonfinite_frames)] = True
        state = _fill_nonfinite(np.asarray(ep.state, np.float64), bad)
        action = _fill_nonfinite(np.asarray(ep.action, np.float64), bad)
        flags = contact.detect(ContactInputs.from_episode(ep, fps=float(source.fps))).per_arm
        rel = relabel_episode(kin, state, action, flags, perturb, episode_index=ep.episode_index)
        rows = np.flatnonzero(rel.augmented & ~bad)
        stats["frames"] += n
        stats["contact_frames"] += int(rel.contact.sum())
        stats["infeasible"] += int((rel.selected & ~rel.augmented).sum())
        stats["skipped_nonfinite"] += int((rel.selected & bad).sum())
        stats["augmented"] += len(rows)

        frames = ep.copy_frames()
        replaced: list[dict[str, Any]] = []
        if len(rows):
            arms = [a.name for a in profile.arms]
            rgb = {"left": ep.left_rgb, "right": ep.right_rgb}
            depth = {"left": ep.left_depth, "right": ep.right_depth} if layout.has_depth else None
            intr = {a.name: a.wrist_camera.intrinsics for a in profile.arms}
            masks = None
            if depth is not None and env is None:
                grip = {a.name: state[:, a.gripper_state_index] for a in profile.arms}
                masks = {k: v[rows] for k, v in episode_gripper_masks(depth, grip).items()}
            batch = SynthesisBatch(
                images={a: rgb[a][rows] for a in arms},
                perturbations={a: rel.camera_perturbation[a][rows] for a in arms},
                intrinsics=intr,
                depth=None if depth is None else {a: depth[a][rows] for a in arms},
                gripper_masks=masks,
                sim=None
                if env is None
                else sim_context_from_relabel(env, rel, rows, np.asarray(ep.frames["sim.state"]), profile),
            )
            out = synth(batch, seed=perturb.seed * 100003 + ep.episode_index)
            for a, key in (("left", layout.left_wrist_key), ("right", layout.right_wrist_key)):
                frames[key][rows] = out.images[a]
            for a, key in (("left", layout.left_depth_key), ("right", layout.right_depth_key)):
                if key and out.depth is not None and a in out.depth:
                    frames[key][rows] = out.depth[a].reshape(frames[key][rows].shape)
            frames[layout.state_key][rows] = rel.state[rows].astype(frames[layout.state_key].dtype)
            frames[layout.action_key][rows] = rel.action[rows].astype(frames[layout.action_key].dtype)
            for a in arms:
                key = f"sim.camera_pose.{a}_wrist"
                if key in frames:  # simulator ground truth follows the synthetic camera
                    frames[key][rows] = rel.camera_pose[a][rows].reshape(len(rows), 16)
            for t in rows:
                replaced.append(
                    {
                        "frame_index": int(t),
                        "contact": bool(rel.contact[t]),
                        **{a: {"T": rel.camera_perturbation[a][t]} for a in arms},
                    }
                )
        return AugmentedEpisode(frames=frames, tasks=list(ep.tasks), replaced_frames=replaced, info=rel.summary())
