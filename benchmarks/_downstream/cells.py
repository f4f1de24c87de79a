"""One cell, (task, method, training seed): train ACT, choose its checkpoint, evaluate it, write the ledger.

A cell resumes from its last ACT checkpoint, is trained again when its settings or data changed, and is only
evaluated again when just its evaluation changed.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import time
from pathlib import Path

from _common import machine_info

from lerobot_dcoda.dataset.writer import write_json

from .configs import CHUNK, POLICY_TEMPLATE, BenchConfig, cell_settings, training_settings
from .datasets import Task
from .runner import cli, done_marker, log, run_logged


def policy_file(cfg: BenchConfig, work: Path, task: str) -> Path:
    """The ACT config for ``task``: policies/act_dcoda_chunk15.yaml with this config's overrides and chunk size."""
    import yaml

    spec = yaml.safe_load(POLICY_TEMPLATE.read_text())
    chunk = CHUNK.get(task, 15)
    spec["policy"].update({**cfg.policy, "chunk_size": chunk, "n_action_steps": chunk, "device": cfg.device})
    for key in ("observation.images.left_wrist", "observation.images.right_wrist"):
        spec["policy"]["input_features"][key]["shape"] = [3, cfg.policy_size, cfg.policy_size]
    spec["batch_size"] = cfg.batch_size
    spec["num_workers"] = cfg.num_workers
    path = work / f"policy_{task}.yaml"
    text = yaml.safe_dump(spec, sort_keys=False)
    if not path.is_file() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return path


def cell_dir(work: Path, task: str, method: str, seed: int) -> Path:
    return work / task / "cells" / f"{method}_seed{seed}"


def ledger_file(ledger: Path, task: str, method: str, seed: int) -> Path:
    return ledger / task / f"{method}_seed{seed}.json"


def _relative_paths(params: dict | None, task: str) -> str:
    """``params`` as JSON with every path cut to its part from ``<task>/`` on: relative to its work dir.

    A dataset's parameters name the fine-tuned model by absolute path; the same build in another checkout or in
    another config's work dir (``cpu64val`` against ``cpu64+steps=3000``) is the same dataset.
    """
    return re.sub(rf'"[^"]*/({re.escape(task)}/[^"]*)"', r'"\1"', json.dumps(params, sort_keys=True))


def _same_data(res: dict, work: Path, task: str) -> bool:
    """Whether ``res`` was trained on the dataset the work dir holds now (not one rebuilt since with other
    demos or another model). Only the parameters count: a rebuild with the same ones (a fresh checkout) gives
    the same dataset. ``dataset`` is relative to the work dir (older results hold an absolute path: it resolves
    the same).
    """
    current = done_marker(work / res["dataset"]) if res.get("dataset") else None
    stored = res.get("dataset_marker")
    if current is None or stored is None:
        return True
    return _relative_paths(stored.get("params"), task) == _relative_paths(current.get("params"), task)


def _valid(res: dict, cfg: BenchConfig, work: Path, task: str, method: str, seed: int) -> bool:
    return res.get("settings") == cell_settings(cfg, task, method, seed) and _same_data(res, work, task)


# what a cell's result says about its training run (not its evaluation): shared by a run measured twice
RUN_FIELDS = ("final_train_loss", "epochs", "finished_at", "dataset", "dataset_marker", "machine")


def from_selection_run(
    cfg: BenchConfig, task: str, method: str, seed: int, ledger: Path, work: Path | None = None
) -> dict | None:
    """A fixed-budget cell measured by another config's cell that chose its checkpoint on validation episodes.

    Why: such a cell (``cpu64val``) is the same training run as the fixed-budget cell whose settings it has
    but for ``selection`` (``cpu64+steps=3000``): saving and evaluating checkpoints on the way does not change
    the weights (the step-3000 weights of both configs' seed-0 runs are identical, tensor for tensor), and it
    evaluates its last checkpoint on the same test episodes too (``selection.last``). So each of its seeds is
    also a seed of the fixed-budget comparison, with no second training run. The result names its source
    (``derived_from``) and carries no timings (the time was spent by the other config's cell). ``work``: also
    check that it was trained on the dataset this config's work dir holds (as ``finished`` does).
    """
    if cfg.val_episodes:
        return None
    want = cell_settings(cfg, task, method, seed)
    for f in sorted(ledger.parent.glob(f"*/{task}/{method}_seed{seed}.json")):
        if f.parent.parent.resolve() == ledger.resolve():
            continue
        res = json.loads(f.read_text())
        last = (res.get("selection") or {}).get("last")
        settings = {k: v for k, v in (res.get("settings") or {}).items() if k != "selection"}
        if last is None or last.get("step") != cfg.steps or settings != want:
            continue
        derived = {
            "settings": want,
            **{k: last[k] for k in ("success_rate", "n_episodes", "n_success")},
            **{k: res[k] for k in RUN_FIELDS if k in res},
            "derived_from": str(f.relative_to(ledger.parent)),
        }
        if work is None or _same_data(derived, work, task):
            return derived
    return None


