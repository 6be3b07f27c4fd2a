"""The one LoRA fine-tuning recipe: `inteliplan train` and `torchrun -m train.recipe`.

Deterministic with a seed: batch order, LoRA init and dropout all come from seeded generators,
and a checkpoint holds everything needed to continue exactly (`--resume`). With torchrun, each
rank takes a slice of every global batch and the gradients are summed across ranks, so N
processes compute the same update as one process with the same global batch.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import torch
import torch.distributed as dist
import torch.nn.functional as F
from tqdm import tqdm

from inteliplan.runtime.errors import ConfigError
from inteliplan.runtime.llm.loading import load_model
from inteliplan.runtime.llm.lora import (
    PEFT_PREFIX,
    inject_lora,
    load_lora_state_dict,
    lora_state_dict,
    mark_only_lora_trainable,
)
from inteliplan.train import data as D
from inteliplan.train.config import TrainConfig, defining, resolve_dtype
from inteliplan.train.export import CHECKPOINT, write_adapter


@dataclass
class World:
    rank: int = 0
    size: int = 1

    @staticmethod
    def init() -> World:
        size = int(os.environ.get("WORLD_SIZE", "1"))
        if size > 1 and not dist.is_initialized():
            dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
        return World(int(os.environ.get("RANK", "0")), size)

    def all_sum(self, t: torch.Tensor) -> torch.Tensor:
        if self.size > 1:
            dist.all_reduce(t, op=dist.ReduceOp.SUM)
        return t


@dataclass
class Run:
    """Everything a step needs, and the state a checkpoint saves."""

    cfg: TrainConfig
    world: World
    model: torch.nn.Module
    params: list
    opt: torch.optim.Optimizer
    train: list[D.Example]
    eval: list[D.Example]
    pad_id: int
    total_steps: int
    first: int = 0  # first layer with LoRA; layers below it are frozen and cached
    steps_per_epoch: int = 1
    step: int = 0
    metrics: list[dict] = field(default_factory=list)
    init: dict | None = None  # the adapter it started from (`--init`), as the manifest records it


# --- data ---------------------------------------------------------------------------------------
def load_examples(cfg: TrainConfig, tok) -> tuple[list[D.Example], list[D.Example], list[dict]]:
    examples, datasets = [], []
    for k, f in enumerate(D.dataset_files(cfg.data)):
        examples += D.encode(D.read_jsonl(f), tok, cfg.max_len, str(f), group=k)
        manifest = f.parent / "manifest.json"
        digest = hashlib.sha256((manifest if manifest.is_file() else f).read_bytes()).hexdigest()
        # the bytes trained on: a template edit that leaves them as they were (a cue only the reader
        # reads) changes the manifest's template hash, not what the adapter is valid for
        datasets.append({"path": str(f.parent if manifest.is_file() else f), "manifest_sha256": digest,
                         "train_sha256": hashlib.sha256(f.read_bytes()).hexdigest()})
    order = torch.randperm(len(examples), generator=torch.Generator().manual_seed(cfg.seed)).tolist()
    n_eval = round(len(examples) * cfg.eval_fraction)
    held = set(order[:n_eval])
    train = [e for i, e in enumerate(examples) if i not in held]
    return train, [examples[i] for i in sorted(held)], datasets


def epoch_batches(cfg: TrainConfig, examples: list[D.Example], world: int, epoch: int) -> list[list[int]]:
    """The epoch's global batches: a seeded shuffle, cut within each dataset so that a batch shares
    one system prompt (packing then computes it once, not once per template), in seeded order."""
    gen = torch.Generator().manual_seed(cfg.seed * 1000 + epoch)
    perm = torch.randperm(len(examples), generator=gen).tolist()
    per_step = cfg.batch_size * cfg.grad_accum * world
    batches = []
    for group in sorted({e.group for e in examples}):
        rows = [i for i in perm if examples[i].group == group]
        batches += [rows[k:k + per_step] for k in range(0, len(rows), per_step)]
    return [batches[i] for i in torch.randperm(len(batches), generator=gen).tolist()]


def steps_per_epoch(cfg: TrainConfig, examples: list[D.Example], world: int) -> int:
    return len(epoch_batches(cfg, examples, world, 0))


def step_batches(run: Run, step: int) -> list[list[D.Example]]:
    """This rank's micro-batches for optimizer step `step`."""
    cfg, w = run.cfg, run.world
    epoch, k = divmod(step, run.steps_per_epoch)
    rows = epoch_batches(cfg, run.train, w.size, epoch)[k]
    micro = cfg.batch_size * w.size
    batches = [rows[i:i + micro][w.rank::w.size] for i in range(0, len(rows), micro)]
    return [[run.train[j] for j in b] for b in batches if b]


