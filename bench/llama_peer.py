"""llama.cpp beside ours, in one run: the same base GGUF, the shipped adapter exported as a LoRA
GGUF (`inteliplan export ADAPTER --gguf`), and each round's grammar as GBNF (runtime/contract/gbnf.py).

    .venv/bin/python bench/llama_peer.py [--prompts 20] [--dev 40] [--new-tokens 32]

The prompts are planner queries: the first rounds of the hsr and kitchen eval splits (as
bench/llm.py takes them) and the queries that the dev file's tasks make
(examples/saycan_families_dev.jsonl on the symbolic kitchen, as `inteliplan eval` runs them).
Prints:
- interop: llama.cpp's greedy replies beside ours, unconstrained, and under the round's GBNF beside
  our constrained greedy reply (the search off) and our shipped constrained reply, with why each
  differing reply differs;
- speed: prefill and decode tokens/s (ours int4 with the adapter beside the packed weights;
  llama.cpp's Q4_1 base with the LoRA GGUF, and the base alone), and the planner query, prompt in and reply out, as
  p50 / p99 / max for ours (constrained as shipped, and unconstrained) and llama.cpp (with the
  grammar, and without), with the ratios. Both reuse the shared start of the prompt across
  queries (our prefix cache; llama.cpp's KV cache keeps the longest matching prefix).
Needs llama-cpp-python (`scripts/setup.sh --dev` builds it; docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.inputs import dataset, exit_code  # noqa: E402

DEV = ROOT / "examples" / "saycan_families_dev.jsonl"
REPLY_TOKENS = 160  # PlannerConfig.max_new_tokens


# --- llama.cpp -------------------------------------------------------------------------------
def load_llama(base: Path, lora: Path | None, threads: int):
    """`Llama` on the base GGUF, with a LoRA GGUF applied, greedy, on `threads` cores."""
    import llama_cpp
    import llama_cpp.llama_cpp as low
    import torch

    default = low.llama_model_default_params

    def params():
        p = default()
        # On a CPU with AMX, llama.cpp's extra buffer types (its AMX path) segfault on the first
        # decode on these VMs; the plain CPU path runs instead (../shared/reference/environment.md).
        if torch.cpu._is_amx_tile_supported():  # as quant.DENSE_ROWS asks
            p.use_extra_bufts = False
        return p

    low.llama_model_default_params = params  # Llama() has no argument for it
    try:
        return llama_cpp.Llama(str(base), lora_path=str(lora) if lora else None, n_ctx=2048, n_threads=threads,
                               n_threads_batch=threads, verbose=False)
    finally:
        low.llama_model_default_params = default


def llama_reply(llm, ids: list[int], gbnf: str | None) -> tuple[str, float]:
    """One planner query as a llama.cpp user runs it: the grammar read, then greedy to the end
    token. The text and the seconds, the grammar's parse included (ours counts its rules too)."""
    import llama_cpp

    t = time.perf_counter()
    grammar = llama_cpp.LlamaGrammar.from_string(gbnf, verbose=False) if gbnf else None
    out = llm.create_completion(ids, max_tokens=REPLY_TOKENS, temperature=0.0, grammar=grammar)
    return out["choices"][0]["text"], time.perf_counter() - t


def time_llama(llm, prompts: list[list[int]], new: int) -> tuple[float, float]:
    """Prefill and decode tokens/s: each prompt from an empty cache, then `new` greedy tokens."""
    pre_tok, pre_s, dec_tok, dec_s = 0, 0.0, 0, 0.0
    for ids in prompts:
        llm.reset()
        t = time.perf_counter()
        llm.eval(ids)
        pre_s, pre_tok = pre_s + time.perf_counter() - t, pre_tok + len(ids)
        t = time.perf_counter()
        for _ in range(new):
            llm.eval([int(llm.sample(temp=0.0))])
        dec_s, dec_tok = dec_s + time.perf_counter() - t, dec_tok + new
    return pre_tok / pre_s, dec_tok / dec_s


# --- the prompts -----------------------------------------------------------------------------
def dev_inputs(planner, n: int) -> list:
    """The inputs of the planner queries that the dev file's first `n` tasks make."""
    from inteliplan.evaluation.scoring import score_task
    from inteliplan.evaluation.tasks import load_tasks

    seen, query = [], planner.query

    def recorded(inputs, constrained=None, on_text=None):
        seen.append(inputs)
        return query(inputs, constrained, on_text)

    planner.query = recorded
    try:
        for task in load_tasks(DEV, planner.template)[:n]:
            score_task(planner, task, "symbolic")
    finally:
        planner.query = query
    return seen


