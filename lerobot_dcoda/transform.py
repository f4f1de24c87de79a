"""The end-to-end D-CODA transform: source dataset in, augmented dataset out (paper §III).

Data flows one way, one episode at a time: decoded episode -> wrist-camera poses (FK) -> contact
decomposition -> perturbation sampling + IK relabelling -> synthesis of both wrist views ->
twin episode (every k-th state replaced) -> writer. The CLI (``lerobot-dcoda augment``) and the
Python API (``DCodaTransform(cfg)(...)``) both call :meth:`DCodaTransform.run`.
"""

from __future__ import annotations

import logging
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .configs import AugmentConfig

logger = logging.getLogger(__name__)


def _intrinsics_matrix(value: Any, width: int, height: int) -> np.ndarray:
    """3x3 K of a profile's wrist camera at the dataset's image size (profiles may be calibrated at another)."""
    from .synthesis import Intrinsics

    return Intrinsics.from_any(value, width, height).scaled_to(width, height).matrix


def _fill_nonfinite(x: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Copy the nearest earlier valid row over invalid rows (only so FK/IK can run; never augmented)."""
    if not bad.any():
        return x
    out = x.copy()
    good = np.flatnonzero(~bad)
    if not len(good):
        raise ValueError("every frame of the episode has a NaN/inf or out-of-limit state; nothing to augment")
    for t in np.flatnonzero(bad):
        prev = good[good < t]
        out[t] = x[prev[-1] if len(prev) else good[0]]
    return out


# Fields that say how a run is carried out, not what it computes: kept out of the recorded config so that a
# resumed, overwritten, pushed or sharded run has the same provenance (and resume fingerprint) as a plain run.
RUN_CONTROL_FIELDS = ("resume", "overwrite", "push_to_hub", "private", "num_shards", "shard_index", "device")


def shard_episodes(episodes: list[int], num_shards: int, shard_index: int) -> list[int]:
    """Shard ``shard_index``'s contiguous block of ``episodes`` (sizes differ by at most one, larger first).

    Contiguous blocks, so concatenating the shards' twins in shard order gives the single run's episode order.
    """
    if num_shards < 1:
        raise ValueError(f"--num-shards must be >= 1, got {num_shards}")
    if not 0 <= shard_index < num_shards:
        raise ValueError(f"--shard-index must be in [0, {num_shards}) for --num-shards {num_shards}, got {shard_index}")
    if num_shards > len(episodes):
        raise ValueError(
            f"--num-shards {num_shards} exceeds the {len(episodes)} selected episode(s); every shard needs one."
        )
    size, extra = divmod(len(episodes), num_shards)
    start = shard_index * size + min(shard_index, extra)
    return list(episodes[start : start + size + (shard_index < extra)])


def recorded_config(cfg: AugmentConfig) -> dict[str, Any]:
    """The augment config as stored in ``meta/dcoda.json`` (and the resume fingerprint): run-control fields dropped."""
    return {k: v for k, v in asdict(cfg).items() if k not in RUN_CONTROL_FIELDS}


def _contact_inputs(ep, fps: float):
    """Contact-method inputs of an episode, NaN/inf state or action rows patched (their frames stay original)."""
    from dataclasses import replace

    from .contacts.base import ContactInputs

    inputs = ContactInputs.from_episode(ep, fps=fps)
    st, ac = np.asarray(inputs.state, np.float64), np.asarray(inputs.action, np.float64)
    bad = ~(np.isfinite(st).all(axis=1) & np.isfinite(ac).all(axis=1))
    if not bad.any():
        return inputs
    return replace(inputs, state=_fill_nonfinite(st, bad), action=_fill_nonfinite(ac, bad))


@dataclass(frozen=True)
class _RunParts:
    """What every episode of one run is augmented with: built once by ``run()``, read by each episode.

    ``noise_seed`` is the learned models' sampling noise (``--synthesis-seed``, else ``--seed``), resolved once
    so that every episode of a run, in any shard, draws from the same rule (:func:`synthesis_noise_seed`).
    ``stats`` is the run's tally, the only part an episode changes; ``contact_cache`` keeps the last episode's
    contact flags, which all its twins share (the writer makes one episode's twins one after another).
    """

    source: Any
    profile: Any
    kin: Any
    synth: Any
    perturb: Any
    contact: Any
    env: Any
    mount_masks: Any
    scene: Any
    noise_seed: int
    stats: dict[str, int]
    contact_cache: dict[int, Any]


def synthesis_noise_seed(noise_seed: int, episode: int, twin: int) -> int:
    """The learned synthesizers' noise seed of one twin. Twin 0 keeps the rule of single-twin runs
    (seed * 100003 + episode), so their images are unchanged; other twins get a hashed seed of their own."""
    if twin == 0:
        return noise_seed * 100003 + episode
    return int(np.random.SeedSequence([int(noise_seed), int(episode), int(twin)]).generate_state(1)[0])


def twin_perturb_config(perturb, twin: int):
    """Twin j replaces the states of phase (phase + j) mod k, so the first k twins augment disjoint states."""
    from dataclasses import replace

    if twin == 0:
        return perturb
    return replace(perturb, replace_phase=(perturb.replace_phase + twin) % perturb.replace_every)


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
        if cfg.num_twins < 1:
            raise ValueError(f"--num-twins must be >= 1 (augmented twins per source episode), got {cfg.num_twins}")
        if cfg.num_twins > cfg.k:
            # Allowed (new perturbations of the same states are still new data), but a user asking for more
            # twins than phases most likely expected every twin to cover states no other twin touches.
            logger.warning(
                "--num-twins %d > --k %d: twins beyond the k-th replace states an earlier twin already replaced "
                "(with perturbations and noise of their own); --num-twins k covers every state once",
                cfg.num_twins,
                cfg.k,
            )
        from .synthesis.masks import GRIPPER_MASK_MODES

        if cfg.gripper_masks not in GRIPPER_MASK_MODES:
            modes = ", ".join(GRIPPER_MASK_MODES)
            raise ValueError(f"--gripper-masks must be one of {modes}, got {cfg.gripper_masks!r}")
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
    @property
    def sharded(self) -> bool:
        return self.cfg.num_shards > 1

    def _open(self, episodes: list[int] | None = None):
        from .dataset.conventions import LayoutOverrides
        from .dataset.reader import open_source

        c = self.cfg
        overrides = LayoutOverrides(
            left_wrist_key=c.left_wrist_key,
            right_wrist_key=c.right_wrist_key,
            left_state_indices=c.left_state_indices,
            right_state_indices=c.right_state_indices,
        )
        chosen = c.episodes if episodes is None else episodes
        return open_source(c.repo_id, c.root, overrides=overrides, episodes=chosen)

    def output_repo_id(self) -> str:
        if self.cfg.output_repo_id:
            return self.cfg.output_repo_id
        shard = f"_shard-{self.cfg.shard_index:03d}-of-{self.cfg.num_shards:03d}" if self.sharded else ""
        return f"{self.cfg.repo_id}_dcoda{shard}"

    def output_root(self) -> Path:
        if self.cfg.output_root:
            return Path(self.cfg.output_root)
        from lerobot.utils.constants import HF_LEROBOT_HOME

        return Path(HF_LEROBOT_HOME) / self.output_repo_id()

    def run(self):
        from .contacts import get_method
        from .dataset.writer import write_augmented
        from .perturb.config import PerturbConfig
        from .robots.kinematics import BimanualKinematics
        from .robots.profile import profile_for_robot_type
        from .synthesis import make_synthesizer
        from .synthesis.scene_motion import check_scene_motion_mode

        c = self.cfg
        if not c.repo_id:
            raise ValueError("--repo-id is required (the source LeRobot dataset)")
        if c.shard_index and not self.sharded:
            raise ValueError(f"--shard-index {c.shard_index} needs --num-shards > 1")
        check_scene_motion_mode(c.scene_motion)
        if self.sharded and c.push_to_hub:
            raise ValueError("a shard is not a finished dataset; push the output of `lerobot-dcoda merge-shards`")
        source = self._open()
        selected = list(source.episode_indices)  # the whole run's episodes, whatever this shard does
        shard = None
        if self.sharded:
            block = shard_episodes(selected, c.num_shards, c.shard_index)
            shard = {"index": c.shard_index, "num_shards": c.num_shards, "episodes": block}
            shard["selected_episodes"] = selected
            source = self._open(episodes=block)
        profile = profile_for_robot_type(source.robot_type, override=c.robot_profile)
        kin = BimanualKinematics(profile)
        from .synthesis.base import LEARNED

        learned = {}
        if c.synthesizer in LEARNED:
            learned = {"model": c.model, "device": c.device, "precision": c.precision}
            learned["num_inference_steps"] = c.num_inference_steps  # None: the model's own
        synth = make_synthesizer(c.synthesizer, **learned)
        if hasattr(synth, "check_dataset"):  # a learned model: refuse data it was not trained for, before any work
            shape = source.features[source.layout.left_wrist_key]["shape"]
            synth.check_dataset((int(shape[0]), int(shape[1])), [a.name for a in profile.arms], source.robot_type)
        if synth.needs_depth and not source.layout.has_depth:
            raise ValueError(
                f"synthesizer {c.synthesizer!r} needs wrist depth, but {c.repo_id} has none; "
                "use --synthesizer identity (or the learned dcoda model)."
            )
        perturb = PerturbConfig(
            seed=c.seed,
            replace_every=c.k,
            rotation_bound=c.rotation_bound,
            min_translation=c.min_translation,
            max_translation=c.max_translation,
        )
        perturb.validate()
        contact = get_method(c.contact_method)
        # Gripper masks (image methods) are calibrated on the first episodes, then detection streams. The first
        # episodes of the whole selection, also in a shard, so that every shard detects contacts as one run would.
        calib = [_contact_inputs(source.read_episode(i), float(source.fps)) for i in selected[:3]]
        contact.fit(calib)
        env = self._sim_env(source) if synth.needs_sim else None
        # The synthesizers keep the gripper fixed: its masks are rendered from the rig's gripper model or
        # estimated from the calibration episodes' fixed wrist mount, once (the simulator's own masks with env).
        mount_masks = None
        if env is None and synth.uses_gripper_masks:
            from .synthesis.masks import gripper_masks_for

            h = int(source.features[source.layout.left_wrist_key]["shape"][0])
            mount_masks = gripper_masks_for(
                profile, h, calib, source.layout.has_depth, c.gripper_masks, contact_aware=True
            )
        state = {"contact_frames": 0, "frames": 0, "augmented": 0, "infeasible": 0, "skipped_invalid": 0}
        parts = _RunParts(
            source=source,
            profile=profile,
            kin=kin,
            synth=synth,
            perturb=perturb,
            contact=contact,
            env=env,
            mount_masks=mount_masks,
            scene=self._scene_motion(profile, synth, source.layout.has_depth),
            noise_seed=c.seed if c.synthesis_seed is None else c.synthesis_seed,
            stats=state,
            contact_cache={},
        )
        result = write_augmented(
            source,
            self.output_root(),
            self.output_repo_id(),
            lambda ep, twin: self._augment_episode(ep, parts, twin),
            num_twins=c.num_twins,
            config={
                "augment": recorded_config(c),
                "perturb": asdict(perturb),
                "profile": profile.name,
                **({"shard": shard} if shard else {}),  # shard bookkeeping; merge-shards checks and drops it
            },
            model=self._model_provenance(synth),
            augmented_only=c.augmented_only or self.sharded,  # a shard holds twins only; merge adds the originals
            resume=c.resume,
            overwrite=c.overwrite,
        )
        if c.push_to_hub:
            from .dataset.hub import push_dataset

            push_dataset(self.output_root(), self.output_repo_id(), private=c.private)
        return result, state

    def _scene_motion(self, profile, synth, has_depth: bool):
        """The other arm's kinematic motion for the warp (``--scene-motion``), or None where it does not apply."""
        from .synthesis.scene_motion import resolve_scene_motion

        if not synth.uses_scene_motion:
            return None
        return resolve_scene_motion(self.cfg.scene_motion, profile, has_depth)

    def _model_provenance(self, synth) -> dict[str, Any]:
        """Which model made the images: id, resolved path and content hash (training-free methods: their name)."""
        c = self.cfg
        model = getattr(synth, "model", None)
        if model is None:
            return {"id": c.synthesizer, "synthesizer": c.synthesizer}
        from .models.pipeline import directory_hash

        path = Path(model.path)
        return {
            "id": c.model,
            "synthesizer": c.synthesizer,
            "path": str(path),
            "sha256": directory_hash(path),
            "variant": model.info.variant,
            "evals_per_pair": synth.evals_per_pair,
            "trained_on": [s.get("repo_id") for s in model.info.training.get("sources", [])],
        }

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
    def _augment_episode(self, ep, run: _RunParts, twin: int = 0):
        from .dataset.writer import AugmentedEpisode
        from .perturb.relabel import relabel_episode
        from .synthesis import SynthesisBatch, sim_context_from_relabel
        from .synthesis.masks import held_object_masks

        source, profile, kin, synth, perturb, env = run.source, run.profile, run.kin, run.synth, run.perturb, run.env
        mount_masks, scene, stats = run.mount_masks, run.scene, run.stats
        layout = source.layout
        n = len(ep)
        bad = np.zeros(n, dtype=bool)
        bad[list(ep.nonfinite_frames)] = True
        # Joints outside the model's limits (a calibration offset, a wrapped encoder): IK cannot
        # return there, so such frames are kept original and counted, like NaN frames.
        raw = np.asarray(ep.state, np.float64)
        for arm in profile.arms:
            q = raw[:, arm.state_indices]
            ak = kin.arms[arm.name]
            with np.errstate(invalid="ignore"):
                bad |= np.any((q < ak.lower - 1e-6) | (q > ak.upper + 1e-6), axis=1)
        state = _fill_nonfinite(raw, bad)
        action = _fill_nonfinite(np.asarray(ep.action, np.float64), bad)
        cache = run.contact_cache
        if ep.episode_index not in cache:
            cache.clear()  # one episode at a time: its twins are made one after another
            cache[ep.episode_index] = run.contact.detect(_contact_inputs(ep, float(source.fps))).per_arm
        flags = cache[ep.episode_index]
        twin_cfg = twin_perturb_config(perturb, twin)
        rel = relabel_episode(kin, state, action, flags, twin_cfg, episode_index=ep.episode_index, twin=twin)
        rows = np.flatnonzero(rel.augmented & ~bad)
        stats["frames"] += n
        stats["contact_frames"] += int(rel.contact.sum())
        stats["infeasible"] += int((rel.selected & ~rel.augmented & ~bad).sum())
        stats["skipped_invalid"] += int((rel.selected & bad).sum())
        stats["augmented"] += len(rows)

        frames = ep.copy_frames()
        replaced: list[dict[str, Any]] = []
        if len(rows):
            arms = [a.name for a in profile.arms]
            rgb = {"left": ep.left_rgb, "right": ep.right_rgb}
            depth = {"left": ep.left_depth, "right": ep.right_depth} if layout.has_depth else None
            intr = {a.name: a.wrist_camera.intrinsics for a in profile.arms}
            masks = None
            if mount_masks is not None:
                # the held object is found over the frames around each row: then every frame's mask is needed
                held = depth is not None and self.cfg.held_object_masks and bool(rel.contact[rows].any())
                frames_of = np.arange(n) if held else rows
                masks = {}
                for arm in profile.arms:
                    a = arm.name
                    opening = None if arm.gripper_state_index is None else state[frames_of, arm.gripper_state_index]
                    dep = None if depth is None else depth[a][frames_of]
                    grip, fixed_mount = mount_masks.with_mount(a, opening, len(frames_of), dep, rel.contact[frames_of])
                    if held:
                        grip = grip | held_object_masks(
                            depth[a],
                            rgb[a],
                            rel.contact,
                            fixed_mount,
                            camera_poses=rel.source_camera_pose[a],
                            intrinsics=_intrinsics_matrix(intr[a], rgb[a].shape[2], rgb[a].shape[1]),
                        )
                    masks[a] = grip[rows] if held else grip
            labels = motions = None
            if scene is not None and depth is not None:  # the other arm moves too (its relabelled joints)
                labels, motions = scene.for_relabel(rel, rows, state, {a: depth[a][rows] for a in arms}, intr, masks)
            batch = SynthesisBatch(
                images={a: rgb[a][rows] for a in arms},
                perturbations={a: rel.camera_perturbation[a][rows] for a in arms},
                intrinsics=intr,
                depth=None if depth is None else {a: depth[a][rows] for a in arms},
                gripper_masks=masks,
                part_labels=labels,
                part_motions=motions,
                sim=None
                if env is None
                else sim_context_from_relabel(env, rel, rows, np.asarray(ep.frames["sim.state"]), profile),
            )
            out = synth(batch, seed=synthesis_noise_seed(run.noise_seed, ep.episode_index, twin))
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
        info = {**rel.summary(), "replace_phase": int(twin_cfg.replace_phase)}
        return AugmentedEpisode(frames=frames, tasks=list(ep.tasks), replaced_frames=replaced, info=info)