# --- the step -----------------------------------------------------------------------------------
def lr_at(cfg: TrainConfig, step: int, total: int) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    progress = (step - cfg.warmup_steps) / max(1, total - cfg.warmup_steps)
    cosine = 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))
    return cfg.lr * (cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * cosine)


def loss_sum(model, batches: list[D.Batch], first: int = 0) -> tuple[torch.Tensor, int]:
    """Summed cross-entropy over supervised positions; the LM head runs only there."""
    hidden, labels = [], []
    for b in batches:
        x, start = (model.model.embed(b.ids), 0) if b.bottoms is None else (b.bottoms, first)
        hidden.append(model.run_layers(x, start, model.cfg.n_layers, packing=b.packing).flatten(0, 1))
        labels.append(b.labels.flatten())
    h, y = torch.cat(hidden), torch.cat(labels)
    mask = y != D.IGNORE
    logits = model.lm_head(model.model.norm(h[mask])).float()
    return F.cross_entropy(logits, y[mask], reduction="sum"), int(mask.sum())


def make_batch(run: Run, examples: list[D.Example]) -> list[D.Batch]:
    return D.pack(examples) if run.cfg.packing else [D.pad(examples, run.pad_id)]


def supervised(batches: list[D.Batch]) -> int:
    return sum(b.supervised for b in batches)


class Clock:
    """Seconds per phase of a step, summed (bench/train.py reads it); `NO_CLOCK` keeps none."""

    def __init__(self):
        self.seconds: dict[str, float] = {}

    @contextmanager
    def __call__(self, phase: str):
        t = time.perf_counter()
        yield
        self.seconds[phase] = self.seconds.get(phase, 0.0) + time.perf_counter() - t


class _NoClock(Clock):
    @contextmanager
    def __call__(self, phase: str):
        yield


NO_CLOCK = _NoClock()


def train_step(run: Run, clock: Clock = NO_CLOCK) -> dict:
    t0 = time.perf_counter()
    with clock("data"):
        batches = [make_batch(run, b) for b in step_batches(run, run.step)]
        n_tokens = run.world.all_sum(torch.tensor(float(sum(supervised(b) for b in batches))))
    lr = lr_at(run.cfg, run.step, run.total_steps)
    for g in run.opt.param_groups:
        g["lr"] = lr
    run.opt.zero_grad(set_to_none=True)
    total = torch.zeros(())
    seen = 0
    for b in batches:
        with clock("forward"):
            loss, _ = loss_sum(run.model, b, run.first)
        with clock("backward"):
            (loss / n_tokens).backward()
        total += loss.detach()
        seen += sum(s.sample_tokens for s in b)
    with clock("optimizer"):
        for p in run.params:
            if p.grad is None:
                p.grad = torch.zeros_like(p)
            run.world.all_sum(p.grad)
        torch.nn.utils.clip_grad_norm_(run.params, run.cfg.max_grad_norm)
        run.opt.step()
    run.step += 1
    dt = time.perf_counter() - t0
    mean = float(run.world.all_sum(total) / n_tokens)
    return {"step": run.step, "loss": mean, "lr": lr, "tokens_per_s": seen * run.world.size / dt}


