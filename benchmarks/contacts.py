"""Benchmark of the contact decomposition (issue 3 item 4): precision / recall / F1 of every method
against the simulator's ground truth (``sim.contact``: a gripper touches a task object) on every task.

    python benchmarks/contacts.py [--episodes 5] [--seed 0] [--heldout-episodes 3] [--heldout-seed 1000]
                                  [--tasks a,b] [--data /tmp/dcoda_contacts/data_step] [--masks mount|render]

Episodes are recorded with ``lerobot-dcoda record`` into ``--data`` (reused when already there) and
decoded once into a cache next to them. The ground truth is part of the recording, so the cache is keyed
by its definition (``gym_dcoda.CONTACT_TRUTH``): the default folder is ``/tmp/dcoda_contacts/data_<it>``
and a folder remembers the definition it was recorded under (``contact_truth.txt``); a folder recorded
under another one, or holding recordings of unknown origin, is refused rather than silently scored.

Scores are frame-level and pooled over episodes; ``f1`` is per frame AND arm (each arm's flag against that
arm's truth), ``f1_combined`` is D-CODA's decomposition (contact-rich if either arm touches). Writes
``benchmarks/results/contacts.json``.

``--masks render`` gives every image method the gripper masks rendered from the simulator rig's gripper
model (``synthesis.masks.gripper_masks_for``, 21 finger openings) instead of letting it estimate them from
the fixed wrist mount, and writes ``contacts_render_masks.json``. Measured with the methods' defaults: depth
improves (mean F1 0.48 -> 0.68, push block 0.62 -> 0.92), depth_boundary and hybrid lose dual_push_buttons
(0.99 -> 0.0): their thresholds sit above the non-contact score the mount masks give (~0.005 of the image),
which is ~0 with rendered masks, where a button press scores ~0.002. Re-tuned on these episodes (an ad-hoc sweep
of threshold, tolerance, ring, per-frame depth-cut masks, 3 or 21 trust bins) no setting keeps every task:
the best hybrid lifts push box 0.81 -> 0.90 but drops lift ball, push buttons and lift drawer to 0.91-0.94
(held-out 0.89-0.94). (Measured before hybrid filled co-motion gaps, which lifted push box to 0.96 with mount masks.)
So the default keeps estimating mount masks.
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from _common import table, write_result  # noqa: E402

from gym_dcoda import CONTACT_TRUTH  # noqa: E402
from lerobot_dcoda.contacts import (  # noqa: E402
    DEFAULT_METHOD,
    ContactInputs,
    get_method,
    precision_recall_f1,
)
from lerobot_dcoda.contacts.temporal import runs  # noqa: E402

METHODS = ("proprio", "depth", "depth_boundary", "comotion", "ssim", "hybrid")
DATA = Path("/tmp/dcoda_contacts") / f"data_{CONTACT_TRUTH}"
TRUTH_STAMP = "contact_truth.txt"


def check_truth(data: Path) -> None:
    """Refuse ``data`` unless its recordings carry the current ground truth; stamp a folder with none yet."""
    stamp = data / TRUTH_STAMP
    if stamp.is_file():
        found = stamp.read_text().strip()
        if found != CONTACT_TRUTH:
            raise SystemExit(
                f"{data} was recorded with contact ground truth {found!r}, the simulator now records "
                f"{CONTACT_TRUTH!r}: delete it or pass another --data (default: {DATA})."
            )
        return
    if any(data.glob("*/meta/info.json")):
        raise SystemExit(
            f"{data} holds recordings but no {TRUTH_STAMP}: their contact ground truth is unknown. Delete them, "
            f"or, if they were recorded with {CONTACT_TRUTH!r}, write that into {stamp}."
        )
    data.mkdir(parents=True, exist_ok=True)
    stamp.write_text(CONTACT_TRUTH + "\n")


def dataset(task: str, n: int, data: Path, seed: int = 0) -> tuple[list[ContactInputs], list[np.ndarray]]:
    """Record (or reuse) ``n`` episodes of ``task`` from ``seed``; returns contact inputs and per-arm truth."""
    from lerobot_dcoda.configs import RecordConfig
    from lerobot_dcoda.dataset.reader import has_episode_index, open_source
    from lerobot_dcoda.dataset.record import record

    name = f"{task}_n{n}" + (f"_s{seed}" if seed else "")
    root = data / name
    cache = data / f"{name}.decoded.pkl"
    if not has_episode_index(root):  # absent, or a recording cut short
        cfg = RecordConfig(
            task=task, num_episodes=n, seed=seed, repo_id=f"local/contacts_{task}", root=str(root), overwrite=True
        )
        record(cfg)
        cache.unlink(missing_ok=True)
    if not cache.is_file():  # plain arrays, so the cache survives changes to the contacts package
        src = open_source(f"local/contacts_{task}", root)
        plain = []
        for ep in src:
            x = ContactInputs.from_episode(ep, fps=float(src.fps))
            fields = {k: getattr(x, k) for k in ("state", "action", "arms", "rgb", "depth", "fps", "episode_index")}
            plain.append({**fields, "truth": ep.frames["sim.contact"] > 0.5})
        cache.write_bytes(pickle.dumps(plain))
    plain = pickle.loads(cache.read_bytes())
    truth = [p.pop("truth") for p in plain]
    return [ContactInputs(**p) for p in plain], truth


def tolerant_scores(pred: np.ndarray, truth: np.ndarray, gap: int = 2, slack: int = 1) -> tuple[float, float, float]:
    """Diagnostic only: P/R/F1 after closing ground-truth gaps of <= ``gap`` frames (chattering contact while
    pushing) and ignoring frames within ``slack`` of a ground-truth on/off switch (onset ambiguity)."""
    keep, gt_all, pr_all = [], [], []
    for a in range(truth.shape[1]):
        gt = truth[:, a].copy()
        for start, stop, value in runs(gt):
            if not value and stop - start <= gap and start > 0 and stop < len(gt):
                gt[start:stop] = True
        near = np.zeros(len(gt), bool)
        for s in np.flatnonzero(np.diff(gt.astype(np.int8))) + 1:
            near[max(0, s - slack) : s + slack] = True
        keep.append(~near)
        gt_all.append(gt)
        pr_all.append(pred[:, a])
    k = np.concatenate(keep)
    return precision_recall_f1(np.concatenate(pr_all)[k], np.concatenate(gt_all)[k])


def rendered_masks(inputs: list[ContactInputs]):
    """The simulator rig's gripper masks at the recorded wrist size (the benchmark records with gym_dcoda)."""
    from lerobot_dcoda.robots.profile import load_profile
    from lerobot_dcoda.synthesis.masks import gripper_masks_for

    size = int(inputs[0].depth["left"].shape[1])  # type: ignore[index]
    return gripper_masks_for(load_profile("dcoda_bimanual_ur5e"), size, [], True, "render")


