#!/usr/bin/env bash
# Refresh the lock files (requirements/*.txt) from pyproject.toml, requirements/*.in and
# constraints.txt, with uv's resolver and every file's sha256. Usage: scripts/lock.sh
# The dev lock is compiled first and the runtime lock under it, so the runtime set is the dev
# set's subset at the same versions: what the tests pass with is what `demo.sh` installs.
# The CPU torch wheel is found in $TORCH_WHEELS (a folder of wheels; /opt/wheels by default).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
UV_VERSION=0.13.15
tool=.venv-lock  # uv lives in its own venv, not in the project's
if [ ! -x "$tool/bin/uv" ] || [ "$("$tool/bin/uv" --version | cut -d' ' -f2)" != "$UV_VERSION" ]; then
  "$PY" -m venv "$tool"
  "$tool/bin/python" -m pip install -q --disable-pip-version-check "uv==$UV_VERSION"
fi
wheels=${TORCH_WHEELS:-/opt/wheels}
[ -d "$wheels" ] || { echo "lock: $wheels: no such folder; set TORCH_WHEELS to a folder holding torch-2.13.0+cpu" >&2; exit 2; }
compile=("$tool/bin/uv" pip compile -q --generate-hashes --find-links "$wheels" --python-version 3.11
         --python-platform x86_64-manylinux_2_28 --custom-compile-command "scripts/lock.sh")
"${compile[@]}" pyproject.toml --extra dev requirements/runtime.in requirements/dev.in -c constraints.txt \
  -o requirements/dev.txt
"${compile[@]}" pyproject.toml requirements/runtime.in -c constraints.txt -c requirements/dev.txt \
  -o requirements/runtime.txt
# lerobot's training venv (.venv-lerobot): its own pins, so neither constraints.txt nor the dev lock.
"${compile[@]}" pyproject.toml requirements/lerobot.in -o requirements/lerobot.txt
"${compile[@]}" --no-deps requirements/nodeps.in -o requirements/nodeps.txt
"${compile[@]}" --no-deps requirements/tokenizers1.in -o requirements/tokenizers1.txt
"${compile[@]}" --no-deps requirements/llama-cpp.in -o requirements/llama-cpp.txt
# The locks name the wheel's folder in their comments only; nothing of this machine goes in.
sed -i "s#$wheels#\$TORCH_WHEELS#g" requirements/*.txt
echo "lock: $(grep -c '^[a-z0-9]' requirements/runtime.txt) runtime, $(grep -c '^[a-z0-9]' requirements/dev.txt) dev," \
  "$(grep -c '^[a-z0-9]' requirements/lerobot.txt) lerobot, $(grep -c '^[a-z0-9]' requirements/nodeps.txt) --no-deps packages"