def derived_source(res: dict) -> str | None:
    """The config whose cell measured ``res`` (``from_selection_run``), None for a cell measured as itself."""
    return res["derived_from"].split("/")[0] if "derived_from" in res else None


def finished(work: Path, cfg: BenchConfig, task: str, method: str, seed: int, ledger: Path) -> dict | None:
    """A finished cell's result: from the work dir, else from the committed ledger.

    The work dir (checkpoints, datasets) is a cache that a fresh checkout does not have; the ledger
    (``benchmarks/results/downstream_cells/<config>/``, one small JSON per cell, written by ``run_cell`` and
    committed) is what lets a comparison that takes many sittings accumulate across machines. Last: the same
    run measured by a config that chose its checkpoint on validation (``from_selection_run``).
    """
    for f in (cell_dir(work, task, method, seed) / "result.json", ledger_file(ledger, task, method, seed)):
        if f.is_file() and _valid(res := json.loads(f.read_text()), cfg, work, task, method, seed):
            return res
    return from_selection_run(cfg, task, method, seed, ledger, work)


def trained_step(train: Path) -> int | None:
    f = train / "checkpoints" / "last" / "training_state" / "training_step.json"
    try:
        return int(json.loads(f.read_text())["step"])
    except (OSError, ValueError, KeyError):
        return None


def train_policy(cfg: BenchConfig, work: Path, task: str, dataset: Path, seed: int, cdir: Path) -> Path:
    """ACT via ``lerobot-train``; continues an interrupted run from its last checkpoint, else starts clean."""
    train = cdir / "train"
    logfile = cdir / "train.log"
    fresh = [
        sys.executable, "-m", "lerobot.scripts.lerobot_train", f"--config_path={policy_file(cfg, work, task)}",
        f"--dataset.repo_id=local/downstream_{task}", f"--dataset.root={dataset}", f"--policy.device={cfg.device}",
        f"--steps={cfg.steps}", f"--save_freq={min(cfg.save_freq, cfg.steps)}", f"--seed={seed}",
        f"--output_dir={train}", "--wandb.enable=false", "--policy.push_to_hub=false",
    ]  # fmt: skip
    step = trained_step(train)
    if step is not None and step >= cfg.steps:
        return train
    if step is not None:
        log(f"  resuming ACT training at step {step}/{cfg.steps}")
        resume = [
            sys.executable, "-m", "lerobot.scripts.lerobot_train",
            f"--config_path={train / 'checkpoints' / 'last' / 'pretrained_model' / 'train_config.json'}",
            "--resume=true", f"--steps={cfg.steps}",
        ]  # fmt: skip
        try:
            run_logged(resume, logfile)
            if (trained_step(train) or 0) >= cfg.steps:
                return train
        except RuntimeError as err:
            log(f"  resume failed ({str(err).splitlines()[0]}); training again from scratch")
    shutil.rmtree(train, ignore_errors=True)
    (cdir / "validation.json").unlink(missing_ok=True)  # rates of checkpoints that no longer exist
    run_logged(fresh, logfile)
    if (trained_step(train) or 0) < cfg.steps:
        raise RuntimeError(f"lerobot-train ended before step {cfg.steps}; see {logfile}")
    return train


def training_summary(logfile: Path) -> dict:
    """The last logged loss and epoch of ``lerobot-train`` (is a policy under-trained? how often did it see the
    data? -- original ∪ augmented has twice the frames, so the same step budget is half the epochs)."""
    found = re.findall(r"step:(\S+) smpl:\S+ ep:\S+ epch:([0-9.]+) loss:([0-9.]+)", logfile.read_text(errors="replace"))
    if not found:
        return {}
    _, epochs, loss = found[-1]
    return {"final_train_loss": float(loss), "epochs": float(epochs)}


