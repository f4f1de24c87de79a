"""The downstream summary as a Markdown page, written beside its JSON by every report.

The docs and the README used to copy the per-seed numbers by hand, in up to six places per config, and each new
seed meant editing all of them (a stale copy was found in review). Everything they quoted is derivable from the
summary JSON, so this page is generated from it alone; the prose cites the page and keeps only the reading.
"""

from __future__ import annotations

import statistics

from .configs import ISSUE_METHODS, SYNTHESIZERS
from .report import mean_sd, over_tasks, paired, paired_tests, task_means


def _signed(x: float, digits: int = 1) -> str:
    x = 0.0 if round(x, digits) == 0 else x  # no "−0.0" for a gap that rounds to nothing
    return f"{x:+.{digits}f}".replace("-", "−")


def _pct(rate: float) -> str:
    return f"{100 * rate:.0f}"


def _row(cells: list) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _table(header: list[str], rows: list[list]) -> list[str]:
    return [_row(header), _row(["---"] * len(header)), *(_row(r) for r in rows)]


def _mean_cell(rates: list[float]) -> str:
    """``mean ± SD (k)``, k = seeds done: the page's table has no fixed seed count to hold cells against."""
    if not rates:
        return "—"
    mean, sd = mean_sd(rates)
    return f"{mean:.1f}{f' ± {sd:.1f}' if len(rates) > 1 else ''} ({len(rates)})"


def _gap(v: dict | None) -> str:
    if v is None:
        return "—"
    se = "" if v["se_seeds"] is None else f" ± {v['se_seeds']:.1f}"
    return f"{_signed(v['mean'])}{se} ({len(v['seeds'])})"


def p_text(x: float | None) -> str:
    return "—" if x is None else f"{x:.3f}"


def tally_text(tests: dict) -> str:
    """``paired_tests``' count of pairs the first method is ahead / behind / level in, as every table prints it."""
    return f"{tests['wins']} / {tests['losses']} / {tests['ties']}"


def tests_p_text(tests: dict) -> str:
    """``paired_tests``' two p-values, paired t / Wilcoxon, as the page's pooled rows and host tables print them."""
    return f"{p_text(tests['t_p'])} / {p_text(tests['wilcoxon_p'])}"


POOLED_NOTE = (
    "Pooled: every (task, seed) pair of the gap, its mean gap (pairs), the first method ahead / behind / level, "
    "and two-sided p of a zero gap (paired t / Wilcoxon signed-rank); the page reads several gaps on two readings, "
    "so take p as rough."
)


def pooled_row(vs: dict, tasks: list[str], pairs: list[tuple[str, str]]) -> list[str] | None:
    """The gaps' row pooled over tasks: the per-task se's of a few seeds each say little on their own, and the
    issue's target is read over the tasks, so the page tests the pooled pairs (None: no gap has 2 pairs). Its
    mean is printed too: the docs quote it, and computing it by hand from the per-seed table is how copies drift."""
    cells = []
    for m, b in pairs:
        diffs = [d for t in tasks if (v := vs[b].get(t, {}).get(m)) for d in v["diff"]]
        if len(diffs) < 2:
            cells.append("—")
            continue
        r = paired_tests(diffs)
        cells.append(f"{_signed(r['mean'])} ({r['n']}): {tally_text(r)}; p {tests_p_text(r)}")
    return None if all(c == "—" for c in cells) else ["pooled", *cells]


# Controls the image sources are also read against, each in a table of its own (one wide table stopped being
# readable at 15 columns): what each says about a gap over none.
CONTROLS = {
    "oracle": "the true views at the same perturbed poses, states and actions: how much of a gap is the pixels",
    "duplicate": "the demos twice over, nothing relabelled: as many frames, so what is left is the relabelling",
    "identity": "the same relabelled states and actions with the source images unchanged: what the new pixels add",
}


