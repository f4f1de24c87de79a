"""Downstream benchmark (issue 6): does D-CODA make LeRobot ACT succeed more often in the simulator?

The paper's comparison, measured here. Per task: record N training demos (seeds from 0, disjoint from the
evaluation seeds at 100000), fine-tune the synthesis model on them (``dcoda``/``dmd`` only), augment them with
each synthesizer, then train ACT with identical settings and step budget on

- ``none``: the original demos alone;
- ``dcoda`` / ``dmd`` / ``identity`` / ``warp`` / ``oracle``: original ∪ augmented (the ``augment`` output holds the
  originals plus their twins);
- ``more_data``: the original demos plus N extra real demos (the upper bound the paper calls "ACT (more data)"),

and evaluate every policy with ``lerobot-eval`` in the MuJoCo env on the same evaluation seeds. A *cell* is
(task, method, training seed).

Resumable at every level, because the CPU config takes many hours over several sittings: each shared per-task
step (demos, extra demos, fine-tuned model, augmented dataset) is built in a scratch folder and moved into
place with a marker of its parameters, so a rerun reuses it and an interrupted one rebuilds it from scratch;
each cell writes ``cells/<method>_seed<S>/result.json`` when done, so a rerun skips it; a cell interrupted
mid-training continues from its last ACT checkpoint (``lerobot-train --resume``), and one whose resume fails
starts again cleanly. Whatever is done at any moment can be summarised (``--report-only``): the table, the
JSON and the chart show the finished cells and mark the missing ones.

    .venv/bin/python benchmarks/downstream.py --config cpu --dry-run          # list the cells and shared steps
    .venv/bin/python benchmarks/downstream.py --config cpu                    # run (resumes where it stopped)
    .venv/bin/python benchmarks/downstream.py --config cpu --report-only      # table/JSON/PNG from what is done
    .venv/bin/python benchmarks/downstream.py --config cpu --tasks coordinated_lift_ball --methods none,dcoda \\
        --seeds 0 --steps 200 --eval-episodes 5       # a probe: its own work dir, ledger and summary

A command line that changes what a config measures (``--steps``, ``--demos``, ``--policy`` ...) names the run
after its overrides (``cpu+steps=200``: ``outputs/downstream/cpu+steps=200/``, ``downstream_cpu+steps=200.json``,
``downstream_cells/cpu+steps=200/``), so a probe never replaces the config's committed results.

Configs: ``cpu`` is sized for the 2-core development machine (the issue asks <= 20 minutes per cell; each
cell's train and eval seconds are in the JSON's ``cells``; what is reduced vs the paper is printed and stored in
the JSON under ``config.reduced_vs_paper``); ``cpu64`` is ``cpu`` with ACT trained and evaluated at 64 px (the
same 128 px demos and augmented sets, area-downscaled: about half the time per cell, so twice the training
seeds per sitting; its summary is downstream_cpu64.json); ``cpu64te`` evaluates cpu64's trained cells again with
ACT's temporal ensembling (a query every control step; no training: it shares cpu64's work dir); ``cpu64val``
is cpu64 at 3000 steps with the paper's checkpoint protocol (every 500-step checkpoint evaluated on 20
validation episodes from seed 200000, the best one on the test episodes; ``--val-episodes`` adds it to any
config); ``gpu`` is the paper's scale
(100 demos, 128 px, the ACT hyperparameters of ``policies/``) for a GPU machine; ``benchmarks/downstream_gpu.sh``
runs a 10-minute slice of it.

Writes benchmarks/results/downstream.json (``success``: task -> method -> per-seed success rates in [0, 1] of the
finished cells, ``success_seeds`` the matching seeds, ``missing`` the unfinished cells, ``cells`` the per-cell
details, ``vs_none`` each method's gap to ``none`` paired by training seed with its noise, ``target`` the
issue's target on those gaps, ``config``, machine info) and benchmarks/results/downstream.png (bar chart, mean ±
std over seeds).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import fcntl
import json
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, table, write_result  # noqa: E402

from lerobot_dcoda.dataset.writer import write_json  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
POLICY_TEMPLATE = REPO / "policies" / "act_dcoda_chunk15.yaml"
# What a config runs unless --methods says otherwise: the issue's methods. The diagnostics answer one question
# each and are asked for by name; a default run of them would add 4 x 9 cells that the issue does not need.
ISSUE_METHODS = ("none", "dcoda", "dmd", "identity", "warp", "oracle", "more_data")
METHODS = (
    *ISSUE_METHODS,
    *("dcoda_paper_rot", "identity_small", "identity_nomove", "duplicate"),  # diagnostics: VARIANTS, Task.duplicate
)
SYNTHESIZERS = ("dcoda", "dmd", "identity", "warp", "oracle")
# Augmentation variants: method -> (synthesizer, extra `augment` flags). dcoda_paper_rot: the paper's stated
# +-0.5 rad contactless rotation bound instead of the code's +-0.5 deg default (issue 3 asks the default to be
# chosen by measurement in the model benchmark, nvs_quality's by_range, and downstream: this cell).
# identity_small: relabelling alone with 3-5 mm camera moves instead of 1-2 cm. On the CPU budget lift tray's
# identity (and oracle) sets trained worse than none (4, 8% vs 24, 20% over training seeds 0-1): does a
# smaller state displacement hurt less? (Contact-rich frames may find no feasible shared move that small and
# stay original: the augmented set's dcoda.json counts them.) It did not (6%). identity_nomove: the whole
# augment pipeline (twins written, every k-th state relabelled by IK) with a camera move of at most 0.1 mm and
# no rotation (joint changes ~3e-4 rad, against ~0.02 rad per control step): it scores like `duplicate` if
# the perturbation is what costs lift tray its points, like `identity` if something else in the twins does.
VARIANTS: dict[str, tuple[str, tuple[str, ...]]] = {
    "dcoda_paper_rot": ("dcoda", ("--rotation-bound", "paper")),
    "identity_small": ("identity", ("--min-translation", "0.003", "--max-translation", "0.005")),
    "identity_nomove": ("identity", ("--min-translation", "0", "--max-translation", "0.0001", "--rotation-bound", "0")),
}


def synthesizer_of(method: str) -> str | None:
    """The synthesizer an augmented method uses (None for the unaugmented ones)."""
    if method in VARIANTS:
        return VARIANTS[method][0]
    return method if method in SYNTHESIZERS else None


LEARNED = ("dcoda", "dmd")
# the synthesizers that read gripper masks (held-object masks change their output)
MASKED_SYNTHESIZERS = ("dcoda", "dmd", "warp")
# The model a fine-tune starts from (and what augment uses when fine_tune_steps is 0).
MODEL_INIT = {"dcoda": "bundled", "dmd": "bundled:dmd"}
# ACT chunk size per task, as in the paper's appendix: 15 for Lift Tray / Push Box, 60 for Dual Push Buttons /
# Straighten Rope; Lift Ball was not tuned there (PerAct2's default, 10). Tasks the paper lacks: 15.
CHUNK = {
    "coordinated_lift_ball": 10,
    "coordinated_lift_tray": 15,
    "coordinated_push_box": 15,
    "dual_push_buttons": 60,
    "bimanual_straighten_rope": 60,
}
EVAL_SEED = 100000  # `lerobot-dcoda eval`'s default; recording starts at 0
VAL_SEED = 200000  # checkpoint selection's episodes: neither trained on nor the test episodes
DONE = ".bench_done.json"


# The learned synthesizers' DDIM steps the first cells were sampled with: a config at another number records it
# in its cells' settings and augmented sets' parameters; at this one neither changes (the ledger keeps them).
MEASURED_SAMPLER_STEPS = 10


@dataclasses.dataclass
class BenchConfig:
    """Everything that decides a result; stored in the JSON and in every cell's result (a change reruns it)."""

    name: str
    tasks: list[str]
    methods: list[str]
    seeds: list[int]
    demos: int  # training demos per task (more_data adds as many again)
    image_size: int  # wrist cameras as recorded and augmented (the bundled model wants 128)
    steps: int  # ACT optimisation steps, the same for every method
    batch_size: int
    eval_episodes: int
    eval_batch_size: int  # environments lerobot-eval steps at once
    policy: dict  # overrides of policies/act_dcoda_chunk15.yaml's `policy` section (chunk size: per task)
    device: str
    num_workers: int
    save_freq: int  # ACT checkpoints: an interrupted cell resumes from the last one
    fine_tune_steps: int  # denoiser steps of train-model on the training demos; 0 = the bundled model as is
    fine_tune_autoencoder_steps: int
    augment_workers: int  # parallel augment shards (merged with merge-shards); 1 on 2 cores
    k: int = 6
    augment_seed: int = 0
    demo_seed: int = 0
    eval_seed: int = EVAL_SEED
    # The paper's protocol: every checkpoint (each save_freq steps) is evaluated on this many validation episodes
    # (seeds from val_seed, disjoint from training and test seeds) and the best is evaluated on the test
    # episodes. 0: the last checkpoint is evaluated, as in the cpu configs, whose cells were measured so.
    val_episodes: int = 0
    val_seed: int = VAL_SEED
    front_size: int = 64  # the front camera is recorded but no policy input: small to save rendering
    # Evaluation renders no front camera (0): the policies read only the wrists, and the front view cost ~40%
    # of an evaluation step (lerobot-eval's videos then show both wrist views). Outcomes do not depend on it.
    eval_front_size: int = 0
    # augment's held-object masks (its default since 2026-12-16); a config measured before keeps them off
    held_object_masks: bool = True
    # augment --gripper-masks: "auto" (hybrid on this rig since 2026-12-16); a config measured before keeps
    # "mount", what auto was then
    gripper_masks: str = "auto"
    # DDIM steps of dcoda / dmd in augment. The cpu configs' cells were measured at 10, the package default until
    # 2026-12-18 (now 1: nvs_quality measured it better); pinned so that one comparison keeps one sampler.
    sampler_steps: int = MEASURED_SAMPLER_STEPS
    reduced_vs_paper: list[str] = dataclasses.field(default_factory=list)
    # The wrist size ACT trains and is evaluated at (0: image_size). Smaller: every method's policy view is
    # area-downscaled from its 128 px set (PNG frames), and evaluation renders at image_size and downscales
    # the same way. Measured on 2 cores, ACT dim 256, batch 8: 0.52 s per step at 64 px (update 0.41, data
    # 0.10) vs ~0.75 at 128 px: the backbone is not most of a step, so 64 px buys ~1.4x the steps, not 4x.
    policy_image_size: int = 0
    # Overrides of the trained policy's config at evaluation only (lerobot-eval's --policy.<key>), e.g. ACT's
    # temporal ensembling: the same checkpoints, executed differently, so a config that differs from another
    # only here re-evaluates that config's trained cells (work_name) instead of training them again.
    eval_policy: dict = dataclasses.field(default_factory=dict)
    # the config whose work dir (demos, augmented sets, trained cells) this one shares ("": its own)
    work_name: str = ""
    # Training demos of the tasks that need another number than ``demos`` (task -> demos). A task whose
    # baseline learns nothing from ``demos`` measures noise around 0 for every method; more demos of that task
    # alone keep the other tasks' cells (and their ledger) as they are.
    task_demos: dict = dataclasses.field(default_factory=dict)
    # what the command line changed of the named config's settings (make_config): such a run's default work dir,
    # ledger and summary are its own (see default_paths), never the named config's committed ones
    cli_overrides: list = dataclasses.field(default_factory=list)

    @property
    def policy_size(self) -> int:
        return self.policy_image_size or self.image_size

    def demos_of(self, task: str) -> int:
        return int(self.task_demos.get(task, self.demos))


