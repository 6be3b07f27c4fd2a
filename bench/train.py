"""Where a training step's time goes, and our trainer against peft + transformers, in one run.

    .venv/bin/python bench/train.py [--data out/data/hsr out/data/kitchen] [--steps 8]

1. This machine's matmul peak: fp32 and bf16 GEMMs of the base's projection shapes (x @ W.T as
   the forward runs them, g @ W as the input gradient does), at a packed row's tokens and at 2048.
   Measured before and after the steps (a shared host's speed drifts); the higher counts.
2. The default recipe (fp32 base, as the peer): the seconds of a step by phase (data, forward,
   backward, optimizer) and, from the profiler, the projections' matmuls' FLOP/s as a fraction
   of that peak, beside the whole step's FLOP/s (all matmul FLOPs over the step's wall time).
3. peft + transformers on the same batches, base, LoRA (r=16/alpha=32 on the same projections of
   the same layers), AdamW and seed: tokens/s, the ratio, and each side's eval loss.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.inputs import dataset, exit_code  # noqa: E402
from inteliplan.runtime.llm.loading import _cache_dir, default_base_path, file_sha256  # noqa: E402
from inteliplan.train import data as D  # noqa: E402
from inteliplan.train.config import TrainConfig  # noqa: E402
from inteliplan.train.recipe import Clock, eval_loss, lr_at, make_batch, setup, step_batches, train_step  # noqa: E402

PHASES = ("data", "forward", "backward", "optimizer")
PROFILED = 3  # steps under the profiler


# --- 1. the machine's peak ------------------------------------------------------------------------
def projection_shapes(model) -> list[tuple[str, int, int]]:
    """(name, in, out) of each distinct projection of the base."""
    c = model.cfg
    q, kv = c.n_heads * c.head_dim, c.n_kv_heads * c.head_dim
    shapes = {"q_proj": (c.dim, q), "k/v_proj": (c.dim, kv), "o_proj": (q, c.dim),
              "gate/up_proj": (c.dim, c.ffn_dim), "down_proj": (c.ffn_dim, c.dim)}
    return [(name, k, n) for name, (k, n) in shapes.items()]


def gemm_rate(m: int, k: int, n: int, dtype: torch.dtype, backward: bool, seconds: float = 0.3) -> float:
    """Best GFLOP/s of [m, k] x W.T ([n, k]), or of the input gradient [m, n] x W, over a few runs."""
    w = torch.randn(n, k, dtype=dtype)
    x = torch.randn(m, n if backward else k, dtype=dtype)

    def once():
        return x @ w if backward else F.linear(x, w)

    once()
    best, end = float("inf"), time.perf_counter() + seconds
    while time.perf_counter() < end:
        t = time.perf_counter()
        once()
        best = min(best, time.perf_counter() - t)
    return 2 * m * k * n / best / 1e9


def gemm_table(model, rows: int) -> dict[str, dict[tuple[str, int], float]]:
    """dtype -> (projection, m) -> the better of its forward and input-gradient GFLOP/s."""
    out = {}
    for name, dtype in (("fp32", torch.float32), ("bf16", torch.bfloat16)):
        out[name] = {(p, m): max(gemm_rate(m, k, n, dtype, bw) for bw in (False, True))
                     for p, k, n in projection_shapes(model) for m in (rows, 2048)}
    return out


def print_gemms(tables: list[dict], rows: int) -> float:
    """Prints the fp32 and bf16 GEMM rates (before / after); returns the fp32 peak."""
    print(f"GEMM GFLOP/s on {torch.get_num_threads()} threads, before / after the steps "
          f"(m = {rows}, a packed row's median tokens, and 2048):")
    keys = list(tables[0]["fp32"])
    print(f"  {'projection':14s} {'m':>5s} {'fp32':>15s} {'bf16':>15s}")
    for p, m in keys:
        cells = ["/".join(f"{t[d][(p, m)]:.0f}" for t in tables) for d in ("fp32", "bf16")]
        print(f"  {p:14s} {m:5d} {cells[0]:>15s} {cells[1]:>15s}")
    peak = {d: max(v for t in tables for v in t[d].values()) for d in ("fp32", "bf16")}
    print(f"  peak: fp32 {peak['fp32']:.0f} GFLOP/s, bf16 {peak['bf16']:.0f} GFLOP/s")
    return peak["fp32"]


# --- 2. the recipe's steps ------------------------------------------------------------------------
def row_tokens(run, steps: int) -> int:
    """The median width of the packed rows of the next `steps` steps."""
    widths = [b.ids.shape[1] for s in range(run.step, run.step + steps)
              for micro in step_batches(run, s) for b in make_batch(run, micro)]
    return int(statistics.median(widths))


def ours(run, steps: int) -> dict:
    clock, tokens = Clock(), 0
    t0 = time.perf_counter()
    for _ in range(steps):
        tokens += sum(sum(len(e.ids) for e in b) for b in step_batches(run, run.step))  # the samples' own tokens
        train_step(run, clock)
    wall = time.perf_counter() - t0
    t = time.perf_counter()
    loss = eval_loss(run)
    return {"wall": wall, "rate": tokens / wall, "phases": clock.seconds, "eval_loss": loss,
            "eval_s": time.perf_counter() - t}


def is_projection(shapes, pairs: set[tuple[int, int]]) -> bool:
    """An aten::mm of activations by a projection weight: [m, a] x [a, b], (a, b) a projection's
    (in, out) or (out, in): the forward and the input gradient. LoRA's rank-16 factors are not."""
    return len(shapes) == 2 and len(shapes[1]) == 2 and tuple(shapes[1]) in pairs