def comparison_groups(methods: list[str]) -> list[tuple[str | None, list[tuple[str, str]]]]:
    """The page's (method, base) pairs in tables: first the issue's two halves, every method against ``none``
    and each ``dcoda`` variant against its ``dmd`` twin (``dcoda_t3`` with ``dmd_t3``); then, per control that
    ran, the issue's image sources against it (titled by what the control isolates). Only the default
    variants share the controls' perturbations and frame count, so only they are paired with them. A pair
    whose reverse an earlier control's table holds (``oracle − identity`` after ``identity − oracle``) is left
    out: the same cells, the sign flipped."""
    main = [(m, "none") for m in methods if m != "none"] if "none" in methods else []
    for m in methods:
        if m.startswith("dcoda") and (twin := "dmd" + m[len("dcoda") :]) in methods:
            main.append((m, twin))
    groups: list[tuple[str | None, list[tuple[str, str]]]] = [(None, main)] if main else []
    seen: set[tuple[str, str]] = set()
    for base, why in CONTROLS.items():
        if base not in methods:
            continue
        pairs = [(m, base) for m in methods if m in SYNTHESIZERS and m != base and (base, m) not in seen]
        seen.update(pairs)
        if pairs:
            groups.append((f"Against `{base}` ({why})", pairs))
    return groups


def comparisons(methods: list[str]) -> list[tuple[str, str]]:
    """Every pair the page reports, in its tables' order."""
    return [pair for _, pairs in comparison_groups(methods) for pair in pairs]


def _gap_tables(vs: dict, tasks: list[str], methods: list[str], means: bool = False) -> list[str]:
    """One table per comparison group, each with its pooled row (and, with ``means``, its mean over tasks)."""
    lines: list[str] = []
    any_pooled = False
    for title, pairs in comparison_groups(methods):
        rows = [[t, *(_gap(vs[b].get(t, {}).get(m)) for m, b in pairs)] for t in tasks]
        if means:
            per_pair = ([v["mean"] for t in tasks if (v := vs[b].get(t, {}).get(m))] for m, b in pairs)
            rows.append(["mean over tasks", *(over_tasks(d, len(tasks), _signed) for d in per_pair)])
        if (pooled := pooled_row(vs, tasks, pairs)) is not None:
            rows.append(pooled)
            any_pooled = True
        lines += [""] + ([f"{title}:", ""] if title else [])
        lines += _table(["task", *(f"{m} − {b}" for m, b in pairs)], rows)
    return lines + ["", POOLED_NOTE] * any_pooled


def cell_text(cell: dict, host: str = "") -> str:
    """A cell's test success, with the checkpoint validation chose and the run's last one where they differ,
    and ``host``, the letter of the host type it trained on (where the page has more than one)."""
    text = f"**{_pct(cell['success_rate'])}**"
    sel = cell.get("selection", {})
    notes = []
    if "step" in sel:
        notes.append(f"step {sel['step']}")
        last = sel.get("last")
        if last is not None and last["step"] != sel["step"]:
            notes.append(f"last {_pct(last['success_rate'])}")
    if cell.get("derived_from"):
        notes.append("†")
    return text + (f" ({'; '.join(notes)})" if notes else "") + (f" [{host}]" if host else "")