@torch.no_grad()
def eval_loss(run: Run) -> float | None:
    if not run.eval:
        return None
    run.model.eval()
    total, n = 0.0, 0
    for i in range(0, len(run.eval), run.cfg.batch_size):
        loss, k = loss_sum(run.model, make_batch(run, run.eval[i:i + run.cfg.batch_size]), run.first)
        total, n = total + float(loss), n + k
    run.model.train()
    return total / n


# --- checkpoints ----------------------------------------------------------------------------
def save_checkpoint(run: Run) -> None:
    if run.world.rank != 0:
        return
    out = Path(run.cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    state = {"step": run.step, "lora": lora_state_dict(run.model), "optim": run.opt.state_dict(),
             "rng": torch.get_rng_state(), "metrics": json.dumps(run.metrics),
             "config": json.dumps(defining(run.cfg), sort_keys=True)}
    tmp = out / f".{CHECKPOINT}.tmp"
    torch.save(state, tmp)
    os.replace(tmp, out / CHECKPOINT)  # atomic: a crash leaves the previous checkpoint whole


def load_checkpoint(run: Run) -> None:
    path = Path(run.cfg.out) / CHECKPOINT
    if not path.is_file():
        raise ConfigError(f"--resume: no checkpoint at {path}")
    state = torch.load(path, weights_only=True)
    if state["config"] != json.dumps(defining(run.cfg), sort_keys=True):
        raise ConfigError(f"--resume: {path} was written with a different config")
    load_lora_state_dict(run.model, state["lora"])
    run.opt.load_state_dict(state["optim"])
    torch.set_rng_state(state["rng"])
    run.step, run.metrics = state["step"], json.loads(state["metrics"])


# --- the recipe -----------------------------------------------------------------------------
def setup(cfg: TrainConfig):
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    world = World.init()
    dtype = resolve_dtype(cfg.base_dtype)
    cfg.base_dtype = {torch.float32: "fp32", torch.bfloat16: "bf16"}[dtype]  # the manifest records what ran
    lm = load_model(cfg.base, dtype=dtype)
    train, held, datasets = load_examples(cfg, lm.tokenizer)
    n = lm.model.cfg.n_layers
    first = max(0, n - cfg.lora_layers) if cfg.lora_layers else 0
    torch.manual_seed(cfg.seed)
    inject_lora(lm.model, cfg.rank, cfg.alpha, cfg.dropout, tuple(cfg.targets), tuple(range(first, n)))
    # before the cache: an --init that does not fit fails in seconds, not after minutes of caching
    init = warm_start(lm, cfg.init, cfg.alpha) if cfg.init else None
    if first:  # layers 0..first-1 hold no LoRA, so caching them after the injection changes nothing
        train, held = cache_bottom(lm.model, train, first), cache_bottom(lm.model, held, first)
    params = mark_only_lora_trainable(lm.model)
    # fused: one kernel over all LoRA tensors, not a dozen small ops for each of 168
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True)
    spe = steps_per_epoch(cfg, train, world.size)
    total = min(cfg.epochs * spe, cfg.max_steps) if cfg.max_steps else cfg.epochs * spe
    run = Run(cfg, world, lm.model.train(), params, opt, train, held, lm.tokenizer.eos_ids[0], total, first, spe,
              init=init)
    return run, lm, datasets


