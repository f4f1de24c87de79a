"""Novel-view quality of the synthesizers against the simulator's true perturbed views (issue 4 item 6).

On held-out simulated episodes (recorded here with seeds disjoint from training: the record CLI's default
seeds start at 0, these at ``--seed``, 10000), every k-th frame gets a perturbation from the real sampler
(``PerturbConfig()`` defaults, plus the 5 degree and the paper's 0.5 rad rotation ranges) and is relabelled
by IK; each synthesizer then produces both wrist views from the RECORDED dataset frames (video-compressed
RGB, quantised depth: what augmentation really sees) and is compared with the ``oracle`` render:

* PSNR / SSIM on the whole image;
* PSNR on the pixels that change between source and true target (FACTS.md §8: ~72 % do not);
* PSNR with the arm's own gripper masked out (the scene only);
* the target depth's median absolute error on the scene (mm; ``identity`` keeps the source depth);

medians over (frame, arm). ``ceiling`` scores the dataset frame against a clean re-render of the
unperturbed frame (video compression bounds every method that starts from the dataset's pixels).
Timing: wall milliseconds per augmented pair (both arms), synthesizing the whole batch at once, with the
gripper masks given (``sim_masks``: rendering them from the simulator's segmentation, timed apart;
``warp_motion`` includes its segmentation and kinematics).

Variants: ``warp`` (static scene, the arm's gripper and, for contact-rich rows, the grasped object held
fixed, simulator masks), ``warp_forward`` (same, colour splatting instead of backward sampling),
``warp_motion`` (also moves the other arm and the grasped object by their known kinematic motion),
``warp_mountmask`` (static scene, gripper mask estimated from stable depth as for a real dataset of another
rig), ``warp_rendermask`` (static scene, the gripper model's rendered masks: ``augment --gripper-masks
render``; no grasped object in them), ``warp_heldmask`` / ``warp_mountheld`` (rendered / fixed-mount masks
plus the held object on contact-rich frames, ``synthesis.masks.held_object_masks``: ``augment
--held-object-masks``, with the static-world test unless ``--held-guard``), ``dcoda`` / ``dmd`` (the
learned models, ``--dcoda-model`` / ``--dmd-model``, default the bundled ones, on RGB-D frames with hybrid
gripper masks plus held-object masks: ``augment``'s default on this rig), ``dcoda_full`` (``dcoda``
re-synthesising observed pixels too), ``dcoda_4step`` / ``dcoda_10step`` / ``dmd_10step`` (the models at 4 or 10
DDIM steps instead of their default 1; 10 was the default until 2026-12-18), ``dcoda_noheld`` (``dcoda`` with the
fixed-mount masks alone: augment's default before 2026-12-16), ``dcoda_nomotion`` (``dcoda`` without the other
arm's motion: what the network's cross-arm attention alone buys over ``dmd``). ``warp_kinmotion``
(``warp_hybridmask`` plus the other arm moved by its relabelled joints, found by the robot model's link capsules,
``synthesis.scene_motion``: what augment's ``--scene-motion auto`` gives warp and dcoda on any RGB-D rig whose
model has capsules); ``dcoda`` gets the same motion, ``dmd`` is handed it and ignores it (per arm: it does not
know the other arm's perturbation). ``scene_motion`` in ``sec_per_pair``: the labels' cost, included in the
times of the variants that use them.
``contact_mask_iou``: on contact-rich rows, each mask kind against what truly stays put
in the view (the gripper and the held object, from the simulator's segmentation); ``mask_iou``: the same
on every row. ``warp_hybridmask`` (and the learned variants): the rendered gripper on contactless rows, plus
the fixed-mount estimate and the held object on contact-rich ones. Held-object masks depend on the episode,
not on the perturbation range: they are found once per episode.
``autoencoder_psnr``: the wrist autoencoder's reconstruction of the held-out source frames (the latent
space's ceiling).

    .venv/bin/python benchmarks/nvs_quality.py     # 3 tasks x 3 episodes: ~4 min on 2 CPU cores, recording included
    .venv/bin/python benchmarks/nvs_quality.py --episodes 5 --tasks coordinated_lift_ball coordinated_push_box
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import table, write_result  # noqa: E402

RANGES = {"default": "code", "rot5deg": str(math.radians(5.0)), "rot0.5rad": "paper"}
VARIANTS = {
    "identity": ("identity", {}),
    "warp": ("warp", {}),
    "warp_forward": ("warp", {"method": "forward"}),
    "warp_motion": ("warp", {"sim_scene_motion": True}),  # + the other arm's / grasped object's known motion
    "warp_mountmask": ("warp", {}),  # gripper mask from the fixed wrist mount (stable depth), as for real data
    "warp_rendermask": ("warp", {}),  # the gripper model rendered per opening (--gripper-masks render)
    # + the held object on contact-rich frames (pixels stable in depth and colour over the contact run)
    "warp_heldmask": ("warp", {}),  # rendered gripper + held object
    "warp_mountheld": ("warp", {}),  # fixed-mount estimate + held object (a real dataset of another rig)
    "warp_hybridmask": ("warp", {}),  # rendered gripper; + fixed-mount estimate + held object on contact rows
    # + the other arm moved by its relabelled joints, located by the robot model's link capsules (no simulator
    # segmentation): augment's warp on this rig (--scene-motion auto)
    "warp_kinmotion": ("warp", {}),
}
# The learned models see what `augment` gives them on this rig: RGB-D frames, the hybrid gripper masks and the
# held-object masks (auto); their ablations change one thing each. `dcoda_noheld`: the fixed-mount masks alone
# (augment's default until 2026-12-16, and what train-model's pairs use).
LEARNED = {"dcoda": "bundled", "dmd": "bundled:dmd"}
# dcoda with one setting changed, augment's masks (see main for what each changes)
DCODA_ABLATIONS = ("dcoda_full", "dcoda_4step", "dcoda_10step", "dcoda_nomotion", "dcoda_fp32", "dcoda_alt")
# dmd with one setting changed: the same number of DDIM steps as a dcoda ablation, for a like-for-like comparison
DMD_ABLATIONS = ("dmd_10step",)
MOUNT_MASK_VARIANTS = {"warp_mountmask", "dcoda_noheld"}
RENDER_MASK_VARIANTS = {"warp_rendermask"}
HELD_MASK_VARIANTS = {
    "warp_heldmask": "render",
    "warp_mountheld": "mount",
    "warp_hybridmask": "hybrid",
    "warp_kinmotion": "hybrid",
    **{v: "hybrid" for v in (*LEARNED, *DCODA_ABLATIONS, *DMD_ABLATIONS)},
}
# Variants handed the other arm's kinematic motion (synthesis.scene_motion), as augment hands it to every
# synthesizer that uses it; dmd gets it too and ignores it (per-arm, DmdConfig.scene_motion False).
KIN_MOTION_VARIANTS = {"warp_kinmotion", *LEARNED, *DCODA_ABLATIONS, *DMD_ABLATIONS, "dcoda_noheld"}
EVALS: dict[str, int] = {}
DTYPES: dict[str, str] = {}  # the learned variants' network precision
# The grid's columns (between source and oracle): the baselines and the learned models at augment's defaults.
GRID_VARIANTS = ("identity", "warp_kinmotion", "dmd", "dcoda")


def ensure_dataset(task: str, root: Path, episodes: int, seed: int) -> Path:
    """Record ``episodes`` expert episodes of ``task`` at ``root`` unless a dataset is already there."""
    if (root / "meta" / "info.json").is_file():
        return root
    from lerobot_dcoda.configs import RecordConfig
    from lerobot_dcoda.dataset.record import record

    record(RecordConfig(task=task, num_episodes=episodes, repo_id=f"local/nvs_eval_{task}", root=str(root), seed=seed))
    return root


def evaluate_task(
    task: str, root: Path, max_episodes: int, ranges: list[str], grid: Path | None, held_guard: str = "static"
) -> dict:
    import gym_dcoda
    from lerobot_dcoda.dataset.reader import open_source
    from lerobot_dcoda.perturb.config import PerturbConfig
    from lerobot_dcoda.perturb.relabel import relabel_episode
    from lerobot_dcoda.robots.kinematics import BimanualKinematics
    from lerobot_dcoda.robots.poses import pose_error
    from lerobot_dcoda.robots.profile import load_profile
    from lerobot_dcoda.synthesis import (
        Intrinsics,
        SimContext,
        SynthesisBatch,
        make_synthesizer,
        sim_context_from_relabel,
    )
    from lerobot_dcoda.synthesis.masks import (
        episode_gripper_masks,
        gripper_masks_for,
        held_object_masks,
        mask_iou,
        segmentation_gripper_masks,
    )
    from lerobot_dcoda.synthesis.metrics import changed_pixels, psnr, ssim

    src = open_source(f"local/nvs_eval_{task}", root)
    prof = load_profile("dcoda_bimanual_ur5e")
    kin = BimanualKinematics(prof)
    arms = prof.arm_names
    size = src.meta.features["observation.images.left_wrist"]["shape"][0]
    env = gym_dcoda.make_env(task, wrist_size=size, depth=True)
    intr = {a: prof.arm(a).wrist_camera.intrinsics for a in arms}
    held_k = {a: Intrinsics.from_any(intr[a], size, size).scaled_to(size, size).matrix for a in arms}
    eps = [src.read_episode(e) for e in src.episode_indices[:max_episodes]]
    from lerobot_dcoda.synthesis.scene_motion import KinematicSceneMotion

    scene_motion = KinematicSceneMotion(prof)
    synths = {name: make_synthesizer(kind, **kw) for name, (kind, kw) in VARIANTS.items()}
    for name, syn in synths.items():
        EVALS[name] = int(getattr(syn, "evals_per_pair", 0))
        if hasattr(syn, "dtype"):
            DTYPES[name] = str(syn.dtype).removeprefix("torch.")
    oracle = make_synthesizer("oracle")
    warmed: set[str] = set()
    # the variants handed the other arm's kinematic motion; labels are computed only when there is one
    movers = {n for n, s in synths.items() if n in KIN_MOTION_VARIANTS and s.uses_scene_motion}
    out: dict = {"episodes": len(eps), "by_range": {}}
    mount_iou: list[float] = []
    render_iou: list[float] = []
    # on contact-rich rows, against the truth that moves with the cameras (gripper + held object)
    kinds = ("render", "mount", "render+held", "mount+held", "hybrid")
    contact_iou: dict[str, list[float]] = {k: [] for k in kinds}
    all_rows_iou: dict[str, list[float]] = {k: [] for k in kinds}  # every row, vs the same truth
    rendered = gripper_masks_for(prof, size, [], True, "render")
    ae_psnr: list[float] = []
    ceiling: list[float] = []
    # episode -> mask kind -> arm -> bool (T, H, W): contact and source poses do not change with the range
    held_all: dict[int, dict[str, dict[str, np.ndarray]]] = {}
    for rname in ranges:
        cfg = PerturbConfig(rotation_bound=RANGES[rname])
        scores: dict[str, list[tuple[float, ...]]] = {v: [] for v in VARIANTS}
        secs: dict[str, list[float]] = {v: [] for v in [*VARIANTS, "oracle", "sim_masks", "scene_motion"]}
        n_pairs = n_contact = n_dropped = 0
        for ep in eps:
            fr = ep.frames
            state, action = ep.state.astype(np.float64), ep.action.astype(np.float64)
            sim_state = fr["sim.state"].astype(np.float64)
            rel = relabel_episode(kin, state, action, fr["sim.contact"] > 0.5, cfg, ep.episode_index)
            rows = np.flatnonzero(rel.augmented)
            # the oracle refuses rows whose relabelled joints miss C T by > 1e-4 m (IK accepts up to 1 mm)
            cam = kin.camera_poses(rel.state[rows])
            err = np.max([pose_error(cam[a], rel.camera_pose[a][rows])[0] for a in arms], axis=0)
            n_dropped += int(np.sum(err > oracle.config.pos_tol))
            rows = rows[err <= oracle.config.pos_tol]
            if not len(rows):
                continue
            n_pairs += len(rows)
            n_contact += int(rel.contact[rows].sum())
            images = {a: (ep.left_rgb if a == "left" else ep.right_rgb)[rows] for a in arms}
            depth_all = {a: ep.left_depth if a == "left" else ep.right_depth for a in arms}
            depth = {a: depth_all[a][rows] for a in arms}
            ctx = sim_context_from_relabel(env, rel, rows, sim_state, prof)
            pert = {a: rel.camera_perturbation[a][rows] for a in arms}
            truth = oracle(SynthesisBatch(images, pert, dict(intr), depth=dict(depth), sim=ctx))
            secs["oracle"].append(truth.info["sec_per_pair"])
            grip = segmentation_gripper_masks(env, sim_state[rows], arms)  # metric mask: the gripper only
            t0 = time.perf_counter()  # warp's own mask: gripper + objects moving with it (contact-rich rows)
            fixed = segmentation_gripper_masks(env, sim_state[rows], arms, with_objects=ctx.object_shift.any(axis=1))
            secs["sim_masks"].append((time.perf_counter() - t0) / len(rows))
            opening = {a: state[:, prof.arm(a).gripper_state_index] for a in arms}
            mount = episode_gripper_masks(depth_all, opening)
            mount_rows = {a: mount[a][rows] for a in arms}
            render_rows = {a: rendered.for_frames(a, opening[a][rows], len(rows), depth=depth[a]) for a in arms}
            rgb_all = {a: ep.left_rgb if a == "left" else ep.right_rgb for a in arms}
            in_contact = rel.contact[rows][:, None, None]
            if ep.episode_index not in held_all:  # every frame's gripper + held-object mask, per kind and arm
                held_all[ep.episode_index] = {}
                for kind, base in (("render", None), ("mount", mount)):
                    held_all[ep.episode_index][kind] = {}
                    for a in arms:
                        grip_all = (
                            base[a]
                            if base is not None
                            else rendered.for_frames(a, opening[a], len(state), depth=depth_all[a])
                        )
                        held = held_object_masks(
                            depth_all[a],
                            rgb_all[a],
                            rel.contact,
                            grip_all,
                            camera_poses=None if held_guard == "view" else rel.source_camera_pose[a],
                            intrinsics=held_k[a] if held_guard == "static" else None,
                        )
                        held_all[ep.episode_index][kind][a] = grip_all | held
            held_rows = {kind: {a: m[a][rows] for a in arms} for kind, m in held_all[ep.episode_index].items()}
            # the rendered gripper alone on contactless rows (exact there, where the fixed-mount estimate
            # may take a steadily seen table for gripper); on contact-rich rows also what stays put while
            # held: the fixed-mount estimate and the held object
            held_rows["hybrid"] = {a: render_rows[a] | (held_rows["mount"][a] & in_contact) for a in arms}
            if rname == ranges[0] and "dcoda" in synths:  # the latent space's own ceiling (issue: >= 30 dB)
                import torch

                syn = synths["dcoda"]
                ae = syn.model.autoencoder
                with syn.model.autocast(syn.dtype):  # at the precision dcoda samples in
                    for a in arms:
                        recon = ae.decode_images(ae.encode_images(torch.from_numpy(images[a]))).numpy()
                        ae_psnr.extend(psnr(recon[i], images[a][i]) for i in range(len(rows)))
            if rname == ranges[0]:
                mount_iou += [mask_iou(mount_rows[a][i], grip[a][i]) for a in arms for i in range(len(rows))]
                render_iou += [mask_iou(render_rows[a][i], grip[a][i]) for a in arms for i in range(len(rows))]
                for kind, m in (
                    ("render", render_rows),
                    ("mount", mount_rows),
                    ("render+held", held_rows["render"]),
                    ("mount+held", held_rows["mount"]),
                    ("hybrid", held_rows["hybrid"]),
                ):
                    contact_iou[kind] += [
                        mask_iou(m[a][i], fixed[a][i]) for a in arms for i in np.flatnonzero(rel.contact[rows])
                    ]
                    all_rows_iou[kind] += [mask_iou(m[a][i], fixed[a][i]) for a in arms for i in range(len(rows))]
                clean = oracle(
                    SynthesisBatch(
                        images,
                        {a: np.tile(np.eye(4), (len(rows), 1, 1)) for a in arms},
                        dict(intr),
                        sim=SimContext(
                            env, sim_state[rows], {a: state[rows][:, prof.arm(a).state_indices] for a in arms}
                        ),
                    )
                )
                ceiling += [psnr(images[a][i], clean.images[a][i]) for a in arms for i in range(len(rows))]
            kin_labels = kin_motions = None
            if movers:
                t0 = time.perf_counter()  # only when a selected variant uses the labels
                kin_labels, kin_motions = scene_motion.for_relabel(rel, rows, state, depth, intr)
                secs["scene_motion"].append((time.perf_counter() - t0) / len(rows))
            results = {}
            for name, syn in synths.items():
                moving = name in movers
                batch = SynthesisBatch(
                    dict(images),
                    dict(pert),
                    dict(intr),
                    depth=dict(depth),
                    gripper_masks=dict(
                        mount_rows
                        if name in MOUNT_MASK_VARIANTS
                        else render_rows
                        if name in RENDER_MASK_VARIANTS
                        else held_rows[HELD_MASK_VARIANTS[name]]
                        if name in HELD_MASK_VARIANTS
                        else fixed
                    ),
                    part_labels=dict(kin_labels) if moving else None,
                    part_motions=dict(kin_motions) if moving else None,
                    sim=None if name in MOUNT_MASK_VARIANTS | RENDER_MASK_VARIANTS | set(HELD_MASK_VARIANTS) else ctx,
                )
                if name not in warmed:  # steady state: torch's one-time kernel setup (~1 s) stays out of timings
                    syn(batch.take([0]))
                    warmed.add(name)
                t0 = time.perf_counter()
                res = syn(batch)
                # the labels' cost belongs to the variants that use them
                secs[name].append((time.perf_counter() - t0) / len(rows) + (secs["scene_motion"][-1] if moving else 0))
                results[name] = res
                for a in arms:
                    for i in range(len(rows)):
                        o, g, s = res.images[a][i], truth.images[a][i], images[a][i]
                        scene = ~grip[a][i]
                        d_err = (
                            float(np.median(np.abs(res.depth[a][i] - truth.depth[a][i])[scene]) * 1000)
                            if res.depth is not None
                            else float(np.median(np.abs(depth[a][i] - truth.depth[a][i])[scene]) * 1000)
                        )
                        scores[name].append(
                            (psnr(o, g), ssim(o, g), psnr(o, g, changed_pixels(s, g)), psnr(o, g, scene), d_err)
                        )
            if grid is not None and rname == ranges[0] and ep is eps[0]:
                _save_grid(grid, images, results, truth.images, rel.contact[rows], arms)
        med = {v: np.nanmedian(np.array(s), axis=0) if s else np.full(5, np.nan) for v, s in scores.items()}
        out["by_range"][rname] = {
            "rotation_bound": RANGES[rname],
            "pairs": n_pairs,
            "contact_rich_pairs": n_contact,
            "dropped_ik_off_target": n_dropped,
            "psnr": {v: round(float(m[0]), 3) for v, m in med.items()},
            "ssim": {v: round(float(m[1]), 4) for v, m in med.items()},
            "psnr_changed": {v: round(float(m[2]), 3) for v, m in med.items()},
            "psnr_scene": {v: round(float(m[3]), 3) for v, m in med.items()},
            # median |target depth - true depth| on the scene (mm); identity: the unchanged source depth
            "depth_err_mm": {v: round(float(m[4]), 2) for v, m in med.items()},
            "ms_per_pair": {v: round(1000 * float(np.median(s)), 2) for v, s in secs.items() if s},
        }
    out["ceiling_psnr_dataset_vs_clean_render"] = round(float(np.median(ceiling)), 3) if ceiling else None
    out["autoencoder_psnr"] = round(float(np.median(ae_psnr)), 3) if ae_psnr else None
    out["mount_mask_iou_vs_segmentation"] = round(float(np.median(mount_iou)), 4) if mount_iou else None
    out["render_mask_iou_vs_segmentation"] = round(float(np.median(render_iou)), 4) if render_iou else None
    out["contact_mask_iou_vs_truth"] = {k: round(float(np.median(v)), 4) if v else None for k, v in contact_iou.items()}
    out["mask_iou_vs_truth"] = {k: round(float(np.median(v)), 4) if v else None for k, v in all_rows_iou.items()}
    env.close()
    return out


def _save_grid(path: Path, images: dict, results: dict, truth: dict, contact: np.ndarray, arms: list[str]) -> None:
    """PNG rows: per sample and arm, source | each grid variant | oracle (first episode, default range).

    Samples: up to two contactless and two contact-rich rows (the first four alone are often all contactless,
    hiding what the shared perturbation and the held-object masks do).
    """
    import cv2

    shown = {v: r for v, r in results.items() if v in GRID_VARIANTS} or results
    free, rich = np.flatnonzero(~contact), np.flatnonzero(contact)
    picks = sorted([*free[:: max(1, len(free) // 2)][:2], *rich[:: max(1, len(rich) // 2)][:2]])
    rows = []
    for i in picks:
        for a in arms:
            rows.append(np.concatenate([images[a][i], *[r.images[a][i] for r in shown.values()], truth[a][i]], 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.concatenate(rows, 0)[..., ::-1])
    kinds = ", ".join("contact-rich" if contact[i] else "contactless" for i in picks)
    print(f"grid (source | {' | '.join(shown)} | oracle; rows: {kinds}, each left then right) -> {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--tasks", nargs="+", default=["coordinated_lift_ball", "coordinated_lift_tray", "coordinated_push_box"]
    )
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=10000, help="first recording seed (disjoint from training's 0..)")
    ap.add_argument("--data-dir", default="/tmp/nvs_eval")
    ap.add_argument("--ranges", nargs="+", default=list(RANGES), choices=list(RANGES))
    ap.add_argument("--grid", default="/tmp/nvs_eval/nvs_grid.png", help="PNG grid path ('' to skip)")
    ap.add_argument("--dcoda-model", default=LEARNED["dcoda"], help="dcoda model ('bundled' or a directory; '' skips)")
    ap.add_argument("--alt-dcoda-model", default="", help="a second dcoda model, scored as variant dcoda_alt")
    ap.add_argument("--dmd-model", default=LEARNED["dmd"], help="dmd model ('bundled:dmd' or a directory; '' skips)")
    ap.add_argument(
        "--held-guard",
        default="static",
        choices=["static", "camera", "view"],
        help="held-object masks need evidence: a contradicted static world (FK poses + intrinsics; what augment "
        "uses), the camera's travel alone, or the view's change (the first version)",
    )
    ap.add_argument("--results", default=None, help="JSON path (default benchmarks/results/nvs_quality.json)")
    ap.add_argument("--variants", default="", help="comma-separated variants to run (default: all)")
    args = ap.parse_args()
    for name, model in (("dcoda", args.dcoda_model), ("dmd", args.dmd_model)):
        if model:
            VARIANTS[name] = (name, {"model": model})
    if args.dcoda_model:
        # the model also re-synthesising observed pixels (keep_observed off: the default until it measured
        # worse); and 4 or 10 DDIM steps instead of the models' 1 (the denoiser's x0 estimate from pure noise: the
        # conditional mean, which PSNR favours over a sample), hole-filling like the default
        VARIANTS["dcoda_full"] = ("dcoda", {"model": args.dcoda_model, "keep_observed": False})
        VARIANTS["dcoda_4step"] = ("dcoda", {"model": args.dcoda_model, "num_inference_steps": 4})
        VARIANTS["dcoda_10step"] = ("dcoda", {"model": args.dcoda_model, "num_inference_steps": 10})
        # float32 networks: what the default (precision auto: bfloat16 autocast on an AMX / AVX512-BF16 CPU)
        # gives up in quality for its speed
        VARIANTS["dcoda_fp32"] = ("dcoda", {"model": args.dcoda_model, "precision": "float32"})
        # the fixed-mount masks alone (no held object, no render): augment's default before 2026-12-16
        VARIANTS["dcoda_noheld"] = ("dcoda", {"model": args.dcoda_model})
        # the joint model without the other arm's kinematic motion: what the network's cross-arm attention
        # alone buys over dmd
        VARIANTS["dcoda_nomotion"] = ("dcoda", {"model": args.dcoda_model, "scene_motion": False})
    if args.dmd_model:  # the per-arm baseline at the step counts dcoda is measured at
        VARIANTS["dmd_10step"] = ("dmd", {"model": args.dmd_model, "num_inference_steps": 10})

    if args.alt_dcoda_model:  # another dcoda model (a fine-tune) side by side, everything else as dcoda
        VARIANTS["dcoda_alt"] = ("dcoda", {"model": args.alt_dcoda_model})
    if args.variants:
        keep = args.variants.split(",")
        unknown = sorted(set(keep) - set(VARIANTS))
        if unknown:
            raise SystemExit(f"unknown variants {unknown}; known: {', '.join(VARIANTS)}")
        for v in list(VARIANTS):
            if v not in keep:
                del VARIANTS[v]
    per_task: dict[str, dict] = {}
    for task in args.tasks:
        start = time.perf_counter()
        root = ensure_dataset(task, Path(args.data_dir) / task, args.episodes, args.seed)
        grid = Path(args.grid.replace(".png", f"_{task}.png")) if args.grid else None
        per_task[task] = evaluate_task(task, root, args.episodes, args.ranges, grid, args.held_guard)
        # each task's table as soon as it is done (a task takes minutes with the learned variants), and the JSON
        # rewritten with the tasks so far: an interrupted run keeps what it measured
        print_task(task, per_task[task], list(VARIANTS))
        print(f"({task}: {time.perf_counter() - start:.0f} s)", flush=True)
        write_result("nvs_quality", summary(per_task, args), path=args.results)


def print_task(t: str, res: dict, variants: list[str]) -> None:
    rows = []
    for rng, r in res["by_range"].items():
        for v in variants:
            rows.append(
                [
                    rng,
                    v,
                    r["psnr"][v],
                    r["ssim"][v],
                    r["psnr_changed"][v],
                    r["psnr_scene"][v],
                    r["depth_err_mm"][v],
                    r["ms_per_pair"][v],
                ]
            )
    pairs = {k: r["pairs"] for k, r in res["by_range"].items()}
    print(
        f"\n{t}: {res['episodes']} held-out episodes; pairs per range {pairs}; ceiling (dataset frame vs "
        f"clean render) {res['ceiling_psnr_dataset_vs_clean_render']} dB; fixed-mount gripper mask IoU "
        f"{res['mount_mask_iou_vs_segmentation']}, rendered {res['render_mask_iou_vs_segmentation']}; "
        f"contact-rich rows vs gripper + held object {res['contact_mask_iou_vs_truth']}; all rows "
        f"{res['mask_iou_vs_truth']}"
    )
    print(table(rows, ["range", "variant", "PSNR", "SSIM", "PSNR changed", "PSNR scene", "depth err mm", "ms/pair"]))


def summary(per_task: dict[str, dict], args: argparse.Namespace) -> dict:
    first = args.ranges[0]
    variants = list(VARIANTS)

    def pick(key: str, rng: str = first) -> dict:
        return {v: {t: per_task[t]["by_range"][rng][key][v] for t in per_task} for v in variants}

    sec = {
        v: float(np.median([per_task[t]["by_range"][first]["ms_per_pair"][v] for t in per_task])) / 1000
        for v in variants
    }
    for extra in ("oracle", "sim_masks", "scene_motion"):  # scene_motion: absent when no variant used the labels
        ms = [per_task[t]["by_range"][first]["ms_per_pair"].get(extra) for t in per_task]
        if all(m is not None for m in ms):
            sec[extra] = float(np.median(ms)) / 1000
    return {
        "what": "median over (frame, arm) vs oracle renders; sources are the recorded (video-compressed) frames",
        "psnr": pick("psnr"),
        "ssim": pick("ssim"),
        "psnr_scene": pick("psnr_scene"),
        "psnr_changed": pick("psnr_changed"),
        "by_range": {
            rng: {k: pick(k, rng) for k in ("psnr", "ssim", "psnr_scene", "psnr_changed", "depth_err_mm")}
            for rng in args.ranges
        },
        "sec_per_pair": {k: round(v, 5) for k, v in sec.items()},
        "evals_per_pair": {**{v: EVALS.get(v, 0) for v in variants}, "oracle": 0},
        "models": {v: VARIANTS[v][1].get("model") for v in variants if "model" in VARIANTS[v][1]},
        "precision": {v: DTYPES[v] for v in variants if v in DTYPES},
        "autoencoder_psnr": {t: per_task[t]["autoencoder_psnr"] for t in per_task},
        "gripper_mask_iou": {
            kind: {t: per_task[t][f"{kind}_mask_iou_vs_segmentation"] for t in per_task} for kind in ("mount", "render")
        },
        # contact-rich rows: masks vs what truly moves with the cameras (gripper + held object)
        "contact_mask_iou": {t: per_task[t]["contact_mask_iou_vs_truth"] for t in per_task},
        "mask_iou": {t: per_task[t]["mask_iou_vs_truth"] for t in per_task},  # all rows, vs the same truth
        "per_task": per_task,
        "config": {
            "episodes": args.episodes,
            "seed": args.seed,
            "held_guard": args.held_guard,
            "ranges": {r: RANGES[r] for r in args.ranges},
        },
    }


if __name__ == "__main__":
    main()
