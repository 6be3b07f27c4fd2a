"""LLM speed: our pure-torch stack against transformers, on the same weights and prompts, in one run.

    .venv/bin/python bench/llm.py [--data out/data/hsr] [--prompts 20] [--new-tokens 32]

Prints prefill and decode tokens/s for ours (fp32, and int4: the GGUF's 4-bit projections packed
for torch's CPU kernel; int4 also with the step graphs off) and for transformers (fp32), the
ratios, and the latency of real planner queries (prompts from the datagen evaluation splits) with
the shipped adapter: constrained and not, constrained without the adapter's drafts, and
constrained with the LM head over the whole vocabulary (the peer of computing only the allowed
rows). The queries run without the search's time budget, so each config does the same work.
llama-cpp-python is measured too when it is installed. With `--base NAME --adapter DIR`, only the
planner's LM head at the allowed rows against the full head, on that base.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.inputs import dataset, exit_code  # noqa: E402
from inteliplan.evaluation.reports import percentiles  # noqa: E402
from inteliplan.runtime import contract as C  # noqa: E402
from inteliplan.runtime.llm import generate as G  # noqa: E402
from inteliplan.runtime.llm.generate import SamplingConfig, forward_chunk, generate  # noqa: E402
from inteliplan.runtime.llm.loading import _cache_dir, default_base_path, file_sha256, load_model  # noqa: E402
from inteliplan.runtime.llm.quant import pack_int4  # noqa: E402
from inteliplan.runtime.planner import Planner, PlannerConfig  # noqa: E402
from inteliplan.runtime.template import load_template  # noqa: E402


def real_inputs(data: Path, n: int) -> list[C.PromptInputs]:
    rows = []
    for f in sorted((data / "eval").glob("*/*.jsonl")):
        rows += [json.loads(x)["meta"]["inputs"] for x in f.read_text().splitlines()[:3]]
    step = max(1, len(rows) // n)
    return [C.PromptInputs.from_dict(r) for r in rows[::step][:n]]


def time_ours(lm, prompts: list[list[int]], new: int) -> tuple[float, float]:
    pre_tok, pre_s, dec_tok, dec_s = 0, 0.0, 0, 0.0
    for ids in prompts:
        lm.model.setup_caches(1, len(ids) + 1)
        t = time.perf_counter()
        forward_chunk(lm.model, ids, 0)
        pre_s += time.perf_counter() - t
        pre_tok += len(ids)
        lm.model.caches = None
        g = generate(lm.model, lm.tokenizer, ids, SamplingConfig(max_new_tokens=new))
        dec_tok, dec_s = dec_tok + g.sampled, dec_s + g.decode_s
    return pre_tok / pre_s, dec_tok / dec_s


@torch.inference_mode()
def time_hf(model, prompts: list[list[int]], new: int) -> tuple[float, float]:
    pre_tok, pre_s, dec_tok, dec_s = 0, 0.0, 0, 0.0
    for ids in prompts:
        x = torch.tensor([ids])
        t = time.perf_counter()
        model(x)
        prefill = time.perf_counter() - t
        pre_s, pre_tok = pre_s + prefill, pre_tok + len(ids)
        t = time.perf_counter()
        out = model.generate(x, max_new_tokens=new, min_new_tokens=new, do_sample=False)
        # generate's time includes one prefill; subtract it to compare decode alone
        dec_s += time.perf_counter() - t - prefill
        dec_tok += out.shape[1] - len(ids) - 1
    return pre_tok / pre_s, dec_tok / dec_s


def time_llama_cpp(path: Path, prompts: list[list[int]], new: int) -> tuple[float, float] | None:
    """llama.cpp on the base GGUF alone (bench/llama_peer.py compares it with the adapter)."""
    try:
        import llama_cpp  # noqa: F401
    except ImportError:
        return None
    from bench.llama_peer import load_llama, time_llama

    return time_llama(load_llama(path, None, torch.get_num_threads()), prompts, new)


def planner_latency(template, data: Path, n: int) -> dict:
    """Median and max planner query per configuration; int4 constrained (the default) also
    without the adapter's drafts, on the same loaded planner, and the replies compared."""
    out, inputs = {}, real_inputs(data, n)
    for weights in ("int4", "fp32"):
        planner = Planner.load(template, cfg=PlannerConfig(weights=weights))
        modes = [("constrained", True, True), ("unconstrained", False, True)]
        modes += [("constrained, no drafts", True, False), ("constrained, full head", True, True)] \
            if weights == "int4" else []
        replies = {}
        for name, constrained, drafts in modes:
            planner.cfg = dataclasses.replace(planner.cfg, drafts=drafts, search_seconds=None)  # the same work each
            run = full_head if name.endswith("full head") else (lambda f, *a: f(*a))
            results = run(queries, planner, inputs, constrained)
            times = [r.timings["planner_s"] for r in results]
            replies[name] = [r.text for r in results]
            out[f"{weights}, {name}"] = (statistics.median(times), max(times),
                                         sum(r.tokens["forwards"] for r in results))
        if weights == "int4":
            same = sum(a == b for a, b in zip(replies["constrained"], replies["constrained, no drafts"], strict=True))
            print(f"int4 constrained replies with and without drafts: {same} of {len(inputs)} identical")
            same = sum(a == b for a, b in zip(replies["constrained"], replies["constrained, full head"], strict=True))
            print(f"int4 constrained replies with the head at the allowed rows and in full: {same} of "
                  f"{len(inputs)} identical")
    return out