PAPER = (
    "paper: 100 demos, 128x128 wrist RGB, ACT dim 512 / ff 3200 / 4 enc / 7 dec layers, batch 16, lr 1e-5, "
    "checkpoint every 2k up to 260k iterations, best of 25 validation episodes, 25 test episodes"
)

_CPU = BenchConfig(
    name="cpu",
    tasks=["coordinated_lift_ball", "coordinated_lift_tray", "dual_push_buttons"],
    methods=list(ISSUE_METHODS),
    seeds=[0, 1, 2],
    demos=10,
    image_size=128,
    steps=1500,
    batch_size=8,
    eval_episodes=50,
    eval_batch_size=5,
    # lr 1e-4 (paper 1e-5): at 1e-5, 1500 steps left ACT at l1 0.19 and 0/30 successes on lift-ball
    policy={
        "dim_model": 256,
        "dim_feedforward": 1024,
        "n_decoder_layers": 1,
        "optimizer_lr": 1e-4,
        "optimizer_lr_backbone": 1e-4,
    },
    device="cpu",
    num_workers=0,
    save_freq=500,
    fine_tune_steps=300,
    fine_tune_autoencoder_steps=0,
    augment_workers=1,
    # its cells were measured before held-object masks and hybrid gripper masks were augment's defaults:
    # kept as they were (not a reduction)
    held_object_masks=False,
    gripper_masks="mount",
    reduced_vs_paper=[
        "10 training demos per task (paper 100); more_data adds 10 (paper 100)",
        "ACT dim_model 256, dim_feedforward 1024, 1 decoder layer (paper 512 / 3200 / 7), batch 8 (paper 16)",
        "ACT lr 1e-4 for policy and backbone (paper 1e-5: too slow for 1500 steps, 0/30 on lift-ball)",
        "1500 ACT steps, last checkpoint evaluated (paper: up to 260k, best checkpoint on validation)",
        "50 evaluation episodes per cell (paper 25 test episodes)",
        "synthesis model: bundled, fine-tuned 300 denoiser steps on the 10 demos (paper: trained per task)",
        "images kept at 128 px (the bundled synthesis model is trained at 128)",
    ],
)

_CPU64 = dataclasses.replace(
    _CPU,
    name="cpu64",
    policy_image_size=64,
    held_object_masks=True,
    gripper_masks="auto",
    # 10 push-buttons demos taught the baseline nothing (none: 2%, 1/50, at 64 px; 0% for all five methods in
    # "cpu"): the buttons spawn over 24 x 36 cm and a press needs ~2 cm, which 10 demos do not cover. The
    # step budget stays 1500, so a cell costs the same; only recording and augmenting take longer.
    task_demos={"dual_push_buttons": 30},
    reduced_vs_paper=[
        "10 training demos per task, 30 on dual_push_buttons (paper 100); more_data adds as many (paper 100)",
        *_CPU.reduced_vs_paper[1:-2],
        "synthesis model: bundled, fine-tuned 300 denoiser steps on the training demos (paper: trained per task)",
        "ACT trains and is evaluated at 64x64 wrist images (paper 128): every set is recorded and augmented "
        "at 128 px (the bundled synthesis model's size) and area-downscaled for the policy",
    ],
)