def profile_steps(run, steps: int, head: tuple[int, int]) -> dict[str, tuple[float, float]]:
    """Matmul FLOPs and seconds over `steps` steps: the projections, the LM head, all."""
    from torch.profiler import ProfilerActivity, profile

    pairs = {pair for _, k, n in projection_shapes(run.model) for pair in ((k, n), (n, k))}
    with profile(activities=[ProfilerActivity.CPU], with_flops=True, record_shapes=True) as prof:
        for _ in range(steps):
            train_step(run)
    out = {"projections": [0.0, 0.0], "LM head": [0.0, 0.0], "all matmuls": [0.0, 0.0]}
    for e in prof.key_averages(group_by_input_shape=True):
        if e.key not in ("aten::mm", "aten::addmm", "aten::bmm"):
            continue
        kinds = ["all matmuls"]
        if is_projection(e.input_shapes, pairs):
            kinds.append("projections")
        elif len(e.input_shapes) == 2 and tuple(e.input_shapes[1]) in (head, head[::-1]):
            kinds.append("LM head")
        for kind in kinds:
            out[kind][0] += e.flops
            out[kind][1] += e.self_cpu_time_total / 1e6
    return {k: (f, s) for k, (f, s) in out.items()}


def print_recipe(cfg: TrainConfig, run, result: dict, matmuls: dict, peak: float, steps: int) -> None:
    n = len(run.train) + len(run.eval)
    print(f"\nrecipe: batch {cfg.batch_size}, LoRA r={cfg.rank} on the top {cfg.lora_layers} layers, "
          f"fp32 base; setup {result['setup_s']:.0f} s for {n} samples (load, encode, cache the frozen layers)")
    print(f"one held-out eval ({len(run.eval)} samples): {result['eval_s']:.1f} s, every "
          f"{cfg.eval_every} steps")
    step = result["wall"] / steps
    print(f"step {step:.2f} s ({result['rate']:.0f} sample tokens/s), by phase:")
    for phase in PHASES:
        s = result["phases"].get(phase, 0.0) / steps
        print(f"  {phase:10s} {s:6.3f} s  {100 * s / step:5.1f}%")
    flops_step = matmuls["all matmuls"][0] / PROFILED
    print(f"matmuls under the profiler ({PROFILED} steps), GFLOP a step, GFLOP/s in them, of the "
          f"{peak:.0f} GFLOP/s fp32 peak:")
    for kind, (f, s) in matmuls.items():
        rate = f / s / 1e9 if s else 0.0
        print(f"  {kind:12s} {f / PROFILED / 1e9:7.1f} {rate:7.1f} {100 * rate / peak:5.1f}%")
    whole = flops_step / step / 1e9
    print(f"the whole step: {whole:.1f} GFLOP/s of matmuls over its wall time, {100 * whole / peak:.1f}% of peak")