def markdown(payload: dict, name: str) -> str:
    """The page of one run (``name``: the config, or config+overrides) from its summary ``payload`` alone, so
    that the page can never say something the JSON does not: only methods and tasks with a cell get a column."""
    cfg, episodes = payload["config"], payload["config"]["eval_episodes"]
    success, seeds_of = payload["success"], payload["success_seeds"]
    cells = {(c["task"], c["method"], c["seed"]): c for c in payload["cells"]}
    # columns for what was measured: a config's ledger holds a few of the many methods it could run
    methods = [m for m in payload["methods"] if any(m == cm for _, cm, _ in cells)]
    tasks = [t for t in payload["tasks"] if any(t == ct for ct, _, _ in cells)]
    pairs = comparisons(methods)
    # the issue's two gaps, the variants' and the pixels' share (against the oracle), seed by seed
    per_seed_pairs = [(m, b) for m, b in pairs if m.startswith("dcoda") and b != "duplicate"]

    gaps = {base: paired(success, seeds_of, episodes, base=base) for base in {b for _, b in pairs}}
    letters = host_letters([c for c in payload["cells"] if c["task"] in tasks and c["method"] in methods])
    lines = [
        f"# Downstream benchmark: `{name}` (generated)",
        "",
        f"Written by `benchmarks/downstream.py` (run `{name}`) from its ledger `{_rel(payload['ledger'])}`; "
        "do not edit by hand: `--report-only` with the same flags rewrites it. Success is % of "
        f"{episodes} test episodes (seeds from {cfg['eval_seed']}).",
        "",
        f"ACT: {cfg['steps']} steps, batch {cfg['batch_size']}, {cfg['policy_image_size'] or cfg['image_size']} px, "
        f"policy {cfg['policy']}; {cfg['demos']} demos per task"
        + (f" ({', '.join(f'{t}: {n}' for t, n in cfg['task_demos'].items())})" if cfg.get("task_demos") else "")
        + "."
        + (
            f" Checkpoint protocol: every {cfg['save_freq']}-step checkpoint on {cfg['val_episodes']} validation "
            f"episodes (seeds from {cfg['val_seed']}), the best on the test episodes."
            if cfg.get("val_episodes")
            else ""
        ),
        "",
        "Reduced vs the paper: " + ("; ".join(cfg["reduced_vs_paper"]) or "nothing") + ".",
        "",
        "## Success % (mean ± SD over the seeds done; (k) = seeds done)",
        "",
    ]
    rows = []
    for task in tasks:
        row = [task]
        for m in methods:
            row.append(_mean_cell(success.get(task, {}).get(m, [])))
        rows.append(row)
    run = "" if len(tasks) == len(payload["tasks"]) else " run"
    rows.append([f"mean over tasks{run}", *task_means(success, tasks, methods)])
    lines += _table(["task", *methods], rows)

    goal = payload["target"]
    lines += ["", "## The issue's target (dcoda ≥ none + 10 points and ≥ dmd, mean over tasks)", ""]
    if goal.get("tasks"):
        verdict = "**met**" if goal["met"] else "**not met**"
        partial = "" if goal["complete"] else " (not every task done)"
        lines.append(
            f"Over {', '.join(goal['tasks'])}: dcoda − none **{_signed(goal['dcoda_minus_none'])}**, "
            f"dcoda − dmd **{_signed(goal['dcoda_minus_dmd'])}** points: {verdict}{partial}."
        )
    else:
        lines.append("No task has dcoda, none and dmd cells on a shared seed yet.")
    if pairs:
        lines += [
            "",
            "## Gaps paired by training seed (points: mean ± se over seeds (seeds))",
            "",
            "Cells of one seed share the ACT seed and the evaluation episodes; the binomial noise of one "
            f"{episodes}-episode cell alone is up to ±{100 * (0.25 / episodes) ** 0.5:.1f} points.",
        ]
        lines += _gap_tables(gaps, tasks, methods)

    for task in tasks:
        seeds = sorted({s for (t, _, s) in cells if t == task})
        if not seeds:
            continue
        lines += ["", f"## {task}: per seed", ""]
        rows = []
        for s in seeds:
            row = [s]
            for m in methods:
                c = cells.get((task, m, s))
                row.append(cell_text(c, letters.get(host_of(c), "") if len(letters) > 1 else "") if c else "—")
            for m, b in per_seed_pairs:
                v = gaps[b].get(task, {}).get(m)
                row.append(_signed(v["diff"][v["seeds"].index(s)], 0) if v and s in v["seeds"] else "—")
            rows.append(row)
        lines += _table(["seed", *methods, *(f"{m} − {b}" for m, b in per_seed_pairs)], rows)
        notes = []
        if any("step" in c.get("selection", {}) for (t, _, _), c in cells.items() if t == task):
            notes.append("step = the checkpoint chosen on validation; last = the same run's last checkpoint on the "
                         "test episodes, where validation chose another")  # fmt: skip
        if any(c.get("derived_from") for (t, _, _), c in cells.items() if t == task):
            notes.append("† = the last checkpoint of another config's run (the same training run, see `derived_from`)")
        if notes:
            lines += ["", "; ".join(notes) + "."]
        if len(letters) > 1:
            here = [c for (t, m, _), c in cells.items() if t == task and m in methods]
            lines += ["", host_legend(letters, any(host_of(c) is None for c in here))]
        curves = {
            (m, s): c["selection"]["val_success"]
            for (t, m, s), c in cells.items()
            if t == task and c.get("selection", {}).get("val_success")
        }
        if curves:
            steps = sorted({int(k) for v in curves.values() for k in v})
            lines += ["", f"Validation success % at steps {' / '.join(map(str, steps))}:", ""]
            rows = [
                [s, *(" / ".join(_pct(curves[(m, s)][str(k)]) if str(k) in curves[(m, s)] else "—" for k in steps)
                      if (m, s) in curves else "—" for m in methods)]
                for s in seeds
            ]  # fmt: skip
            lines += _table(["seed", *methods], rows)
    lines += choice_gains(cells, methods)
    lines += late_validation_section(payload.get("late_validation") or {}, tasks, methods)
    lines += same_host_section(payload, gaps, tasks, methods)
    missing: dict[tuple[str, str], list[int]] = {}
    for c in payload.get("missing", []):
        if c["task"] in tasks and c["method"] in methods:
            missing.setdefault((c["task"], c["method"]), []).append(c["seed"])
    # the issue's methods first, on a line of their own: the probes' unrun seeds would bury them
    for label, issue in (("Not done yet", True), ("Probes not run for", False)):
        todo = "; ".join(
            f"{t} / {m} seed{'s' * (len(seeds) > 1)} {', '.join(map(str, seeds))}"
            for (t, m), seeds in missing.items()
            if (m in ISSUE_METHODS) == issue
        )
        if todo:
            lines += ["", f"{label}: {todo}."]
    unrun = [m for m in payload["methods"] if m not in methods] + [t for t in payload["tasks"] if t not in tasks]
    if unrun:
        lines += ["", f"Not run in this config: {', '.join(unrun)}."]
    return "\n".join(lines) + "\n"


