"""Configuration dataclasses, one per CLI verb (parsed with draccus, as in LeRobot)."""

from __future__ import annotations

from dataclasses import dataclass, field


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
    # 0: no front camera in the dataset (the front view is for people and third-person policies)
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
    # >0: render the wrists at this size and downscale to wrist_size (area), for a policy trained on a
    # dataset recorded at this size and downscaled; 0: render at wrist_size
    wrist_render_size: int = 0
    # 0: no front camera (a wrist-camera policy never reads it; ~40% faster; the videos then show both wrists)
    front_size: int = 128
    output_dir: str = "outputs/eval"


@dataclass
class AugmentConfig:
    """``lerobot-dcoda augment``: the D-CODA transform of a bimanual LeRobot dataset."""

    # Source dataset (read locally; with HF_HUB_OFFLINE=1 nothing is downloaded).
    repo_id: str | None = None
    root: str | None = None
    # Output dataset; default repo id: <repo_id>_dcoda, default root: $HF_LEROBOT_HOME/<output_repo_id>.
    output_repo_id: str | None = None
    output_root: str | None = None
    # Novel-view synthesizer: dcoda (the learned joint two-arm model), dmd (one model per arm, the paper's
    # baseline), warp (training-free depth reprojection, needs wrist depth), identity (source images unchanged:
    # relabelling alone), oracle (simulator datasets: true re-render).
    synthesizer: str = "dcoda"
    # The learned model for dcoda/dmd: "bundled" (the package's model of that synthesizer) or a directory
    # written by `lerobot-dcoda train-model` (not used by the training-free synthesizers, recorded anyway).
    model: str = "bundled"
    # Where the learned model samples: cpu, cuda, cuda:1 ...
    device: str = "cpu"
    # The learned model's network precision: "auto" (bfloat16 autocast where the hardware computes it natively:
    # AMX / AVX512-BF16 CPUs, bf16 GPUs; ~2x faster dcoda pairs on such a CPU, same scores in
    # benchmarks/nvs_quality.py), "float32" or "bfloat16".
    precision: str = "auto"
    # DDIM steps of the learned model (dcoda / dmd; network evaluations per pair = steps, x2 for dmd). Default:
    # the model's own (its model_index.json `num_inference_steps`, set by `train-model --num-inference-steps`).
    num_inference_steps: int | None = None
    # Robot profile name or file; default: chosen from the dataset's robot_type.
    robot_profile: str | None = None
    # Replace every k-th state by its augmented twin (paper §III-D).
    k: int = 6
    # Augmented twins per source episode (the paper makes one). Twin j replaces the states of phase j mod k
    # (frames j, j+k, ...) with perturbations of its own, so up to k twins augment disjoint states: k twins
    # cover every state once; beyond k the phases repeat with new perturbations. Twin 0 is the one-twin run's.
    num_twins: int = 1
    seed: int = 0
    # The synthesizer's sampling-noise seed (the learned models' initial noise; default: `seed`). Another value
    # draws other images for the same perturbations, states and actions: how far two draws of one model apart
    # are is the yardstick for any difference between two synthesizers' sets (benchmarks/augmented_sets.py).
    synthesis_seed: int | None = None
    # Contactless rotation bound: "code" (±0.5°, default, see lerobot_dcoda/perturb/config.py), "paper" (±0.5 rad).
    rotation_bound: str = "code"
    # Camera translation magnitude bounds (metres) of every perturbation, contactless and contact-rich (paper
    # appendix: 1-2 cm). Smaller moves relabel the joints less (a median ~0.02 rad per joint at the defaults on
    # the simulator's UR5e rig): a knob for how far the states move from the demonstrations.
    min_translation: float = 0.01
    max_translation: float = 0.02
    # Contact decomposition method (`hybrid` = proprioceptive OR depth boundary; see lerobot_dcoda/contacts).
    contact_method: str = "hybrid"
    # Gripper masks (the pixels a camera perturbation never moves): "auto", with wrist depth, is "hybrid" on
    # the simulator's rig (the rendered gripper; on contact-rich frames also the fixed-mount estimate, which
    # keeps a held object fixed) and the fixed-mount estimate on any other rig; without depth it renders the
    # rig's gripper model per finger opening when the rig is the simulator's, else none. Or force "render",
    # "mount", "hybrid" or "none" (see lerobot_dcoda/synthesis/masks.py: gripper_masks_for).
    gripper_masks: str = "auto"
    # With wrist depth: add, on contact-rich frames, the pixels of what the grippers hold (stable in depth and
    # colour over the frames around, and contradicting a static world as the cameras move): under the shared
    # perturbation it moves with the cameras, so it must stay put in the image like the gripper
    # (lerobot_dcoda/synthesis/masks.py). On by default: dcoda with them >= dcoda without on all 7 simulated
    # tasks, +2.95 dB on push_block (benchmarks/results/nvs_quality_held.json). --no-held-object-masks: off.
    held_object_masks: bool = True
    # With wrist depth: both arms move in a D-CODA pair, so each wrist view also sees the OTHER arm move (by its
    # own relabelled joints). Scene points within 1 cm of the other arm's link capsules (its robot model, posed
    # by FK) take that link's motion in the depth warp (lerobot_dcoda/synthesis/scene_motion.py): on held-out
    # lift-ball pairs +2.5 dB for warp, +1.8 for dcoda; 0 where no arm sees the other (nvs_quality.json).
    # "auto": on when the profile's arm model has link capsules (Menagerie arms do), "kinematic": required,
    # "none": off. dmd, one independent model per arm, never uses it (it does not know the other arm's
    # perturbation).
    scene_motion: str = "auto"
    # Source episodes to augment (default: all); all originals are always written unless augmented_only.
    episodes: list[int] | None = None
    augmented_only: bool = False
    resume: bool = False
    overwrite: bool = False
    push_to_hub: bool = False
    private: bool = False
    # Scale-out: process only shard `shard_index` of `num_shards` contiguous blocks of the selected episodes and
    # write its twins alone (a shard dataset); `lerobot-dcoda merge-shards` assembles the shards into the dataset
    # a single run gives. Default output repo id of a shard: <repo_id>_dcoda_shard-III-of-NNN.
    num_shards: int = 1
    shard_index: int = 0
    # Explicit layout overrides when the dataset's camera / joint names are not recognised.
    left_wrist_key: str | None = None
    right_wrist_key: str | None = None
    left_state_indices: list[int] | None = None
    right_state_indices: list[int] | None = None


