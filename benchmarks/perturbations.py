"""Benchmark of perturbation sampling (issue 3 item 5): contact-rich optimisation time and feasibility,
how often each constraint binds, and the contactless rotation presets' IK feasibility.

    python benchmarks/perturbations.py [--episodes 10] [--out benchmarks/results/perturbations.json]

Contact-rich states are the frames of scripted expert episodes where either gripper touches the task
object during the control step (the simulator's ground truth, ``env.step_contact()``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _common import torch_run_info, write_result
from expert_episodes import ARMS, record

from lerobot_dcoda.perturb.config import ROTATION_BOUNDS, PerturbConfig
from lerobot_dcoda.perturb.relabel import relabel_end_effector, relabel_episode
from lerobot_dcoda.perturb.sampling import CONSTRAINTS, PerturbationSampler, frame_rng
from lerobot_dcoda.robots.kinematics import BimanualKinematics

OUT = Path(__file__).resolve().parent / "results" / "perturbations.json"
MAIN_TASK = "coordinated_lift_ball"


def _contact_rich(kin, sampler, eps, n_probe: int, n_ik_probe: int, rng) -> dict:
    times, feasible, nfev, rounds, annealed, reasons = [], [], [], [], [], {}
    reject = {c: [] for c in CONSTRAINTS}
    ik_agree, ik_true_ok = [], []
    probes = rng.uniform(-1.0, 1.0, (n_probe, 3))
    for ei, ep in enumerate(eps):
        rows = np.flatnonzero(ep["contact"].any(axis=1))
        for t in rows:
            state = ep["state"][t].astype(np.float64)
            p = sampler.contact_rich(state, frame_rng(0, ei, int(t)))
            times.append(p.seconds)
            feasible.append(p.feasible)
            nfev.append(p.nfev)
            rounds.append(p.rounds)
            annealed.append(p.annealed_rounds > 0)
            if not p.feasible:
                reasons[p.reason] = reasons.get(p.reason, 0) + 1
            prob = sampler.problem(state)
            v = prob.violations(probes)
            for c in CONSTRAINTS:
                reject[c].append(float((v[c] > 0).mean()))
            # check the cost's first-order IK term against the full IK solver on a few probes
            sub = probes[:n_ik_probe]
            surrogate_ok = prob.violations(sub)["ik"] <= 0
            deltas = sub * sampler.cfg.max_translation
            tg = {a: np.stack([prob.targets(d)[a][0] for d in deltas]) for a in ARMS}
            res = kin.ik(tg, np.repeat(state[None], len(sub), 0), "end_effector", sampler.cfg.ik)
            true_ok = np.all([res[a].success for a in ARMS], axis=0)
            ik_agree.append(float((surrogate_ok == true_ok).mean()))
            ik_true_ok.append(float(true_ok.mean()))
    t = np.asarray(times)
    rej = {c: np.asarray(x) for c, x in reject.items()}
    return {
        "states": len(times),
        "feasible_rate": float(np.mean(feasible)) if feasible else None,
        "ms_median": float(np.median(t) * 1e3) if len(t) else None,
        "ms_p90": float(np.percentile(t, 90) * 1e3) if len(t) else None,
        "ms_max": float(t.max() * 1e3) if len(t) else None,
        "nfev_median": float(np.median(nfev)) if nfev else None,
        "rounds_max": int(max(rounds)) if rounds else None,
        # share of states where dual annealing ran (the rest: the seeded random start was already feasible)
        "annealed_rate": float(np.mean(annealed)) if annealed else None,
        "infeasible_reasons": reasons,
        # share of the search box [-m_ub, m_ub]^3 each constraint rules out (mean over states), and the
        # share of states in which the constraint rules out anything at all (it "binds")
        "constraint_reject_fraction": {c: float(r.mean()) for c, r in rej.items()} if times else {},
        "constraint_binds_rate": {c: float((r > 0).mean()) for c, r in rej.items()} if times else {},
        "ik_first_order_vs_full_agreement": float(np.mean(ik_agree)) if ik_agree else None,
        "ik_full_feasible_fraction_of_box": float(np.mean(ik_true_ok)) if ik_true_ok else None,
    }


def _contactless(kin, eps, every: int) -> dict:
    """IK feasibility and joint motion of contactless perturbations under both rotation presets."""
    out = {}
    states = np.concatenate([ep["state"][~ep["contact"].any(axis=1)][::every] for ep in eps]).astype(np.float64)
    cams, ees = kin.camera_poses(states), kin.end_effector_poses(states)
    for preset in ROTATION_BOUNDS:
        s = PerturbationSampler(kin, PerturbConfig(rotation_bound=preset))
        ts = [s.contactless(frame_rng(0, 0, i)).transforms for i in range(len(states))]
        tg = {a: relabel_end_effector(cams[a], np.stack([t[a] for t in ts]), ees[a]) for a in ARMS}
        res = kin.ik(tg, states, "end_effector", s.cfg.ik)
        ok = np.all([res[a].success for a in ARMS], axis=0)
        dq = np.concatenate(
            [
                np.abs(res[a].q - states[:, idx]).max(1)[ok]
                for a, idx in (("left", slice(0, 6)), ("right", slice(7, 13)))
            ]
        )
        cam_move = np.concatenate([np.linalg.norm(np.stack([t[a] for t in ts])[:, :3, 3], axis=1) for a in ARMS])
        out[preset] = {
            "rotation_bound_rad": ROTATION_BOUNDS[preset],
            "states": len(states),
            "ik_feasible_rate": float(ok.mean()),
            "max_joint_change_rad_median": float(np.median(dq)) if len(dq) else None,
            "max_joint_change_rad_max": float(dq.max()) if len(dq) else None,
            "camera_translation_m_median": float(np.median(cam_move)),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="all", help="comma-separated task names, or 'all' registered tasks")
    ap.add_argument("--episodes", type=int, default=10, help=f"expert episodes of {MAIN_TASK}")
    ap.add_argument("--other-episodes", type=int, default=4, help="expert episodes of every other task")
    ap.add_argument("--probes", type=int, default=512, help="candidate translations per state for binding stats")
    ap.add_argument("--ik-probes", type=int, default=16, help="of those, checked with the full IK solver")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    info = torch_run_info()
    import gym_dcoda

    kin = BimanualKinematics("dcoda_bimanual_ur5e")
    cfg = PerturbConfig()
    sampler = PerturbationSampler(kin, cfg)
    tasks = list(gym_dcoda.TASKS) if args.tasks == "all" else args.tasks.split(",")
    if MAIN_TASK in tasks:
        tasks = [MAIN_TASK] + [t for t in tasks if t != MAIN_TASK]
    rng = np.random.default_rng(0)
    per_task, skipped, relabel_ms = {}, {}, []
    contactless = None
    for task in tasks:
        try:
            eps = record(task, args.episodes if task == MAIN_TASK else args.other_episodes)
        except Exception as e:  # a task under development must not hide the others' numbers
            skipped[task] = f"{type(e).__name__}: {e}"
            continue
        per_task[task] = _contact_rich(kin, sampler, eps, args.probes, args.ik_probes, rng)
        if task == MAIN_TASK:
            contactless = _contactless(kin, eps, every=3)
            for ei, ep in enumerate(eps):
                t = time.perf_counter()
                relabel_episode(kin, ep["state"], ep["action"], ep["contact"], cfg, episode_index=ei)
                relabel_ms.append((time.perf_counter() - t) * 1e3)
    main = per_task.get(MAIN_TASK)
    if main is None:
        raise SystemExit(f"{MAIN_TASK} could not be recorded: {skipped}")
    all_states = sum(d["states"] for d in per_task.values())
    all_feasible = sum(d["states"] * (d["feasible_rate"] or 0) for d in per_task.values())
    result = {
        "contact_rich_ms_median": main["ms_median"],
        "feasible_rate": main["feasible_rate"],
        "contact_rich_states": main["states"],
        "feasible_rate_all_tasks": all_feasible / all_states if all_states else None,
        "constraint_binds_rate": main["constraint_binds_rate"],
        "constraint_reject_fraction": main["constraint_reject_fraction"],
        "tasks": per_task,
        "tasks_skipped": skipped,
        "contactless_rotation_presets": contactless,
        "relabel_episode_ms_median": float(np.median(relabel_ms)) if relabel_ms else None,
        "config": {k: v for k, v in cfg.__dict__.items() if k != "ik"} | {"ik": cfg.ik.__dict__},
        "main_task": MAIN_TASK,
        "run": info,
    }
    out = write_result(args.out.stem, result, path=args.out)

    print(f"perturbation benchmark ({info['cpu_count']} CPUs); contact-rich = either gripper touches the object")
    hdr = f"  {'task':<24}{'states':>7}{'feasible':>10}{'ms med':>8}{'ms p90':>8}{'nfev':>6}  binds (share of states)"
    print(hdr)
    for task, d in per_task.items():
        if not d["states"]:
            print(f"  {task:<24}{0:>7}  (no contact-rich states)")
            continue
        binds = ", ".join(f"{c} {v:.0%}" for c, v in d["constraint_binds_rate"].items())
        print(
            f"  {task:<24}{d['states']:>7}{d['feasible_rate']:>10.1%}{d['ms_median']:>8.1f}{d['ms_p90']:>8.1f}"
            f"{d['nfev_median']:>6.0f}  {binds}"
        )
    for task, why in skipped.items():
        print(f"  skipped {task}: {why}")
    print(
        f"  targets: {MAIN_TASK} median <= 50 ms (got {main['ms_median']:.1f}), feasible >= 95 % "
        f"(got {100 * main['feasible_rate']:.1f} %)"
    )
    if contactless:
        for preset, d in contactless.items():
            print(
                f"  contactless '{preset}' (+-{d['rotation_bound_rad']:.4f} rad): IK feasible "
                f"{100 * d['ik_feasible_rate']:.1f} %, median max joint change "
                f"{d['max_joint_change_rad_median']:.3f} rad"
            )
    print(f"  relabel one {MAIN_TASK} episode (every 6th frame): median {result['relabel_episode_ms_median']:.0f} ms")
    print(f"results in {out}")


if __name__ == "__main__":
    main()
