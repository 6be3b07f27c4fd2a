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

from inteliplan.runtime import jsonfile
from inteliplan.runtime.errors import ModelLoadError, closest
from inteliplan.runtime.llm.drafts import DraftTable, read_drafts
from inteliplan.runtime.llm.loading import LoadedModel, read_safetensors
from inteliplan.runtime.llm.lora import PEFT_PREFIX, merge_state_dict
from inteliplan.runtime.llm.tokenizer import TextTokenizer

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


def default_adapter_dir(base_sha256: str | None = None) -> Path:
    """The adapter shipped inside the package for the base with this sha256 (its manifest says
    which base it was trained on); `default`, the SmolLM2 one, where none is or no base is given."""
    root = Path(str(resources.files("inteliplan.runtime"))) / "adapters"
    for manifest in sorted(root.glob("*/manifest.json")) if base_sha256 else ():
        try:
            if json.loads(manifest.read_text(encoding="utf-8"))["base"]["sha256"] == base_sha256:
                return manifest.parent
        except (OSError, ValueError, KeyError, TypeError):
            continue  # a broken shipped manifest is reported when that folder is read
    return root / "default"


def tokenizer_identity(tok: TextTokenizer) -> dict:
    return {"vocab_size": tok.vocab_size, "eos_ids": list(tok.eos_ids),
            "chat_template_sha256": hashlib.sha256(tok.chat_template.encode()).hexdigest()}


FORMAT_VERSION = 1  # what train/export writes and this reader knows

# The manifest's schema: key -> type, every key required but the optional ones. The nested
# objects of MANIFEST_PARTS are checked key by key too.
MANIFEST_KEYS: dict[str, type] = {"kind": str, "format_version": int, "base": dict, "tokenizer": dict, "files": dict,
                                  "datasets": list, "train_config": dict, "metrics": dict, "init": dict}
MANIFEST_OPTIONAL = ("datasets", "train_config", "metrics", "init")
MANIFEST_PARTS: dict[str, dict[str, type]] = {
    "base": {"name": str, "format": str, "file": str, "sha256": str},
    "tokenizer": {"vocab_size": int, "eos_ids": list, "chat_template_sha256": str},
    "init": {"path": str, "adapter_model_sha256": str},  # the adapter training started from
}


def read_manifest(folder: Path) -> dict:
    """The adapter folder's manifest, checked against its schema: a misspelt or missing key, a
    value of the wrong type or a key given twice is an error naming it, never a guess."""
    path = folder / MANIFEST
    if not path.is_file():
        raise ModelLoadError(f"{path}: expected an adapter manifest (is {folder} an adapter folder?)")
    try:
        manifest = jsonfile.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ModelLoadError(f"{path}: line {e.lineno}: expected valid JSON") from None
    except jsonfile.DuplicateKeyError as e:
        raise ModelLoadError(f"{path}: line {e.line}: expected {e}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ModelLoadError(f"{path}: expected a readable UTF-8 file ({e})") from None
    if not isinstance(manifest, dict):
        raise ModelLoadError(f"{path}: expected a JSON object, not {type(manifest).__name__}")
    if manifest.get("kind") != "inteliplan-adapter":
        raise ModelLoadError(f"{path}: kind: expected 'inteliplan-adapter'")
    _check_keys(path, "", manifest, MANIFEST_KEYS, required=[k for k in MANIFEST_KEYS if k not in MANIFEST_OPTIONAL])
    if manifest["format_version"] != FORMAT_VERSION:
        raise ModelLoadError(f"{path}: format_version: expected {FORMAT_VERSION}, the version this "
                             f"toolkit reads, not {manifest['format_version']!r}")
    for part, keys in MANIFEST_PARTS.items():
        if part in manifest:
            _check_keys(path, f"{part}.", manifest[part], keys, required=list(keys))
    if not all(isinstance(v, str) for v in manifest["files"].values()):
        raise ModelLoadError(f"{path}: files: expected an object of file name -> sha256 string")
    if not all(isinstance(i, int) and not isinstance(i, bool) for i in manifest["tokenizer"]["eos_ids"]):
        raise ModelLoadError(f"{path}: tokenizer.eos_ids: expected a list of token ids")
    return manifest


def _check_keys(path: Path, where: str, obj: dict, types: dict, required: list[str]) -> None:
    for key, value in obj.items():
        if key not in types:
            raise ModelLoadError(f"{path}: {where}{key}: expected one of the keys "
                                 f"{', '.join(types)}{closest(key, types)}")
        typ = types[key]
        if not isinstance(value, typ) or isinstance(value, bool) and typ is int:
            raise ModelLoadError(f"{path}: {where}{key}: expected a {typ.__name__}, "
                                 f"not {type(value).__name__}")
    for key in required:
        if key not in obj:
            raise ModelLoadError(f"{path}: {where}{key}: expected this key (the manifest is incomplete)")


def read_adapter(folder: str | Path, lm: LoadedModel) -> Adapter:
    """Read and check an adapter against the loaded base; raises AdapterMismatchError."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    base = manifest["base"]
    if base["sha256"] != lm.identity["sha256"]:
        raise AdapterMismatchError(
            f"{folder}: trained on base {base['name']!r} (sha256 {base['sha256'][:12]}…), "
            f"but the loaded base is {lm.identity['name']!r} (sha256 {str(lm.identity['sha256'])[:12]}…)")
    if manifest.get("tokenizer") != tokenizer_identity(lm.tokenizer):
        raise AdapterMismatchError(f"{folder}: trained with a different tokenizer or chat template")
    cfg = _read_config(folder / ADAPTER_CONFIG)
    _check_file(folder, manifest, ADAPTER_WEIGHTS)  # before loading: a damaged file is refused whole
    weights = read_safetensors(folder / ADAPTER_WEIGHTS)
    drafts = None
    if DRAFTS in manifest["files"]:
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
    if manifest["files"].get(name) != hashlib.sha256(path.read_bytes()).hexdigest():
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
