"""benchmarks/downstream.py: a real tiny end-to-end comparison, its resumability, and partial-result reporting.

The tiny run is the whole pipeline at toy size (2 demos at 64 px, 5 ACT steps, 1 evaluation episode) so that
the plumbing between record, augment, lerobot-train and lerobot-eval is exercised for real; the numbers it
produces mean nothing. The report test fakes finished cells to check what a partially done comparison shows.

The three tests that run the harness for real (record, augment, lerobot-train, lerobot-eval as subprocesses) take
~15 minutes on a slow 2-core host, as long as the rest of the suite together: they are marked ``slow``, left out
of ``scripts/test.sh``'s default run and run by ``.ci/run`` (``bash scripts/test.sh -m slow``). The plain
lerobot-train → lerobot-eval path stays in the default run (tests/test_lerobot_integration.py).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import importlib.util
import json
import math
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _load():
    """The benchmark script as a module (benchmarks/ is no package; its dataclasses need it in sys.modules)."""
    if "downstream_benchmark" in sys.modules:
        return sys.modules["downstream_benchmark"]
    spec = importlib.util.spec_from_file_location("downstream_benchmark", ROOT / "benchmarks" / "downstream.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["downstream_benchmark"] = mod
    spec.loader.exec_module(mod)
    return mod


def _part(name: str):
    """One of the benchmark's modules under benchmarks/_downstream/ (importable once the script put benchmarks/ on
    sys.path)."""
    _load()
    return importlib.import_module(f"_downstream.{name}")


def _write_cell(ledger: Path, cfg, task: str, method: str, seed: int, rate: float, **extra) -> Path:
    """A finished cell as the harness writes it into a ledger: the config's own settings for the cell (so it
    counts), its test success over 50 episodes, and whatever else a test needs (``extra`` replaces keys)."""
    f = _part("cells").ledger_file(ledger, task, method, seed)
    f.parent.mkdir(parents=True, exist_ok=True)
    res = {"settings": _part("configs").cell_settings(cfg, task, method, seed), "success_rate": rate}
    f.write_text(json.dumps({**res, "n_episodes": 50, **extra}))
    return f


TINY = [
    "--config", "cpu", "--tasks", "coordinated_lift_ball", "--methods", "none,identity", "--seeds", "0",
    "--demos", "2", "--steps", "5", "--save-freq", "5", "--batch-size", "2", "--eval-episodes", "1",
    "--image-size", "64", "--fine-tune-steps", "0",
]  # fmt: skip


@pytest.mark.slow
def test_tiny_end_to_end_and_reuse(tmp_path, capsys):
    ds = _load()
    configs = _part("configs")
    cells = _part("cells")
    work, results = tmp_path / "work", tmp_path / "downstream.json"
    args = TINY + ["--work-dir", str(work), "--results", str(results), "--plot", str(tmp_path / "downstream.png")]
    assert ds.main(args) == 0
    data = json.loads(results.read_text())
    assert set(data["success"]) == {"coordinated_lift_ball"}
    for method in ("none", "identity"):
        rates = data["success"]["coordinated_lift_ball"][method]
        assert len(rates) == 1 and all(0.0 <= r <= 1.0 for r in rates)
        assert data["success_seeds"]["coordinated_lift_ball"][method] == [0]
    assert data["missing"] == [] and data["complete"]
    assert data["config"]["steps"] == 5 and "machine" in data
    assert (tmp_path / "downstream.png").stat().st_size > 0
    # original ∪ augmented: the identity dataset holds the 2 demos and their 2 twins
    info = json.loads((work / "coordinated_lift_ball" / "augmented" / "identity" / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 4
    # ACT trains on a view holding only what it reads (no depth, no front camera), all frames kept
    view = json.loads((work / "coordinated_lift_ball" / "policy_view" / "identity" / "meta" / "info.json").read_text())
    assert {k for k in view["features"] if k.startswith("observation.")} == {
        "observation.images.left_wrist", "observation.images.right_wrist", "observation.state"
    }  # fmt: skip
    assert view["total_frames"] == info["total_frames"] and view["total_episodes"] == 4

    result_files = sorted((work / "coordinated_lift_ball" / "cells").glob("*/result.json"))
    assert len(result_files) == 2
    # contents, not modification times: a rerun would rewrite result.json (finished_at) and append to train.log
    before = {p: p.read_bytes() for p in result_files}
    train_logs = {p: (p.parent / "train.log").read_bytes() for p in result_files}
    capsys.readouterr()
    assert ds.main(args) == 0  # the second invocation reuses every finished cell: nothing is trained again
    out = capsys.readouterr().out
    assert out.count("done before, reusing its result") == 2
    assert {p: p.read_bytes() for p in result_files} == before
    assert {p: (p.parent / "train.log").read_bytes() for p in result_files} == train_logs

    # a fresh checkout has no work dir but the committed ledger beside the results: nothing runs again
    ledger = tmp_path / "downstream_cells" / "cpu" / "coordinated_lift_ball"
    assert sorted(f.name for f in ledger.glob("*.json")) == ["identity_seed0.json", "none_seed0.json"]
    # each cell names the host it ran on (a comparison's cells are run over many sittings and hosts)
    host = json.loads((ledger / "none_seed0.json").read_text())["machine"]
    assert host["cpu"] and host["cpu_count"] >= 1 and "torch" in host["versions"]
    assert host["cpu_id"]["torch_capability"]  # the vector ISA the run's floating point came from
    shutil.rmtree(work / "coordinated_lift_ball" / "cells")
    assert ds.main(args) == 0
    assert capsys.readouterr().out.count("done before, reusing its result") == 2
    assert not (work / "coordinated_lift_ball" / "cells").exists()
    assert json.loads(results.read_text())["success"]["coordinated_lift_ball"].keys() == {"none", "identity"}

    # other settings (one more ACT step): the cell trains again from scratch; its old, finished checkpoint
    # neither counts as done nor is resumed
    more = [("6" if a == "5" and args[i - 1] == "--steps" else a) for i, a in enumerate(args)]
    more[more.index("--methods") + 1] = "none"
    assert ds.main(more) == 0
    cell = work / "coordinated_lift_ball" / "cells" / "none_seed0"
    assert json.loads((cell / "result.json").read_text())["settings"]["steps"] == 6
    assert cells.trained_step(cell / "train") == 6

    # other evaluation only (2 episodes, and ACT's temporal ensembling): the trained policy is evaluated again,
    # not trained again, and lerobot-eval really ran it with the overrides (its logged config says so). Either
    # change alone is evaluation-only too (one lerobot-eval run fewer than testing each through main):
    settings = json.loads((cell / "result.json").read_text())["settings"]
    for change in ({"eval_episodes": 2}, {"eval_policy": {"n_action_steps": 1}}, {"eval_seed": 7}):
        assert configs.training_settings({**settings, **change}) == configs.training_settings(settings), change
    assert configs.training_settings({**settings, "steps": 7}) != configs.training_settings(settings)
    log_before = (cell / "train.log").read_bytes()
    finished_before = (cell / "result.json").read_text()
    more[more.index("--eval-episodes") + 1] = "2"
    te = more + ["--eval-policy", json.dumps({"n_action_steps": 1, "temporal_ensemble_coeff": 0.01})]
    assert ds.main(te) == 0
    res = json.loads((cell / "result.json").read_text())
    assert res["n_episodes"] == 2 and res["training_reused"]
    assert res["machine"] == json.loads(finished_before)["machine"] and res["eval_machine"]["cpu"]
    assert res["settings"]["eval_policy"]["temporal_ensemble_coeff"] == 0.01
    assert (cell / "train.log").read_bytes() == log_before
    log = (cell / "eval.log").read_text()
    assert "'temporal_ensemble_coeff': 0.01" in log and "'n_action_steps': 1," in log

    # a re-evaluation that fails (an override lerobot-eval rejects, so it fails twice: the retry too) leaves
    # the finished result in place: the earlier evaluation's cell still counts as done
    finished = (cell / "result.json").read_bytes()
    with pytest.raises(RuntimeError):
        ds.main(more + ["--eval-policy", json.dumps({"no_such_option": 1})])
    assert (cell / "result.json").read_bytes() == finished
    capsys.readouterr()
    assert ds.main(te) == 0
    assert "done before, reusing its result" in capsys.readouterr().out


@pytest.mark.slow
def test_small_policy_view_and_duplicate_control(tmp_path):
    """A policy smaller than the recordings trains on area-downscaled PNG frames and is evaluated on a large
    render downscaled the same way; ``duplicate`` is the demos twice over, frame for frame."""
    import cv2
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = _load()
    work = tmp_path / "work"
    args = TINY + ["--policy-image-size", "32", "--work-dir", str(work)]
    args[args.index("--methods") + 1] = "none,duplicate"
    args += ["--results", str(tmp_path / "d.json"), "--plot", ""]
    # --prepare-only builds what the cells train on and trains nothing; the run then reuses those builds
    assert ds.main([*args, "--prepare-only"]) == 0
    task = work / "coordinated_lift_ball"
    assert not (task / "cells").exists() and not (tmp_path / "d.json").exists()
    built = {m: (task / "policy_view" / m / ".bench_done.json").read_bytes() for m in ("none", "duplicate")}
    assert ds.main(args) == 0
    assert {m: (task / "policy_view" / m / ".bench_done.json").read_bytes() for m in built} == built
    demos = LeRobotDataset("d", root=task / "demos")
    twice = LeRobotDataset("d2", root=task / "duplicate")
    assert twice.meta.total_episodes == 2 * demos.meta.total_episodes
    n = demos.meta.total_frames
    assert twice.meta.total_frames == 2 * n
    for i in (0, n - 1):
        a, b = twice[i], twice[n + i]
        assert int(b["episode_index"]) == int(a["episode_index"]) + demos.meta.total_episodes
        for k in ("observation.state", "action", "observation.images.left_wrist"):
            assert (a[k] == b[k]).all(), k
    view = LeRobotDataset("v", root=task / "policy_view" / "none")
    assert view.meta.features["observation.images.left_wrist"]["dtype"] == "image"
    assert tuple(view.meta.features["observation.images.left_wrist"]["shape"]) == (32, 32, 3)
    assert view.meta.total_frames == n
    src = (demos[3]["observation.images.right_wrist"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8)
    want = cv2.resize(src, (32, 32), interpolation=cv2.INTER_AREA)
    got = (view[3]["observation.images.right_wrist"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(got, want)  # lossless: PNG frames, not one more video encode
    for method in ("none", "duplicate"):
        cell = task / "cells" / f"{method}_seed0"
        res = json.loads((cell / "result.json").read_text())
        assert res["settings"]["policy_image_size"] == 32 and res["n_episodes"] == 1
        policy = json.loads((cell / "train/checkpoints/last/pretrained_model/config.json").read_text())
        assert policy["input_features"]["observation.images.left_wrist"]["shape"] == [3, 32, 32]
        assert "--wrist-size 32 --front-size 0 --output-dir" in (log := (cell / "eval.log").read_text())
        assert "--wrist-render-size 64" in log


@pytest.mark.slow
def test_the_checkpoint_is_chosen_on_validation_episodes(tmp_path):
    """The paper's protocol (``--val-episodes``): every checkpoint is evaluated on validation seeds, the best is
    evaluated on the test seeds and kept; the choice survives a re-evaluation of the cell."""
    ds = _load()
    configs = _part("configs")
    cells = _part("cells")
    work = tmp_path / "work"
    args = [("4" if a == "5" and TINY[i - 1] == "--steps" else a) for i, a in enumerate(TINY)]
    args[args.index("--methods") + 1] = "none"
    args[args.index("--save-freq") + 1] = "2"
    args[args.index("--demos") + 1] = "1"
    args += ["--val-episodes", "1", "--work-dir", str(work), "--results", str(tmp_path / "d.json"), "--plot", ""]
    assert ds.main(args) == 0
    cell = work / "coordinated_lift_ball" / "cells" / "none_seed0"
    res = json.loads((cell / "result.json").read_text())
    sel = res["selection"]
    assert res["settings"]["selection"] == {"val_episodes": 1, "val_seed": configs.VAL_SEED, "save_freq": 2}
    assert set(sel["val_success"]) == {"2", "4"} and sel["step"] in (2, 4)
    best = max(sel["val_success"].values())
    assert sel["val_success"][str(sel["step"])] == best
    assert sel["step"] == 4 or sel["val_success"]["4"] < best  # ties go to the later checkpoint
    # each candidate ran on the validation seed, the test evaluation on the chosen checkpoint and the test seed
    val_log = (cell / "val.log").read_text()
    assert val_log.count(f"--seed {configs.VAL_SEED} ") == 2
    chosen = f"{sel['step']:06d}"
    assert f"checkpoints/{chosen}/pretrained_model --task" in (cell / "eval.log").read_text()
    kept = {d.name for d in (cell / "train" / "checkpoints").iterdir()}
    assert kept == {"last", chosen, "000004"}
    # the run's last checkpoint is measured on the same test episodes too (what the choice bought)
    last = sel["last"]
    assert last["step"] == 4 and last["n_episodes"] == res["n_episodes"] and 0 <= last["success_rate"] <= 1
    if sel["step"] == 4:
        assert last["success_rate"] == res["success_rate"] and not (cell / "eval_last.log").exists()
    else:
        assert "checkpoints/000004/pretrained_model --task" in (cell / "eval_last.log").read_text()
    summary = json.loads((tmp_path / "d.json").read_text())
    assert summary["success_last"] == {"coordinated_lift_ball": {"none": {"0": last["success_rate"]}}}
    # a re-evaluation of the cell (other test episodes) makes the same choice without validating again
    before = (cell / "validation.json").read_bytes()
    cfg = ds.make_config(ds.build_parser().parse_args(args))
    assert cells.select_checkpoint(cfg, "coordinated_lift_ball", cell / "train", cell)[0] == sel["step"]
    assert (cell / "validation.json").read_bytes() == before and (cell / "val.log").read_text() == val_log
    with pytest.raises(SystemExit, match="overlap the test seeds"):
        ds.make_config(ds.build_parser().parse_args(["--config", "cpu64val", "--eval-episodes", "100001"]))


def test_partial_results_are_reported(tmp_path, capsys):
    """Finished cells are summarised; unfinished ones are listed as missing and shown as such in the table."""
    ds = _load()
    configs = _part("configs")
    cells = _part("cells")
    work = tmp_path / "work"
    cfg = ds.make_config(ds.build_parser().parse_args([]))
    for method, seed, rate in (("none", 0, 0.2), ("none", 1, 0.4), ("dcoda", 0, 0.6)):
        cdir = cells.cell_dir(work, "coordinated_lift_ball", method, seed)
        cdir.mkdir(parents=True)
        result = {"settings": configs.cell_settings(cfg, "coordinated_lift_ball", method, seed), "success_rate": rate}
        result |= {"n_episodes": 30, "n_success": round(30 * rate)}
        if (method, seed) == ("none", 1):  # one cell chose its checkpoint on validation episodes
            result["selection"] = {"step": 2500, "val_episodes": 20, "val_success": {"2500": 0.5, "3000": 0.3}}
        (cdir / "result.json").write_text(json.dumps(result))
    # a cell run with other settings does not count
    stale = cells.cell_dir(work, "coordinated_lift_ball", "dmd", 0)
    stale.mkdir(parents=True)
    (stale / "result.json").write_text(json.dumps({"settings": {"steps": 1}, "success_rate": 1.0}))

    results = tmp_path / "downstream.json"
    assert ds.main(["--work-dir", str(work), "--results", str(results), "--plot", "", "--report-only"]) == 0
    data = json.loads(results.read_text())
    assert data["success"] == {"coordinated_lift_ball": {"none": [0.2, 0.4], "dcoda": [0.6]}}
    assert data["success_seeds"]["coordinated_lift_ball"]["none"] == [0, 1]
    assert not data["complete"]
    assert {"task": "coordinated_lift_ball", "method": "dmd", "seed": 0} in data["missing"]
    # the issue's seven methods are due; the diagnostics, never run here, are neither columns nor missing
    assert len(data["missing"]) == 3 * len(configs.ISSUE_METHODS) * 3 - 3 and len(configs.ISSUE_METHODS) == 7
    assert data["methods"] == ["none", "dcoda", "dmd", "identity", "warp", "oracle", "more_data"]
    out = capsys.readouterr().out
    assert "30.0 ± 10.0 (2/3)" in out and "60.0 ± 0.0 (1/3)" in out and "—" in out
    chosen = out.split("checkpoint chosen on validation")[1].splitlines()
    assert next(r for r in chosen if r.startswith("coordinated_lift_ball")).split()[1:4] == ["—", "/", "2500"]
    assert math.isclose(data["cells"][0]["success_rate"], 0.2)

    assert ds.main(["--work-dir", str(work), "--results", str(results), "--dry-run"]) == 0
    listing = capsys.readouterr().out
    n = 3 * len(configs.ISSUE_METHODS) * 3
    assert f"{n - 3} of {n} cells to run" in listing


def test_a_narrow_run_reports_every_cell_in_the_ledger(tmp_path):
    """A run of one cell ends by writing the summary: it must keep the cells other runs measured."""
    ds = _load()
    report = _part("report")
    work, ledger = tmp_path / "work", tmp_path / "downstream_cells" / "cpu"
    full = ds.make_config(ds.build_parser().parse_args([]))
    for task, method, seed, rate in (
        ("coordinated_lift_ball", "none", 0, 0.2),
        ("coordinated_lift_tray", "dcoda", 3, 0.6),
        ("coordinated_lift_tray", "duplicate", 1, 0.1),
    ):
        _write_cell(ledger, full, task, method, seed, rate)
    narrow = ds.make_config(ds.build_parser().parse_args(["--tasks", "coordinated_lift_ball", "--methods", "none"]))
    cfg = report.widened(narrow, ledger)
    # the config's own tasks, methods and seeds, in its order, and what the ledger adds (duplicate, seed 3)
    assert cfg.tasks == full.tasks == ["coordinated_lift_ball", "coordinated_lift_tray", "dual_push_buttons"]
    assert cfg.methods == [*full.methods, "duplicate"] and cfg.seeds == [0, 1, 2, 3]
    # a run started for the config's second task reports the same: a page never depends on what ran last
    narrow = ds.make_config(ds.build_parser().parse_args(["--tasks", "coordinated_lift_tray", "--methods", "none"]))
    assert report.widened(narrow, ledger) == report.widened(full, ledger) == cfg
    results = tmp_path / "downstream.json"
    # the run itself: its one cell is in the ledger, so nothing trains; the summary holds all three
    args = ["--tasks", "coordinated_lift_ball", "--methods", "none", "--seeds", "0", "--work-dir", str(work)]
    assert ds.main([*args, "--results", str(results), "--plot", ""]) == 0
    data = json.loads(results.read_text())
    assert data["success"] == {
        "coordinated_lift_ball": {"none": [0.2]},
        "coordinated_lift_tray": {"dcoda": [0.6], "duplicate": [0.1]},
    }


def test_a_validation_runs_last_checkpoint_counts_for_the_fixed_budget_config(tmp_path, capsys):
    """A cpu64val cell (checkpoint chosen on validation) also measured its run's step 3000 on the test episodes:
    that is a cell of cpu64+steps=3000 (the same training run), counted there, with its source named; a cell of
    other settings, another last step or another dataset is not."""
    ds = _load()
    configs = _part("configs")
    cells = _part("cells")
    root, work, task = tmp_path / "downstream_cells", tmp_path / "work", "coordinated_lift_ball"
    val = ds.make_config(ds.build_parser().parse_args(["--config", "cpu64val"]))
    fixed_args = ["--config", "cpu64", "--steps", "3000", "--ledger", str(root / "cpu64+steps=3000")]
    fixed = ds.make_config(ds.build_parser().parse_args(fixed_args))
    params = {"source": {"model": "/elsewhere/outputs/downstream/cpu64val/coordinated_lift_ball/models/dcoda"}}

    def ledger_cell(config, cfg, method, seed, rate, last=None, **extra):
        res = {"n_success": round(50 * rate), "dataset": f"{task}/policy_view/{method}"}
        res |= {
            "dataset_marker": {"params": params},
            "final_train_loss": 0.25,
            "machine": {"cpu": "AMD EPYC", "cpu_count": 2},
            "train_seconds": 1400.0,
            "eval_seconds": 150.0,
        }
        if last is not None:
            res["selection"] = {"step": 1000, "val_success": {"1000": 0.6, "3000": 0.5}, "last": last}
        _write_cell(root / config, cfg, task, method, seed, rate, **res, **extra)

    ledger_cell("cpu64+steps=3000", fixed, "dcoda", 0, 0.46)  # the config's own cell
    ledger_cell(
        "cpu64val", val, "dcoda", 0, 0.26, last={"step": 3000, "success_rate": 0.9, "n_episodes": 50, "n_success": 45}
    )
    ledger_cell("cpu64val", val, "dcoda", 3, 0.30, last={"step": 3000, "success_rate": 0.42, "n_episodes": 50,
                                                         "n_success": 21})  # fmt: skip
    ledger_cell("cpu64val", val, "dcoda", 4, 0.30, last={"step": 2500, "success_rate": 0.5, "n_success": 25,
                                                         "n_episodes": 50})  # fmt: skip
    other = configs.cell_settings(val, task, "dcoda", 5) | {"eval_seed": 7}
    ledger_cell("cpu64val", val, "dcoda", 5, 0.3, last={"step": 3000, "success_rate": 0.5, "n_success": 25,
                                                        "n_episodes": 50}, settings=other)  # fmt: skip
    ledger_cell("cpu64val", val, "none", 3, 0.2)  # measured before the last checkpoint was: nothing to count

    res = cells.finished(work, fixed, task, "dcoda", 3, root / "cpu64+steps=3000")
    assert res["success_rate"] == 0.42 and res["n_success"] == 21 and res["settings"]["steps"] == 3000
    assert res["derived_from"] == f"cpu64val/{task}/dcoda_seed3.json" and "train_seconds" not in res
    assert "selection" not in res["settings"] and res["final_train_loss"] == 0.25
    assert res["machine"]["cpu"] == "AMD EPYC"  # the host that trained the run, not the one reporting it
    assert cells.finished(work, val, task, "dcoda", 3, root / "cpu64val")["success_rate"] == 0.30
    # the work dir's dataset: the same parameters in another work dir count, other parameters do not
    marker = work / task / "policy_view" / "dcoda" / ".bench_done.json"
    marker.parent.mkdir(parents=True)
    here = {"source": {"model": f"{work}/{task}/models/dcoda"}}
    marker.write_text(json.dumps({"params": here}))
    assert cells.finished(work, fixed, task, "dcoda", 3, root / "cpu64+steps=3000") is not None
    marker.write_text(json.dumps({"params": {"source": {"model": f"{work}/{task}/models/other"}}}))
    assert cells.finished(work, fixed, task, "dcoda", 3, root / "cpu64+steps=3000") is None
    marker.write_text(json.dumps({"params": here}))

    results = tmp_path / "d.json"
    common = ["--work-dir", str(work), "--results", str(results), "--plot", ""]
    assert ds.main([*fixed_args, *common, "--report-only"]) == 0
    data = json.loads(results.read_text())
    # its own seed 0 (not the validation run's), the derived seed 3; not 4 (last step 2500), 5 (other eval), none 3
    assert data["success"] == {task: {"dcoda": [0.46, 0.42]}} and data["success_seeds"][task]["dcoda"] == [0, 3]
    assert data["seeds"] == [0, 1, 2, 3]
    out = capsys.readouterr().out
    assert "of which 1 measured as the last checkpoint of cpu64val's runs" in out
    assert ds.main([*fixed_args, *common, "--dry-run", "--tasks", task, "--methods", "dcoda", "--seeds", "3,4"]) == 0
    rows = [r.split() for r in capsys.readouterr().out.splitlines() if r.startswith(task)]
    assert [r[3] for r in rows] == ["done", "todo"] and "cpu64val's last checkpoint" in " ".join(rows[0])


def test_training_summary_reads_the_last_logged_step(tmp_path):
    """The loss / epoch parsed from a lerobot-train log (lines as lerobot 0.6.1 prints them)."""
    cells = _part("cells")
    log = tmp_path / "train.log"
    log.write_text(
        "INFO 2026-12-16 05:40:01 ot_train.py:641 step:800 smpl:6K ep:76 epch:7.62 loss:5.797 grdn:80.1 lr:1.0e-04\n"
        "INFO 2026-12-16 05:43:02 ot_train.py:641 step:1K smpl:8K ep:95 epch:9.52 loss:3.726 grdn:61.0 lr:1.0e-04\n"
    )
    assert cells.training_summary(log) == {"final_train_loss": 3.726, "epochs": 9.52}
    log.write_text("no step logged yet\n")
    assert cells.training_summary(log) == {}


@pytest.mark.parametrize(
    ("field", "measured", "gpu", "other", "key_value"),
    [
        # held-object masks: the CPU config, measured before they were augment's default, keeps them off
        ("held_object_masks", False, True, True, True),
        # gripper masks: the CPU config's cells were measured when auto was the fixed-mount estimate
        ("gripper_masks", "mount", "auto", "auto", "auto"),
    ],
)
def test_mask_settings_reach_only_mask_reading_cells(field, measured, gpu, other, key_value):
    """A mask setting changes what dcoda / dmd / warp synthesize, so a config with another value has other
    cells for those methods; the CPU config keeps the value its cells were measured under, and their settings
    carry no key for it (so its finished cells in the ledger stay what they were)."""
    configs = _part("configs")
    cpu = configs.CONFIGS["cpu"]
    assert getattr(cpu, field) == measured and getattr(configs.CONFIGS["gpu"], field) == gpu
    changed = dataclasses.replace(cpu, **{field: other})
    for method in ("dcoda", "dmd", "warp"):
        assert field not in configs.cell_settings(cpu, "coordinated_lift_ball", method, 0)
        assert configs.cell_settings(changed, "coordinated_lift_ball", method, 0)[field] == key_value
    for method in ("none", "identity", "oracle", "more_data"):
        assert configs.cell_settings(changed, "coordinated_lift_ball", method, 0) == configs.cell_settings(
            cpu, "coordinated_lift_ball", method, 0
        )


def test_the_sampler_steps_reach_only_the_learned_cells():
    """The cpu configs' cells were sampled at 10 DDIM steps (the package default then, 1 now): they keep 10 and
    carry no key for it, so the ledger's finished cells stay valid; another number is its own cell for dcoda and
    dmd only, and the command line's --sampler-steps is an override with its own ledger."""
    ds = _load()
    configs = _part("configs")
    cpu, cpu64, gpu = configs.CONFIGS["cpu"], configs.CONFIGS["cpu64"], configs.CONFIGS["gpu"]
    assert cpu.sampler_steps == cpu64.sampler_steps == 10 and gpu.sampler_steps == 1
    one = dataclasses.replace(cpu64, sampler_steps=1)
    for method in ("dcoda", "dmd"):
        assert "num_inference_steps" not in configs.cell_settings(cpu64, "coordinated_lift_tray", method, 0)
        assert configs.cell_settings(one, "coordinated_lift_tray", method, 0)["num_inference_steps"] == 1
    for method in ("none", "identity", "warp", "oracle", "more_data"):
        assert configs.cell_settings(one, "coordinated_lift_tray", method, 0) == configs.cell_settings(
            cpu64, "coordinated_lift_tray", method, 0
        )
    cfg = ds.make_config(ds.build_parser().parse_args(["--config", "cpu64", "--sampler-steps", "1"]))
    assert cfg.sampler_steps == 1 and cfg.cli_overrides == ["sampler_steps=1"]


