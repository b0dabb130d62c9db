#!/usr/bin/env bash
# Create the project venv with ROS 2 Jazzy from PyPI wheels, idempotently.
# Writes only inside the repository (.venv). Re-runs are no-ops unless
# tooling/requirements.txt changed (stamp file).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
req="$root/tooling/requirements.txt"
stamp="$venv/.requirements.stamp"
python="${PYTHON:-python3}"

if [[ -f "$stamp" ]] && cmp -s "$stamp" "$req"; then
  exit 0
fi
echo "[setup] creating venv in $venv with $($python --version 2>&1)"
"$python" -m venv "$venv"
log="$venv/pip-install.log"
if ! { "$venv/bin/python" -m pip install --disable-pip-version-check --upgrade pip &&
       "$venv/bin/python" -m pip install --disable-pip-version-check -r "$req"; } >"$log" 2>&1; then
  grep -v '^WARNING: Location' "$log" | tail -n 30 >&2
  echo "[setup] pip install failed; full log in $log" >&2
  exit 1
fi
"$venv/bin/python" "$root/tooling/rewrite_wheel_paths.py" "$venv"
cp "$req" "$stamp"
echo "[setup] venv ready"
