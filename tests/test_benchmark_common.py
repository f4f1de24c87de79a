"""benchmarks/_common.py: a result names the code its process started from, in a real git checkout.

A downstream runner lives for hours while the checkout is committed to; a result that named HEAD at write
time would credit code the process never ran (this happened: cells of 2026-12-22 named a commit that
postdated their runner). The checkout here is a real temporary git repository holding a copy of the module.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = """
import json, subprocess, sys
sys.path.insert(0, "benchmarks")
import _common
subprocess.run(sys.argv[1:], check=True)  # the checkout moves on while this process runs
info = _common.machine_info()
print(json.dumps({k: info.get(k) for k in ("commit", "uncommitted_code_changes", "commit_at_write")}))
"""


def _git(repo: Path, *args: str) -> str:
    cmd = ["git", "-c", "user.name=t", "-c", "user.email=t@t", *args]
    return subprocess.run(cmd, cwd=repo, check=True, capture_output=True, text=True).stdout.strip()


def _child(repo: Path, *then: str) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, *then], cwd=repo, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_result_names_the_start_commit_and_changed_code(tmp_path):
    repo = tmp_path / "checkout"
    (repo / "benchmarks" / "results").mkdir(parents=True)
    shutil.copy(ROOT / "benchmarks" / "_common.py", repo / "benchmarks" / "_common.py")
    (repo / "code.py").write_text("x = 1\n")
    (repo / "benchmarks" / "results" / "r.json").write_text("{}\n")
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "commit", "-qm", "one")
    first = _git(repo, "rev-parse", "HEAD")

    moved = _child(
        repo, "git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "--allow-empty", "-m", "two"
    )
    second = _git(repo, "rev-parse", "HEAD")
    assert second != first
    assert moved == {"commit": first, "uncommitted_code_changes": False, "commit_at_write": second}

    # a result file changed (a runner writing its ledger) is not changed code; no move, no commit_at_write
    (repo / "benchmarks" / "results" / "r.json").write_text('{"a": 1}\n')
    assert _child(repo, "true") == {"commit": second, "uncommitted_code_changes": False, "commit_at_write": None}
    (repo / "code.py").write_text("x = 2\n")
    assert _child(repo, "true")["uncommitted_code_changes"] is True


def test_power_analysis_pairs_by_seed_number():
    """A report lists only the seeds done; pairing by list position would pair dcoda's seed 0 with dmd's 1."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import downstream_power

    report = {
        "success": {"t": {"dcoda": [0.40, 0.46, 0.38], "dmd": [0.42, 0.32], "none": [0.26, 0.28, 0.26]}},
        "success_seeds": {"t": {"dcoda": [0, 1, 3], "dmd": [1, 3], "none": [0, 1, 3]}},
        "config": {"eval_episodes": 50},
    }
    dmd = downstream_power.paired_gaps(report, "dmd")
    assert [(s, round(g, 6)) for _, s, g in dmd] == [(1, 4.0), (3, 6.0)]
    assert len(downstream_power.paired_gaps(report, "none")) == 3
    assert downstream_power.paired_gaps(report, "oracle") == []

    # same_host: only the seeds whose two cells trained on one recorded host type (microcode aside)
    def cell(method: str, seed: int, family: str | None, microcode: str = "0x1") -> dict:
        cpu = {"cpu family": family, "model": "2", "stepping": "1", "microcode": microcode, "torch_capability": "AVX2"}
        return {"task": "t", "method": method, "seed": seed, "machine": {"cpu_id": cpu} if family else {}}

    report["cells"] = [
        cell("dcoda", 1, "26"), cell("dmd", 1, "26", microcode="0x2"),  # one host type: kept
        cell("dcoda", 3, "26"), cell("dmd", 3, "23"),  # two: dropped
        cell("dcoda", 0, None), cell("none", 0, None),  # not recorded: dropped
    ]  # fmt: skip
    dmd = downstream_power.paired_gaps(report, "dmd", same_host=True)
    assert [(s, round(g, 6)) for _, s, g in dmd] == [(1, 4.0)]
    assert downstream_power.paired_gaps(report, "none", same_host=True) == []
    assert len(downstream_power.paired_gaps(report, "none")) == 3


def test_paired_tests_count_sides_and_reject_only_a_consistent_gap():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import downstream_power

    steady = downstream_power.paired_tests([8.0, 10.0, 12.0, 6.0, 9.0, 11.0, 7.0, 10.0])
    assert steady["wins"] == 8 and steady["losses"] == 0 and steady["t_p"] < 0.001 and steady["wilcoxon_p"] < 0.01
    mixed = downstream_power.paired_tests([10.0, -8.0, 4.0, -6.0, 0.0, 2.0, -4.0])
    assert (mixed["wins"], mixed["losses"], mixed["ties"]) == (3, 3, 1)
    assert mixed["t_p"] > 0.5 and mixed["wilcoxon_p"] > 0.5