def queries(planner, inputs: list, constrained: bool) -> list:
    return [planner.query(i, constrained=constrained) for i in inputs]


def full_head(fn, *args):
    """Run with the LM head over the whole vocabulary, the allowed tokens then picked out of it:
    the peer of the shipped head, which computes only the allowed rows (generate.scored_candidates)."""
    shipped = G.scored_candidates

    @torch.inference_mode()
    def scored(model, hidden, constraint):
        ids = constraint.candidates() if constraint else None
        if ids is None:
            return None
        logits = model.lm_head(hidden).float()[constraint.scope(ids)]
        return ids, logits[: len(ids)], torch.logsumexp(logits, -1)

    G.scored_candidates = scored
    try:
        return fn(*args)
    finally:
        G.scored_candidates = shipped


def eager(fn, *args):
    """Run with the step graphs off (generate.GRAPH_ROWS = 0: every chunk runs eagerly)."""
    saved, G.GRAPH_ROWS = G.GRAPH_ROWS, 0
    try:
        return fn(*args)
    finally:
        G.GRAPH_ROWS = saved


def head_only(template, data: Path, n: int, base: str, adapter: str | None) -> int:
    """`--base`: the planner on that base (and its adapter), the LM head at the allowed rows
    against the full head, on the same queries (a 262k-token head is where it counts)."""
    planner = Planner.load(template, base, adapter or None, PlannerConfig())
    planner.cfg = dataclasses.replace(planner.cfg, search_seconds=None)  # the same work each
    inputs = real_inputs(data, n)
    queries(planner, inputs[:1], True)  # warm-up
    rows = {"allowed rows": queries(planner, inputs, True), "full head": full_head(queries, planner, inputs, True)}
    for name, results in rows.items():
        q = percentiles([r.timings["planner_s"] for r in results])
        print(f"planner query on {base} ({planner.cfg.weights}, {name}): p50 {q['p50']:.2f} s, p99 {q['p99']:.2f} s, "
              f"max {q['max']:.2f} s")
    same = sum(a.text == b.text for a, b in zip(*rows.values(), strict=True))
    a, b = ([r.timings["planner_s"] for r in v] for v in rows.values())
    print(f"ratio head at the allowed rows/full head: median {statistics.median(b) / statistics.median(a):.2f}x "
          f"faster, max {max(b) / max(a):.2f}x; {same} of {len(inputs)} replies identical")
    return 0


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser()
    p.add_argument("--data", type=Path, default=Path("out/data/hsr"))
    p.add_argument("--prompts", type=int, default=20)
    p.add_argument("--new-tokens", type=int, default=32)
    p.add_argument("--base", default=None, help="only the planner's LM-head comparison, on this base")
    p.add_argument("--adapter", default=None, help="with --base: its adapter folder")
    return p.parse_args()