CONFIGS = {
    # Per cell on 2 cores (measured 2026-12-16 on lift ball; each cell's seconds are in the JSON's `cells`):
    # ACT at 128 px, dim 256, batch 8: 0.63-0.71 s per step on the policy view (wrists, state, action; video
    # decoding 0.13 s per batch of 8 of it, 0.33 s with depth and front decoded too; a worker process was no
    # faster: it competes for the same 2 cores); evaluation with 5 async envs and no front camera ~2.7 s
    # per episode (12.5 s per full-length one with 1 env and the front camera). Cells: none 17.7 + 2.3 min,
    # dcoda 16.7 + 2.3, identity 15.6 + 2.2: within the issue's 20 min, barely, on an otherwise idle
    # machine. Fewer steps do not work: at 900 steps ACT's loss was still 5.8 (1.56 at 1500) and `none`
    # succeeded 1/50 (downstream_cells/cpu_900steps/). The first config (1500 steps, 30 episodes, 1 env,
    # every feature decoded) took ~31 min per cell (downstream_cpu_1500steps.json).
    "cpu": _CPU,
    # ACT at 64 px: the same 128 px demos and augmented sets as "cpu" (the bundled synthesis model's size), each
    # area-downscaled for the policy; evaluation renders 128 px and downscales the same way. Measured
    # 2026-12-17 on lift ball, none, seed 0: 0.33 s per ACT step (update 0.27, data 0.06) vs 0.63-0.75 at
    # 128 px, so a cell trains in ~8.5 min and evaluates in 2; success 26% at 1500 steps and 24% at 3000
    # (checkpoints of one run), vs 16% for the 128 px cell: the smaller view costs the policy nothing here,
    # and at half the time per cell a comparison gets twice the training seeds. Masks: augment's defaults.
    "cpu64": _CPU64,
    # cpu64's trained cells, executed with ACT's temporal ensembling (the ACT paper's inference: a policy query
    # every control step, each step's action the exponentially weighted mean of every chunk predicting it,
    # coefficient 0.01 as there) instead of open-loop chunks of 10 actions. Evaluation only: it asks whether
    # the run-to-run spread of cpu64 (0 vs 26% for one method between training seeds) is in how a chunked
    # policy executes, and whether the methods' order holds under the smoother controller.
    "cpu64te": dataclasses.replace(
        _CPU64,
        name="cpu64te",
        work_name="cpu64",
        eval_policy={"n_action_steps": 1, "temporal_ensemble_coeff": 0.01},
    ),
    # cpu64 under the paper's checkpoint protocol: 3000 ACT steps, a checkpoint every 500, each evaluated on 20
    # validation episodes (seeds 200000+), the best one evaluated on the 50 test episodes. Why: cpu64's fixed
    # budget favours one task or the other (10 demos, seeds 0-2: from 1500 to 3000 steps lift ball's none goes
    # 12.0 -> 20.0% and dcoda 18.0 -> 36.0%, while lift tray's none goes 36 -> 26 and 32 -> 20 on seeds 0 and 1),
    # and the augmented sets, twice the frames, peak later than the originals. ~4 min more per cell than a plain
    # 3000-step cell (120 validation episodes). Its own work dir: its cells keep their candidates until chosen.
    "cpu64val": dataclasses.replace(
        _CPU64,
        name="cpu64val",
        steps=3000,
        save_freq=500,
        val_episodes=20,
        reduced_vs_paper=[
            *[r for r in _CPU64.reduced_vs_paper if "ACT steps" not in r],
            "3000 ACT steps, a checkpoint every 500 chosen on 20 validation episodes (paper: every 2k up to 260k, "
            "best of 25 validation episodes)",
        ],
    ),
    # the paper's scale on a GPU: what differs from the CPU config
    "gpu": dataclasses.replace(
        _CPU,
        name="gpu",
        demos=100,
        steps=20000,
        batch_size=16,
        eval_episodes=50,
        eval_batch_size=10,
        policy={},
        device="cuda",
        num_workers=4,
        save_freq=5000,
        fine_tune_steps=2000,
        augment_workers=8,
        sampler_steps=1,  # the package default (nvs_quality's best); no gpu cell was measured at 10
        held_object_masks=True,
        gripper_masks="auto",
        reduced_vs_paper=[
            "20k ACT steps, last checkpoint evaluated (paper: up to 260k, best checkpoint on validation)",
            "synthesis model: bundled, fine-tuned 2000 denoiser steps per task (paper: trained per task)",
        ],
    ),
}


# ----------------------------------------------------------------------------------------------- helpers


def log(msg: str) -> None:
    print(f"[downstream {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def _kill_group(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def run_logged(cmd: list[str], logfile: Path, env: dict | None = None, timeout: float | None = None) -> None:
    """Run a child with its output in ``logfile``; raise with the log's tail on failure (the cell stays unfinished).

    ``timeout``: seconds, after which the child's whole process group is killed and the call fails. A vector-env
    worker that dies natively (a MuJoCo worker once aborted on heap corruption) leaves lerobot-eval waiting on
    its pipe forever with idle cores; without a limit one such cell stalls a run of many hours.
    """
    logfile.parent.mkdir(parents=True, exist_ok=True)
    with logfile.open("a") as fh:
        fh.write(f"\n$ {' '.join(cmd)}\n")
        fh.flush()
        # own session: the env workers lerobot-eval forks are killed with it
        proc = subprocess.Popen(
            cmd, stdout=fh, stderr=subprocess.STDOUT, env={**os.environ, **(env or {})}, start_new_session=True
        )
        try:
            rc = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            what = f"{' '.join(cmd[:6])} ...; log {logfile}"
            raise RuntimeError(f"timed out after {timeout:.0f} s (killed): {what}") from None
        except BaseException:  # interrupted: leave no orphaned workers behind
            _kill_group(proc)
            raise
    if rc != 0:
        raise RuntimeError(f"exit {rc}: {' '.join(cmd[:6])} ...; log {logfile}:\n{logfile.read_text()[-3000:]}")


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "lerobot_dcoda.cli.main", *args]


def done_marker(path: Path) -> dict | None:
    f = path / DONE
    return json.loads(f.read_text()) if f.is_file() else None


def build_step(path: Path, params: dict, build, what: str) -> Path:
    """Reuse ``path`` when its marker says it was built with ``params``; else build it in a scratch sibling.

    The scratch folder is moved into place only when complete, so an interrupted build leaves nothing that
    a rerun could mistake for a result.
    """
    marker = done_marker(path)
    if marker is not None and marker.get("params") == params:
        log(f"reusing {what}: {path}")
        return path
    if marker is not None:
        log(f"{what}: cached at {path} with other parameters; rebuilding")
    tmp = path.parent / f".{path.name}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    log(f"building {what} ...")
    build(tmp)
    seconds = time.perf_counter() - t0
    (tmp / DONE).write_text(json.dumps({"params": params, "seconds": seconds}, indent=2))
    shutil.rmtree(path, ignore_errors=True)
    os.replace(tmp, path)
    log(f"built {what} in {seconds:.0f} s")
    return path


# ------------------------------------------------------------------------------------------ shared steps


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
        extra = VARIANTS[method][1] if method in VARIANTS else ()
        model = self.model(synthesizer) if synthesizer in LEARNED else None
        params = {
            "synthesizer": synthesizer,
            "model": model,
            "k": c.k,
            "seed": c.augment_seed,
            "demos": done_marker(demos)["params"],
        }
        if extra:
            params["augment_flags"] = list(extra)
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
            common += ["--k", str(c.k), "--seed", str(c.augment_seed), *masks, *sampler, *extra]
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


# ------------------------------------------------------------------------------------------------- cells


def policy_file(cfg: BenchConfig, work: Path, task: str) -> Path:
    """The ACT config for ``task``: policies/act_dcoda_chunk15.yaml with this config's overrides and chunk size."""
    import yaml

    spec = yaml.safe_load(POLICY_TEMPLATE.read_text())
    chunk = CHUNK.get(task, 15)
    spec["policy"].update({**cfg.policy, "chunk_size": chunk, "n_action_steps": chunk, "device": cfg.device})
    for key in ("observation.images.left_wrist", "observation.images.right_wrist"):
        spec["policy"]["input_features"][key]["shape"] = [3, cfg.policy_size, cfg.policy_size]
    spec["batch_size"] = cfg.batch_size
    spec["num_workers"] = cfg.num_workers
    path = work / f"policy_{task}.yaml"
    text = yaml.safe_dump(spec, sort_keys=False)
    if not path.is_file() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return path