def test_the_committed_cells_fine_tunes_are_still_the_bundled_models():
    """Every committed cpu64 dcoda / dmd cell's fine-tune fingerprint is reproduced from the bundled models as they
    are now: a change of the bundled files that is no change of the model (its sampling default) keeps the
    ledger's cells valid; a re-trained bundled model would fail here, and its cells would have to run again."""
    import hashlib

    configs = _part("configs")
    datasets = _part("datasets")
    ledger = sorted((ROOT / "benchmarks" / "results" / "downstream_cells" / "cpu64").glob("*/d*_seed*.json"))
    assert ledger
    for f in ledger:
        source = json.loads(f.read_text())["dataset_marker"]["params"]["source"]
        variant = source["synthesizer"]
        # Task.model's parameters of the cpu64 fine-tunes
        params = {
            "variant": variant, "init": configs.MODEL_INIT[variant], "denoiser_steps": 300, "autoencoder_steps": 0,
            "demos": source["demos"], "init_fingerprint": datasets.model_fingerprint(configs.MODEL_INIT[variant]),
        }  # fmt: skip
        expected = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]
        assert source["model_fingerprint"] == expected, f.name


def test_a_fine_tunes_fingerprint_is_its_parameters_not_its_files(tmp_path):
    """A rebuilt fine-tune (same parameters, other sample grids/logs/paths) keeps its fingerprint, so a fresh
    checkout's rebuild does not invalidate finished cells; other parameters or another bundled init change it."""
    runner = _part("runner")
    datasets = _part("datasets")
    bundled = datasets.model_fingerprint("bundled:dmd")
    assert bundled is not None and bundled != datasets.model_fingerprint("bundled")

    def fine_tune(name: str, steps: int, extra: bytes) -> str:
        d = tmp_path / name
        d.mkdir()
        (d / "samples.png").write_bytes(extra)  # what a rebuild never reproduces byte for byte
        (d / "model_index.json").write_text(json.dumps({"root": str(d)}))
        params = {"variant": "dmd", "denoiser_steps": steps, "init_fingerprint": bundled}
        (d / runner.DONE).write_text(json.dumps({"params": params, "seconds": 1.0}))
        return datasets.model_fingerprint(str(d))

    first = fine_tune("a", 300, b"x" * 10)
    assert fine_tune("b", 300, b"y" * 99) == first
    assert fine_tune("c", 301, b"x" * 10) != first
    assert datasets.model_fingerprint(str(tmp_path / "missing")) is None