def make_method(method: str, masks=None):
    """``method`` with its defaults; ``masks`` (GripperMasks) replace its own mount-mask calibration."""
    import copy

    if masks is None or method == "proprio":
        return get_method(method)
    if method == "hybrid":
        return get_method(method, depth_params={"masks": copy.deepcopy(masks)})
    return get_method(method, masks=copy.deepcopy(masks))


def evaluate(method: str, inputs: list[ContactInputs], truth: list[np.ndarray], masks=None) -> dict:
    t0 = time.perf_counter()
    m = make_method(method, masks).fit(inputs)
    preds = [m.detect(ep).per_arm for ep in inputs]
    seconds = time.perf_counter() - t0
    pred, gt = np.concatenate(preds), np.concatenate(truth)
    p, r, f = precision_recall_f1(pred, gt)
    pc, rc, fc = precision_recall_f1(pred.any(1), gt.any(1))
    ft = tolerant_scores(pred, gt)[2]
    return {"precision": p, "recall": r, "f1": f, "precision_combined": pc, "recall_combined": rc,
            "f1_combined": fc, "f1_tolerant": ft, "ms_per_frame": 1e3 * seconds / len(gt)}  # fmt: skip


def proprio_measurements(inputs: list[ContactInputs], truth: list[np.ndarray]) -> dict:
    """What the proprioceptive thresholds were chosen from: tracking residuals and stalled grip values."""
    m = get_method("proprio").fit(inputs)
    res = {True: [], False: []}
    grip = {True: [], False: []}
    for ep, gt in zip(inputs, truth, strict=True):
        for a, arm in enumerate(("left", "right")):
            r = m.tracking_residual(ep, arm)
            g, cmd = ep.gripper(arm), ep.gripper(arm, "action")
            for c in (True, False):
                sel = gt[:, a] == c
                res[c].extend(r[sel].tolist())
                if g is not None and cmd is not None:
                    grip[c].extend(g[sel & (cmd > 0.5) & (g > 0.1)].round(3).tolist())

    def pct(x: list[float], qs: tuple[float, ...]) -> list[float] | None:
        return [round(float(v), 4) for v in np.percentile(x, qs)] if x else None

    return {
        "tracking_residual_rad_free_p50_p99_max": pct(res[False], (50, 99, 100)),
        "tracking_residual_rad_contact_p10_p50_p90": pct(res[True], (10, 50, 90)),
        "closed_grip_opening_contact_min_max": pct(grip[True], (0, 100)),
        "closed_grip_opening_free_values": sorted(set(grip[False]))[-6:],
    }