EVAL_SETTINGS = ("eval_episodes", "eval_seed", "eval_policy")


def training_settings(settings: dict) -> dict:
    """The part of a cell's settings its trained policy depends on (a change of evaluation only re-evaluates)."""
    return {k: v for k, v in settings.items() if k not in EVAL_SETTINGS}


def cell_settings(cfg: BenchConfig, task: str, method: str, seed: int) -> dict:
    """What a cell's result depends on; a finished cell with other settings is run again."""
    return {
        "task": task,
        "method": method,
        "seed": seed,
        "demos": cfg.demos_of(task),
        "image_size": cfg.image_size,
        "steps": cfg.steps,
        "batch_size": cfg.batch_size,
        "policy": {**cfg.policy, "chunk_size": CHUNK.get(task, 15)},
        "eval_episodes": cfg.eval_episodes,
        "eval_seed": cfg.eval_seed,
        "fine_tune_steps": cfg.fine_tune_steps if synthesizer_of(method) in LEARNED else None,
        "k": cfg.k if synthesizer_of(method) is not None else None,
        **({"augment_flags": list(VARIANTS[method][1])} if method in VARIANTS else {}),
        **mask_settings(cfg, synthesizer_of(method)),
        **sampler_settings(cfg, synthesizer_of(method)),
        **({"policy_image_size": cfg.policy_size} if cfg.policy_size != cfg.image_size else {}),
        **({"eval_policy": dict(cfg.eval_policy)} if cfg.eval_policy else {}),
        # absent when 0, so the cells measured before selection existed keep their settings
        **({"selection": selection_settings(cfg)} if cfg.val_episodes else {}),
    }


def selection_settings(cfg: BenchConfig) -> dict:
    """What the chosen checkpoint depends on. A training setting: the candidates are dropped after a cell, so
    another selection needs another training run."""
    return {"val_episodes": cfg.val_episodes, "val_seed": cfg.val_seed, "save_freq": cfg.save_freq}


def mask_settings(cfg: BenchConfig, synthesizer: str | None) -> dict:
    """The mask settings that change what ``synthesizer`` makes, where they differ from what the first cells
    were measured under (no held-object masks, fixed-mount gripper masks): absent, a finished cell's settings
    and its augmented set's parameters stay what they were, so the ledger keeps it."""
    if synthesizer not in MASKED_SYNTHESIZERS:
        return {}
    out: dict = {"held_object_masks": True} if cfg.held_object_masks else {}
    if cfg.gripper_masks != "mount":
        out["gripper_masks"] = cfg.gripper_masks
    return out


def sampler_settings(cfg: BenchConfig, synthesizer: str | None) -> dict:
    """The learned synthesizers' DDIM steps where they differ from the first cells' (absent: as measured)."""
    if synthesizer not in LEARNED or cfg.sampler_steps == MEASURED_SAMPLER_STEPS:
        return {}
    return {"num_inference_steps": cfg.sampler_steps}


def cell_dir(work: Path, task: str, method: str, seed: int) -> Path:
    return work / task / "cells" / f"{method}_seed{seed}"


def ledger_file(ledger: Path, task: str, method: str, seed: int) -> Path:
    return ledger / task / f"{method}_seed{seed}.json"


def _valid(res: dict, cfg: BenchConfig, work: Path, task: str, method: str, seed: int) -> bool:
    if res.get("settings") != cell_settings(cfg, task, method, seed):
        return False
    # Trained on a dataset that has since been rebuilt with other parameters (other demos, another model)?
    # Only the parameters count: a rebuild with the same ones (a fresh checkout) gives the same dataset.
    # ``dataset`` is relative to the work dir (older results hold an absolute path: it resolves the same).
    current = done_marker(work / res["dataset"]) if res.get("dataset") else None
    stored = res.get("dataset_marker")
    return current is None or stored is None or stored.get("params") == current.get("params")


def finished(work: Path, cfg: BenchConfig, task: str, method: str, seed: int, ledger: Path) -> dict | None:
    """A finished cell's result: from the work dir, else from the committed ledger.

    The work dir (checkpoints, datasets) is a cache that a fresh checkout does not have; the ledger
    (``benchmarks/results/downstream_cells/<config>/``, one small JSON per cell, written by ``run_cell`` and
    committed) is what lets a comparison that takes many sittings accumulate across machines.
    """
    for f in (cell_dir(work, task, method, seed) / "result.json", ledger_file(ledger, task, method, seed)):
        if f.is_file() and _valid(res := json.loads(f.read_text()), cfg, work, task, method, seed):
            return res
    return None


def trained_step(train: Path) -> int | None:
    f = train / "checkpoints" / "last" / "training_state" / "training_step.json"
    try:
        return int(json.loads(f.read_text())["step"])
    except (OSError, ValueError, KeyError):
        return None


def train_policy(cfg: BenchConfig, work: Path, task: str, dataset: Path, seed: int, cdir: Path) -> Path:
    """ACT via ``lerobot-train``; continues an interrupted run from its last checkpoint, else starts clean."""
    train = cdir / "train"
    logfile = cdir / "train.log"
    fresh = [
        sys.executable, "-m", "lerobot.scripts.lerobot_train", f"--config_path={policy_file(cfg, work, task)}",
        f"--dataset.repo_id=local/downstream_{task}", f"--dataset.root={dataset}", f"--policy.device={cfg.device}",
        f"--steps={cfg.steps}", f"--save_freq={min(cfg.save_freq, cfg.steps)}", f"--seed={seed}",
        f"--output_dir={train}", "--wandb.enable=false", "--policy.push_to_hub=false",
    ]  # fmt: skip
    step = trained_step(train)
    if step is not None and step >= cfg.steps:
        return train
    if step is not None:
        log(f"  resuming ACT training at step {step}/{cfg.steps}")
        resume = [
            sys.executable, "-m", "lerobot.scripts.lerobot_train",
            f"--config_path={train / 'checkpoints' / 'last' / 'pretrained_model' / 'train_config.json'}",
            "--resume=true", f"--steps={cfg.steps}",
        ]  # fmt: skip
        try:
            run_logged(resume, logfile)
            if (trained_step(train) or 0) >= cfg.steps:
                return train
        except RuntimeError as err:
            log(f"  resume failed ({str(err).splitlines()[0]}); training again from scratch")
    shutil.rmtree(train, ignore_errors=True)
    (cdir / "validation.json").unlink(missing_ok=True)  # rates of checkpoints that no longer exist
    run_logged(fresh, logfile)
    if (trained_step(train) or 0) < cfg.steps:
        raise RuntimeError(f"lerobot-train ended before step {cfg.steps}; see {logfile}")
    return train


def training_summary(logfile: Path) -> dict:
    """The last logged loss and epoch of ``lerobot-train`` (is a policy under-trained? how often did it see the
    data? -- original ∪ augmented has twice the frames, so the same step budget is half the epochs)."""
    found = re.findall(r"step:(\S+) smpl:\S+ ep:\S+ epch:([0-9.]+) loss:([0-9.]+)", logfile.read_text(errors="replace"))
    if not found:
        return {}
    _, epochs, loss = found[-1]
    return {"final_train_loss": float(loss), "epochs": float(epochs)}


