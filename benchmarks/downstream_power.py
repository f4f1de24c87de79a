"""How many paired training seeds the downstream comparison needs, from the gaps measured so far.

Reads the committed reports of ``benchmarks/downstream.py`` (``results/downstream_<config>.json``), pairs each
method with ``dcoda`` by (config, task, training seed) with the report's own pairing
(``_downstream.report.paired``: by seed number, a report lists only the seeds done) and applies the
paired-test sample size n = ((z_{1-α/2} + z_{1-β}) · SD / gap)² at α = 0.05, 80% power.
Configs that share training runs (``cpu64val`` cells count in ``cpu64+steps=3000``) make some pairs
dependent, so n is a lower bound on what a fresh comparison needs. A second table tests each config's gaps
on their own (its pairs are independent training runs): a paired t-test and a Wilcoxon signed-rank test of
gap = 0, two-sided, so a gap quoted as "about two standard errors" has its p beside it. Each reading is also
sized and tested over the pairs whose two cells trained on one host type alone (``same host``: the report's
``machine.cpu_id``, as its page's "Same host type only" section): the same cell trained on another CPU type is
another policy, so those pairs' SD is the training noise without the hosts' difference. Prints the tables and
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
from _downstream.markdown import host_of, p_text, tally_text  # noqa: E402
from _downstream.report import paired, paired_tests  # noqa: E402

Z = 1.959964 + 0.841621  # two-sided α = 0.05, power 0.8


def paired_gaps(report: dict, other: str, late: bool = False, same_host: bool = False) -> list[tuple[str, int, float]]:
    """(task, seed, dcoda − other in points) for every seed both methods finished; ``late``: on the report's
    second reading (validation success averaged over the second half of training), where it has one;
    ``same_host``: only the seeds whose two cells trained on one recorded host type."""
    source, episodes = report, report["config"]["eval_episodes"]
    if late:
        source = report.get("late_validation") or {}
        if not source:
            return []
        episodes = source["val_episodes"]
    by_task = paired(source["success"], source["success_seeds"], episodes, base=other)
    hosts = {(c["task"], c["method"], c["seed"]): host_of(c) for c in report.get("cells", [])}

    def kept(task: str, seed: int) -> bool:
        host = hosts.get((task, "dcoda", seed))
        return not same_host or (host is not None and host == hosts.get((task, other, seed)))

    return [
        (task, seed, diff)
        for task, methods in by_task.items()
        if "dcoda" in methods
        for seed, diff in zip(methods["dcoda"]["seeds"], methods["dcoda"]["diff"], strict=True)
        if kept(task, seed)
    ]


def _key(late: bool, other: str, same_host: bool) -> str:
    return ("late_validation:" * late) + f"dcoda-{other}" + (":same_host" * same_host)


def _label(late: bool, other: str, same_host: bool) -> str:
    return f"dcoda − {other}" + (" (late validation)" * late) + (" (same host)" * same_host)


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
    readings = [(late, other, same) for late in (False, True) for other in ("none", "dmd") for same in (False, True)]
    gaps_of = {(c, *r): paired_gaps(report, r[1], r[0], r[2]) for c, report in reports.items() for r in readings}
    rows, out = [], {}
    for late, other, same in readings:
        pairs = [(c, *g) for c in configs for g in gaps_of[(c, late, other, same)]]
        gaps = [g for *_, g in pairs]
        if len(gaps) < 2:
            continue
        mean, sd = statistics.mean(gaps), statistics.stdev(gaps)
        need = {f"{e:g}": round((Z * sd / e) ** 2, 1) for e in effects}
        out[_key(late, other, same)] = {"pairs": pairs, "n": len(gaps), "mean": mean, "sd": sd, "n_needed": need}
        rows.append(
            [_label(late, other, same), len(gaps), f"{mean:+.1f}", f"{sd:.1f}"] + [f"{v:.0f}" for v in need.values()]
        )
    print(table(rows, ["gap", "pairs", "mean", "SD", *(f"n for {e:g} pts" for e in effects)]))
    print("late validation: each run's validation success averaged over its checkpoints from half the steps on")
    print("same host: only the pairs whose two cells trained on one host type (machine.cpu_id)")
    tests, rows = {}, []
    for config in configs:
        for late, other, same in readings:
            gaps = [g for *_, g in gaps_of[(config, late, other, same)]]
            if len(gaps) < 2:
                continue
            t = tests[f"{config}:{_key(late, other, same)}"] = paired_tests(gaps)
            ps = p_text(t["t_p"]), p_text(t["wilcoxon_p"])
            rows.append([config, _label(late, other, same), t["n"], f"{t['mean']:+.1f}", tally_text(t), *ps])
    print()
    print(table(rows, ["config", "gap", "pairs", "mean", "dcoda ahead / behind / level", "p (t)", "p (Wilcoxon)"]))
    print("p: two-sided, gap = 0, over the config's (task, seed) pairs pooled; configs share runs, so test one")
    result = {"configs": configs, "alpha": 0.05, "power": 0.8, "gaps": out, "tests": tests}
    write_result("downstream_power", result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
