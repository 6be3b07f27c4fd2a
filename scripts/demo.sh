#!/usr/bin/env bash
# The main job on a fresh machine: set up, then a `plan` episode with one failure and one recovery
# (the real SmolLM2, the shipped adapter, constrained decoding).
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}  # headless rendering
bash scripts/setup.sh
.venv/bin/inteliplan plan "bring me an orange" --guidance "it's in the cupboard" "$@"