def evaluate(
    cfg: BenchConfig,
    task: str,
    policy: Path,
    cdir: Path,
    *,
    episodes: int | None = None,
    seed: int | None = None,
    name: str = "eval",
) -> dict:
    """``lerobot-dcoda eval`` (lerobot-eval with the gym_dcoda plugin) of the checkpoint ``policy``: on the shared
    test seeds, unless told others (checkpoint selection's validation episodes)."""
    episodes = cfg.eval_episodes if episodes is None else episodes
    seed = cfg.eval_seed if seed is None else seed
    out = cdir / name
    shutil.rmtree(out, ignore_errors=True)
    cmd = cli(
        "eval", "--policy-path", str(policy), "--task", task,
        "--n-episodes", str(episodes), "--batch-size", str(min(cfg.eval_batch_size, episodes)), "--device", cfg.device,
        "--seed", str(seed), "--wrist-size", str(cfg.policy_size), "--front-size", str(cfg.eval_front_size),
        "--output-dir", str(out),
    )  # fmt: skip
    if cfg.policy_size != cfg.image_size:  # the pixels the policy was trained on: a large render, downscaled
        cmd += ["--wrist-render-size", str(cfg.image_size)]
    cmd += [f"--policy.{k}={json.dumps(v)}" for k, v in cfg.eval_policy.items()]  # passed on to lerobot-eval
    # Normal: 3-5 s per episode here. A hung or crashed evaluation is killed and run once more; the same seeds,
    # so the retry measures the same episodes.
    limit = 300 + 30 * episodes
    for attempt in (1, 2):
        try:
            run_logged(cmd, cdir / f"{name.partition('/')[0]}.log", timeout=limit)
            break
        except RuntimeError as err:
            if attempt == 2:
                raise
            log(f"  evaluation failed ({str(err).splitlines()[0][:120]}); evaluating once more")
            shutil.rmtree(out, ignore_errors=True)
    info = json.loads((out / "eval_info.json").read_text())
    overall = info.get("overall", info)
    successes = [bool(x) for t in info.get("per_task") or [] for x in (t.get("metrics") or {}).get("successes", [])]
    n = int(overall.get("n_episodes", len(successes)))
    if len(successes) != n:  # another lerobot-eval layout: the aggregate is authoritative
        successes = []
    rate = sum(successes) / n if successes else float(overall["pc_success"]) / 100.0
    return {"success_rate": rate, "n_episodes": n, "n_success": sum(successes) if successes else round(rate * n)}


def checkpoints(train: Path) -> dict[int, Path]:
    """A training run's kept checkpoints by step (lerobot-train names them by zero-padded step)."""
    root = train / "checkpoints"
    return {int(d.name): d / "pretrained_model" for d in sorted(root.iterdir()) if d.name.isdigit()}


def select_checkpoint(cfg: BenchConfig, task: str, train: Path, cdir: Path) -> tuple[int, dict]:
    """The paper's protocol: the checkpoint with the best success on the validation episodes (ties: the later).

    Why: a fixed step budget favours one task or the other (at 10 demos lift ball gains from 1500 to 3000 steps,
    lift tray loses), and the paper picks each policy's checkpoint on validation episodes. Every method gets
    the same candidates and episodes, so the budget stays identical. Each checkpoint's rate is stored in
    ``validation.json`` as it is measured, so an interrupted selection resumes, and a re-evaluation of the
    cell (other test episodes) reuses the choice after the candidates are gone.
    """
    f = cdir / "validation.json"
    rates = {int(k): v for k, v in json.loads(f.read_text()).items()} if f.is_file() else {}
    for step, policy in checkpoints(train).items():
        if step in rates:
            continue
        ev = evaluate(cfg, task, policy, cdir, episodes=cfg.val_episodes, seed=cfg.val_seed, name=f"val/{step}")
        rates[step] = ev["success_rate"]
        write_json(f, {str(k): v for k, v in sorted(rates.items())})
        log(f"  validation: step {step}: {100 * ev['success_rate']:.0f}% of {cfg.val_episodes}")
    if not rates:
        raise RuntimeError(f"no checkpoint to select under {train / 'checkpoints'}")
    best = max(rates, key=lambda k: (rates[k], k))
    return best, {"step": best, "val_episodes": cfg.val_episodes, "val_seed": cfg.val_seed, "val_success": rates}


def _trained_data(cdir: Path) -> dict | None:
    """The parameters of the dataset a cell's checkpoints were trained on (None: unknown).

    Cells trained before the policy view recorded only their result's ``dataset_marker``: that of the full
    dataset the view is made from (the same frames), so it counts as the view's source.
    """
    f = cdir / "dataset_marker.json"
    if f.is_file():
        return json.loads(f.read_text())
    r = cdir / "result.json"
    if r.is_file():
        return (json.loads(r.read_text()).get("dataset_marker") or {}).get("params")
    return None


