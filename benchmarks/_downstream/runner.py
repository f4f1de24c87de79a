"""Child processes with their logs, and the build step every cached shared folder is made by.

Both exist for resumability over many sittings: a child's output survives in its log when it fails or
hangs, and a shared folder is moved into place only when complete, with a marker of what built it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

DONE = ".bench_done.json"


def log(msg: str) -> None:
    print(f"[downstream {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def _kill_group(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def run_logged(cmd: list[str], logfile: Path, env: dict | None = None, timeout: float | None = None) -> None:
    """Run a child with its output in ``logfile``; raise with the log's tail on failure (the cell stays unfinished).

    ``timeout``: seconds, after which the child's whole process group is killed and the call fails. A vector-env
    worker that dies natively (a MuJoCo worker once aborted on heap corruption) leaves lerobot-eval waiting on
    its pipe forever with idle cores; without a limit one such cell stalls a run of many hours.
    """
    logfile.parent.mkdir(parents=True, exist_ok=True)
    with logfile.open("a") as fh:
        fh.write(f"\n$ {' '.join(cmd)}\n")
        fh.flush()
        # own session: the env workers lerobot-eval forks are killed with it
        proc = subprocess.Popen(
            cmd, stdout=fh, stderr=subprocess.STDOUT, env={**os.environ, **(env or {})}, start_new_session=True
        )
        try:
            rc = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            what = f"{' '.join(cmd[:6])} ...; log {logfile}"
            raise RuntimeError(f"timed out after {timeout:.0f} s (killed): {what}") from None
        except BaseException:  # interrupted: leave no orphaned workers behind
            _kill_group(proc)
            raise
    if rc != 0:
        raise RuntimeError(f"exit {rc}: {' '.join(cmd[:6])} ...; log {logfile}:\n{logfile.read_text()[-3000:]}")


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "lerobot_dcoda.cli.main", *args]


def done_marker(path: Path) -> dict | None:
    f = path / DONE
    return json.loads(f.read_text()) if f.is_file() else None


def _table_digest(path: Path) -> str:
    """A parquet file by its columns alone. Why: the datasets library writes a cache ``fingerprint`` into each
    file's schema metadata that depends on where the set was built, so the same frames built in two work dirs
    (``cpu64val`` and a probe of it) differ in bytes though every column is equal."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(path).replace_schema_metadata(None)
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return hashlib.sha256(sink.getvalue().to_pybytes()).hexdigest()


def content_digests(root: Path) -> dict:
    """What a built folder holds: ``content_sha256`` over every file's bytes, ``data_sha256`` over all but
    ``meta/`` (the float-summed statistics there may differ in the last bits when the same frames are
    assembled in another order), and ``frames_sha256`` like ``data_sha256`` with each parquet file taken by its
    columns (``_table_digest``): equal for the same frames wherever they were built.

    Kept beside the parameters, never compared with them: a rebuild on another host or day is reused by its
    parameters, and the digest in a cell's ledger entry tells afterwards whether two sittings' cells trained on
    the very same bytes (the same settings rerun elsewhere has given other policies; was it the data?).
    """
    every, data, frames = hashlib.sha256(), hashlib.sha256(), hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file() and p.name != DONE):
        rel = f.relative_to(root).as_posix()
        h = hashlib.sha256()
        with f.open("rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        line = f"{rel} {h.hexdigest()}\n".encode()
        every.update(line)
        if not rel.startswith("meta/"):
            data.update(line)
            content = _table_digest(f) if f.suffix == ".parquet" else h.hexdigest()
            frames.update(f"{rel} {content}\n".encode())
    digests = {"content_sha256": every, "data_sha256": data, "frames_sha256": frames}
    return {k: v.hexdigest()[:16] for k, v in digests.items()}


def build_step(path: Path, params: dict, build, what: str) -> Path:
    """Reuse ``path`` when its marker says it was built with ``params``; else build it in a scratch sibling.

    The scratch folder is moved into place only when complete, so an interrupted build leaves nothing that
    a rerun could mistake for a result.
    """
    marker = done_marker(path)
    if marker is not None and marker.get("params") == params:
        log(f"reusing {what}: {path}")
        return path
    if marker is not None:
        log(f"{what}: cached at {path} with other parameters; rebuilding")
    tmp = path.parent / f".{path.name}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    log(f"building {what} ...")
    build(tmp)
    seconds = time.perf_counter() - t0
    marker = {"params": params, "seconds": seconds, **content_digests(tmp)}
    (tmp / DONE).write_text(json.dumps(marker, indent=2))
    shutil.rmtree(path, ignore_errors=True)
    os.replace(tmp, path)
    log(f"built {what} in {seconds:.0f} s")
    return path
