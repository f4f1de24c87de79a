"""What decides a downstream result: the configs, the methods, and each cell's settings.

A finished cell is reused only while its stored settings equal ``cell_settings`` of the current config, so
everything here is part of the committed ledger's meaning: a setting added later must be absent at its old
value (see ``mask_settings``), or every measured cell would count as stale.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent.parent
POLICY_TEMPLATE = REPO / "policies" / "act_dcoda_chunk15.yaml"
# What a config runs unless --methods says otherwise: the issue's methods. The diagnostics answer one question
# each and are asked for by name; a default run of them would add 4 x 9 cells that the issue does not need.
ISSUE_METHODS = ("none", "dcoda", "dmd", "identity", "warp", "oracle", "more_data")
METHODS = (
    *ISSUE_METHODS,
    *("dcoda_paper_rot", "identity_small", "identity_nomove", "duplicate"),  # diagnostics: VARIANTS, Task.duplicate
    *("dmd_renoise", "dmd_reseed", "dcoda_k2", "dmd_k2", "dcoda_t3", "dmd_t3"),
)
SYNTHESIZERS = ("dcoda", "dmd", "identity", "warp", "oracle")
# Augmentation variants: method -> Variant (a synthesizer, what it changes of augment). dcoda_paper_rot: the
# paper's stated +-0.5 rad contactless rotation bound instead of the code's +-0.5 deg default (issue 3 asks the
# default to be chosen by measurement in the model benchmark, nvs_quality's by_range, and downstream: this cell).
# identity_small: relabelling alone with 3-5 mm camera moves instead of 1-2 cm. On the CPU budget lift tray's
# identity (and oracle) sets trained worse than none (4, 8% vs 24, 20% over training seeds 0-1): does a
# smaller state displacement hurt less? (Contact-rich frames may find no feasible shared move that small and
# stay original: the augmented set's dcoda.json counts them.) It did not (6%). identity_nomove: the whole
# augment pipeline (twins written, every k-th state relabelled by IK) with a camera move of at most 0.1 mm and
# no rotation (joint changes ~3e-4 rad, against ~0.02 rad per control step): it scores like `duplicate` if
# the perturbation is what costs lift tray its points, like `identity` if something else in the twins does.
# dmd_renoise / dmd_reseed: the noise floor of a synthesizer comparison. Under cpu64val dmd led dcoda by 12
# points on lift ball (3/3 seeds) although the two training sets differ on ~8% of frames by ~2 levels of 255
# (augmented_sets.py). dmd_renoise is dmd's set with other sampling noise (augment --synthesis-seed 1): the
# same perturbations, states and actions, other images from the same model, i.e. a change of exactly the kind
# dcoda vs dmd is, with no difference in method; augmented_sets.py measures its size against dcoda vs dmd, a
# cell of it how far such a change moves success. dmd_reseed redraws the perturbations too (--seed 1).
# dcoda_k2 / dmd_k2: every 2nd state replaced instead of every 6th (the paper found k insensitive): 3x the
# frames on which the two synthesizers' sets differ, to see whether a bigger difference in the data separates
# them. dcoda_t3 / dmd_t3: three twins of every demo (augment --num-twins 3: twin j replaces the states of
# phase j mod k, each with perturbations and sampling noise of its own) at the config's k: the paper's
# per-twin structure kept, 3x the augmented frames, and an average over three draws of each synthesizer's
# noise instead of one, which is what a single twin's synthesizer comparison is lost in.


@dataclasses.dataclass(frozen=True)
class Variant:
    """An augmented method that is a synthesizer with some of ``augment``'s settings changed.

    What the config itself sets (``k``, ``augment_seed``) a variant overrides by field, so the augment command
    holds each flag once; ``flags`` are the augment options no config sets.
    """

    synthesizer: str
    k: int | None = None  # replace every k-th state (None: the config's k)
    seed: int | None = None  # augment --seed, the perturbations' seed (None: the config's augment_seed)
    flags: tuple[str, ...] = ()

    @property
    def augment_flags(self) -> tuple[str, ...]:
        """All the variant changes, as augment flags: what its cells' settings and its set's parameters record
        (the ledger's keys: for a measured variant they must stay as they were)."""
        own = [("--k", self.k), ("--seed", self.seed)]
        return (*(x for flag, v in own if v is not None for x in (flag, str(v))), *self.flags)


VARIANTS: dict[str, Variant] = {
    "dcoda_paper_rot": Variant("dcoda", flags=("--rotation-bound", "paper")),
    "identity_small": Variant("identity", flags=("--min-translation", "0.003", "--max-translation", "0.005")),
    "identity_nomove": Variant(
        "identity", flags=("--min-translation", "0", "--max-translation", "0.0001", "--rotation-bound", "0")
    ),
    "dmd_renoise": Variant("dmd", flags=("--synthesis-seed", "1")),
    "dmd_reseed": Variant("dmd", seed=1),
    "dcoda_k2": Variant("dcoda", k=2),
    "dmd_k2": Variant("dmd", k=2),
    "dcoda_t3": Variant("dcoda", flags=("--num-twins", "3")),
    "dmd_t3": Variant("dmd", flags=("--num-twins", "3")),
}


def synthesizer_of(method: str) -> str | None:
    """The synthesizer an augmented method uses (None for the unaugmented ones)."""
    if method in VARIANTS:
        return VARIANTS[method].synthesizer
    return method if method in SYNTHESIZERS else None


def augment_k(cfg: BenchConfig, method: str) -> int:
    """The k an augmented method's set is built with: its variant's, else the config's."""
    k = VARIANTS[method].k if method in VARIANTS else None
    return cfg.k if k is None else k


def augment_seed(cfg: BenchConfig, method: str) -> int:
    """The perturbation seed an augmented method's set is built with: its variant's, else the config's."""
    seed = VARIANTS[method].seed if method in VARIANTS else None
    return cfg.augment_seed if seed is None else seed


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
        "k": augment_k(cfg, method) if synthesizer_of(method) is not None else None,
        **({"augment_flags": list(VARIANTS[method].augment_flags)} if method in VARIANTS else {}),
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
