"""The shared, cached per-task steps: training demos, extra demos, fine-tuned models, augmented sets, the
policy's view of each. Every one is built once per work dir by ``build_step`` and reused by every cell."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

from .configs import (
    LEARNED,
    MASKED_SYNTHESIZERS,
    MEASURED_SAMPLER_STEPS,
    MODEL_INIT,
    POLICY_TEMPLATE,
    REPO,
    VARIANTS,
    BenchConfig,
    augment_k,
    augment_seed,
    mask_settings,
    sampler_settings,
    synthesizer_of,
)
from .runner import DONE, build_step, cli, done_marker, run_logged


def model_fingerprint(model: str) -> str | None:
    """What identifies a synthesis model, so that a re-trained bundled model or a rebuilt fine-tune with other
    parameters invalidates the augmented datasets made with the old one.

    A bundled model is its files (names, sizes, model_index.json). A fine-tune this benchmark built is its build
    step's parameters (which hold its init's fingerprint): hashing its files would tie the fingerprint to what a
    rebuild never reproduces (sample grids, logs, the absolute paths in model_index.json), and a fresh checkout
    rebuilding a fine-tune with the same parameters would look like another model.
    """
    import hashlib

    if model.startswith("bundled"):
        variant = model.partition(":")[2] or "dcoda"
        path = REPO / "lerobot_dcoda" / "models" / "bundled" / variant
    else:
        path = Path(model)
    if not path.is_dir():
        return None
    h = hashlib.sha256()
    if (marker := done_marker(path)) is not None:
        h.update(json.dumps(marker["params"], sort_keys=True).encode())
        return h.hexdigest()[:16]
    index = path / "model_index.json"
    # The index's sampling default is no part of the model (augment is told its steps: sampler_steps); written as
    # the first cells saw it, so that changing the package's default does not invalidate the ledger's cells.
    info = json.loads(index.read_text()) if index.is_file() else None
    if info is not None and "num_inference_steps" in info:
        info["num_inference_steps"] = MEASURED_SAMPLER_STEPS
    index_bytes = (json.dumps(info, indent=2) + "\n").encode() if info is not None else b""
    for f in sorted(p for p in path.rglob("*") if p.is_file() and p.name != DONE):
        size = len(index_bytes) if f == index else f.stat().st_size
        h.update(f"{f.relative_to(path)}:{size}".encode())
    h.update(index_bytes)
    return h.hexdigest()[:16]


class Task:
    """The shared, cached per-task steps under ``<work>/<task>/``; each built on first use."""

    def __init__(self, cfg: BenchConfig, work: Path, task: str) -> None:
        self.cfg, self.task, self.dir = cfg, task, work / task
        self.logs = self.dir / "logs"
        self.n_demos = cfg.demos_of(task)

    def _record_params(self) -> dict:
        c = self.cfg
        return {"task": self.task, "seed": c.demo_seed, "wrist_size": c.image_size, "front_size": c.front_size}

    def demos(self) -> Path:
        n, seed = self.n_demos, self.cfg.demo_seed
        params = {**self._record_params(), "episodes": n}

        def build(tmp: Path) -> None:
            run_logged(self._record_cmd(tmp, n, seed), self.logs / "record_demos.log")

        return build_step(self.dir / "demos", params, build, f"{self.task}: {n} training demos")

    def more_data(self) -> Path:
        """The training demos plus as many new ones (``record --resume``: seeds continue after theirs)."""
        n, seed = self.n_demos, self.cfg.demo_seed
        demos = self.demos()
        params = {**self._record_params(), "episodes": 2 * n, "base": done_marker(demos)["params"]}

        def build(tmp: Path) -> None:
            shutil.copytree(demos, tmp)
            (tmp / DONE).unlink()
            cmd = self._record_cmd(tmp, n, seed) + ["--resume"]
            run_logged(cmd, self.logs / "record_more_data.log")

        return build_step(self.dir / "more_data", params, build, f"{self.task}: {n} + {n} demos")

    def duplicate(self) -> Path:
        """The training demos twice over, unchanged: the control for what augmenting does besides relabelling.

        Original ∪ augmented has twice the episodes (at one step budget each distinct frame is seen half as
        often, from the same sample distribution); the twins also carry replaced states and new images. This
        set has the doubling alone (LeRobot's ``merge_datasets`` of the demos with themselves): what an
        augmented set gains or loses against it is the augmentation's, not the doubling's. Measured on lift
        tray at the CPU budget: 2, 8, 26% over three training seeds (none: 24, 20, 16, 8%): one run spans the
        whole range, so the identity / oracle gap there (4-8%) is within training-run variance, not ruled out.
        """
        from lerobot.datasets.dataset_tools import merge_datasets
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        demos = self.demos()
        params = {"base": done_marker(demos)["params"], "copies": 2}

        def build(tmp: Path) -> None:
            ds = LeRobotDataset(self.repo_id, root=demos)
            merge_datasets([ds, ds], output_repo_id=f"{self.repo_id}_duplicate", output_dir=tmp)

        return build_step(self.dir / "duplicate", params, build, f"{self.task}: demos twice over")

    def _record_cmd(self, root: Path, episodes: int, seed: int) -> list[str]:
        c = self.cfg
        return cli(
            "record", "--task", self.task, "--num-episodes", str(episodes), "--repo-id", self.repo_id,
            "--root", str(root), "--seed", str(seed), "--wrist-size", str(c.image_size),
            "--front-size", str(c.front_size),
        )  # fmt: skip

    @property
    def repo_id(self) -> str:
        return f"local/downstream_{self.task}"

    def model(self, variant: str) -> str:
        """The synthesis model for ``variant``: the bundled one, or it fine-tuned on the training demos."""
        c = self.cfg
        if c.fine_tune_steps <= 0:
            return MODEL_INIT[variant]
        demos = self.demos()
        params = {
            "variant": variant,
            "init": MODEL_INIT[variant],
            "denoiser_steps": c.fine_tune_steps,
            "autoencoder_steps": c.fine_tune_autoencoder_steps,
            "demos": done_marker(demos)["params"],
            # a re-trained bundled model rebuilds the fine-tunes made from it
            "init_fingerprint": model_fingerprint(MODEL_INIT[variant]),
        }

        def build(tmp: Path) -> None:
            cmd = cli(
                "train-model", "--repo-id", self.repo_id, "--root", str(demos), "--output-dir", str(tmp),
                "--variant", variant, "--init", MODEL_INIT[variant], "--denoiser-steps", str(c.fine_tune_steps),
                "--autoencoder-steps", str(c.fine_tune_autoencoder_steps), "--progress", "false", "--overwrite",
            )  # fmt: skip
            run_logged(cmd, self.logs / f"train_model_{variant}.log")

        what = f"{self.task}: {variant} model fine-tuned {c.fine_tune_steps} steps"
        return str(build_step(self.dir / "models" / variant, params, build, what))

    def augmented(self, method: str) -> Path:
        c = self.cfg
        demos = self.demos()
        synthesizer = synthesizer_of(method)
        assert synthesizer is not None, method
        variant = VARIANTS.get(method)
        extra = variant.flags if variant else ()
        model = self.model(synthesizer) if synthesizer in LEARNED else None
        k, seed = augment_k(c, method), augment_seed(c, method)
        params = {
            "synthesizer": synthesizer,
            "model": model,
            "k": k,
            "seed": seed,
            "demos": done_marker(demos)["params"],
        }
        if variant:
            params["augment_flags"] = list(variant.augment_flags)
        sampler: list[str] = []
        if model is not None:
            params["model_fingerprint"] = model_fingerprint(model)
            sampler = ["--num-inference-steps", str(c.sampler_steps)]
            params.update(sampler_settings(c, synthesizer))
        masks: list[str] = []  # identity / oracle read no masks: their commands do not pretend otherwise
        if synthesizer in MASKED_SYNTHESIZERS:
            masks = ["--held-object-masks" if c.held_object_masks else "--no-held-object-masks"]
            masks += ["--gripper-masks", c.gripper_masks]
        params.update(mask_settings(c, synthesizer))

        def build(tmp: Path) -> None:
            common = ["--repo-id", self.repo_id, "--root", str(demos), "--synthesizer", synthesizer]
            common += ["--k", str(k), "--seed", str(seed), *masks, *sampler, *extra]
            if model is not None:
                common += ["--model", model]
            out = ["--output-repo-id", f"{self.repo_id}_{method}", "--output-root", str(tmp), "--overwrite"]
            logfile = self.logs / f"augment_{method}.log"
            n = min(c.augment_workers, self.n_demos)
            if n <= 1:
                run_logged(cli("augment", *common, *out), logfile)
                return
            # Scale-out on many cores: n shard processes, then merge-shards (same result as one run).
            shards = [tmp.parent / f".{tmp.name}.shard{i}" for i in range(n)]
            procs = []
            for i, shard in enumerate(shards):
                shutil.rmtree(shard, ignore_errors=True)
                cmd = cli("augment", *common, "--output-root", str(shard), "--num-shards", str(n))
                cmd += ["--shard-index", str(i), "--overwrite"]
                fh = (self.logs / f"augment_{method}_shard{i}.log").open("w")
                procs.append((subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT), fh, cmd))
            failed = []
            for proc, fh, cmd in procs:
                if proc.wait() != 0:
                    failed.append(" ".join(cmd))
                fh.close()
            if failed:
                raise RuntimeError(f"augment shards failed: {failed}; logs in {self.logs}")
            merge = cli("merge-shards", "--repo-id", self.repo_id, "--root", str(demos), "--shards")
            run_logged(merge + [str(s) for s in shards] + out, logfile)
            for s in shards:
                shutil.rmtree(s, ignore_errors=True)

        return build_step(self.dir / "augmented" / method, params, build, f"{self.task}: augment {method}")

    def dataset(self, method: str) -> Path:
        """What ACT trains on for ``method``."""
        if method == "none":
            return self.demos()
        if method == "more_data":
            return self.more_data()
        if method == "duplicate":
            return self.duplicate()
        return self.augmented(method)

    def policy_view(self, method: str) -> Path:
        """``dataset(method)`` with only what ACT reads: the wrist cameras, the state and the action.

        LeRobotDataset decodes every video feature of a frame, used or not; the recorded and augmented
        datasets also carry wrist depth and the front camera, so training on them decoded five videos per
        sample where the policy needs two (measured: 0.33 -> 0.13 s of decoding per batch of 8, ~20% of a
        training step). LeRobot's own ``remove_feature`` (``lerobot-edit-dataset``) copies the rest unchanged
        (the kept videos byte for byte), so every method still trains on exactly its frames.
        """
        import yaml
        from lerobot.datasets.dataset_tools import remove_feature
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
        from lerobot.utils.constants import DEFAULT_FEATURES  # LeRobot's own columns, never removable

        src = self.dataset(method)
        spec = yaml.safe_load(POLICY_TEMPLATE.read_text())["policy"]
        keep = sorted({*spec["input_features"], *spec["output_features"]})
        size = self.cfg.policy_size
        params = {"source": done_marker(src)["params"], "keep": keep}
        if size != self.cfg.image_size:
            params["image_size"] = size

        def build(tmp: Path) -> None:
            ds = LeRobotDataset(f"{self.repo_id}_{method}", root=src)
            missing = [k for k in keep if k not in ds.meta.features]
            if missing:
                raise ValueError(f"{src} lacks the policy inputs {missing}")
            if size != self.cfg.image_size:
                downscaled(ds, keep, size, tmp, f"{self.repo_id}_{method}_policy")
                return
            drop = [k for k in ds.meta.features if k not in keep and k not in DEFAULT_FEATURES]
            remove_feature(ds, drop, output_dir=tmp, repo_id=f"{self.repo_id}_{method}_policy")

        return build_step(self.dir / "policy_view" / method, params, build, f"{self.task}: policy view of {method}")

    def shared_steps(self, method: str) -> list[str]:
        """The shared folders ``method`` needs, for --dry-run (nothing is built)."""
        steps = ["demos"]
        if method in ("more_data", "duplicate"):
            steps.append(method)
        synth = synthesizer_of(method)
        if synth in LEARNED and self.cfg.fine_tune_steps > 0:
            steps.append(f"models/{synth}")
        if synth is not None:
            steps.append(f"augmented/{method}")
        steps.append(f"policy_view/{method}")
        return steps

    def cached(self, step: str) -> bool:
        return done_marker(self.dir / step) is not None


def downscaled(ds, keep: list[str], size: int, out: Path, repo_id: str) -> None:
    """``keep`` of ``ds`` with its videos area-downscaled to ``size`` px, written as a new LeRobotDataset.

    A smaller policy input buys ACT steps on a CPU (~1.4x at 64 px: see ``policy_image_size``), while
    synthesis needs the bundled model's 128 px: so every method is recorded and augmented at 128 and only
    the policy's view is made small, the same way for all (``cv2.INTER_AREA``, as the evaluation env's
    ``wrist_render_size`` does).
    """
    import cv2
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {}
    for k in keep:
        ft = {key: val for key, val in ds.meta.features[k].items() if key != "info"}
        if ft["dtype"] in ("video", "image"):
            # stored as PNG frames: lossless (one more video encode at 64 px cost ~30 dB PSNR, as much as
            # the render gap wrist_render_size avoids) and nothing to decode per training step
            ft.update(dtype="image", shape=[size, size, ft["shape"][2]])
        features[k] = ft
    videos = [k for k in keep if features[k]["dtype"] == "image"]
    new = LeRobotDataset.create(
        repo_id, fps=ds.fps, root=out, features=features, robot_type=ds.meta.robot_type, use_videos=False
    )
    for ep in range(ds.meta.total_episodes):
        row = ds.meta.episodes[ep]
        for i in range(int(row["dataset_from_index"]), int(row["dataset_to_index"])):
            item = ds[i]
            frame = {"task": item["task"]}
            for k in keep:
                x = item[k].numpy()
                if k in videos:  # CHW float in [0, 1] -> HWC uint8, downscaled
                    hwc = (x.transpose(1, 2, 0) * 255.0).round().clip(0, 255).astype("uint8")
                    x = cv2.resize(hwc, (size, size), interpolation=cv2.INTER_AREA)
                frame[k] = x
            new.add_frame(frame)
        new.save_episode()
    new.finalize()
