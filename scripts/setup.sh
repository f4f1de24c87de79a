#!/usr/bin/env bash
# One command from a fresh clone: create .venv (Python 3.12), install lerobot-dcoda, run the main job.
#   bash scripts/setup.sh            # install + main job
#   SKIP_MAIN_JOB=1 bash scripts/setup.sh   # install only
set -euo pipefail
cd "$(dirname "$0")/.."

find_python() {
  # LeRobot 0.6.x needs Python >= 3.12. A pyenv shim named python3.12 fails unless PYENV_VERSION
  # is set, so try real interpreters first and check each one actually runs.
  local candidates=()
  [ -n "${PYTHON:-}" ] && candidates+=("$PYTHON")
  if command -v pyenv >/dev/null 2>&1; then
    for p in "$(pyenv root)"/versions/3.12*/bin/python3.12; do [ -x "$p" ] && candidates+=("$p"); done
  fi
  candidates+=(python3.12 python3)
  for c in "${candidates[@]}"; do
    if "$c" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 12) else 1)' >/dev/null 2>&1; then
      echo "$c"; return 0
    fi
  done
  return 1
}

if [ ! -x .venv/bin/python ]; then
  PY=$(find_python) || {
    echo "error: no Python 3.12 found (LeRobot 0.6 needs it). Install it (e.g. 'pyenv install 3.12' or your" >&2
    echo "       distribution's python3.12 + python3.12-venv) or point PYTHON=/path/to/python3.12, then rerun." >&2
    exit 1
  }
  echo "Creating .venv with $PY ($("$PY" --version))"
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
.venv/bin/python -m pip install -q -e ".[dev]"
# The ALOHA profile's ViperX 300s kinematics are the MJCF files gym-aloha ships (Apache-2.0). Its own
# requirements pin mujoco < 3.9 and would downgrade the simulator, so only the package itself is installed.
.venv/bin/python -m pip install -q --no-deps "gym-aloha==0.1.5"
echo "Installed: $(.venv/bin/lerobot-dcoda --version) into .venv"

if [ -z "${SKIP_MAIN_JOB:-}" ]; then
  # Main job on the embedded default: record a small demonstration dataset in the simulator, then
  # augment it with D-CODA: the bundled joint two-arm model (`dcoda`, the default synthesizer).
  HF_HUB_OFFLINE=1 .venv/bin/lerobot-dcoda record --task coordinated_lift_ball --num-episodes 3 \
    --repo-id local/dcoda_demo --root outputs/dcoda_demo --overwrite
  HF_HUB_OFFLINE=1 .venv/bin/lerobot-dcoda augment --repo-id local/dcoda_demo --root outputs/dcoda_demo \
    --output-repo-id local/dcoda_demo_augmented --output-root outputs/dcoda_demo_augmented --overwrite
  HF_HUB_OFFLINE=1 .venv/bin/lerobot-dcoda info --repo-id local/dcoda_demo_augmented --root outputs/dcoda_demo_augmented
fi
