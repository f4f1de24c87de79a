"""How many paired training seeds the downstream comparison needs, from the gaps measured so far.

Reads the committed reports of ``benchmarks/downstream.py`` (``results/downstream_<config>.json``), pairs each
method with ``dcoda`` by (config, task, training seed) with the report's own pairing
(``_downstream.report.paired``: by seed number, a report lists only the seeds done) and applies the
paired-test sample size n = ((z_{1-α/2} + z_{1-β}) · SD / gap)² at α = 0.05, 80% power.
Configs that share training runs (``cpu64val`` cells count in ``cpu64+steps=3000``) make some pairs
dependent, so n is a lower bound on what a fresh comparison needs. A second table tests each config's gaps
on their own (its pairs are independent training runs): a paired t-test and a Wilcoxon signed-rank test of
gap = 0, two-sided, so a gap quoted as "about two standard errors" has its p beside it. Prints the tables and
writes ``results/downstream_power.json``.

    python benchmarks/downstream_power.py [--configs cpu64,cpu64+steps=3000,cpu64val]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, table, write_result  # noqa: E402
from _downstream.markdown import p_text, tally_text  # noqa: E402
from _downstream.report import paired, paired_tests  # noqa: E402

Z = 1.959964 + 0.841621  # two-sided α = 0.05, power 0.8


def paired_gaps(report: dict, other: str, late: bool = False) -> list[tuple[str, int, float]]:
    """(task, seed, dcoda − other in points) for every seed both methods finished; ``late``: on the report's
    second reading (validation success averaged over the second half of training), where it has one."""
    source, episodes = report, report["config"]["eval_episodes"]
    if late:
        source = report.get("late_validation") or {}
        if not source:
            return []
        episodes = source["val_episodes"]
    by_task = paired(source["success"], source["success_seeds"], episodes, base=other)
    return [
        (task, seed, diff)
        for task, methods in by_task.items()
        if "dcoda" in methods
        for seed, diff in zip(methods["dcoda"]["seeds"], methods["dcoda"]["diff"], strict=True)
    ]


def _key(late: bool, other: str) -> str:
    return f"late_validation:dcoda-{other}" if late else f"dcoda-{other}"


def _label(late: bool, other: str) -> str:
    return f"dcoda − {other}" + (" (late validation)" if late else "")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--configs", default="cpu64,cpu64+steps=3000,cpu64val")
    parser.add_argument("--gaps", default="5,10", help="effect sizes (points) to size the comparison for")
    args = parser.parse_args(argv)
    configs = args.configs.split(",")
    effects = [float(g) for g in args.gaps.split(",")]
    reports = {config: json.loads((RESULTS / f"downstream_{config}.json").read_text()) for config in configs}
    # the test success of each cell's checkpoint (every config), then the late-validation reading of the configs
    # that validate: the same runs without the checkpoint's swings, so a smaller SD there says how much of the
    # seeds' spread is the checkpoint rather than the training run
    readings = [(late, other) for late in (False, True) for other in ("none", "dmd")]
    gaps_of = {(c, *r): paired_gaps(report, r[1], r[0]) for c, report in reports.items() for r in readings}
    rows, out = [], {}
    for late, other in readings:
        pairs = [(c, *g) for c in configs for g in gaps_of[(c, late, other)]]
        gaps = [g for *_, g in pairs]
        if len(gaps) < 2:
            continue
        mean, sd = statistics.mean(gaps), statistics.stdev(gaps)
        need = {f"{e:g}": round((Z * sd / e) ** 2, 1) for e in effects}
        out[_key(late, other)] = {"pairs": pairs, "n": len(gaps), "mean": mean, "sd": sd, "n_needed": need}
        rows.append([_label(late, other), len(gaps), f"{mean:+.1f}", f"{sd:.1f}"] + [f"{v:.0f}" for v in need.values()])
    print(table(rows, ["gap", "pairs", "mean", "SD", *(f"n for {e:g} pts" for e in effects)]))
    print("late validation: each run's validation success averaged over its checkpoints from half the steps on")
    tests, rows = {}, []
    for config in configs:
        for late, other in readings:
            gaps = [g for *_, g in gaps_of[(config, late, other)]]
            if len(gaps) < 2:
                continue
            t = tests[f"{config}:{_key(late, other)}"] = paired_tests(gaps)
            ps = p_text(t["t_p"]), p_text(t["wilcoxon_p"])
            rows.append([config, _label(late, other), t["n"], f"{t['mean']:+.1f}", tally_text(t), *ps])
    print()
    print(table(rows, ["config", "gap", "pairs", "mean", "dcoda ahead / behind / level", "p (t)", "p (Wilcoxon)"]))
    print("p: two-sided, gap = 0, over the config's (task, seed) pairs pooled; configs share runs, so test one")
    result = {"configs": configs, "alpha": 0.05, "power": 0.8, "gaps": out, "tests": tests}
    write_result("downstream_power", result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
