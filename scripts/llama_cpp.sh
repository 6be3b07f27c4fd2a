#!/usr/bin/env bash
# Install llama-cpp-python into .venv: the speed peer of bench/llama_peer.py and the runtime of the
# exported adapter's interop test. Run by `scripts/setup.sh --dev`; usage: scripts/llama_cpp.sh
# The package is a source distribution only (pinned with its sha256 in requirements/llama-cpp.txt).
# It is compiled for this machine's CPU (GGML_NATIVE) with the system's cmake and compiler, without
# build isolation, on the build tools the dev lock names (scikit-build-core), so nothing unlocked is
# fetched. The wheel is kept in a cache folder, keyed by the lock, the build flags and the CPU's
# flags: the build happens once per machine kind (docs/benchmarks.md has its time), and a second
# setup installs the cached wheel in seconds. The folder is under pip's cache by default, since
# that is the cache a CI runner keeps; INTELIPLAN_WHEELS moves it.
set -euo pipefail
cd "$(dirname "$0")/.."
lock=requirements/llama-cpp.txt
# Only the library the binding loads: no llava, tools, examples, tests or server; no network.
flags="-DGGML_NATIVE=ON -DLLAVA_BUILD=OFF -DLLAMA_BUILD_TESTS=OFF -DLLAMA_BUILD_EXAMPLES=OFF \
-DLLAMA_BUILD_TOOLS=OFF -DLLAMA_BUILD_SERVER=OFF -DLLAMA_CURL=OFF"
pip_cache=$(.venv/bin/python -m pip cache dir 2>/dev/null || echo "$HOME/.cache/pip")
cache=${INTELIPLAN_WHEELS:-$pip_cache/inteliplan-wheels}
cpu=$(grep -m1 '^flags' /proc/cpuinfo | tr ' ' '\n' | sort | tr '\n' ' ')
key=$(printf '%s\n' "$(cat "$lock")" "$flags" "$cpu" | sha256sum | cut -c1-16)
dir="$cache/llama-cpp-python-$key"
wheel() { ls "$dir"/llama_cpp_python-*.whl 2>/dev/null | head -1; }
if [ -z "$(wheel)" ]; then
  mkdir -p "$cache"
  tmp=$(mktemp -d "$cache/.building-XXXXXX")
  trap 'rm -rf "$tmp"' EXIT
  echo "setup: compiling llama-cpp-python for this CPU, once (5 minutes on 2 idle cores, 15 beside other work)" >&2
  start=$SECONDS
  CMAKE_ARGS="$flags" CMAKE_BUILD_PARALLEL_LEVEL=$(nproc) .venv/bin/python -m pip wheel -q \
    --disable-pip-version-check --no-deps --no-build-isolation --require-hashes -r "$lock" -w "$tmp" \
    >"$tmp/build.log" 2>&1 || { tail -40 "$tmp/build.log" >&2; echo "setup: the llama-cpp-python build failed" >&2; exit 1; }
  echo "setup: llama-cpp-python compiled in $((SECONDS - start)) s" >&2
  rm -rf "$dir"
  mv "$tmp" "$dir"  # whole or not at all: a cut build leaves no wheel behind
  trap - EXIT
fi
.venv/bin/python -m pip install -q --disable-pip-version-check --no-deps "$(wheel)"
