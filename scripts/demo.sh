#!/usr/bin/env bash
# The main job on a fresh machine: set up, then generate both templates' datasets.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/inteliplan datagen --template hsr --out out/data/hsr
.venv/bin/inteliplan datagen --template kitchen --out out/data/kitchen