@dataclass
class MergeShardsConfig:
    """``lerobot-dcoda merge-shards``: one augmented dataset from the shard datasets of ``augment --num-shards``."""

    # The source dataset the shards were made from (originals are copied from it, unless augmented_only).
    repo_id: str | None = None
    root: str | None = None
    # Shard dataset directories (any order; `--shards DIR0 DIR1 ...`); all shards of one run are needed.
    shards: list[str] | None = None
    output_repo_id: str | None = None
    output_root: str | None = None
    augmented_only: bool = False
    overwrite: bool = False


@dataclass
class VisualizeConfig:
    """``lerobot-dcoda visualize``: PNG sheets of original vs augmented wrist pairs and the state-coverage plot."""

    repo_id: str | None = None
    root: str | None = None
    output_dir: str = "outputs/visualize"
    max_episodes: int = 3


@dataclass
class TrainModelConfig:
    """``lerobot-dcoda train-model``: train (or fine-tune) the synthesis model on bimanual LeRobot datasets.

    Defaults are the bundled model's recipe (``lerobot_dcoda/models/bundled/README.md``).
    """

    # Training data: one dataset (--repo-id, --root) or several (--repo-ids A B --roots DIR_A DIR_B), multi-task.
    repo_id: str | None = None
    root: str | None = None
    repo_ids: list[str] | None = None
    roots: list[str] | None = None
    output_dir: str = "outputs/dcoda_model"
    # "dcoda": one joint network for both arms; "dmd": one independent network per arm (the paper's baseline).
    variant: str = "dcoda"
    # Start from a trained model ("bundled" or a model directory) and fine-tune it on this data.
    init: str | None = None
    # Use this model directory's autoencoder as is (frozen) instead of training one.
    autoencoder: str | None = None
    robot_profile: str | None = None
    # Gripper masks of the training pairs' warp: auto (the fixed-mount estimate with depth, else the render on
    # the simulator's rig; with --held-object-masks, what augment's auto picks) | render | mount | hybrid
    # (augment's default on the simulator's rig: the render on contactless frames, + the fixed-mount estimate
    # on contact-rich ones; contacts detected as augment does) | none.
    gripper_masks: str = "auto"
    # With depth: add augment's held-object masks on the pairs' contact-rich source frames (what the grippers
    # hold stays put in the warp, as it does in augment's and as it moves with the gripper between the frames).
    held_object_masks: bool = False
    # Episodes held out per dataset for the validation PSNR / sample grids.
    holdout_episodes: int = 1
    autoencoder_steps: int = 4000
    # What the autoencoder stage trains: "all" (encoder and decoder) or "decoder" (needs --init: the encoder is
    # frozen, so the latent space, and every denoiser trained on it, stays valid; with --denoiser-steps 0 this
    # writes the init model with the refined decoder, as Stable Diffusion's ft-MSE decoder was made).
    autoencoder_train: str = "all"
    # With --autoencoder-train decoder: residual blocks added to each decoder stage first (starting as the
    # identity, so training starts from the init's reconstructions); decoding costs a little more per block.
    decoder_extra_blocks: int = 0
    # Draw autoencoder training frames so that every dataset weighs the same, however many frames it has
    # (multi-task training: a task with short episodes is otherwise reconstructed worse).
    balance_datasets: bool = False
    autoencoder_batch_size: int = 32
    autoencoder_crop: int = 64
    autoencoder_lr: float = 1e-3
    kl_weight: float = 1e-6
    latent_channels: int = 16
    autoencoder_channels: list[int] = field(default_factory=lambda: [32, 64, 128])
    denoiser_steps: int = 4000
    denoiser_channels: list[int] = field(default_factory=lambda: [80, 160])
    batch_size: int = 16
    lr: float = 4e-4
    ema_decay: float = 0.995
    # Training pairs: target frame t+δ for source t, |δ| in [delta_min, delta_max] steps, pairs_per_frame per frame.
    delta_min: int = 5
    delta_max: int = 15
    pairs_per_frame: int = 2
    # Share of pairs trained without their depth warp (base = source latent, zero mask): RGB-only datasets.
    depth_dropout: float = 0.15
    # With depth: warp the training pairs with the other arm moved to its joints at the target frame, as augment's
    # --scene-motion moves it to its relabelled joints, so that the denoiser trains on the conditioning it samples
    # with. "auto" (default): on for dcoda where the robot model has link capsules, off for dmd (per-arm: augment
    # never gives it the other arm's motion); "kinematic": on, required; "none": the static warp. The bundled
    # dcoda was fine-tuned so (benchmarks/results/nvs_quality.json: dcoda vs dcoda_alt, the model before);
    # building the pairs takes longer (~4x on a CPU: the other arm's labels per pair).
    scene_motion: str = "auto"
    # The model's default DDIM steps at sampling time (augment --num-inference-steps overrides it). One step, the
    # denoiser's x0 estimate from pure noise (the conditional mean), measured best: on held-out validation
    # episodes of the 7 simulated tasks, 1 step beat 4 and 10 (dcoda) and 10 (dmd) in mean PSNR and SSIM at every
    # perturbation range (benchmarks/results/nvs_quality_steps_val.json): the model only fills the depth warp's
    # holes, where a sample's extra detail is as likely wrong as right, and one step costs a tenth of ten.
    num_inference_steps: int = 1
    # Encoded training pairs are cached here (default: <output_dir>/cache); share it between runs on one autoencoder.
    cache_dir: str | None = None
    save_every: int = 500
    log_every: int = 50
    seed: int = 0
    # 0: torch's default thread count.
    num_threads: int = 0
    device: str = "auto"
    # Mixed precision of the training steps: "no" (float32, how the bundled models were trained) or "bf16"
    # (autocast; the loss and optimizer stay float32). On a CPU with AMX / AVX512-BF16, bf16 made one training
    # step ~1.7x (denoiser) and ~1.8x (autoencoder) faster at one thread; no model trained with it has been
    # benchmarked yet.
    mixed_precision: str = "no"
    progress: bool = True
    resume: bool = False
    overwrite: bool = False

    def datasets(self) -> list[tuple[str, str | None]]:
        ids = list(self.repo_ids or []) + ([self.repo_id] if self.repo_id else [])
        roots = list(self.roots or []) + ([self.root] if self.repo_id else [])
        if self.roots and len(self.roots) != len(self.repo_ids or []):
            raise ValueError(f"--roots has {len(self.roots)} entries for {len(self.repo_ids or [])} --repo-ids")
        if not self.roots:
            roots = [None] * len(self.repo_ids or []) + ([self.root] if self.repo_id else [])
        return list(zip(ids, roots, strict=True))