def main() -> int:
    args = parse_args()
    args.data = dataset(args.data, "bench/llm.py")
    if args.base:
        template = load_template(json.loads((args.data / "manifest.json").read_text())["template"])
        return head_only(template, args.data, args.prompts, args.base, args.adapter)
    from inteliplan.runtime.torchvision_ops import ensure_torchvision_ops

    ensure_torchvision_ops()  # transformers imports torchvision, which needs this beside a CPU torch
    import transformers

    template = load_template(json.loads((args.data / "manifest.json").read_text())["template"])
    lm = load_model()
    inputs = real_inputs(args.data, args.prompts)
    prompts = [lm.tokenizer.encode(C.render_prompt(template, i, lm.tokenizer.chat_template)) for i in inputs]
    # transformers reads the same dequantized weights from the converted cache folder
    hf_dir = _cache_dir() / f"gguf-{file_sha256(default_base_path())[:32]}"
    hf = transformers.AutoModelForCausalLM.from_pretrained(hf_dir, dtype=torch.float32).eval()
    print(f"threads {torch.get_num_threads()}, {len(prompts)} prompts of median "
          f"{statistics.median(len(x) for x in prompts)} tokens, {args.new_tokens} new tokens, fp32")
    packed = load_model()
    pack_int4(packed.model)  # the GGUF's Q4_1 projections, packed for torch's int4 CPU kernel
    # One untimed pass each first: the first calls pay for lazy set-up (allocator, kernels),
    # which would otherwise land on whichever system is measured first.
    time_ours(lm, prompts[:1], 4), time_hf(hf, prompts[:1], 4), time_ours(packed, prompts[:1], 4)
    eager(time_ours, packed, prompts[:1], 4)
    rows = {"ours fp32": time_ours(lm, prompts, args.new_tokens),
            "transformers fp32": time_hf(hf, prompts, args.new_tokens),
            "ours int4": time_ours(packed, prompts, args.new_tokens),
            "ours int4 eager": eager(time_ours, packed, prompts, args.new_tokens)}
    cpp = time_llama_cpp(default_base_path(), prompts, args.new_tokens)
    if cpp:
        rows["llama.cpp (Q4_1)"] = cpp
    print(f"{'system':18s} {'prefill tok/s':>14s} {'decode tok/s':>13s}")
    for name, (pre, dec) in rows.items():
        print(f"{name:18s} {pre:14.1f} {dec:13.1f}")
    ref = rows["transformers fp32"]
    graph, plain = rows["ours int4"], rows["ours int4 eager"]
    print(f"ratio ours int4 step graphs/eager: decode {graph[1] / plain[1]:.2f}x")
    for name in ("ours fp32", "ours int4"):
        ours = rows[name]
        print(f"ratio {name}/transformers fp32: prefill {ours[0] / ref[0]:.2f}x, decode {ours[1] / ref[1]:.2f}x")
        if cpp:
            print(f"ratio {name}/llama.cpp: prefill {ours[0] / cpp[0]:.2f}x, decode {ours[1] / cpp[1]:.2f}x")
    if not cpp:
        print("llama.cpp: llama-cpp-python is not installed (scripts/setup.sh --dev builds it); not measured")
    latency = planner_latency(template, args.data, args.prompts)
    for mode, (median, worst, forwards) in latency.items():
        print(f"planner query ({mode}, shipped adapter): median {median:.2f} s, max {worst:.2f} s, "
              f"{forwards} decode forwards")
    drafts, plain = latency["int4, constrained"], latency["int4, constrained, no drafts"]
    print(f"ratio drafts/no drafts (int4 constrained): median latency {plain[0] / drafts[0]:.2f}x faster, "
          f"forwards {drafts[2] / plain[2]:.2f}x")
    full = latency["int4, constrained, full head"]
    print(f"ratio head at the allowed rows/full head (int4 constrained): median latency {full[0] / drafts[0]:.2f}x "
          f"faster, max {full[1] / drafts[1]:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main, "bench/llm.py"))