def choice_gains(cells: dict, methods: list[str]) -> list[str]:
    """What choosing the checkpoint on validation bought over the run's last one, per method, on the test
    episodes: the cells where the two differ (a method whose runs are noisier across checkpoints gains more from
    the choice, and a method it hurts loses ground in the comparison)."""
    per: dict[str, list[float]] = {}
    for (_, m, _), c in cells.items():
        sel = c.get("selection", {})
        last = sel.get("last")
        if last is not None and last["step"] != sel.get("step"):
            per.setdefault(m, []).append(100 * (c["success_rate"] - last["success_rate"]))
    if not per:
        return []
    rows = []
    for m in (m for m in methods if m in per):
        d = per[m]
        se = f" ± {statistics.stdev(d) / len(d) ** 0.5:.1f}" if len(d) > 1 else ""
        n_runs = sum(1 for (_, cm, _), c in cells.items() if cm == m and "last" in c.get("selection", {}))
        better, worse = sum(x > 0 for x in d), sum(x < 0 for x in d)
        rows.append([m, f"{len(d)} of {n_runs}", f"{_signed(statistics.fmean(d))}{se}", f"{better} / {worse}"])
    head = ["method", "runs where validation chose another", "chosen − last (points, ± se)", "better / worse"]
    intro = "## What the checkpoint choice bought (test success, chosen checkpoint − the same run's last)"
    return ["", intro, "", *_table(head, rows)]


def late_validation_section(late: dict, tasks: list[str], methods: list[str]) -> list[str]:
    """The same runs read by their mean validation success over the second half of training (``report.
    late_validation``): per method, and the page's paired gaps on it."""
    if not late:
        return []
    success, seeds_of = late["success"], late["success_seeds"]
    methods = [m for m in methods if any(m in success.get(t, {}) for t in tasks)]
    pairs = comparisons(methods)  # the same pairs as the page's test-success gaps, paired the same way
    vs = {b: paired(success, seeds_of, late["val_episodes"], base=b) for b in {b for _, b in pairs}}
    means = [[t, *(_mean_cell(success.get(t, {}).get(m, [])) for m in methods)] for t in tasks]
    means.append(["mean over tasks", *task_means(success, tasks, methods)])
    intro = (
        f"## A second reading: validation success averaged over steps ≥ {late['from_step']} (not the paper's protocol)"
    )
    why = (
        f"Each run's mean success on the {late['val_episodes']} validation episodes over its checkpoints from step "
        f"{late['from_step']} on: the same training runs as above, read without picking one checkpoint (whose test "
        "rate carries the run's checkpoint-to-checkpoint swings and the pick's selection effect). The checkpoints "
        "share their episodes. Success %: mean ± SD over seeds (k seeds done)."
    )
    lines = ["", intro, "", why, "", *_table(["task", *methods], means)]
    if pairs:
        lines += ["", "Gaps paired by training seed on it (points: mean ± se over seeds (seeds)):"]
        lines += _gap_tables(vs, tasks, methods, means=True)
    return lines


def host_of(cell: dict) -> tuple | None:
    """The host type a cell trained on: its CPU (family, model, stepping) and the SIMD kernels torch ran, from
    the ledger's ``machine.cpu_id`` (microcode left out: an update does not change float results). None where
    the cell predates that record."""
    cpu = (cell.get("machine") or {}).get("cpu_id")
    if not cpu:
        return None
    return tuple((k, cpu.get(k)) for k in ("cpu family", "model", "stepping", "torch_capability"))