def warm_start(lm, folder: str, alpha: float) -> dict:
    """Load an adapter's weights into the freshly injected LoRA modules (`--init`); returns what
    the manifest records of it. The adapter must fit this run's LoRA exactly: a rank, a target or
    a layer that differs is an error naming it, never a partial load."""
    from inteliplan.runtime.llm.adapter import ADAPTER_WEIGHTS, read_adapter

    adapter = read_adapter(folder, lm)  # refuses another base or tokenizer
    expected = lora_state_dict(lm.model)
    for key in sorted(set(expected) | set(adapter.weights)):
        if key not in adapter.weights or key not in expected:
            where = "this run's LoRA" if key not in expected else f"{folder}"
            raise ConfigError(f"--init {folder}: {key.removeprefix(PEFT_PREFIX)} is not in {where}; "
                              f"give the --rank, --targets and --lora-layers it was trained with "
                              f"(its manifest's train_config)")
        if adapter.weights[key].shape != expected[key].shape:
            raise ConfigError(f"--init {folder}: {key} has shape {tuple(adapter.weights[key].shape)}, this run's "
                              f"{tuple(expected[key].shape)}; give --rank {adapter.rank}")
    if adapter.alpha != alpha:
        raise ConfigError(f"--init {folder}: trained with alpha {adapter.alpha:g}; give --alpha {adapter.alpha:g}")
    load_lora_state_dict(lm.model, adapter.weights)
    return {"path": str(folder), "adapter_model_sha256": adapter.manifest["files"][ADAPTER_WEIGHTS]}


@torch.no_grad()
def cache_bottom(model, examples: list[D.Example], first: int, batch: int = 32) -> list[D.Example]:
    """Run the frozen bottom layers once per sample; training then starts at layer `first`. A
    chunk of samples of similar length is one packed row (its system prompt computed once)."""
    out: list[D.Example | None] = [None] * len(examples)
    order = sorted(range(len(examples)), key=lambda i: (examples[i].group, len(examples[i].ids)))
    for k in tqdm(range(0, len(order), batch), desc=f"cache layers 0-{first - 1}", unit="batch"):
        chunk = order[k:k + batch]
        rows = [examples[i] for i in chunk]
        where = {id(e): i for e, i in zip(rows, chunk, strict=True)}
        for b in D.pack(rows):
            h = model.run_layers(model.model.embed(b.ids), 0, first, packing=b.packing)
            for e, bottom in zip(b.members, b.per_sample(h), strict=True):
                out[where[id(e)]] = D.Example(e.ids, e.n_prompt, e.group, bottom)  # cat copies
    return out


def train(cfg: TrainConfig) -> Path | None:
    """Returns the adapter folder, or None when stopped early (a checkpoint was saved)."""
    run, lm, datasets = setup(cfg)
    if cfg.resume:
        load_checkpoint(run)
    started = time.perf_counter()
    bar = tqdm(total=run.total_steps, initial=run.step, desc="train", unit="step",
               disable=run.world.rank != 0)
    previous = signal.getsignal(signal.SIGINT)
    try:
        while run.step < run.total_steps:
            row = train_step(run)
            if run.step % cfg.eval_every == 0 or run.step == run.total_steps:
                row["eval_loss"] = eval_loss(run)
            run.metrics.append(row)
            bar.set_postfix(loss=f"{row['loss']:.4f}", lr=f"{row['lr']:.1e}",
                            tok_s=f"{row['tokens_per_s']:.0f}")
            bar.update(1)
            if run.step % cfg.save_every == 0:
                save_checkpoint(run)
            if cfg.stop_after and run.step >= cfg.stop_after and run.step < run.total_steps:
                save_checkpoint(run)
                return None
    except KeyboardInterrupt:
        save_checkpoint(run)
        print(f"\ninterrupted at step {run.step}; continue with --resume", file=sys.stderr)
        return None
    finally:
        bar.close()
        signal.signal(signal.SIGINT, previous)
    wall = time.perf_counter() - started
    if run.world.rank == 0:
        save_checkpoint(run)
        return write_adapter(run, lm, datasets, wall)
    return Path(cfg.out)


def main(argv: list[str] | None = None) -> int:
    """Entry for `torchrun --nproc_per_node=N -m train.recipe --data ... --out ...`."""
    import argparse

    from inteliplan.train.config import add_arguments, from_args

    p = argparse.ArgumentParser(prog="inteliplan.train.recipe")
    add_arguments(p)
    train(from_args(p.parse_args(argv)))
    if dist.is_initialized():
        dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