# --- 3. the peer ----------------------------------------------------------------------------------
def reference(cfg: TrainConfig, run, steps: int):
    from inteliplan.runtime.torchvision_ops import ensure_torchvision_ops

    ensure_torchvision_ops()  # transformers (and so peft) imports torchvision: needs this beside a CPU torch
    import peft
    import transformers

    hf_dir = _cache_dir() / f"gguf-{file_sha256(default_base_path())[:32]}"
    model = transformers.AutoModelForCausalLM.from_pretrained(hf_dir, dtype=torch.float32)
    n = model.config.num_hidden_layers
    layers = list(range(n - cfg.lora_layers, n)) if cfg.lora_layers else None
    lcfg = peft.LoraConfig(r=cfg.rank, lora_alpha=cfg.alpha, lora_dropout=0.0, target_modules=list(cfg.targets),
                           layers_to_transform=layers)
    torch.manual_seed(cfg.seed)
    model = peft.get_peft_model(model, lcfg).train()
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=cfg.lr)
    t0, tokens = time.perf_counter(), 0
    for step in range(steps):
        batches = [D.pad(b, run.pad_id) for b in step_batches(run, step)]
        n_sup = sum(b.supervised for b in batches)
        opt.zero_grad()
        for b in batches:
            logits = model(b.ids).logits  # the full LM head: how peft + transformers usually run
            loss = F.cross_entropy(logits.flatten(0, 1).float(), b.labels.flatten(), reduction="sum")
            (loss / n_sup).backward()
            tokens += b.sample_tokens
        torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
        for g in opt.param_groups:
            g["lr"] = lr_at(cfg, step, run.total_steps)
        opt.step()
    rate = tokens / (time.perf_counter() - t0)
    model.eval()
    total, count = 0.0, 0
    with torch.no_grad():
        for i in range(0, len(run.eval), cfg.batch_size):
            b = D.pad(run.eval[i:i + cfg.batch_size], run.pad_id)
            logits = model(b.ids).logits
            total += float(F.cross_entropy(logits.flatten(0, 1).float(), b.labels.flatten(), reduction="sum"))
            count += b.supervised
    return rate, total / count


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--data", nargs="+", default=["out/data/hsr", "out/data/kitchen"])
    p.add_argument("--steps", type=int, default=8)
    p.add_argument("--no-peer", action="store_true", help="skip peft + transformers")
    args = p.parse_args()
    data = [str(dataset(d, "bench/train.py")) for d in args.data]
    # the default recipe, fp32 as the peer (and as `auto` picks without native bf16)
    cfg = TrainConfig(data=data, out="/tmp/bench_train", max_steps=args.steps + PROFILED, base_dtype="fp32")
    t = time.perf_counter()
    run, _, _ = setup(cfg)
    setup_s = time.perf_counter() - t
    rows = row_tokens(run, args.steps)
    before = gemm_table(run.model, rows)
    result = ours(run, args.steps) | {"setup_s": setup_s}
    head = (run.model.cfg.dim, run.model.cfg.vocab_size)
    matmuls = profile_steps(run, PROFILED, head)
    after = gemm_table(run.model, rows)
    peak = print_gemms([before, after], rows)
    print_recipe(cfg, run, result, matmuls, peak, args.steps)
    if args.no_peer:
        return 0
    # peft has no frozen-bottom cache; compare on equal footing with the same LoRA layers
    rate_ref, loss_ref = reference(cfg, run, args.steps)
    print(f"\n{'system':22s} {'tokens/s':>9s} {'eval loss':>10s}  (after {args.steps} steps)")
    print(f"{'ours':22s} {result['rate']:9.1f} {result['eval_loss']:10.4f}")
    print(f"{'peft + transformers':22s} {rate_ref:9.1f} {loss_ref:10.4f}")
    print(f"ratio ours/peft: {result['rate'] / rate_ref:.2f}x tokens/s; eval loss differs by "
          f"{100 * abs(result['eval_loss'] - loss_ref) / loss_ref:.1f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main, "bench/train.py"))