def test_a_built_folders_marker_holds_digests_of_its_bytes(tmp_path):
    """Two builds of the same bytes get the same digests (so two sittings' cells can be told to have trained on
    identical data); a changed frame changes all three; a change only in meta/ (float-summed stats) leaves
    ``data_sha256`` alone, and one only in a parquet file's schema metadata (the datasets library's cache
    fingerprint, which depends on the build's folder) leaves ``frames_sha256`` alone. The digests are no
    parameters: the second build with other bytes is still reused."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    runner = _part("runner")

    def build(name: str, frame: list[float], stats: str, fingerprint: str = "e729"):
        def fill(tmp: Path) -> None:
            (tmp / "data").mkdir(parents=True)
            (tmp / "meta").mkdir()
            table = pa.table({"action": frame}).replace_schema_metadata({"huggingface": fingerprint})
            pq.write_table(table, tmp / "data" / "chunk.parquet")
            (tmp / "meta" / "stats.json").write_text(stats)

        return runner.done_marker(runner.build_step(tmp_path / name, {"p": 1}, fill, name))

    a = build("a", [0.5, 1.0], '{"mean": 0.1}')
    assert build("b", [0.5, 1.0], '{"mean": 0.1}') | {"seconds": 0} == a | {"seconds": 0}
    other_meta = build("c", [0.5, 1.0], '{"mean": 0.10000001}')
    assert other_meta["data_sha256"] == a["data_sha256"] and other_meta["content_sha256"] != a["content_sha256"]
    elsewhere = build("e", [0.5, 1.0], '{"mean": 0.1}', fingerprint="400a")
    assert elsewhere["data_sha256"] != a["data_sha256"] and elsewhere["frames_sha256"] == a["frames_sha256"]
    other_frame = build("d", [0.5, 2.0], '{"mean": 0.1}')
    assert all(other_frame[k] != a[k] for k in ("content_sha256", "data_sha256", "frames_sha256"))
    runner.build_step(tmp_path / "a", {"p": 1}, lambda tmp: pytest.fail("rebuilt"), "a")  # reused by its params


def test_every_variants_augment_flags_parse_into_a_valid_config():
    """A variant's flags reach `augment` only when its cell runs, tens of minutes in: a misspelt or out-of-range
    flag must fail here instead. identity_nomove is the pipeline without a move: at most 0.1 mm, no rotation."""
    from lerobot_dcoda.cli.args import parse
    from lerobot_dcoda.configs import AugmentConfig

    configs = _part("configs")
    base = ["--repo-id", "local/x", "--output-repo-id", "local/y"]
    cfg64 = configs.CONFIGS["cpu64val"]
    for method, variant in configs.VARIANTS.items():
        assert method in configs.METHODS and variant.synthesizer in configs.SYNTHESIZERS
        # the command the harness builds: the resolved --k / --seed once, then the variant's own flags
        k, seed = configs.augment_k(cfg64, method), configs.augment_seed(cfg64, method)
        cmd = [*base, "--synthesizer", variant.synthesizer, "--k", str(k), "--seed", str(seed), *variant.flags]
        cfg = parse(AugmentConfig, cmd, prog="augment")
        assert (cfg.synthesizer, cfg.k, cfg.seed) == (variant.synthesizer, k, seed)
        assert "--k" not in variant.flags and "--seed" not in variant.flags  # set by field, never twice
    nomove = parse(AugmentConfig, [*base, *configs.VARIANTS["identity_nomove"].flags], prog="augment")
    assert nomove.max_translation <= 1e-4 and float(nomove.rotation_bound) == 0.0
    assert (configs.augment_k(cfg64, "dmd_reseed"), configs.augment_seed(cfg64, "dmd_reseed")) == (6, 1)
    assert (configs.augment_k(cfg64, "dcoda_k2"), configs.augment_seed(cfg64, "dcoda_k2")) == (2, 0)
    assert (configs.augment_k(cfg64, "dcoda"), configs.augment_seed(cfg64, "dcoda")) == (6, 0)
    # what the ledger records of a variant: its changes in augment's own spelling
    assert configs.VARIANTS["dcoda_k2"].augment_flags == ("--k", "2")
    assert configs.VARIANTS["dmd_renoise"].augment_flags == ("--synthesis-seed", "1")
    assert parse(AugmentConfig, [*base, *configs.VARIANTS["dmd_t3"].flags], prog="augment").num_twins == 3


def test_every_committed_cell_of_a_named_config_is_still_current():
    """A finished cell counts only while its stored settings equal ``cell_settings`` now (and a variant's set
    was built with the variant's flags): a change to the harness that silently altered them would make a fresh
    checkout retrain every measured cell. Probes (``cpu64+steps=3000``...) are checked by their own configs."""
    configs = _part("configs")
    root = ROOT / "benchmarks" / "results" / "downstream_cells"
    checked = 0
    for name, cfg in configs.CONFIGS.items():
        for f in sorted((root / name).glob("*/*.json")):
            res = json.loads(f.read_text())
            s = res["settings"]
            assert configs.cell_settings(cfg, s["task"], s["method"], s["seed"]) == s, f
            if s["method"] in configs.VARIANTS:
                built = res["dataset_marker"]["params"]["source"]
                variant = configs.VARIANTS[s["method"]]
                assert built["augment_flags"] == list(variant.augment_flags), f
                assert (built["k"], built["seed"]) == (
                    configs.augment_k(cfg, s["method"]),
                    configs.augment_seed(cfg, s["method"]),
                ), f
            checked += 1
    assert checked >= 80  # cpu, cpu64, cpu64te, cpu64val: 88 cells on 2026-12-23


def test_gaps_are_paired_on_the_training_seeds_both_methods_have():
    """dcoda - none is taken seed by seed on the seeds both ran (a seed only one method ran does not count),
    with its seed spread and the evaluation's binomial noise; the target pairs dcoda with dmd on their own
    shared seeds."""
    report = _part("report")
    success = {"t": {"none": [0.2, 0.4], "dcoda": [0.6, 0.4, 1.0], "dmd": [0.2]}}
    seeds_of = {"t": {"none": [0, 1], "dcoda": [0, 1, 2], "dmd": [1]}}
    vs = report.paired(success, seeds_of, episodes=50)
    dcoda = vs["t"]["dcoda"]
    assert dcoda["seeds"] == [0, 1] and dcoda["diff"] == pytest.approx([40.0, 0.0])
    assert dcoda["mean"] == pytest.approx(20.0) and dcoda["se_seeds"] == pytest.approx(20.0)
    # pooled rates 0.5 and 0.3 over 2 x 50 episodes each
    assert dcoda["se_eval"] == pytest.approx(100 * ((0.25 + 0.21) / 100) ** 0.5)
    assert vs["t"]["dmd"]["seeds"] == [1] and vs["t"]["dmd"]["se_seeds"] is None
    goal = report.target(success, seeds_of, 50, ["t", "u"])
    assert goal["tasks"] == ["t"] and not goal["complete"]
    assert goal["dcoda_minus_none"] == pytest.approx(20.0) and goal["dcoda_minus_dmd"] == pytest.approx(20.0)
    assert goal["met"] is True
    success["t"]["dmd"] = [0.8]  # dmd ahead on the seed they share: the target is not met
    assert report.target(success, seeds_of, 50, ["t"])["met"] is False
    assert report.target({"t": {"none": [0.1]}}, {"t": {"none": [0]}}, 50, ["t"]) == {"tasks": [], "met": None}


def test_a_hung_child_is_killed_with_its_workers(tmp_path):
    """A child whose worker hangs (as lerobot-eval did when a MuJoCo env worker died) must not stall the run:
    after the timeout the whole process group goes, grandchildren included, and the cell fails."""
    import time

    runner = _part("runner")
    pid_file = tmp_path / "worker.pid"
    hang = ["bash", "-c", f"sleep 300 & echo $! > {pid_file}; wait"]
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match="timed out after 2 s"):
        runner.run_logged(hang, tmp_path / "hang.log", timeout=2)
    assert time.monotonic() - t0 < 30
    worker = int(pid_file.read_text())

    def alive(pid: int) -> bool:  # a killed orphan may linger as a zombie until init reaps it: that is dead
        try:
            return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
        except FileNotFoundError:
            return False

    deadline = time.monotonic() + 10
    while alive(worker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive(worker)  # the grandchild is gone too
    runner.run_logged(["bash", "-c", "echo fine"], tmp_path / "ok.log", timeout=30)  # a quick child is unaffected
    assert "fine" in (tmp_path / "ok.log").read_text()
    with pytest.raises(RuntimeError, match="exit 3"):
        runner.run_logged(["bash", "-c", "exit 3"], tmp_path / "bad.log", timeout=30)


def test_a_task_can_have_its_own_number_of_demos(tmp_path):
    """``task_demos`` gives one task more demos (cpu64: push buttons, whose baseline learned nothing from 10)
    without touching the other tasks' cells: their committed cpu64 results stay finished. The demos step
    records the task's own number, and --demos N means N for every task."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = _load()
    configs = _part("configs")
    datasets = _part("datasets")
    cells = _part("cells")
    cpu64 = configs.CONFIGS["cpu64"]
    assert cpu64.demos_of("dual_push_buttons") == 30 and cpu64.demos_of("coordinated_lift_ball") == 10
    assert configs.cell_settings(cpu64, "dual_push_buttons", "none", 0)["demos"] == 30
    ledger = ROOT / "benchmarks" / "results" / "downstream_cells" / "cpu64"
    kept = 0
    for task in ("coordinated_lift_ball", "coordinated_lift_tray"):
        for f in sorted((ledger / task).glob("*_seed*.json")):
            method, _, seed = f.stem.rpartition("_seed")
            assert cells.finished(tmp_path / "none", cpu64, task, method, int(seed), ledger) is not None, f
            kept += 1
    assert kept >= 15  # lift ball's 15 cells at least

    parse = ds.build_parser().parse_args
    assert ds.make_config(parse(["--config", "cpu64", "--demos", "4"])).demos_of("dual_push_buttons") == 4
    with pytest.raises(SystemExit, match="does not have"):
        ds.make_config(parse(["--tasks", "coordinated_lift_ball", "--task-demos", '{"coordinated_lift_tray": 3}']))
    cfg = ds.make_config(parse(TINY + ["--task-demos", '{"coordinated_lift_ball": 1}']))
    assert cfg.demos_of("coordinated_lift_ball") == 1 and cfg.demos == 2
    root = datasets.Task(cfg, tmp_path / "work", "coordinated_lift_ball").demos()
    assert LeRobotDataset("d", root=root).meta.total_episodes == 1


def test_a_run_that_overrides_settings_keeps_off_the_configs_committed_results():
    """``--steps 3000`` on cpu64 measures other cells than cpu64's: under cpu64's names they would replace the
    committed ledger's results for the same (task, method, seed) and its summary JSON. Such a run gets a name
    of its own; an evaluation-only change re-evaluates cpu64's trained cells (its work dir) under its own
    ledger; how a run goes (device, workers) changes nothing."""
    ds = _load()
    parse = ds.build_parser().parse_args

    def paths(*argv: str):
        args = parse(["--config", "cpu64", *argv])
        run = ds.default_paths(ds.make_config(args), args)
        assert run.page == run.results.with_suffix(".md")  # the page lies beside its JSON
        return run.work.name, run.results.name, run.ledger.name

    assert paths() == ("cpu64", "downstream_cpu64.json", "cpu64")
    assert paths("--eval-batch-size", "2", "--num-workers", "1") == paths()
    assert paths("--steps", "3000") == ("cpu64+steps=3000", "downstream_cpu64+steps=3000.json", "cpu64+steps=3000")
    # what the summary says was reduced states the budget that ran, not the named config's
    reduced = ds.make_config(parse(["--config", "cpu64", "--steps", "3000"])).reduced_vs_paper
    assert any(line.startswith("3000 ACT steps") for line in reduced)
    assert not any(line.startswith("1500 ACT steps") for line in reduced)
    work, results, ledger = paths("--eval-policy", '{"n_action_steps": 1, "temporal_ensemble_coeff": 0.01}')
    assert work == "cpu64" and ledger.startswith("cpu64+eval_policy=") and ledger != "cpu64"
    # a long JSON override: a short name, still one per set of overrides
    a = paths("--policy", '{"dim_model": 128, "dim_feedforward": 512, "n_encoder_layers": 2, "kl_weight": 5}')
    b = paths("--policy", '{"dim_model": 128, "dim_feedforward": 512, "n_encoder_layers": 2, "kl_weight": 6}')
    assert len(a[0]) <= 80 and a[0] != b[0]
    # the same overrides typed another way (key order, spaces, flag order) are the same run
    retyped = '{"kl_weight":5,"n_encoder_layers":2, "dim_feedforward":512,"dim_model":128}'
    c = paths("--steps", "3000", "--policy", retyped)
    assert c == paths("--policy", '{"dim_model": 128, "dim_feedforward": 512, "n_encoder_layers": 2, "kl_weight": 5}',
                      "--steps", "3000") and c != a  # fmt: skip
    with pytest.raises(SystemExit, match="--policy takes a JSON object"):
        paths("--policy", "dim_model=128")
    with pytest.raises(SystemExit, match="--task-demos takes a JSON object"):
        paths("--task-demos", "[30]")
    assert paths("--config", "cpu64te")[0] == "cpu64"  # a config sharing another's work dir still does


def test_the_summary_page_holds_every_number_the_docs_quote(tmp_path):
    """The Markdown page written beside the JSON: per-seed chosen / last checkpoints, validation curves, the
    paired gaps per seed and their mean, the issue's target, and what is not done, all from the ledger (the
    docs cite this page instead of copying numbers by hand)."""
    ds = _load()
    ledger, task = tmp_path / "cells" / "cpu64val", "coordinated_lift_tray"
    cfg = ds.make_config(ds.build_parser().parse_args(["--config", "cpu64val"]))
    measured = {  # method, seed: test rate, chosen step, last checkpoint's rate
        ("none", 0): (0.26, 500, 0.38),
        ("dcoda", 0): (0.40, 2500, 0.30),
        ("dmd", 0): (0.52, 3000, 0.52),
        ("none", 1): (0.28, 2000, 0.28),
        ("dcoda", 1): (0.46, 2000, 0.28),
    }
    for (method, seed), (rate, step, last) in measured.items():
        lift = {"none": 0.0, "dcoda": 0.1, "dmd": 0.2}[method]  # each method's validation curve its own
        curve = {str(s): 0.05 * (s // 500) + lift for s in range(500, 3001, 500)}
        selection = {"step": step, "val_success": curve, "last": {"step": 3000, "success_rate": last}}
        _write_cell(ledger, cfg, task, method, seed, rate, selection=selection)
    results = tmp_path / "d.json"
    args = ["--config", "cpu64val", "--work-dir", str(tmp_path / "w"), "--results", str(results), "--plot", ""]
    assert ds.main([*args, "--ledger", str(ledger), "--report-only"]) == 0
    page = results.with_suffix(".md").read_text()
    rows: dict[str, str] = {}  # each table's first column -> its first row (the success table's, for a task)
    for line in page.splitlines():
        if line.startswith("| "):
            rows.setdefault(line.split(" | ")[0].lstrip("| "), line)
    seed0 = next(r for r in page.splitlines() if r.startswith("| 0 | **"))
    # chosen step with the last checkpoint where validation chose another; dcoda - none, dcoda - dmd per seed
    assert seed0.split(" | ")[1:4] == [
        "**26** (step 500; last 38)",
        "**40** (step 2500; last 30)",
        "**52** (step 3000)",
    ]
    assert seed0.rstrip(" |").split(" | ")[-2:] == ["+14", "−12"]
    assert "| 1 | 5 / 10 / 15 / 20 / 25 / 30 |" in page  # a validation curve, in step order
    assert rows[task].split(" | ")[1:3] == ["27.0 ± 1.0 (2)", "43.0 ± 3.0 (2)"]
    data = json.loads(results.read_text())
    gap = data["vs_none"][task]["dcoda"]
    assert f"+{gap['mean']:.1f} ± {gap['se_seeds']:.1f} (2)" in page and gap["mean"] == pytest.approx(16.0)
    assert "dcoda − none **+16.0**, dcoda − dmd **−12.0** points: **not met** (not every task done)" in page
    # the gaps pooled over (task, seed) and tested: +14, +18 give t = 8 on 1 df, p = 1 - 2/pi atan 8 = 0.079;
    # a gap of one pair is not tested
    pooled = next(r for r in page.splitlines() if r.startswith("| pooled |"))
    assert pooled.rstrip(" |").split(" | ")[1:] == ["+16.0 (2): 2 / 0 / 0; p 0.079 / 0.500", "—", "—"]
    assert f"{task} / dmd seeds 1, 2" in page and "Not run in this config: identity" in page
    assert "identity" not in rows["task"]  # no column for a method without a cell
    # what the choice bought over the last checkpoint: only runs where it chose another (not dmd's seed 0)
    assert "| none | 2 of 2 | −6.0 ± 6.0 | 0 / 1 |" in page and "| dcoda | 2 of 2 | +14.0 ± 4.0 | 2 / 0 |" in page
    assert "| dmd | " not in page.split("What the checkpoint choice bought")[1]
    # the second reading: each run's validation mean over steps 1500-3000 (15..30 % plus its method's lift)
    late = page.split("A second reading: validation success averaged over steps ≥ 1500")[1]
    late_rows = [r for r in late.splitlines() if r.startswith(f"| {task} |")]
    assert late_rows[0].rstrip(" |").split(" | ")[1:4] == ["22.5 ± 0.0 (2)", "32.5 ± 0.0 (2)", "42.5 (1)"]
    assert late_rows[1].split(" | ")[1] == "+10.0 ± 0.0 (2)"  # dcoda − none, paired on seeds 0 and 1
    assert late_rows[1].rstrip(" |").split(" | ")[-1] == "−10.0 (1)"  # dcoda − dmd, on seed 0 alone
    assert data["late_validation"]["vs"]["none"][task]["dcoda"]["seeds"] == [0, 1]
    assert ds.main([*args, "--ledger", str(ledger), "--report-only", "--markdown", ""]) == 0
    # a probe's unrun seeds go on a line of their own, after the issue's methods' (which they would bury)
    _write_cell(ledger, cfg, task, "dmd_renoise", 0, 0.3)
    assert ds.main([*args, "--ledger", str(ledger), "--report-only"]) == 0
    lines = results.with_suffix(".md").read_text().splitlines()
    todo = next(r for r in lines if r.startswith("Not done yet: "))
    probes = next(r for r in lines if r.startswith("Probes not run for: "))
    assert f"{task} / dmd seeds 1, 2" in todo and "dmd_renoise" not in todo
    assert probes == f"Probes not run for: {task} / dmd_renoise seeds 1, 2."
    assert lines.index(todo) < lines.index(probes)


def test_the_page_reads_the_image_sources_against_the_controls(tmp_path):
    """With ``oracle``, ``duplicate`` or ``identity`` cells the page pairs each of the issue's image sources with
    them, each control in a table of its own after the issue's gaps (the oracle: same perturbed poses, states and
    actions, only the pixels differ; duplicate: as many frames, nothing relabelled; identity: relabelled, the
    pixels unchanged), so the docs need not compute "identity − duplicate" by hand; a variant with its own
    perturbations (``dcoda_k2``) is not paired with them, nor a pair whose reverse is already on the page."""
    ds = _load()
    ledger, task = tmp_path / "cells" / "cpu64val", "coordinated_lift_ball"
    cfg = ds.make_config(ds.build_parser().parse_args(["--config", "cpu64val"]))
    measured = {("none", 0): 0.20, ("none", 1): 0.30, ("dcoda", 0): 0.36, ("dcoda", 1): 0.40}
    measured |= {("oracle", 0): 0.30, ("oracle", 1): 0.46, ("identity", 0): 0.24, ("dcoda_k2", 0): 0.5}
    measured |= {("duplicate", 0): 0.22, ("duplicate", 1): 0.26}
    for (method, seed), rate in measured.items():
        _write_cell(ledger, cfg, task, method, seed, rate)
    results = tmp_path / "d.json"
    args = ["--config", "cpu64val", "--work-dir", str(tmp_path / "w"), "--results", str(results), "--plot", ""]
    assert ds.main([*args, "--ledger", str(ledger), "--report-only"]) == 0
    lines = results.with_suffix(".md").read_text().splitlines()

    def table(first: str) -> tuple[list[str], list[str], list[str] | None]:
        """The columns, the task's row and the pooled row (None: under 2 pairs) of the table whose first gap is
        ``first``."""
        at = next(i for i, r in enumerate(lines) if r.startswith(f"| task | {first} |"))
        body = [r.rstrip(" |").split(" | ") for r in lines[at + 2 :]]
        body = body[: next(i for i, r in enumerate(body) if not r[0].startswith("|"))]
        return lines[at].rstrip(" |").split(" | ")[1:], body[0], next((r for r in body if r[0] == "| pooled"), None)

    issue, _, _ = table("dcoda − none")
    assert "dcoda − oracle" not in issue and "duplicate − none" in issue and "identity − duplicate" not in issue
    columns, row, pooled = table("dcoda − oracle")
    assert columns == ["dcoda − oracle", "identity − oracle"]  # no dcoda_k2 − oracle, no duplicate − oracle
    assert row == [f"| {task}", "+0.0 ± 6.0 (2)", "−6.0 (1)"]  # +6 and −6; 24 − 30
    assert pooled[1] == "+0.0 (2): 1 / 1 / 0; p 1.000 / 1.000"
    columns, row, _ = table("dcoda − duplicate")
    assert columns == ["dcoda − duplicate", "identity − duplicate", "oracle − duplicate"]
    assert row[1:] == ["+14.0 ± 0.0 (2)", "+2.0 (1)", "+14.0 ± 6.0 (2)"]  # 36 − 22, 40 − 26; 24 − 22; 8, 20
    assert lines.index("Against `duplicate` (" + _part("markdown").CONTROLS["duplicate"] + "):") > 0
    columns, row, pooled = table("dcoda − identity")
    # Not oracle − identity: identity − oracle, the sign flipped, is in the oracle's table.
    assert pooled is None and columns == ["dcoda − identity"]
    assert row[1:] == ["+12.0 (1)"]  # 36 − 24
    assert lines.index("Against `identity` (" + _part("markdown").CONTROLS["identity"] + "):") > 0
    per_seed = next(r for r in lines if r.startswith("| seed | none |"))
    assert "dcoda − oracle" in per_seed and "dcoda − duplicate" not in per_seed


def test_the_page_pools_the_pairs_from_one_host_type_apart(tmp_path):
    """Cells of one seed trained on two CPU types are two policies even with every setting equal, so the page
    pools, apart, only the pairs whose two cells ran on one host type: a microcode update does not split a
    host type, another CPU model or SIMD level does, and a cell without the record is left out."""
    ds = _load()
    ledger, task = tmp_path / "cells" / "cpu64val", "coordinated_lift_ball"
    cfg = ds.make_config(ds.build_parser().parse_args(["--config", "cpu64val"]))

    def machine(family: str, simd: str = "AVX512", microcode: str = "0x1") -> dict:
        cpu_id = {"cpu family": family, "model": "2", "stepping": "1", "microcode": microcode}
        return {"machine": {"cpu_id": cpu_id | {"torch_capability": simd}}}

    def curve(late: float) -> dict:  # validation: 0.0 early (not read), ``late`` at both late checkpoints
        return {"selection": {"step": 1500, "val_success": {"500": 0.0, "1500": late, "3000": late}}}

    cells = {
        ("none", 0): (0.20, machine("26"), 0.10), ("dcoda", 0): (0.30, machine("26"), 0.30),  # same: +10 / +20
        ("none", 1): (0.20, machine("26"), 0.10), ("dcoda", 1): (0.60, machine("23"), 0.90),  # other CPU: out
        ("none", 2): (0.20, machine("26"), 0.10), ("dcoda", 2): (0.60, machine("26", "AVX2"), 0.9),  # other SIMD
        ("none", 3): (0.40, {}, 0.10), ("dcoda", 3): (0.60, machine("26"), 0.90),  # no record: out
        ("none", 4): (0.40, machine("26", microcode="0x1"), 0.20),
        ("dcoda", 4): (0.44, machine("26", microcode="0x2"), 0.25),  # a microcode update: in, +4 / +5
        ("none", 5): (0.30, machine("26"), 0.10), ("dcoda", 5): (0.32, machine("26"), None),  # +2, no curve
    }  # fmt: skip
    for (method, seed), (rate, extra, late) in cells.items():
        _write_cell(ledger, cfg, task, method, seed, rate, **extra, **(curve(late) if late is not None else {}))
    results = tmp_path / "d.json"
    args = ["--config", "cpu64val", "--work-dir", str(tmp_path / "w"), "--results", str(results), "--plot", ""]
    assert ds.main([*args, "--ledger", str(ledger), "--report-only"]) == 0
    lines = results.with_suffix(".md").read_text().splitlines()
    at = lines.index("## Same host type only")
    header = next(r for r in lines[at:] if r.startswith("| gap |")).strip("| ").split(" | ")
    assert header[:3] == ["gap", "same-host pairs", "test: mean"] and header[5].startswith("late")
    row = next(r for r in lines[at:] if r.startswith("| dcoda − none |")).strip("| ").split(" | ")
    # test: +10, +4, +2 (mean +5.3, 3 / 0; t on 2 df: 5.33 / 2.40 = 2.22, p 0.157); late: +20, +5 (mean +12.5,
    # over the 2 pairs with a curve each: the late cell says it has fewer pairs than the test reading's count)
    assert row[1:4] == ["3 of 6", "+5.3", "3 / 0 / 0"] and row[4].startswith("0.157 / ")
    assert row[5:7] == ["+12.5 (2 pairs)", "2 / 0 / 0"]
    # the per-seed table letters each cell's host type (sorted: 23 / AVX512, 26 / AVX2, 26 / AVX512), so a
    # reader sees which pairs the section above pooled; a microcode update keeps the letter, no record has none
    at = lines.index(f"## {task}: per seed")
    table = lines[at + 2 : lines.index("", at + 2)]  # the per-seed table, up to its blank line
    header = table[0].strip("| ").split(" | ")
    per_seed = {r.strip("| ").split(" | ")[0]: r.strip("| ").split(" | ") for r in table[2:]}
    none, dcoda = header.index("none"), header.index("dcoda")
    assert per_seed["0"][none].endswith("[C]") and per_seed["0"][dcoda].endswith("[C]")
    assert per_seed["1"][dcoda].endswith("[A]") and per_seed["2"][dcoda].endswith("[B]")
    assert not per_seed["3"][none].endswith("]") and per_seed["4"][dcoda].endswith("[C]")
    legend = next(r for r in lines[at:] if r.startswith("Host type each cell trained on"))
    assert "[A] CPU family 23 model 2 stepping 1 (AVX512); [B] CPU family 26 model 2 stepping 1 (AVX2)" in legend
    assert legend.endswith("; no letter: not recorded.")


def _pooled_cells(page: str) -> dict[tuple[str, str], str]:
    """(reading, gap) -> its pooled cell, reading "test" above the page's late-validation section, "late" below;
    the same-host table's rows keyed ("same host", gap) -> the row's test-reading cells joined by " | "."""
    cells: dict[tuple[str, str], str] = {}
    reading, header = "test", []
    for line in page.splitlines():
        if line.startswith("## A second reading"):
            reading = "late"
        elif line.startswith("## Same host type only"):
            reading = "same host"
        if not line.startswith("| "):
            continue
        row = [c.strip() for c in line.strip().strip("|").split("|")]
        if row[0] in ("task", "gap"):
            header = row
        elif row[0] == "pooled":
            cells |= {(reading, gap): cell for gap, cell in zip(header[1:], row[1:], strict=True)}
        elif reading == "same host" and header[:1] == ["gap"]:
            cells[(reading, row[0])] = " | ".join(row[1:5])
    return cells


@functools.cache
def _committed_pooled_cells() -> dict[tuple[str, str], str]:
    """The committed cpu64val page's cells, read once for every quote checked against them."""
    return _pooled_cells((ROOT / "benchmarks" / "results" / "downstream_cpu64val.md").read_text())


# What docs/downstream.md and the README say of the committed `cpu64val` page, with the page's own text of it:
# a cell landed in the ledger (pages regenerated) that moves one of these fails here until the prose follows.
DOCS_QUOTES = [
    (
        "docs/downstream.md",
        "identity − duplicate +8.0, ahead on 9 of 10 pairs (p 0.020)",
        ("test", "identity − duplicate"),
        "+8.0 (10): 9 / 1 / 0; p 0.020 /",
    ),
    (
        "docs/downstream.md",
        "**+7.9 above it on the late one**\n  (ahead on 13 of 14 pairs, none behind, p < 0.001",
        ("late", "dmd − identity"),
        "+7.9 (14): 13 / 0 / 1; p 0.000 /",
    ),
    (
        "docs/downstream.md",
        "**+6.1** ± 2.0 (lift ball +7.5, lift tray +4.6; dcoda above none on 11 of 14 seeds; p 0.008 / 0.019)",
        ("late", "dcoda − none"),
        "+6.1 (14): 11 / 3 / 0; p 0.008 / 0.019",
    ),
    (
        "docs/downstream.md",
        "dcoda − dmd **−4.2** ± 1.6 (−3.9, −4.5; dmd ahead on 10 of 14, dcoda on 3; p 0.019 / 0.023)",
        ("late", "dcoda − dmd"),
        "−4.2 (14): 3 / 10 / 1; p 0.019 / 0.023",
    ),
    (
        "docs/downstream.md",
        "dcoda − none +4.2 (7 of 9 pairs; late +2.8)",
        ("same host", "dcoda − none"),
        "9 of 14 | +4.2 | 7 / 2 / 0 |",
    ),
    (
        "README.md",
        "same-host pairs only: dcoda − none +4.2, dcoda − dmd −2.0",
        ("same host", "dcoda − dmd"),
        "9 of 14 | −2.0 |",
    ),
    ("README.md", "+6.1 ± 2.0 and −4.2 ± 1.6", ("late", "dcoda − dmd"), "−4.2 (14):"),
    ("README.md", "dcoda − none **+6.3** ± 2.6 paired by seed", ("test", "dcoda − none"), "+6.3 (14): 12 / 2 / 0;"),
    ("README.md", "dcoda − dmd **−3.1** (not met", ("test", "dcoda − dmd"), "−3.1 (14):"),
]


@pytest.mark.parametrize(
    ("doc", "quote", "key", "on_page"), DOCS_QUOTES, ids=[f"{q[0]}: {q[2][0]}, {q[2][1]}" for q in DOCS_QUOTES]
)
def test_the_docs_quote_the_committed_page(doc, quote, key, on_page):
    """The few gaps the prose still quotes by hand (the rest it cites) are the committed page's: the page is
    regenerated from the ledger whenever a cell lands, the prose is not."""
    text = (ROOT / doc).read_text()
    assert quote in text, f"{doc} no longer says {quote!r}: update DOCS_QUOTES with the prose"
    cells = _committed_pooled_cells()
    assert key in cells, f"the cpu64val page has no {key} row"
    assert f"{cells[key]} |".startswith(on_page), (
        f"{doc} quotes {quote!r} but the cpu64val page's {key} now reads {cells[key]!r}: update the prose"
    )