def evaluate(
    cfg: BenchConfig,
    task: str,
    policy: Path,
    cdir: Path,
    *,
    episodes: int | None = None,
    seed: int | None = None,
    name: str = "eval",
) -> dict:
    """``lerobot-dcoda eval`` (lerobot-eval with the gym_dcoda plugin) of the checkpoint ``policy``: on the shared
    test seeds, unless told others (checkpoint selection's validation episodes)."""
    episodes = cfg.eval_episodes if episodes is None else episodes
    seed = cfg.eval_seed if seed is None else seed
    out = cdir / name
    shutil.rmtree(out, ignore_errors=True)
    cmd = cli(
        "eval", "--policy-path", str(policy), "--task", task,
        "--n-episodes", str(episodes), "--batch-size", str(min(cfg.eval_batch_size, episodes)), "--device", cfg.device,
        "--seed", str(seed), "--wrist-size", str(cfg.policy_size), "--front-size", str(cfg.eval_front_size),
        "--output-dir", str(out),
    )  # fmt: skip
    if cfg.policy_size != cfg.image_size:  # the pixels the policy was trained on: a large render, downscaled
        cmd += ["--wrist-render-size", str(cfg.image_size)]
    cmd += [f"--policy.{k}={json.dumps(v)}" for k, v in cfg.eval_policy.items()]  # passed on to lerobot-eval
    # Normal: 3-5 s per episode here. A hung or crashed evaluation is killed and run once more; the same seeds,
    # so the retry measures the same episodes.
    limit = 300 + 30 * episodes
    for attempt in (1, 2):
        try:
            run_logged(cmd, cdir / f"{name.partition('/')[0]}.log", timeout=limit)
            break
        except RuntimeError as err:
            if attempt == 2:
                raise
            log(f"  evaluation failed ({str(err).splitlines()[0][:120]}); evaluating once more")
            shutil.rmtree(out, ignore_errors=True)
    info = json.loads((out / "eval_info.json").read_text())
    overall = info.get("overall", info)
    successes = [bool(x) for t in info.get("per_task") or [] for x in (t.get("metrics") or {}).get("successes", [])]
    n = int(overall.get("n_episodes", len(successes)))
    if len(successes) != n:  # another lerobot-eval layout: the aggregate is authoritative
        successes = []
    rate = sum(successes) / n if successes else float(overall["pc_success"]) / 100.0
    return {"success_rate": rate, "n_episodes": n, "n_success": sum(successes) if successes else round(rate * n)}


def checkpoints(train: Path) -> dict[int, Path]:
    """A training run's kept checkpoints by step (lerobot-train names them by zero-padded step)."""
    root = train / "checkpoints"
    return {int(d.name): d / "pretrained_model" for d in sorted(root.iterdir()) if d.name.isdigit()}


def select_checkpoint(cfg: BenchConfig, task: str, train: Path, cdir: Path) -> tuple[int, dict]:
    """The paper's protocol: the checkpoint with the best success on the validation episodes (ties: the later).

    Why: a fixed step budget favours one task or the other (at 10 demos lift ball gains from 1500 to 3000 steps,
    lift tray loses), and the paper picks each policy's checkpoint on validation episodes. Every method gets
    the same candidates and episodes, so the budget stays identical. Each checkpoint's rate is stored in
    ``validation.json`` as it is measured, so an interrupted selection resumes, and a re-evaluation of the
    cell (other test episodes) reuses the choice after the candidates are gone.
    """
    f = cdir / "validation.json"
    rates = {int(k): v for k, v in json.loads(f.read_text()).items()} if f.is_file() else {}
    for step, policy in checkpoints(train).items():
        if step in rates:
            continue
        ev = evaluate(cfg, task, policy, cdir, episodes=cfg.val_episodes, seed=cfg.val_seed, name=f"val/{step}")
        rates[step] = ev["success_rate"]
        write_json(f, {str(k): v for k, v in sorted(rates.items())})
        log(f"  validation: step {step}: {100 * ev['success_rate']:.0f}% of {cfg.val_episodes}")
    if not rates:
        raise RuntimeError(f"no checkpoint to select under {train / 'checkpoints'}")
    best = max(rates, key=lambda k: (rates[k], k))
    return best, {"step": best, "val_episodes": cfg.val_episodes, "val_seed": cfg.val_seed, "val_success": rates}


def _trained_data(cdir: Path) -> dict | None:
    """The parameters of the dataset a cell's checkpoints were trained on (None: unknown).

    Cells trained before the policy view recorded only their result's ``dataset_marker``: that of the full
    dataset the view is made from (the same frames), so it counts as the view's source.
    """
    f = cdir / "dataset_marker.json"
    if f.is_file():
        return json.loads(f.read_text())
    r = cdir / "result.json"
    if r.is_file():
        return (json.loads(r.read_text()).get("dataset_marker") or {}).get("params")
    return None


