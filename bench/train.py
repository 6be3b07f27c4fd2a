"""LoRA training speed: our trainer against peft + transformers, same base, data, hyperparameters
and seed, in one run.

    .venv/bin/python bench/train.py [--data out/data/hsr] [--steps 8] [--lora-layers 12]

Both see the same batches (our seeded order), LoRA r=16/alpha=32 on the same projections, AdamW
with the same learning rate, fp32. Prints tokens/s, the ratio, and each side's eval loss on the
same held-out samples after the same number of steps.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.inputs import dataset, exit_code  # noqa: E402
from runtime.llm.loading import _cache_dir, default_base_path, file_sha256  # noqa: E402
from train import data as D  # noqa: E402
from train.config import TrainConfig  # noqa: E402
from train.recipe import eval_loss, setup, step_batches, train_step  # noqa: E402


def ours(cfg: TrainConfig, steps: int):
    run, _, _ = setup(cfg)
    t0, tokens = time.perf_counter(), 0
    for _ in range(steps):
        tokens += sum(sum(len(e.ids) for e in b) for b in step_batches(run, run.step))  # the samples' own tokens
        train_step(run)
    return tokens / (time.perf_counter() - t0), eval_loss(run), run


def reference(cfg: TrainConfig, run, steps: int):
    from runtime.torchvision_ops import ensure_torchvision_ops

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
        batches = [D.collate(b, run.pad_id) for b in step_batches(run, step)]
        n_sup = sum(int((b.labels != D.IGNORE).sum()) for b in batches)
        opt.zero_grad()
        for b in batches:
            logits = model(b.ids).logits  # the full LM head: how peft + transformers usually run
            loss = F.cross_entropy(logits.flatten(0, 1).float(), b.labels.flatten(), reduction="sum")
            (loss / n_sup).backward()
            tokens += b.sample_tokens
        torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
        for g in opt.param_groups:
            from train.recipe import lr_at
            g["lr"] = lr_at(cfg, step, run.total_steps)
        opt.step()
    rate = tokens / (time.perf_counter() - t0)
    model.eval()
    total, count = 0.0, 0
    with torch.no_grad():
        for i in range(0, len(run.eval), cfg.batch_size):
            b = D.collate(run.eval[i:i + cfg.batch_size], run.pad_id)
            ids, labels = b.ids, b.labels
            logits = model(ids).logits
            total += float(F.cross_entropy(logits.flatten(0, 1).float(), labels.flatten(), reduction="sum"))
            count += int((labels != D.IGNORE).sum())
    return rate, total / count


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--data", default="out/data/hsr")
    p.add_argument("--steps", type=int, default=8)
    p.add_argument("--lora-layers", type=int, default=12)
    args = p.parse_args()
    data = str(dataset(args.data, "bench/train.py"))
    cfg = TrainConfig(data=[data], out="/tmp/bench_train", lora_layers=args.lora_layers or None,
                      max_steps=args.steps, eval_fraction=0.05, base_dtype="fp32")  # as the peer
    rate_ours, loss_ours, run = ours(cfg, args.steps)
    # peft has no frozen-bottom cache; compare on equal footing with the same LoRA layers
    rate_ref, loss_ref = reference(cfg, run, args.steps)
    print(f"steps {args.steps}, batch {cfg.batch_size}, LoRA r={cfg.rank} on layers "
          f"{'all' if not cfg.lora_layers else f'top {cfg.lora_layers}'}")
    print(f"{'system':22s} {'tokens/s':>9s} {'eval loss':>10s}")
    print(f"{'ours':22s} {rate_ours:9.1f} {loss_ours:10.4f}")
    print(f"{'peft + transformers':22s} {rate_ref:9.1f} {loss_ref:10.4f}")
    print(f"ratio ours/peft: {rate_ours / rate_ref:.2f}x tokens/s; eval loss differs by "
          f"{100 * abs(loss_ours - loss_ref) / loss_ref:.1f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main, "bench/train.py"))
