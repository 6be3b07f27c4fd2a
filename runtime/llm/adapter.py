"""Load a trained adapter folder onto its base model. The folder describes itself (manifest.json);
nothing is guessed from file names, and an adapter is never applied to a base it was not trained on.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import torch

from runtime.errors import ModelLoadError
from runtime.llm.drafts import DraftTable, read_drafts
from runtime.llm.loading import LoadedModel
from runtime.llm.lora import PEFT_PREFIX, merge_state_dict
from runtime.llm.tokenizer import TextTokenizer

MANIFEST = "manifest.json"
ADAPTER_WEIGHTS = "adapter_model.safetensors"
ADAPTER_CONFIG = "adapter_config.json"
DRAFTS = "drafts.json"


class AdapterMismatchError(ModelLoadError):
    """The adapter was trained on another base model or tokenizer."""


@dataclass
class Adapter:
    folder: Path
    manifest: dict
    weights: dict[str, torch.Tensor]
    alpha: float
    rank: int
    drafts: DraftTable | None = None  # for speculative decoding (drafts.py); older folders lack it

    @property
    def scaling(self) -> float:
        return self.alpha / self.rank


def default_adapter_dir() -> Path:
    """The adapter shipped inside the package."""
    return Path(str(resources.files("runtime"))) / "adapters" / "default"


def tokenizer_identity(tok: TextTokenizer) -> dict:
    return {"vocab_size": tok.vocab_size, "eos_ids": list(tok.eos_ids),
            "chat_template_sha256": hashlib.sha256(tok.chat_template.encode()).hexdigest()}


def read_manifest(folder: Path) -> dict:
    path = folder / MANIFEST
    if not path.is_file():
        raise ModelLoadError(f"{path}: expected an adapter manifest (is {folder} an adapter folder?)")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ModelLoadError(f"{path}: line {e.lineno}: expected valid JSON") from None
    if not isinstance(manifest, dict):
        raise ModelLoadError(f"{path}: expected a JSON object, not {type(manifest).__name__}")
    if manifest.get("kind") != "inteliplan-adapter":
        raise ModelLoadError(f"{path}: kind: expected 'inteliplan-adapter'")
    return manifest


def read_adapter(folder: str | Path, lm: LoadedModel) -> Adapter:
    """Read and check an adapter against the loaded base; raises AdapterMismatchError."""
    from safetensors.torch import load_file

    folder = Path(folder)
    manifest = read_manifest(folder)
    base = manifest.get("base", {})
    if base.get("sha256") != lm.identity["sha256"]:
        raise AdapterMismatchError(
            f"{folder}: trained on base {base.get('name')!r} (sha256 {str(base.get('sha256'))[:12]}…), "
            f"but the loaded base is {lm.identity['name']!r} (sha256 {str(lm.identity['sha256'])[:12]}…)")
    if manifest.get("tokenizer") != tokenizer_identity(lm.tokenizer):
        raise AdapterMismatchError(f"{folder}: trained with a different tokenizer or chat template")
    cfg = _read_config(folder / ADAPTER_CONFIG)
    _check_file(folder, manifest, ADAPTER_WEIGHTS)  # before loading: a damaged file is refused whole
    weights = load_file(str(folder / ADAPTER_WEIGHTS))
    drafts = None
    if DRAFTS in manifest.get("files", {}):
        _check_file(folder, manifest, DRAFTS)
        drafts = read_drafts(folder / DRAFTS, lm.tokenizer.vocab_size)
    return Adapter(folder, manifest, weights, float(cfg["lora_alpha"]), int(cfg["r"]), drafts)


def _read_config(path: Path) -> dict:
    try:
        cfg = json.loads(path.read_text())
    except OSError:
        raise ModelLoadError(f"{path}: expected the adapter's LoRA config (missing)") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ModelLoadError(f"{path}: expected valid JSON") from None
    ok = isinstance(cfg, dict) and isinstance(cfg.get("r"), int) and cfg["r"] > 0 \
        and isinstance(cfg.get("lora_alpha"), (int, float))
    if not ok:
        raise ModelLoadError(f"{path}: expected an object with a positive integer 'r' and a number 'lora_alpha'")
    return cfg


def _check_file(folder: Path, manifest: dict, name: str) -> None:
    path = folder / name
    if not path.is_file():
        raise ModelLoadError(f"{path}: listed in the manifest, but missing")
    if manifest.get("files", {}).get(name) != hashlib.sha256(path.read_bytes()).hexdigest():
        raise ModelLoadError(f"{path}: sha256 differs from the manifest's")


def adapter_deltas(lm: LoadedModel, adapter: Adapter) -> dict[str, tuple[torch.Tensor, torch.Tensor, float]]:
    """Module name -> (A, B, scaling) for every module the adapter adapts; checked against the base."""
    modules = dict(lm.model.named_modules())
    deltas = {}
    for key in sorted(adapter.weights):
        if not key.endswith(".lora_A.weight"):
            continue
        name = key[len(PEFT_PREFIX):-len(".lora_A.weight")]
        b_key = key.replace(".lora_A.", ".lora_B.")
        if name not in modules or not hasattr(modules[name], "weight"):
            raise AdapterMismatchError(f"{adapter.folder}: adapts {name}.weight, which the base model lacks")
        if b_key not in adapter.weights:
            raise AdapterMismatchError(f"{adapter.folder}: {key} has no matching {b_key}")
        deltas[name] = (adapter.weights[key], adapter.weights[b_key], adapter.scaling)
    return deltas


@torch.no_grad()
def apply_adapter(lm: LoadedModel, folder: str | Path) -> Adapter:
    """Merge the adapter into the base weights in place (fastest for dense inference)."""
    adapter = read_adapter(folder, lm)
    params = dict(lm.model.named_parameters())
    base = {f"{m}.weight": params[f"{m}.weight"].detach() for m in adapter_deltas(lm, adapter)}
    for name, w in merge_state_dict(base, adapter.weights, adapter.scaling).items():
        params[name].copy_(w)
    return adapter
