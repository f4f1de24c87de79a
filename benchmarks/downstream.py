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
    .venv/bin/python benchmarks/downstream.py --config cpu --prepare-only     # build the cells' data, train nothing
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

This file is the command line; the parts live in ``benchmarks/_downstream/`` in the order data flows:
``configs`` (what decides a result), ``runner`` (logged children, cached build steps), ``datasets`` (the per-task
shared steps), ``cells`` (train, select, evaluate one cell) and ``report``.

Writes benchmarks/results/downstream.json (``success``: task -> method -> per-seed success rates in [0, 1] of the
finished cells, ``success_seeds`` the matching seeds, ``missing`` the unfinished cells, ``cells`` the per-cell
details, ``vs_none`` each method's gap to ``none`` paired by training seed with its noise, ``target`` the
issue's target on those gaps, ``config``, machine info), benchmarks/results/downstream.png (bar chart, mean ±
std over seeds) and benchmarks/results/downstream.md (the same summary as a page: per-seed cells with the chosen
and last checkpoints, validation curves, paired gaps, the target; the docs cite it instead of copying numbers).
"""

from __future__ import annotations

import argparse
import dataclasses
import fcntl
import json
import os
import re
import signal
import sys
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, table  # noqa: E402
from _downstream.cells import derived_source, finished, run_cell  # noqa: E402
from _downstream.configs import CONFIGS, ISSUE_METHODS, METHODS, REPO, BenchConfig  # noqa: E402
from _downstream.datasets import Task  # noqa: E402
from _downstream.markdown import markdown  # noqa: E402
from _downstream.report import report, widened  # noqa: E402
from _downstream.runner import log  # noqa: E402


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


def run_name(cfg: BenchConfig) -> str:
    """The config's name, or for a command line that changes what it measures, the name plus its overrides."""
    if not cfg.cli_overrides:
        return cfg.name
    slug = re.sub(r"[^A-Za-z0-9=.,_-]+", "", ",".join(cfg.cli_overrides))
    if len(slug) > 60:  # JSON overrides: keep the name short and still one per set of overrides
        import hashlib

        slug = f"{slug[:50]}-{hashlib.sha256(slug.encode()).hexdigest()[:8]}"
    return f"{cfg.name}+{slug}"


@dataclasses.dataclass(frozen=True)
class RunPaths:
    """Where one run reads and writes: its work dir, and its summary in three forms beside the cells' ledger."""

    work: Path
    results: Path
    plot: Path | None
    ledger: Path
    page: Path | None


def default_paths(cfg: BenchConfig, args: argparse.Namespace) -> RunPaths:
    """Work dir, summary JSON, chart, Markdown page and ledger of a run: the named config's unless told otherwise.

    A run whose command line changes what the config measures (``--steps 3000``, ``--demos 30`` ...) gets a
    name of its own (``cpu64+steps=3000``) for all of them. Under the config's own names, its cells would
    replace the committed ledger's results for the same (task, method, seed), its summary the config's JSON,
    and its training the cached checkpoints. An evaluation-only change keeps the config's work dir, whose
    trained cells it re-evaluates.
    """
    name = run_name(cfg)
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
    page = Path(args.markdown) if args.markdown else (results.with_suffix(".md") if args.markdown is None else None)
    return RunPaths(work, results, plot_path, ledger, page)


def order(cfg: BenchConfig) -> list[tuple[str, str, int]]:
    """Seed-major: a run stopped early (time budget, interruption) has whole seeds of the comparison first."""
    return [(t, m, s) for s in cfg.seeds for t in cfg.tasks for m in cfg.methods]


def prepare(cfg: BenchConfig, tasks: dict[str, Task]) -> None:
    """Build what the selected cells train on, finished cells' too, and train nothing.

    For looking at the data before spending ACT time on it (``benchmarks/augmented_sets.py`` compares two
    methods' policy views), or for building a sitting's sets while the machine is otherwise idle. Each step is
    the same cached build a cell makes (one per task and method, whatever the seeds), so the cells reuse it.
    """
    for t, m in dict.fromkeys((t, m) for t, m, _ in order(cfg)):
        todo = [x for x in tasks[t].shared_steps(m) if not tasks[t].cached(x)]
        log(f"shared steps of {t} / {m}: " + (f"building {', '.join(todo)}" if todo else "all built before"))
        tasks[t].policy_view(m)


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
    p.add_argument("--markdown", help="the summary as a Markdown page ('' for none; default: beside --results)")
    p.add_argument(
        "--ledger", help="committed per-cell results (default: <results stem>_cells/<config>/ beside --results)"
    )
    p.add_argument("--time-budget", type=float, help="seconds: start no new cell after this (then report)")
    p.add_argument("--dry-run", action="store_true", help="list the cells and shared steps; run nothing")
    p.add_argument("--report-only", action="store_true", help="table/JSON/PNG from the finished cells; run nothing")
    p.add_argument(
        "--prepare-only",
        action="store_true",
        help="build the selected cells' shared steps (demos, fine-tunes, augmented sets, policy views), train nothing",
    )
    p.add_argument("--keep-going", action="store_true", help="a failing cell is logged and skipped, not fatal")
    return p


def summarise(cfg: BenchConfig, paths: RunPaths) -> None:
    """The table, JSON, chart and Markdown page of every cell the ledger holds for this run."""
    payload = report(widened(cfg, paths.ledger), paths.work, paths.results, paths.plot, paths.ledger)
    if paths.page is not None:
        paths.page.write_text(markdown(payload, run_name(cfg)))
        print(f"wrote {paths.page}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = make_config(args)
    paths = default_paths(cfg, args)
    work, ledger = paths.work, paths.ledger
    if cfg.cli_overrides:
        log(f"settings overridden ({', '.join(cfg.cli_overrides)}): work dir {work}, ledger {ledger}")
    tasks = {t: Task(cfg, work, t) for t in cfg.tasks}

    if args.dry_run:
        rows = []
        for t, m, s in order(cfg):
            steps = tasks[t].shared_steps(m)
            res = finished(work, cfg, t, m, s, ledger)
            state = "todo" if res is None else "done"
            if res is not None and (source := derived_source(res)):  # a config that selects checkpoints measured it
                state += f" ({source}'s last checkpoint)"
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
        summarise(cfg, paths)
        return 0

    work.mkdir(parents=True, exist_ok=True)
    # closed (and so unlocked) on return, also when a reference cycle would keep the file object alive
    with (work / ".lock").open("w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SystemExit(f"another downstream run holds {work}/.lock; use --report-only to see progress") from None
        if args.prepare_only:
            prepare(cfg, tasks)
            return 0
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
        summarise(cfg, paths)
        for f in failures:
            print(f"failed: {f}")
        return 1 if failures else 0


if __name__ == "__main__":
    # children run in their own sessions (run_logged), so a `kill` of this run would not reach them: turn
    # SIGTERM into an exit, whose unwinding kills the running child's process group
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    sys.exit(main())
