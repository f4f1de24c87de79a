"""What a comparison shows at any moment: the table, the gaps paired by training seed, the issue's target,
the JSON summary and the chart, from whichever cells are finished."""

from __future__ import annotations

import dataclasses
import json
import statistics
from pathlib import Path

from _common import table, write_result

from .cells import derived_source, finished, from_selection_run
from .configs import CHUNK, CONFIGS, METHODS, PAPER, BenchConfig
from .runner import DONE


def mean_sd(rates: list[float]) -> tuple[float, float]:
    """Points: the mean and the population SD over seeds (0 for one seed), as the paper's table gives them."""
    return 100 * statistics.fmean(rates), 100 * statistics.pstdev(rates) if len(rates) > 1 else 0.0


def fmt_cell(rates: list[float], expected: int) -> str:
    if not rates:
        return "—"
    mean, sd = mean_sd(rates)
    mark = "" if len(rates) == expected else f" ({len(rates)}/{expected})"
    return f"{mean:.1f} ± {sd:.1f}{mark}"


def over_tasks(per_task: list[float], n_tasks: int, fmt=lambda x: f"{x:.1f}") -> str:
    """A mean over tasks as text; ``*`` where it covers only some of the ``n_tasks`` (a mean over fewer tasks
    is not comparable with the others')."""
    if not per_task:
        return "—"
    return fmt(statistics.fmean(per_task)) + ("" if len(per_task) == n_tasks else "*")


def _points(rate: float) -> str:
    """A rate as points, scaled after the mean (as the per-task cells are, so the two round alike)."""
    return f"{100 * rate:.1f}"


def task_means(success: dict, tasks: list[str], methods: list[str]) -> list[str]:
    """Each method's mean over tasks of its per-task mean success, in points (``over_tasks``)."""
    return [
        over_tasks([statistics.fmean(success[t][m]) for t in tasks if success.get(t, {}).get(m)], len(tasks), _points)
        for m in methods
    ]


def collect(cfg: BenchConfig, work: Path, ledger: Path) -> dict:
    success, seeds_of, cells, missing, success_last = {}, {}, [], [], {}
    for task in cfg.tasks:
        for method in cfg.methods:
            for seed in cfg.seeds:
                res = finished(work, cfg, task, method, seed, ledger)
                if res is None:
                    missing.append({"task": task, "method": method, "seed": seed})
                    continue
                success.setdefault(task, {}).setdefault(method, []).append(res["success_rate"])
                if "last" in res.get("selection", {}):  # a checkpoint chosen on validation: the run's last one too
                    last = success_last.setdefault(task, {}).setdefault(method, {})
                    last[seed] = res["selection"]["last"]["success_rate"]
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
    return {
        "success": success,
        "success_seeds": seeds_of,
        "success_last": success_last,  # task -> method -> {seed: rate of the run's last checkpoint}
        "missing": missing,
        "cells": cells,
        "shared_steps": shared,
    }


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


def paired_tests(gaps: list[float]) -> dict:
    """Two-sided tests of a zero mean gap over independent pairs. Both, because the gaps are few and their
    distribution unknown: the t-test assumes normal gaps, Wilcoxon only symmetric ones (ties at 0 dropped)."""
    from scipy import stats

    wins, losses = sum(g > 0 for g in gaps), sum(g < 0 for g in gaps)
    out = {"n": len(gaps), "mean": statistics.mean(gaps), "wins": wins, "losses": losses}
    out["ties"] = len(gaps) - wins - losses
    out["t_p"] = float(stats.ttest_1samp(gaps, 0.0).pvalue) if len(gaps) > 1 and len(set(gaps)) > 1 else None
    out["wilcoxon_p"] = float(stats.wilcoxon(gaps).pvalue) if wins + losses > 0 else None
    return out