def _hosts(earlier: Path, evaluated_only: bool) -> dict:
    """``machine``: the training run's host (an evaluation-only rerun keeps the earlier result's, and names
    its own host ``eval_machine``)."""
    host = machine_info()
    if not evaluated_only:
        return {"machine": host}
    before = json.loads(earlier.read_text()) if earlier.is_file() else {}
    return {**({"machine": before["machine"]} if "machine" in before else {}), "eval_machine": host}


def run_cell(cfg: BenchConfig, work: Path, task: Task, method: str, seed: int, ledger: Path) -> dict:
    cdir = cell_dir(work, task.task, method, seed)
    settings = cell_settings(cfg, task.task, method, seed)
    marker = cdir / "settings.json"
    dataset = task.policy_view(method)
    old = json.loads(marker.read_text()) if marker.is_file() else None
    trained_on = cdir / "dataset_marker.json"
    data = (done_marker(dataset) or {}).get("params")
    same_data = _trained_data(cdir) in (data, (data or {}).get("source"))
    if cdir.exists() and (old is None or training_settings(old) != training_settings(settings) or not same_data):
        # trained under other settings or on another dataset: its checkpoints must not be resumed or reused
        # (same training settings and data, other evaluation: the trained policy is evaluated again)
        shutil.rmtree(cdir)
    cdir.mkdir(parents=True, exist_ok=True)
    marker.write_text(json.dumps(settings, indent=2))
    trained_on.write_text(json.dumps(data, indent=2))
    # An earlier result (other evaluation settings: another config sharing this work dir, e.g. cpu64te) stays
    # until the new one replaces it: ``finished`` tells them apart by their settings, and a failed
    # re-evaluation then leaves the earlier config's cell finished.
    done_before = (trained_step(cdir / "train") or 0) >= cfg.steps  # only evaluated now (other evaluation)
    t0 = time.perf_counter()
    train = train_policy(cfg, work, task.task, dataset, seed, cdir)
    t1 = time.perf_counter()
    selection: dict = {}
    policy = train / "checkpoints" / "last" / "pretrained_model"
    if cfg.val_episodes:
        step, selection = select_checkpoint(cfg, task.task, train, cdir)
        candidates = checkpoints(train)
        policy = candidates[step]
    t_sel = time.perf_counter()
    ev = evaluate(cfg, task.task, policy, cdir)
    if selection:
        # The same run's last checkpoint on the same test episodes: what the choice on validation bought over
        # the fixed budget, within one training run (20 validation episodes pick among noisy estimates).
        last = max(candidates)
        ev_last = ev if last == step else evaluate(cfg, task.task, candidates[last], cdir, name="eval_last")
        selection["last"] = {"step": last, **ev_last}
    t2 = time.perf_counter()  # eval_seconds: every evaluation on the test episodes
    result = {
        "settings": settings,
        **ev,
        **training_summary(cdir / "train.log"),
        "train_seconds": t1 - t0,  # of this invocation (a resumed cell counts only its remaining steps)
        "training_reused": done_before,
        "eval_seconds": t2 - t_sel,
        **({"selection": selection, "selection_seconds": t_sel - t1} if selection else {}),
        "dataset": str(dataset.relative_to(work)) if dataset.is_relative_to(work) else str(dataset),
        "dataset_marker": done_marker(dataset),
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
        # the host that trained the run: cells of one comparison are run over many sittings, and a rerun of a
        # cell's exact settings on another day gave another policy (lift ball none seed 1 at 3000 steps: 12%, 26%)
        **_hosts(cdir / "result.json", done_before),
    }
    write_json(cdir / "result.json", result)
    write_json(ledger_file(ledger, task.task, method, seed), result)
    # Disk: ~70 MB of weights per cell at the CPU size, 3x that with the optimizer state, which only a resume
    # needs; keep the weights of the last checkpoint (what tells a rerun the cell is trained) and of the one
    # evaluated (the same, unless chosen on validation), and drop the rest.
    ckpts = train / "checkpoints"
    keep = {(ckpts / "last").resolve(), policy.parent.resolve()}  # what resumes / re-evaluates, what was evaluated
    for d in ckpts.iterdir():
        if d.name != "last" and d.resolve() not in keep:
            shutil.rmtree(d, ignore_errors=True)
    for d in keep:
        (d / "training_state" / "optimizer_state.safetensors").unlink(missing_ok=True)
    return result
