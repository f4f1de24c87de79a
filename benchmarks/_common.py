"""Shared by the benchmark scripts: machine info and result writing (JSON in benchmarks/results/)."""

from __future__ import annotations

import json
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def _git(*args: str) -> str | None:
    try:
        return subprocess.run(
            ["git", *args], capture_output=True, text=True, cwd=Path(__file__).parent, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


# The code a result comes from is the code the process loaded, not HEAD when it writes: a downstream
# runner lives for hours and the checkout is committed to meanwhile. Changed tracked code (results and docs
# aside) at start makes the commit alone an incomplete account, so that is recorded too. Subprocesses a
# runner starts later (lerobot-train, augment) import the editable checkout as it is then: `commit_at_write`
# says that it moved, so keep the checkout still while a comparison runs.
def _code_changed() -> bool | None:
    pathspec = (":/", ":(top,exclude)benchmarks/results", ":(top,exclude)docs")
    out = _git("status", "--porcelain", "--untracked-files=no", "--", *pathspec)
    return None if out is None else bool(out)


_START_COMMIT = _git("rev-parse", "HEAD")
_START_CODE_CHANGED = _code_changed()


def machine_info() -> dict:
    def version(pkg: str) -> str | None:
        try:
            return metadata.version(pkg)
        except metadata.PackageNotFoundError:
            return None

    head = _git("rev-parse", "HEAD")
    cpu = platform.processor() or platform.machine()
    # A virtual machine names its CPU vaguely ("AMD EPYC"); family / model / stepping and the vector ISA
    # torch dispatches to tell two hosts apart, and a training run's floating point differs between them
    # (docs/downstream.md: the same settings on another day gave another policy).
    cpu_id: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = (part.strip() for part in line.partition(":"))
            if key == "model name":
                cpu = value
            elif key in ("cpu family", "model", "stepping", "microcode") and key not in cpu_id:
                cpu_id[key] = value
            elif not key:  # the first processor's block is enough
                break
    except OSError:
        pass
    try:
        import torch

        cpu_id["torch_capability"] = torch.backends.cpu.get_cpu_capability()
    except ImportError:
        pass
    return {
        "cpu": cpu,
        "cpu_id": cpu_id,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "lp_num_threads": os.environ.get("LP_NUM_THREADS"),
        # the machine is shared: the load when the result was written says how noisy the timings are
        "load_average": list(os.getloadavg()),
        "commit": _START_COMMIT,
        "uncommitted_code_changes": _START_CODE_CHANGED,
        # only when the checkout moved on while the process ran (the result is still the start commit's code)
        **({"commit_at_write": head} if head != _START_COMMIT else {}),
        "versions": {p: version(p) for p in ("mujoco", "torch", "lerobot", "gymnasium", "pytorch-kinematics", "scipy")},
    }


def torch_run_info() -> dict:
    """What the torch-based benchmarks add: threads (2 shared cores skew timings)."""
    import torch

    from lerobot_dcoda.robots.kinematics import TORCH_THREADS

    return {
        "cpu_count": os.cpu_count(),
        "torch_threads_default": torch.get_num_threads(),
        "torch_threads_in_kinematics": TORCH_THREADS,
    }


def write_result(name: str, payload: dict, path: Path | None = None) -> Path:
    path = Path(path) if path is not None else RESULTS / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({**payload, "machine": machine_info()}, indent=2) + "\n")
    print(f"wrote {path}")
    return path


def table(rows: list[list], header: list[str]) -> str:
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows, strict=True)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join(
        [fmt.format(*header), fmt.format(*("-" * w for w in widths))] + [fmt.format(*map(str, r)) for r in rows]
    )