def late_validation(cells: list[dict], steps: int, val_episodes: int) -> dict:
    """Each run's validation success averaged over its checkpoints in the second half of training, and the gaps
    paired by seed on it: a second reading of the same runs, not the paper's protocol.

    Why: the test rate of one checkpoint carries the run's checkpoint-to-checkpoint swings (and, chosen on 20
    validation episodes, a selection effect of the size of the gaps); the mean over the late checkpoints keeps what
    the run learned and averages the swings out, at no extra evaluation. The checkpoints share their validation
    episodes, so ``se_eval`` is that of ``val_episodes`` episodes (conservative), and ``se_seeds`` is the figure
    to read. Empty where no cell has a validation curve, or the config chooses no checkpoint on validation.
    """
    if val_episodes <= 0:
        return {}
    from_step = steps // 2
    success: dict = {}
    seeds_of: dict = {}
    for c in cells:  # collect's order: task, method, seed, so each list lines up with its seeds
        curve = c.get("selection", {}).get("val_success") or {}
        late = [rate for step, rate in curve.items() if int(step) >= from_step]
        if late:
            success.setdefault(c["task"], {}).setdefault(c["method"], []).append(statistics.fmean(late))
            seeds_of.setdefault(c["task"], {}).setdefault(c["method"], []).append(c["seed"])
    if not success:
        return {}
    return {
        "from_step": from_step,
        "val_episodes": val_episodes,
        "success": success,
        "success_seeds": seeds_of,
        # the two gaps, for readers of the JSON; the page and the power analysis pair what they need
        "vs": {b: paired(success, seeds_of, val_episodes, base=b) for b in ("none", "dmd")},
    }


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
    still do not count (``finished`` checks them): they show as missing. The cells of configs that chose a
    checkpoint on validation and measured this config's run on the way (``from_selection_run``) count too.
    """
    # the named config's own tasks, methods and seeds too: the summary (its "not every task done", its list of
    # what was not run) is then the same whichever --tasks / --methods the run that wrote it was started with. A
    # run with overrides (a probe: cpu64+steps=3000) has no selection of its own to hold itself to but the cells
    # run under it, and is not widened to its base config's.
    named = None if cfg.cli_overrides else CONFIGS.get(cfg.name)
    tasks, methods, seeds = (
        list(dict.fromkeys([*getattr(cfg, k), *(getattr(named, k) if named else [])]))
        for k in ("tasks", "methods", "seeds")
    )
    for f in sorted(ledger.parent.glob("*/*/*_seed*.json")):
        method, _, seed = f.stem.rpartition("_seed")
        if method in METHODS and seed.isdigit():
            task = f.parent.name
            own = f.parent.parent.resolve() == ledger.resolve()
            if not own and from_selection_run(cfg, task, method, int(seed), ledger) is None:
                continue
            tasks += [task] if task not in tasks else []
            methods += [method] if method not in methods else []
            seeds += [int(seed)] if int(seed) not in seeds else []
    # the named config's task order, whichever task this run was started for (the page and chart read the same)
    canon = CONFIGS[cfg.name].tasks if cfg.name in CONFIGS else []
    first = list(tasks)
    tasks = sorted(first, key=lambda t: (canon.index(t) if t in canon else len(canon), first.index(t)))
    return dataclasses.replace(cfg, tasks=tasks, methods=[m for m in METHODS if m in methods], seeds=sorted(seeds))


def report(cfg: BenchConfig, work: Path, results_path: Path, plot_path: Path | None, ledger: Path) -> dict:
    data = collect(cfg, work, ledger)
    success = data["success"]
    n = len(cfg.seeds)
    rows = [[task] + [fmt_cell(success.get(task, {}).get(m, []), n) for m in cfg.methods] for task in cfg.tasks]
    rows.append(["mean over tasks"] + task_means(success, cfg.tasks, cfg.methods))
    print(f"\nsuccess % (mean ± std over seeds {cfg.seeds}; '(k/{n})' = only k seeds done, '—' = none done,")
    print("'*' = mean over the tasks done only)")
    print(table(rows, ["task"] + list(cfg.methods)))
    total = len(cfg.tasks) * len(cfg.methods) * n
    print(f"cells done: {total - len(data['missing'])}/{total}")
    sources = [s for c in data["cells"] if (s := derived_source(c))]
    if sources:
        derived, n_derived = sorted(set(sources)), len(sources)
        print(f"of which {n_derived} measured as the last checkpoint of {', '.join(derived)}'s runs "
              "(the same training run: that config also chose a checkpoint on validation)")  # fmt: skip
    cell_s = [
        c["train_seconds"] + c.get("selection_seconds", 0) + c["eval_seconds"]
        for c in data["cells"]
        if "train_seconds" in c and not c.get("training_reused")
    ]
    if cell_s:
        print(f"cell time (train + validation + eval, this machine): median {statistics.median(cell_s) / 60:.1f} min, "
              f"max {max(cell_s) / 60:.1f} min")  # fmt: skip
    chosen = {(c["task"], c["method"], c["seed"]): c["selection"]["step"] for c in data["cells"] if "selection" in c}
    last = {
        (c["task"], c["method"], c["seed"]): f"{100 * c['selection']['last']['success_rate']:.0f}"
        for c in data["cells"]
        if "last" in c.get("selection", {})
    }
    for values, title in (
        # which checkpoint validation picked tells whether a method needed the longer budget
        (chosen, f"checkpoint chosen on validation (ACT step per seed {cfg.seeds}; '—' = not done)"),
        (last, "the same runs' last checkpoint on the test episodes (success % per seed; '—' = not measured)"),
    ):
        if values:
            print(f"\n{title}")
            per_seed = [
                [t] + [" / ".join(str(values.get((t, m, s), "—")) for s in cfg.seeds) for m in cfg.methods]
                for t in cfg.tasks
            ]
            print(table(per_seed, ["task"] + list(cfg.methods)))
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
        "late_validation": late_validation(data["cells"], cfg.steps, cfg.val_episodes),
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
    # tab20's dark half is tab10 exactly, so up to 10 methods keep their colours; the variants past 10
    # (dcoda_t3, dmd_t3, ...) take the light half instead of repeating none's and dcoda's colours.
    tab20 = plt.get_cmap("tab20").colors
    colors = tab20[0::2] + tab20[1::2]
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
