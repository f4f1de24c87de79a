#!/usr/bin/env bash
# The test suite, offline (no Hub access: anything that tries to download fails fast).
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
if [[ -z "${SKIP_RUFF:-}" ]]; then  # .ci/run's second call (the slow tests) sets it: linted once is enough
  .venv/bin/ruff check .
  .venv/bin/ruff format --check . >/dev/null || { echo "ruff format: files need formatting (run .venv/bin/ruff format .)"; exit 1; }
fi
.venv/bin/python -m pytest -m "not slow" -q --durations=12 "$@"  # the slowest tests, to keep the run short