@dataclasses.dataclass
class Query:
    name: str  # the split or the dev file
    planner: object  # ours, with this query's template
    inputs: object
    ids: list[int]
    gbnf: str


def queries(args) -> list[Query]:
    from bench.llm import real_inputs
    from inteliplan.runtime.contract.gbnf import round_gbnf
    from inteliplan.runtime.contract.round import RoundRules
    from inteliplan.runtime.planner import Planner, PlannerConfig
    from inteliplan.runtime.template import load_template

    # The search without its time budget: the same work on any machine (as bench/llm.py).
    hsr = Planner.load(load_template("hsr"), cfg=PlannerConfig(search_seconds=None))
    kitchen = dataclasses.replace(hsr, template=load_template("kitchen"), _prefix=None)
    rows = []
    for planner in (hsr, kitchen):
        data = dataset(Path("out/data") / planner.template.name, "bench/llama_peer.py")
        rows += [(f"{planner.template.name} splits", planner, i) for i in real_inputs(data, args.prompts)]
    rows += [("dev file", kitchen, i) for i in dev_inputs(kitchen, args.dev)]
    return [Query(name, p, i, p.prompt_ids(i), round_gbnf(RoundRules.for_round(i, p.template)).text())
            for name, p, i in rows]


# --- the run ---------------------------------------------------------------------------------
def ours(q: Query, constrained: bool, **change) -> tuple[str, float]:
    """Our planner query, with `change` made to its config for this query."""
    planner = q.planner
    shipped = planner.cfg
    planner.cfg = dataclasses.replace(shipped, **change)
    planner.prefix()  # built once per template, outside the timing (as at start-up)
    try:
        r = planner.query(q.inputs, constrained=constrained)
    finally:
        planner.cfg = shipped
    return r.text, r.timings["planner_s"]


def our_rules_allow(q: Query, text: str) -> bool:
    """Whether our constrained decoder could write `text` (its preconditions and progress rules)."""
    from inteliplan.runtime.contract.round import RoundRules
    from inteliplan.runtime.planner import round_constraint

    p = q.planner
    cons = round_constraint(p.lm.tokenizer, RoundRules.for_round(q.inputs, p.template, p.cfg.progress),
                            p.cfg.max_new_tokens)
    try:
        for token in p.lm.tokenizer.encode(text):
            cons.advance(token)
    except ValueError:
        return False
    return cons._may_end() or cons._must_end()


def why(q: Query, got: dict[str, str]) -> str:
    """Why llama.cpp's grammar reply differs from our shipped one."""
    if got["llama grammar"] == got["ours greedy"]:
        return "our search (greedy replies equal)"
    if not our_rules_allow(q, got["llama grammar"]):
        return "our rules cut llama.cpp's reply (progress, or an end the grammar cannot count)"
    if got["llama plain"] != got["ours plain"]:
        return "the numbers: the unconstrained replies differ too (quantization, the adapter's sum)"
    return "the numbers under the constraint (the unconstrained replies agree)"