def main(argv: list[str] | None = None) -> int:
    import gym_dcoda

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--tasks", default=",".join(gym_dcoda.TASKS))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--seed", type=int, default=0, help="first recording seed (another seed = held-out episodes)")
    ap.add_argument("--heldout-seed", type=int, default=1000, help="also score the default on these episodes")
    ap.add_argument("--heldout-episodes", type=int, default=3, help="0 skips the held-out check")
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument(
        "--masks",
        choices=("mount", "render"),
        default="mount",
        help="gripper masks of the image methods: estimated per dataset, or rendered from the rig's model",
    )
    ap.add_argument(
        "--result-name",
        help="name of the JSON under benchmarks/results/ (default: contacts, or contacts_render_masks with "
        "--masks render); recordings differ between CPU kinds, so a run on another host kind is kept beside "
        "the committed one (contacts_amd.json) rather than over it",
    )
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    tasks, methods = args.tasks.split(","), args.methods.split(",")
    check_truth(args.data)
    res: dict[str, dict[str, dict]] = {m: {} for m in methods}
    frames, contact_frac, proprio_meas = {}, {}, {}
    for task in tasks:
        inputs, truth = dataset(task, args.episodes, args.data, args.seed)
        gt = np.concatenate(truth)
        frames[task], contact_frac[task] = int(len(gt)), float(gt.mean())
        proprio_meas[task] = proprio_measurements(inputs, truth)
        masks = rendered_masks(inputs) if args.masks == "render" else None
        for m in methods:
            res[m][task] = evaluate(m, inputs, truth, masks)
            print(f"{task:28s} {m:16s} F1 {res[m][task]['f1']:.3f}", file=sys.stderr)
    rows = [
        [m, t, *(f"{res[m][t][k]:.3f}" for k in ("precision", "recall", "f1", "f1_combined", "f1_tolerant")),
         f"{res[m][t]['ms_per_frame']:.2f}"]
        for m in methods for t in tasks
    ]  # fmt: skip
    header = ["method", "task", "precision", "recall", "F1 (per arm)", "F1 (either arm)", "F1 tolerant*", "ms/frame"]
    print(table(rows, header))
    print("* diagnostic: ground-truth gaps <= 2 frames closed, frames within 1 of a truth switch ignored")
    mean_f1 = {m: float(np.mean([res[m][t]["f1"] for t in tasks])) for m in methods}
    min_f1 = {m: float(np.min([res[m][t]["f1"] for t in tasks])) for m in methods}
    print("\nmean F1:", {m: round(v, 3) for m, v in mean_f1.items()})
    print("min F1: ", {m: round(v, 3) for m, v in min_f1.items()})
    heldout: dict[str, dict] = {}
    if args.heldout_episodes > 0:
        for task in tasks:
            inputs, truth = dataset(task, args.heldout_episodes, args.data, args.heldout_seed)
            masks = rendered_masks(inputs) if args.masks == "render" else None
            heldout[task] = evaluate(DEFAULT_METHOD, inputs, truth, masks)
        rows = [[t, *(f"{heldout[t][k]:.3f}" for k in ("precision", "recall", "f1", "f1_combined"))] for t in tasks]
        print(f"\nheld-out episodes (seed {args.heldout_seed}+, {args.heldout_episodes} per task), {DEFAULT_METHOD}:")
        print(table(rows, ["task", "precision", "recall", "F1 (per arm)", "F1 (either arm)"]))
    failing = [t for t in tasks if DEFAULT_METHOD in res and res[DEFAULT_METHOD][t]["f1"] < 0.95]
    print(f"default method {DEFAULT_METHOD!r}: F1 >= 0.95 on {len(tasks) - len(failing)}/{len(tasks)} tasks"
          + (f" (below: {', '.join(failing)})" if failing else ""))  # fmt: skip
    if not args.no_write:
        pick = {k: {m: {t: round(res[m][t][k], 4) for t in tasks} for m in methods}
                for k in ("f1", "precision", "recall", "f1_combined", "precision_combined", "recall_combined",
                          "f1_tolerant", "ms_per_frame")}  # fmt: skip
        write_result(
            args.result_name or ("contacts" if args.masks == "mount" else "contacts_render_masks"),
            {
                "gripper_masks": args.masks,
                "data": str(args.data),
                "contact_truth": CONTACT_TRUTH,
                **pick,
                "default_method": DEFAULT_METHOD,
                "default_meets_0_95_on": [t for t in tasks if t not in failing],
                "default_below_0_95_on": failing,
                "mean_f1": mean_f1,
                "min_f1": min_f1,
                "episodes_per_task": args.episodes,
                "seed": args.seed,
                "heldout": {
                    "method": DEFAULT_METHOD,
                    "seed": args.heldout_seed,
                    "episodes_per_task": args.heldout_episodes,
                    "f1": {t: round(v["f1"], 4) for t, v in heldout.items()},
                    "f1_combined": {t: round(v["f1_combined"], 4) for t, v in heldout.items()},
                },
                "frames": frames,
                "contact_fraction": contact_frac,
                "proprio_measurements": proprio_meas,
                "truth": "sim.contact per frame and arm (gripper-object contact in MuJoCo)",
                "default_reason": (
                    "highest minimum and mean per-arm F1 over the tasks, on these episodes and on held-out ones: "
                    "the proprioceptive gripper-holding cue is exact for grasps (tray, rope), the depth-boundary "
                    "test sees open-fingered squeezes, side contacts and fingertip presses (ball, drawer, buttons), "
                    "co-motion sees pushes with closed fingers (push box, push block), whose contact is hidden "
                    "behind the gripper and chatters frame to frame in the ground truth (see f1_tolerant); the "
                    "co-motion cue itself drops out for a few frames mid-push, so hybrid fills its gaps of up to "
                    "comotion_fill_gap frames (6, chosen on these training episodes: push box 0.81 -> 0.96), "
                    "and up to comotion_bridge_gap (16) once a push is established (comotion_min_push frames): "
                    "recordings on an AMD EPYC host dropped out for 10-11 frames late in a push"
                ),
            },
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