def run_cell(cfg: BenchConfig, work: Path, task: Task, method: str, seed: int, ledger: Path) -> dict:
    cdir = cell_dir(work, task.task, method, seed)
    settings = cell_settings(cfg, task.task, method, seed)
    marker = cdir / "settings.json"
    dataset = task.policy_view(method)
    old = json.loads(marker.read_text()) if marker.is_file() else None
    trained_on = cdir / "dataset_marker.json"
    data = (done_marker(dataset) or {}).get("params")
    same_data = _trained_data(cdir) in (data, (data or {}).get("source"))
    if cdir.exists() and (old is None or training_settings(old) != training_settings(settings) or not same_data):
        # trained under other settings or on another dataset: its checkpoints must not be resumed or reused
        # (same training settings and data, other evaluation: the trained policy is evaluated again)
        shutil.rmtree(cdir)
    cdir.mkdir(parents=True, exist_ok=True)
    marker.write_text(json.dumps(settings, indent=2))
    trained_on.write_text(json.dumps(data, indent=2))
    # An earlier result (other evaluation settings: another config sharing this work dir, e.g. cpu64te) stays
    # until the new one replaces it: ``finished`` tells them apart by their settings, and a failed
    # re-evaluation then leaves the earlier config's cell finished.
    done_before = (trained_step(cdir / "train") or 0) >= cfg.steps  # only evaluated now (other evaluation)
    t0 = time.perf_counter()
    train = train_policy(cfg, work, task.task, dataset, seed, cdir)
    t1 = time.perf_counter()
    selection: dict = {}
    policy = train / "checkpoints" / "last" / "pretrained_model"
    if cfg.val_episodes:
        step, selection = select_checkpoint(cfg, task.task, train, cdir)
        policy = checkpoints(train)[step]
    t_sel = time.perf_counter()
    ev = evaluate(cfg, task.task, policy, cdir)
    t2 = time.perf_counter()
    result = {
        "settings": settings,
        **ev,
        **training_summary(cdir / "train.log"),
        "train_seconds": t1 - t0,  # of this invocation (a resumed cell counts only its remaining steps)
        "training_reused": done_before,
        "eval_seconds": t2 - t_sel,
        **({"selection": selection, "selection_seconds": t_sel - t1} if selection else {}),
        "dataset": str(dataset.relative_to(work)) if dataset.is_relative_to(work) else str(dataset),
        "dataset_marker": done_marker(dataset),
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    write_json(cdir / "result.json", result)
    write_json(ledger_file(ledger, task.task, method, seed), result)
    # Disk: ~70 MB of weights per cell at the CPU size, 3x that with the optimizer state, which only a resume
    # needs; keep the weights of the last checkpoint (what tells a rerun the cell is trained) and of the one
    # evaluated (the same, unless chosen on validation), and drop the rest.
    ckpts = train / "checkpoints"
    keep = {(ckpts / "last").resolve(), policy.parent.resolve()}  # what resumes / re-evaluates, what was evaluated
    for d in ckpts.iterdir():
        if d.name != "last" and d.resolve() not in keep:
            shutil.rmtree(d, ignore_errors=True)
    for d in keep:
        (d / "training_state" / "optimizer_state.safetensors").unlink(missing_ok=True)
    return result


# ------------------------------------------------------------------------------------------------ report


def fmt_cell(rates: list[float], expected: int) -> str:
    if not rates:
        return "—"
    mean = 100 * statistics.fmean(rates)
    std = 100 * statistics.pstdev(rates) if len(rates) > 1 else 0.0
    mark = "" if len(rates) == expected else f" ({len(rates)}/{expected})"
    return f"{mean:.1f} ± {std:.1f}{mark}"


def collect(cfg: BenchConfig, work: Path, ledger: Path) -> dict:
    success, seeds_of, cells, missing = {}, {}, [], []
    for task in cfg.tasks:
        for method in cfg.methods:
            for seed in cfg.seeds:
                res = finished(work, cfg, task, method, seed, ledger)
                if res is None:
                    missing.append({"task": task, "method": method, "seed": seed})
                    continue
                success.setdefault(task, {}).setdefault(method, []).append(res["success_rate"])
                seeds_of.setdefault(task, {}).setdefault(method, []).append(seed)
                cells.append(
                    {k: res[k] for k in res if k not in ("settings", "dataset_marker")}
                    | {"task": task, "method": method, "seed": seed}
                )
    shared = {}  # what each cached per-task step cost to build (for sizing a run)
    for task in cfg.tasks:
        for marker in sorted((work / task).glob(f"**/{DONE}")):
            seconds = json.loads(marker.read_text()).get("seconds")
            shared.setdefault(task, {})[str(marker.parent.relative_to(work / task))] = seconds
    return {"success": success, "success_seeds": seeds_of, "missing": missing, "cells": cells, "shared_steps": shared}


def paired(success: dict, seeds_of: dict, episodes: int, base: str = "none") -> dict:
    """Each method's success minus ``base``'s, per task, on the training seeds both have.

    Cells of one seed share the evaluation seeds and the ACT seed, so the per-seed difference is the
    comparison; a mean of unpaired cells would mix seed luck into it. Two noise figures go with it, in
    points: ``se_seeds`` from the spread of the paired differences (None below 2 seeds), and ``se_eval``,
    the binomial standard error of the difference that the finite evaluation alone leaves (at 50 episodes
    a 20 % cell is +-5.7 points by itself): a gap below ~2 of either is not a finding.
    """
    out: dict = {}
    for task, methods in success.items():
        if base not in methods:
            continue
        ref = dict(zip(seeds_of[task][base], methods[base], strict=True))
        for method, rates in methods.items():
            own = dict(zip(seeds_of[task][method], rates, strict=True))
            common = sorted(set(own) & set(ref))
            if method == base or not common:
                continue
            diffs = [100 * (own[s] - ref[s]) for s in common]
            pm, pb = (statistics.fmean(d[s] for s in common) for d in (own, ref))
            se_eval = 100 * ((pm * (1 - pm) + pb * (1 - pb)) / (episodes * len(common))) ** 0.5
            out.setdefault(task, {})[method] = {
                "seeds": common,
                "diff": diffs,
                "mean": statistics.fmean(diffs),
                "se_seeds": statistics.stdev(diffs) / len(diffs) ** 0.5 if len(diffs) > 1 else None,
                "se_eval": se_eval,
            }
    return out


def target(success: dict, seeds_of: dict, episodes: int, tasks: list[str]) -> dict:
    """The issue's target, on the tasks where dcoda has paired cells with both none and dmd.

    Each gap is paired on its own seeds (dcoda - dmd on the seeds those two share), not a difference of
    two gaps measured on different seeds.
    """
    vs_none, vs_dmd = paired(success, seeds_of, episodes), paired(success, seeds_of, episodes, base="dmd")
    done = [t for t in tasks if "dcoda" in vs_none.get(t, {}) and "dcoda" in vs_dmd.get(t, {})]
    if not done:
        return {"tasks": [], "met": None}
    gain = statistics.fmean(vs_none[t]["dcoda"]["mean"] for t in done)
    over_dmd = statistics.fmean(vs_dmd[t]["dcoda"]["mean"] for t in done)
    return {
        "tasks": done,
        "dcoda_minus_none": gain,
        "dcoda_minus_dmd": over_dmd,
        "met": gain >= 10 and over_dmd >= 0,
        "complete": done == list(tasks),
    }


def widened(cfg: BenchConfig, ledger: Path) -> BenchConfig:
    """``cfg`` with its tasks, methods and seeds widened to every cell the ledger holds for this config.

    A run of a few cells (one method, one seed) ends by writing the summary; reporting only its own
    selection would replace the committed table with a one-cell one. Cells measured under other settings
    still do not count (``finished`` checks them): they show as missing.
    """
    tasks, methods, seeds = list(cfg.tasks), list(cfg.methods), list(cfg.seeds)
    for f in sorted(ledger.glob("*/*_seed*.json")):
        method, _, seed = f.stem.rpartition("_seed")
        if method in METHODS and seed.isdigit():
            task = f.parent.name
            tasks += [task] if task not in tasks else []
            methods += [method] if method not in methods else []
            seeds += [int(seed)] if int(seed) not in seeds else []
    return dataclasses.replace(cfg, tasks=tasks, methods=[m for m in METHODS if m in methods], seeds=sorted(seeds))


def report(cfg: BenchConfig, work: Path, results_path: Path, plot_path: Path | None, ledger: Path) -> dict:
    data = collect(cfg, work, ledger)
    success = data["success"]
    n = len(cfg.seeds)
    rows = [[task] + [fmt_cell(success.get(task, {}).get(m, []), n) for m in cfg.methods] for task in cfg.tasks]
    means = []
    for m in cfg.methods:
        per_task = [statistics.fmean(success[t][m]) for t in cfg.tasks if success.get(t, {}).get(m)]
        complete = len(per_task) == len(cfg.tasks)
        means.append(f"{100 * statistics.fmean(per_task):.1f}" + ("" if complete else "*") if per_task else "—")
    rows.append(["mean over tasks"] + means)
    print(f"\nsuccess % (mean ± std over seeds {cfg.seeds}; '(k/{n})' = only k seeds done, '—' = none done,")
    print("'*' = mean over the tasks done only)")
    print(table(rows, ["task"] + list(cfg.methods)))
    total = len(cfg.tasks) * len(cfg.methods) * n
    print(f"cells done: {total - len(data['missing'])}/{total}")
    cell_s = [
        c["train_seconds"] + c["eval_seconds"]
        for c in data["cells"]
        if "train_seconds" in c and not c.get("training_reused")
    ]
    if cell_s:
        print(f"cell time (train + eval, this machine): median {statistics.median(cell_s) / 60:.1f} min, "
              f"max {max(cell_s) / 60:.1f} min")  # fmt: skip
    vs = paired(success, data["success_seeds"], cfg.eval_episodes)
    if vs:
        print("\npoints vs none on the same training seeds: mean (± se over seeds; ± se of the evaluation alone)")
        methods = [m for m in cfg.methods if m != "none"]
        vrows = []
        for task in cfg.tasks:
            row = [task]
            for m in methods:
                v = vs.get(task, {}).get(m)
                seeds = "" if v is None or v["se_seeds"] is None else f" ± {v['se_seeds']:.1f}"
                row.append("—" if v is None else f"{v['mean']:+.1f}{seeds}; ±{v['se_eval']:.1f} ({len(v['seeds'])})")
            vrows.append(row)
        print(table(vrows, ["task"] + methods))
    goal = target(success, data["success_seeds"], cfg.eval_episodes, cfg.tasks)
    if goal["tasks"]:
        print(
            f"target (dcoda >= none + 10 and >= dmd, mean over {', '.join(goal['tasks'])}): "
            f"dcoda - none {goal['dcoda_minus_none']:+.1f}, dcoda - dmd {goal['dcoda_minus_dmd']:+.1f} points: "
            + ("met" if goal["met"] else "not met")
            + ("" if goal["complete"] else " (not every task done)")
        )
    print("reduced vs the paper: " + ("; ".join(cfg.reduced_vs_paper) or "nothing"))
    payload = {
        **data,
        "methods": list(cfg.methods),
        "tasks": list(cfg.tasks),
        "seeds": list(cfg.seeds),
        "complete": not data["missing"],
        "config": dataclasses.asdict(cfg) | {"paper": PAPER, "chunk_size": {t: CHUNK.get(t, 15) for t in cfg.tasks}},
        "work_dir": str(work),
        "ledger": str(ledger),
        "table": rows,
        "vs_none": vs,
        "target": goal,
    }
    write_result("downstream", payload, path=results_path)
    if plot_path is not None:
        plot(cfg, success, plot_path)
    return payload


def plot(cfg: BenchConfig, success: dict, path: Path) -> None:
    """Grouped bars per task, one per method, mean ± std over seeds; missing cells are left empty."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    width = 0.8 / max(1, len(cfg.methods))
    colors = plt.get_cmap("tab10").colors
    fig, ax = plt.subplots(figsize=(max(6, 1.6 * len(cfg.tasks) * len(cfg.methods) / 3), 4.2))
    for j, m in enumerate(cfg.methods):
        xs, ys, es = [], [], []
        for i, t in enumerate(cfg.tasks):
            x = i + (j - (len(cfg.methods) - 1) / 2) * width
            rates = success.get(t, {}).get(m)
            if rates:
                xs.append(x)
                ys.append(100 * statistics.fmean(rates))
                es.append(100 * statistics.pstdev(rates) if len(rates) > 1 else 0.0)
            else:  # a cell not run yet: say so instead of drawing a 0 % bar
                ax.text(x, 1, "n/a", ha="center", va="bottom", rotation=90, fontsize=6, color="grey")
        bars = ax.bar(xs, ys, width, yerr=es, capsize=2, color=colors[j % len(colors)])
        ax.bar_label(bars, fmt="%.0f", fontsize=6, padding=2)
    ax.set_xticks(range(len(cfg.tasks)), cfg.tasks, fontsize=8)
    ax.set_xlim(-0.5, len(cfg.tasks) - 0.5)  # every method's slot stays in view, done or not
    ax.set_ylabel("success %")
    ax.set_ylim(0, 105)
    ax.set_title(f"ACT success in gym_dcoda ({cfg.name} config; mean ± std over seeds {cfg.seeds})", fontsize=9)
    handles = [Patch(color=colors[j % len(colors)], label=m) for j, m in enumerate(cfg.methods)]
    ax.legend(handles=handles, fontsize=7, ncol=len(cfg.methods), loc="upper center", bbox_to_anchor=(0.5, -0.1))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")


# -------------------------------------------------------------------------------------------------- main


def csv(text: str, cast=str) -> list:
    return [cast(x.strip()) for x in text.split(",") if x.strip()]


def json_flag(flag: str, text: str | None) -> dict:
    """A JSON-object flag's value; a malformed one stops the run before any cell with a message naming it."""
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise SystemExit(f"{flag} takes a JSON object such as '{{\"key\": 1}}'; could not parse {text!r}: {e}") from e
    if not isinstance(value, dict):
        raise SystemExit(f"{flag} takes a JSON object such as '{{\"key\": 1}}', not {text!r}")
    return value


def canonical(value: dict) -> str:
    """One spelling per set of overrides (sorted keys, no spaces): the run's name does not depend on how the
    flag was typed, so the same probe typed twice resumes its own work dir instead of starting another."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def make_config(args: argparse.Namespace) -> BenchConfig:
    cfg = dataclasses.replace(CONFIGS[args.config])
    for name, cast in (("tasks", str), ("methods", str), ("seeds", int)):
        if getattr(args, name):
            setattr(cfg, name, csv(getattr(args, name), cast))
    overrides = {
        "demos": args.demos, "steps": args.steps, "eval_episodes": args.eval_episodes, "image_size": args.image_size,
        "batch_size": args.batch_size, "fine_tune_steps": args.fine_tune_steps, "device": args.device,
        "eval_batch_size": args.eval_batch_size, "save_freq": args.save_freq, "augment_workers": args.augment_workers,
        "num_workers": args.num_workers, "policy_image_size": args.policy_image_size,
        "sampler_steps": args.sampler_steps, "val_episodes": args.val_episodes,
    }  # fmt: skip
    changed = []
    selecting = (args.val_episodes if args.val_episodes is not None else cfg.val_episodes) > 0
    for k, v in overrides.items():
        if v is not None and v != getattr(cfg, k):
            setattr(cfg, k, v)
            if k not in UNMEASURED or (k == "save_freq" and selecting):  # the candidates of the selection
                changed.append(f"{k}={v}")
    policy = json_flag("--policy", args.policy)
    eval_policy = json_flag("--eval-policy", args.eval_policy)
    task_demos = json_flag("--task-demos", args.task_demos)
    if policy:
        cfg.policy = {**cfg.policy, **policy}
        changed.append(f"policy={canonical(policy)}")
    if eval_policy:
        cfg.eval_policy = {**cfg.eval_policy, **eval_policy}
        changed.append(f"eval_policy={canonical(eval_policy)}")
    if args.demos is not None and cfg.task_demos:  # --demos N means N for every task
        cfg.task_demos = {}
        changed.append("task_demos={}")
    if task_demos:
        cfg.task_demos = {**cfg.task_demos, **task_demos}
        changed.append(f"task_demos={canonical(task_demos)}")
    if changed:  # the stored config says the numbers are not the named config's
        reduced = cfg.reduced_vs_paper
        if args.steps is not None:  # the named config's step line would state the wrong budget
            reduced = [re.sub(r"^\d+k? ACT steps", f"{cfg.steps} ACT steps", line) for line in reduced]
        cfg.reduced_vs_paper = reduced + [f"overridden on the command line: {', '.join(changed)}"]
        cfg.cli_overrides = changed
    bad = [m for m in cfg.methods if m not in METHODS]
    if bad:
        raise SystemExit(f"unknown methods {bad}; choose from {list(METHODS)}")
    import gym_dcoda

    for t in cfg.tasks:
        gym_dcoda.get_task(t)  # unknown task -> error listing the tasks
    unknown = sorted(set(task_demos) - set(cfg.tasks))
    if unknown:  # a typo would otherwise leave the task at --demos without a word
        raise SystemExit(f"--task-demos names tasks this run does not have: {unknown} (tasks: {cfg.tasks})")
    most = max(cfg.demos_of(t) for t in cfg.tasks)
    if 2 * most * 2 + cfg.demo_seed >= cfg.eval_seed:  # record tries up to 2 seeds per kept episode
        raise SystemExit("training seeds could reach the evaluation seeds: fewer demos or a larger eval seed")
    test = range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)
    if cfg.val_episodes and (cfg.val_seed < test.stop and test.start < cfg.val_seed + cfg.val_episodes):
        raise SystemExit(f"validation seeds {cfg.val_seed}+ overlap the test seeds {test.start}..{test.stop - 1}")
    return cfg


# Overrides that change how a run goes, not what it measures: they keep the named config's paths.
UNMEASURED = ("device", "eval_batch_size", "save_freq", "augment_workers", "num_workers")
# Overrides of evaluation only: such a run re-evaluates the named config's trained cells (as cpu64te does).
EVAL_ONLY = ("eval_episodes", "eval_policy")


def default_paths(cfg: BenchConfig, args: argparse.Namespace) -> tuple[Path, Path, Path | None, Path]:
    """Work dir, summary JSON, chart and ledger of a run: the named config's unless told otherwise.

    A run whose command line changes what the config measures (``--steps 3000``, ``--demos 30`` ...) gets a
    name of its own (``cpu64+steps=3000``) for all of them. Under the config's own names, its cells would
    replace the committed ledger's results for the same (task, method, seed), its summary the config's JSON,
    and its training the cached checkpoints. An evaluation-only change keeps the config's work dir, whose
    trained cells it re-evaluates.
    """
    name = cfg.name
    if cfg.cli_overrides:
        slug = re.sub(r"[^A-Za-z0-9=.,_-]+", "", ",".join(cfg.cli_overrides))
        if len(slug) > 60:  # JSON overrides: keep the name short and still one per set of overrides
            import hashlib

            slug = f"{slug[:50]}-{hashlib.sha256(slug.encode()).hexdigest()[:8]}"
        name = f"{cfg.name}+{slug}"
    eval_only = all(c.partition("=")[0] in EVAL_ONLY for c in cfg.cli_overrides)
    work_name = (cfg.work_name or cfg.name) if eval_only else name
    work = Path(args.work_dir or REPO / "outputs" / "downstream" / work_name).resolve()
    # the cpu config's summary is downstream.json (the issue's); another config's is downstream_<name>.json
    stem = "downstream" if name == "cpu" else f"downstream_{name}"
    results = Path(args.results) if args.results else RESULTS / f"{stem}.json"
    plot_path = Path(args.plot) if args.plot else (RESULTS / f"{stem}.png" if args.plot is None else None)
    # the committed per-cell results, beside the JSON summary: <results stem>_cells/<config>/
    ledger = Path(args.ledger) if args.ledger else results.parent / f"{results.stem}_cells" / cfg.name
    if not args.ledger and not args.results:  # every config's cells in one committed ledger, by config name
        ledger = RESULTS / "downstream_cells" / name
    return work, results, plot_path, ledger


def order(cfg: BenchConfig) -> list[tuple[str, str, int]]:
    """Seed-major: a run stopped early (time budget, interruption) has whole seeds of the comparison first."""
    return [(t, m, s) for s in cfg.seeds for t in cfg.tasks for m in cfg.methods]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", choices=sorted(CONFIGS), default="cpu")
    p.add_argument("--tasks", help="comma-separated; default: the config's")
    p.add_argument(
        "--methods", help=f"comma-separated from {','.join(METHODS)}; default: the issue's {','.join(ISSUE_METHODS)}"
    )
    p.add_argument("--seeds", help="comma-separated ACT training seeds; default 0,1,2")
    p.add_argument("--demos", type=int, help="training demos per task (every task: clears the config's task_demos)")
    p.add_argument("--task-demos", help="JSON task -> training demos where a task needs another number than --demos")
    p.add_argument("--steps", type=int, help="ACT training steps (every method alike)")
    p.add_argument("--eval-episodes", type=int)
    p.add_argument(
        "--val-episodes", type=int, help="choose each cell's checkpoint on this many validation episodes (0: the last)"
    )
    p.add_argument("--eval-batch-size", type=int, help="environments lerobot-eval runs at once")
    p.add_argument("--image-size", type=int, help="wrist camera size as recorded and augmented")
    p.add_argument("--policy-image-size", type=int, help="wrist size ACT trains and is evaluated at (0: image size)")
    p.add_argument("--batch-size", type=int, help="ACT batch size")
    p.add_argument("--policy", help="JSON overrides of the ACT policy section, e.g. '{\"dim_model\": 128}'")
    p.add_argument(
        "--eval-policy",
        help="JSON overrides of the policy at evaluation only (training reused), e.g. "
        '\'{"n_action_steps": 1, "temporal_ensemble_coeff": 0.01}\'',
    )
    p.add_argument("--sampler-steps", type=int, help="DDIM steps of dcoda / dmd in augment (cpu configs: 10)")
    p.add_argument("--fine-tune-steps", type=int, help="train-model denoiser steps on the demos; 0 = bundled as is")
    p.add_argument("--save-freq", type=int, help="ACT checkpoint interval (what an interrupted cell resumes from)")
    p.add_argument("--augment-workers", type=int, help="parallel augment shards")
    p.add_argument("--num-workers", type=int, help="lerobot-train dataloader workers")
    p.add_argument("--device", help="cpu or cuda")
    p.add_argument("--work-dir", help="default: outputs/downstream/<config> (cpu64te: cpu64's)")
    p.add_argument("--results", help="the JSON summary (default: benchmarks/results/downstream[_<config>].json)")
    p.add_argument("--plot", help="the bar chart ('' for none; default: beside the default results)")
    p.add_argument(
        "--ledger", help="committed per-cell results (default: <results stem>_cells/<config>/ beside --results)"
    )
    p.add_argument("--time-budget", type=float, help="seconds: start no new cell after this (then report)")
    p.add_argument("--dry-run", action="store_true", help="list the cells and shared steps; run nothing")
    p.add_argument("--report-only", action="store_true", help="table/JSON/PNG from the finished cells; run nothing")
    p.add_argument("--keep-going", action="store_true", help="a failing cell is logged and skipped, not fatal")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = make_config(args)
    work, results, plot_path, ledger = default_paths(cfg, args)
    if cfg.cli_overrides:
        log(f"settings overridden ({', '.join(cfg.cli_overrides)}): work dir {work}, ledger {ledger}")
    tasks = {t: Task(cfg, work, t) for t in cfg.tasks}

    if args.dry_run:
        rows = []
        for t, m, s in order(cfg):
            steps = tasks[t].shared_steps(m)
            state = "done" if finished(work, cfg, t, m, s, ledger) else "todo"
            shared = ", ".join(f"{x}{'' if tasks[t].cached(x) else ' (build)'}" for x in steps)
            rows.append([t, m, s, state, shared])
        print(table(rows, ["task", "method", "seed", "cell", "shared steps (cached unless 'build')"]))
        print(f"{sum(r[3] == 'todo' for r in rows)} of {len(rows)} cells to run; work dir {work}")
        px = f"{cfg.image_size} px" + (f" (ACT at {cfg.policy_size})" if cfg.policy_size != cfg.image_size else "")
        print(f"ACT: {cfg.steps} steps, batch {cfg.batch_size}, {px}, policy overrides {cfg.policy}, "
              f"device {cfg.device}; eval {cfg.eval_episodes} episodes from seed {cfg.eval_seed}")  # fmt: skip
        print("reduced vs the paper: " + ("; ".join(cfg.reduced_vs_paper) or "nothing"))
        return 0
    if args.report_only:  # every cell the ledger holds for this config, as at the end of a run
        report(widened(cfg, ledger), work, results, plot_path, ledger)
        return 0

    work.mkdir(parents=True, exist_ok=True)
    # closed (and so unlocked) on return, also when a reference cycle would keep the file object alive
    with (work / ".lock").open("w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SystemExit(f"another downstream run holds {work}/.lock; use --report-only to see progress") from None
        t_start = time.perf_counter()
        failures = []
        for t, m, s in order(cfg):
            if finished(work, cfg, t, m, s, ledger):
                log(f"cell {t} / {m} / seed {s}: done before, reusing its result")
                continue
            if args.time_budget is not None and time.perf_counter() - t_start > args.time_budget:
                log(f"time budget of {args.time_budget:.0f} s spent: not starting {t} / {m} / seed {s}")
                break
            log(f"cell {t} / {m} / seed {s}: running")
            try:
                res = run_cell(cfg, work, tasks[t], m, s, ledger)
            except (RuntimeError, OSError) as err:
                if not args.keep_going:
                    raise
                failures.append(f"{t}/{m}/{s}: {str(err).splitlines()[0]}")
                log(f"cell {t} / {m} / seed {s} FAILED: {err}")
                continue
            chosen = f", checkpoint {res['selection']['step']} chosen on validation" if "selection" in res else ""
            log(
                f"cell {t} / {m} / seed {s}: success {100 * res['success_rate']:.1f}% "
                f"(train {res['train_seconds']:.0f} s, eval {res['eval_seconds']:.0f} s{chosen})"
            )
        report(widened(cfg, ledger), work, results, plot_path, ledger)
        for f in failures:
            print(f"failed: {f}")
        return 1 if failures else 0


if __name__ == "__main__":
    # children run in their own sessions (run_logged), so a `kill` of this run would not reach them: turn
    # SIGTERM into an exit, whose unwinding kills the running child's process group
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    sys.exit(main())
