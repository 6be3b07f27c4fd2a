#!/usr/bin/env bash
# Set up with the dev extra (and .venv-lerobot, lerobot's training venv), then run the linter and the test suite; then the tokenizer tests and
# a planning episode again with tokenizers 1.x (what a plain `pip install -e .` resolves today,
# while the dev extra's transformers holds it below 1.0), in .venv-tokenizers1: a venv holding
# only requirements/tokenizers1.txt, laid over .venv's packages.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}  # headless rendering
bash scripts/setup.sh --dev
bash scripts/setup.sh --lerobot  # lerobot's own commands, for tests/runtime/sim/test_lerobot_chain.py
export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
.venv/bin/ruff check .
.venv/bin/python -m pytest -q "$@"

over=.venv-tokenizers1
purelib() { "$1/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])'; }
if [ ! -x "$over/bin/python" ] || ! cmp -s requirements/tokenizers1.txt "$over/lock.txt"; then
  rm -rf "$over"
  .venv/bin/python -m venv --without-pip "$over"
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-deps --require-hashes \
    --target "$(purelib "$over")" -r requirements/tokenizers1.txt
  # .venv's packages after the venv's own, with their .pth files (MuJoCo's and placo's paths)
  echo "import site; site.addsitedir('$(purelib .venv)')" > "$(purelib "$over")/zz_inteliplan_venv.pth"
  cp requirements/tokenizers1.txt "$over/lock.txt"
fi
echo "test: tokenizers $("$over/bin/python" -c 'import tokenizers; print(tokenizers.__version__)') in $over"
"$over/bin/python" -m pytest -q -p no:cacheprovider tests/runtime/llm/test_tokenizer.py \
  tests/runtime/llm/test_gemma3.py -k "not transformers"
"$over/bin/python" -m inteliplan plan "bring me an orange" --guidance "it's in the cupboard" --world symbolic