def run(args) -> int:
    from inteliplan.evaluation.reports import percentiles
    from inteliplan.runtime.llm.loading import default_base_path
    from inteliplan.runtime.threads import usable_cores

    threads = usable_cores()
    qs = queries(args)
    with tempfile.TemporaryDirectory() as tmp:
        lora = Path(tmp) / "adapter.gguf"
        export_gguf(lora)
        llm = load_llama(default_base_path(), lora, threads)
        bare = load_llama(default_base_path(), None, threads)
        run_all(qs[:1], llm)  # warm-up: the first calls pay for lazy set-up
        got, secs = run_all(qs, llm)
        speed = throughput(qs, llm, bare, args.new_tokens)
    print(f"{len(qs)} planner queries ({', '.join(f'{n} {k}' for k, n in Counter(q.name for q in qs).items())}); "
          f"threads {threads}; replies of up to {REPLY_TOKENS} tokens")
    print("\ninterop (greedy replies equal):")
    pairs = [("llama plain", "ours plain"), ("llama grammar", "ours greedy"), ("llama grammar", "ours")]
    for a, b in pairs:
        same = sum(g[a] == g[b] for g in got)
        print(f"  {a} = {b}: {same} of {len(got)} ({100 * same / len(got):.0f}%)")
    reasons = Counter(why(q, g) for q, g in zip(qs, got, strict=True) if g["llama grammar"] != g["ours"])
    for reason, n in reasons.items():
        print(f"  llama grammar != ours: {n}: {reason}")
    for q, g in zip(qs, got, strict=True):
        if g["llama grammar"] != g["ours"]:
            print(f"    {q.name}, {q.inputs.user!r}: llama.cpp {g['llama grammar']!r}, ours {g['ours']!r}")
    print("\nplanner query, prompt in, reply out (s):")
    print(f"  {'system':34s} {'p50':>6s} {'p99':>6s} {'max':>6s}")
    table = {k: percentiles(v) for k, v in secs.items()}
    for name, q in table.items():
        print(f"  {name:34s} {q['p50']:6.2f} {q['p99']:6.2f} {q['max']:6.2f}")
    # Ours as shipped (greedy, then the search for a likelier reply) and ours greedy (what
    # llama.cpp does: greedy under the grammar), each against llama.cpp with the grammar.
    for mine, peer in (("ours", "llama grammar"), ("ours, 1 s search budget", "llama grammar"),
                       ("ours greedy", "llama grammar"), ("ours plain", "llama plain")):
        a, b = table[mine], table[peer]
        print(f"ratio {peer}/{mine}: p50 {b['p50'] / a['p50']:.2f}x, p99 {b['p99'] / a['p99']:.2f}x, "
              f"max {b['max'] / a['max']:.2f}x")
        same = [i for i, g in enumerate(got) if g[peer] == g[mine]]
        if same:
            a, b = (percentiles([secs[k][i] for i in same]) for k in (mine, peer))
            print(f"  on the {len(same)} queries where the replies are equal: p50 {b['p50'] / a['p50']:.2f}x, "
                  f"p99 {b['p99'] / a['p99']:.2f}x")
    print(f"\n{'system':34s} {'prefill tok/s':>14s} {'decode tok/s':>13s}")
    for name, (pre, dec) in speed.items():
        print(f"{name:34s} {pre:14.1f} {dec:13.1f}")
    a, b = speed["ours int4 + adapter"], speed["llama.cpp Q4_1 + LoRA GGUF"]
    print(f"ratio ours/llama.cpp (with the adapter): prefill {a[0] / b[0]:.2f}x, decode {a[1] / b[1]:.2f}x")
    return 0


def run_all(qs: list[Query], llm) -> tuple[list[dict[str, str]], dict[str, list[float]]]:
    """Each query under each system in turn, so that the machine's drift falls on all alike."""
    got, secs = [], {}
    for q in qs:
        # "ours": the search without its time budget (the same work on any machine); "ours, 1 s
        # search budget": as `inteliplan plan` runs it (PlannerConfig's default).
        row = {"ours": ours(q, True), "ours, 1 s search budget": ours(q, True, search_seconds=1.0),
               "ours greedy": ours(q, True, detours=0), "ours plain": ours(q, False),
               "llama grammar": llama_reply(llm, q.ids, q.gbnf), "llama plain": llama_reply(llm, q.ids, None)}
        got.append({k: text.strip() for k, (text, _) in row.items()})
        for k, (_, s) in row.items():
            secs.setdefault(k, []).append(s)
    return got, secs


def throughput(qs: list[Query], llm, bare, new: int) -> dict[str, tuple[float, float]]:
    from bench.llm import time_ours

    prompts = [q.ids for q in qs[:: max(1, len(qs) // 20)]]
    lm = qs[0].planner.lm
    return {"ours int4 + adapter": time_ours(lm, prompts, new),
            "llama.cpp Q4_1 + LoRA GGUF": time_llama(llm, prompts, new),
            "llama.cpp Q4_1, base alone": time_llama(bare, prompts, new)}


def export_gguf(path: Path) -> None:
    """The shipped adapter as a LoRA GGUF, by the command a user runs."""
    import subprocess

    from inteliplan.runtime.llm.adapter import default_adapter_dir

    subprocess.run([sys.executable, "-m", "inteliplan", "export", str(default_adapter_dir()), "--gguf", str(path)],
                   check=True, stdout=subprocess.DEVNULL)


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--prompts", type=int, default=20, help="first-round queries from each template's splits")
    p.add_argument("--dev", type=int, default=40, help="tasks of the dev file whose queries are taken")
    p.add_argument("--new-tokens", type=int, default=32, help="tokens per prompt for decode tokens/s")
    return p.parse_args()


def main() -> int:
    from inteliplan.runtime.threads import quiet_openmp

    quiet_openmp("passive")  # what `inteliplan` sets, before torch loads
    args = parse_args()
    try:
        import llama_cpp  # noqa: F401
    except ImportError:
        print("bench/llama_peer.py: llama-cpp-python is not installed; `scripts/setup.sh --dev` builds it",
              file=sys.stderr)
        return 2
    return run(args)


if __name__ == "__main__":
    raise SystemExit(exit_code(main, "bench/llama_peer.py"))