def host_letters(cells: list[dict]) -> dict[tuple, str]:
    """A letter for each host type the cells trained on, in the order of the types themselves (so that a page
    with the same types letters them alike), for the per-seed tables: a reader sees which pairs the same-host
    section pools without reading the ledger."""
    kinds = sorted({h for c in cells if (h := host_of(c)) is not None}, key=_host_key)
    return {h: chr(ord("A") + i) for i, h in enumerate(kinds)}


def _host_key(host: tuple) -> tuple:
    """Numeric where the field is a number (CPU family 9 before 23), text otherwise."""
    return tuple((0, int(v), "") if str(v).isdigit() else (1, 0, str(v)) for _, v in host)


def host_legend(letters: dict[tuple, str], unrecorded: bool) -> str:
    """The per-seed tables' key to their host letters (``unrecorded``: some cell predates the record)."""
    names = []
    for host, x in letters.items():
        d = dict(host)
        names.append(
            f"[{x}] CPU family {d['cpu family']} model {d['model']} stepping {d['stepping']} ({d['torch_capability']})"
        )
    return (
        "Host type each cell trained on (`machine.cpu_id`): "
        + "; ".join(names)
        + ("; no letter: not recorded" * unrecorded)
        + "."
    )


def same_host_gaps(vs: dict, hosts: dict, tasks: list[str], m: str, b: str) -> tuple[list, int]:
    """``m − b`` in points over the pairs of ``vs`` (``paired``'s, against ``b``) whose two cells ran on one host
    type, and how many pairs there are at all (the same-host ones are a subset the reader should see the size of)."""
    diffs, total = [], 0
    for t in tasks:
        if (v := vs.get(t, {}).get(m)) is None:
            continue
        total += len(v["seeds"])
        for s, d in zip(v["seeds"], v["diff"], strict=True):
            if (h := hosts.get((t, m, s))) is not None and h == hosts.get((t, b, s)):
                diffs.append(d)
    return diffs, total


def same_host_section(payload: dict, gaps: dict, tasks: list[str], methods: list[str]) -> list[str]:
    """The page's gaps (``gaps``: its test-success ``paired`` per base) pooled over the pairs whose two cells
    ran on the same host type, on both readings.

    Why: training is deterministic on one host, but the same cell trained on another CPU type (other SIMD
    kernels, other float rounding) is another policy, and the ledger's cells ran on several types over the
    sittings. A pair from one host type carries no such difference, so these rows are the comparison's
    cleanest, if smaller, reading.
    """
    hosts = {(c["task"], c["method"], c["seed"]): host_of(c) for c in payload["cells"]}
    late = payload.get("late_validation") or {}
    readings = [gaps]
    if late:
        su, se = late["success"], late["success_seeds"]
        readings.append({b: paired(su, se, late["val_episodes"], base=b) for b in gaps})
    rows = []
    for m, b in comparisons(methods):
        per_reading = [same_host_gaps(vs[b], hosts, tasks, m, b) for vs in readings]
        (diffs, total), *_ = per_reading
        if not diffs:
            continue
        row = [f"{m} − {b}", f"{len(diffs)} of {total}"]
        for d, _ in per_reading:
            if not d:
                row += ["—", "—", "—"]
                continue
            r = paired_tests(d)
            # the pair count is the test reading's: a reading with fewer (a cell without a curve) says so
            n = f" ({len(d)} pairs)" if len(d) != len(diffs) else ""
            row += [_signed(r["mean"]) + n, tally_text(r), tests_p_text(r)]
        rows.append(row)
    if not rows:
        return []
    header = ["gap", "same-host pairs", "test: mean", "ahead / behind / level", "p (t / Wilcoxon)"]
    if late:
        header += [f"late (steps ≥ {late['from_step']}): mean", "ahead / behind / level", "p (t / Wilcoxon)"]
    why = (
        "The page's gaps over the (task, seed) pairs whose two cells trained on one host type (the ledger's "
        "`machine.cpu_id`: CPU family, model, stepping and torch's SIMD level; cells from before it was recorded "
        "are left out). Training is deterministic on one host type, not across them: the same cell trained on "
        "another CPU is another policy, so a pair across host types carries the hosts' difference too."
    )
    return ["", "## Same host type only", "", why, "", *_table(header, rows)]


def _rel(path: str) -> str:
    """The ledger's path from the repository root where it lies inside it (a page should not name a home dir)."""
    marker = "benchmarks/results/"
    return path[path.index(marker) :] if marker in path else path
