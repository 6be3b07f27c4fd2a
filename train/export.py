"""Writing a self-describing adapter folder, and exporting it (merged HF checkpoint, llama.cpp GGUF)."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

from inteliplan.runtime.llm.adapter import (
    ADAPTER_CONFIG,
    ADAPTER_WEIGHTS,
    DRAFTS,
    FORMAT_VERSION,
    MANIFEST,
    read_adapter,
    tokenizer_identity,
)
from inteliplan.runtime.llm.drafts import build_drafts, drafts_json
from inteliplan.runtime.llm.loading import LoadedModel, hf_config_dict, permute_qk
from inteliplan.runtime.llm.lora import PEFT_PREFIX, lora_state_dict, merge_state_dict
from inteliplan.runtime.outputs import swap_in

# What an adapter folder holds beside the files its manifest lists (the runtime checks those):
# the peft config, the metrics, the loss plot and the checkpoint for --resume.
CHECKPOINT = "checkpoint.pt"
ADAPTER_EXTRAS = (ADAPTER_CONFIG, "metrics.jsonl", "loss.png", CHECKPOINT)


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _json(obj) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode()


def write_adapter(run, lm: LoadedModel, datasets: list[dict], wall_s: float) -> Path:
    target = Path(run.cfg.out)
    # Written whole into a folder beside, then swapped in: a Ctrl-C or a full disk mid-write
    # leaves the earlier adapter (and the checkpoint) as they were, never new weights under an
    # old manifest.
    target.parent.mkdir(parents=True, exist_ok=True)
    out = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        _write_adapter_files(run, lm, datasets, wall_s, out)
        _keep_the_rest(target, out)
        swap_in(out, target)
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)
        raise
    return target


def _keep_the_rest(old: Path, new: Path) -> None:
    """The files of the old folder the new one does not rewrite (the checkpoint): linked, since
    they are only ever replaced by rename, never written in place."""
    if not old.is_dir():
        return
    for p in old.iterdir():
        if p.is_file() and not p.name.startswith(".") and not (new / p.name).exists():
            try:
                os.link(p, new / p.name)
            except OSError:
                shutil.copy2(p, new / p.name)


def _write_adapter_files(run, lm: LoadedModel, datasets: list[dict], wall_s: float, out: Path) -> None:
    from safetensors.torch import save

    cfg = run.cfg
    weights = {k: v.contiguous() for k, v in lora_state_dict(run.model).items()}
    _atomic_write(out / ADAPTER_WEIGHTS, save(weights))
    _atomic_write(out / DRAFTS, drafts_json(train_drafts(run.train)))
    _atomic_write(out / ADAPTER_CONFIG, _json({
        "peft_type": "LORA", "task_type": "CAUSAL_LM", "r": cfg.rank, "lora_alpha": cfg.alpha,
        "lora_dropout": cfg.dropout, "target_modules": list(cfg.targets), "bias": "none",
        "fan_in_fan_out": False, "inference_mode": True, "modules_to_save": None,
        "base_model_name_or_path": lm.identity["name"],
        "layers_to_transform": list(range(run.first, run.model.cfg.n_layers)) if run.first else None,
    }))
    _atomic_write(out / "metrics.jsonl", "".join(json.dumps(m) + "\n" for m in run.metrics).encode())
    plot_losses(run.metrics, out / "loss.png")
    last = run.metrics[-1] if run.metrics else {}
    evals = [m["eval_loss"] for m in run.metrics if m.get("eval_loss") is not None]
    from inteliplan.train.config import defining

    manifest = {
        "kind": "inteliplan-adapter", "format_version": FORMAT_VERSION,
        "base": {k: lm.identity[k] for k in ("name", "format", "file", "sha256")},
        "tokenizer": tokenizer_identity(lm.tokenizer), "datasets": datasets,
        "train_config": defining(cfg),
        "metrics": {"steps": run.step, "final_train_loss": last.get("loss"),
                    "final_eval_loss": evals[-1] if evals else None, "wall_s": round(wall_s, 1),
                    "train_samples": len(run.train), "eval_samples": len(run.eval)},
        "files": {name: hashlib.sha256((out / name).read_bytes()).hexdigest() for name in (ADAPTER_WEIGHTS, DRAFTS)},
    }
    if run.init:
        manifest["init"] = run.init
    _atomic_write(out / MANIFEST, _json(manifest))


def train_drafts(examples, context: int = 4, horizon: int = 4):
    """The draft table of the training replies, each with the last `context` prompt tokens
    in front (the reply prefix, where the runtime starts looking drafts up)."""
    return build_drafts([e.ids[max(0, e.n_prompt - context):] for e in examples], context, horizon)


def plot_losses(metrics: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot([m["step"] for m in metrics], [m["loss"] for m in metrics], label="train loss", lw=1)
    ev = [(m["step"], m["eval_loss"]) for m in metrics if m.get("eval_loss") is not None]
    if ev:
        ax.plot(*zip(*ev, strict=True), "o-", label="eval loss")
    ax.set(xlabel="optimizer step", ylabel="loss (reply tokens)", yscale="log", title="LoRA fine-tune")
    ax.legend()
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def export_merged(adapter_dir: Path, lm: LoadedModel, out: Path) -> Path:
    """Merged safetensors with an HF config.json, tokenizer and chat template beside it."""
    from safetensors.torch import save_file

    adapter = read_adapter(adapter_dir, lm)
    base = {k: v.detach() for k, v in lm.model.state_dict().items()}
    merged = merge_state_dict(base, adapter.weights, adapter.scaling)
    if lm.model.cfg.tie_embeddings:
        merged.pop("lm_head.weight", None)
    if lm.model.cfg.norm_offset:  # back to the checkpoint's convention (Gemma: w for x * (1 + w))
        merged = {k: v - lm.model.cfg.norm_offset if k.endswith("norm.weight") else v for k, v in merged.items()}
    # Written whole beside the target and swapped in: nothing of an earlier export (a shard
    # index that would win over the new file) survives, and a crash leaves the old folder.
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        save_file({k: v.contiguous() for k, v in merged.items()}, str(tmp / "model.safetensors"))
        cfg = hf_config_dict(lm.model.cfg, lm.identity["name"] + "+" + adapter_dir.name, lm.tokenizer.eos_ids[0])
        (tmp / "config.json").write_text(json.dumps(cfg, indent=1))
        lm.tokenizer.save(tmp / "tokenizer.json")
        (tmp / "tokenizer_config.json").write_text(json.dumps(
            {"chat_template": lm.tokenizer.chat_template,
             "eos_token": lm.tokenizer.id_to_token(lm.tokenizer.eos_ids[0])}))
        files = sorted(p.name for p in tmp.iterdir())  # listed, so that a file of the user's put here is not deleted
        (tmp / "manifest.json").write_text(json.dumps({"kind": MERGED_KIND, "adapter": str(adapter_dir),
                                                       "files": files}) + "\n")
        swap_in(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


MERGED_KIND = "inteliplan-merged"



GGUF_MODULES = {"self_attn.q_proj": "attn_q", "self_attn.k_proj": "attn_k", "self_attn.v_proj": "attn_v",
                "self_attn.o_proj": "attn_output", "mlp.gate_proj": "ffn_gate", "mlp.up_proj": "ffn_up",
                "mlp.down_proj": "ffn_down"}


def export_gguf(adapter_dir: Path, lm: LoadedModel, out: Path) -> Path:
    """A llama.cpp LoRA GGUF. Q/K lora_B rows go back into GGUF's interleaved order."""
    import gguf

    adapter = read_adapter(adapter_dir, lm)
    cfg = lm.model.cfg
    tmp = out.with_name(f".{out.name}.tmp")
    writer = gguf.GGUFWriter(str(tmp), cfg.arch)
    writer.add_string("general.type", "adapter")
    writer.add_string("adapter.type", "lora")
    writer.add_float32("adapter.lora.alpha", float(adapter.alpha))
    for key, w in sorted(adapter.weights.items()):
        module, _, kind = key[len(PEFT_PREFIX):].rpartition(".lora_")
        _, _, layer, *rest = module.split(".")
        name = GGUF_MODULES[".".join(rest)]
        t = w.float()
        if kind == "B.weight" and name in ("attn_q", "attn_k") and cfg.arch == "llama":
            t = permute_qk(t, cfg.n_heads if name == "attn_q" else cfg.n_kv_heads)
        suffix = "lora_a" if kind == "A.weight" else "lora_b"
        writer.add_tensor(f"blk.{layer}.{name}.weight.{suffix}", t.contiguous().numpy())
    writer.write_header_to_file()
    writer.write_kv_data_to_file()
    writer.write_tensors_to_file()
    writer.close()
    os.replace(tmp, out)  # a crash mid-write leaves no half file under the name asked for
    return out

