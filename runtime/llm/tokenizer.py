"""Tokenizers built with `tokenizers`, from GGUF metadata or from a tokenizer.json."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tokenizers import AddedToken, Tokenizer, decoders, models, pre_tokenizers
from tokenizers.decoders import DecodeStream

from runtime.errors import ModelLoadError

CONTROL_TOKEN = 3  # llama.cpp's token_type for control tokens (<|im_start|> ...)
# GGUF `tokenizer.ggml.pre` values whose pre-tokenizer we know how to rebuild.
PRE_TOKENIZERS: dict[str, Callable[[], pre_tokenizers.PreTokenizer]] = {
    "smollm": lambda: pre_tokenizers.Sequence([
        pre_tokenizers.Digits(individual_digits=True),
        pre_tokenizers.ByteLevel(add_prefix_space=False),
    ]),
    "gpt2": lambda: pre_tokenizers.ByteLevel(add_prefix_space=False),
    "default": lambda: pre_tokenizers.ByteLevel(add_prefix_space=False),
}


@dataclass(eq=False)  # hashable by identity: per-tokenizer tables are cached on it
class TextTokenizer:
    """The tokenizer, its end-of-turn ids and the model's chat template, in one place."""

    tk: Tokenizer
    eos_ids: tuple[int, ...]
    chat_template: str

    @property
    def vocab_size(self) -> int:
        return self.tk.get_vocab_size(with_added_tokens=True)

    def encode(self, text: str) -> list[int]:
        return self.tk.encode(text, add_special_tokens=False).ids

    def decode(self, ids: list[int]) -> str:
        return self.tk.decode(ids, skip_special_tokens=False)

    def stream(self) -> DecodeStream:
        """Incremental decoding that keeps multi-byte characters whole."""
        return DecodeStream(skip_special_tokens=True)

    def special_ids(self) -> set[int]:
        return {self.tk.token_to_id(t.content) for t in self.tk.get_added_tokens_decoder().values()
                if t.special}


def tokenizer_from_gguf(fields: dict, path: str) -> TextTokenizer:
    model = fields.get("tokenizer.ggml.model")
    if model != "gpt2":
        raise ModelLoadError(
            f"{path}: tokenizer.ggml.model is {model!r}; only BPE ('gpt2') GGUF tokenizers are "
            "supported; use a Hugging Face folder with tokenizer.json for this model")
    pre = fields.get("tokenizer.ggml.pre", "default")
    if pre not in PRE_TOKENIZERS:
        raise ModelLoadError(f"{path}: unsupported tokenizer.ggml.pre {pre!r}; known: {list(PRE_TOKENIZERS)}")
    tokens = fields["tokenizer.ggml.tokens"]
    merges = [tuple(m.split(" ", 1)) for m in fields["tokenizer.ggml.merges"]]
    tk = Tokenizer(models.BPE(vocab={t: i for i, t in enumerate(tokens)}, merges=merges))
    tk.pre_tokenizer = PRE_TOKENIZERS[pre]()
    tk.decoder = decoders.ByteLevel()
    types = fields.get("tokenizer.ggml.token_type", [])
    tk.add_special_tokens([AddedToken(tokens[i], special=True, normalized=False)
                           for i, kind in enumerate(types) if kind == CONTROL_TOKEN])
    eos = fields.get("tokenizer.ggml.eos_token_id")
    if eos is None or "tokenizer.chat_template" not in fields:
        raise ModelLoadError(f"{path}: the GGUF has no eos_token_id or chat_template; expected both")
    return TextTokenizer(tk, (int(eos),), fields["tokenizer.chat_template"])


def tokenizer_from_folder(folder: Path, config: dict) -> TextTokenizer:
    import json

    tok_file = folder / "tokenizer.json"
    if not tok_file.is_file():
        raise ModelLoadError(f"{tok_file}: expected a tokenizer.json in the model folder")
    tk = Tokenizer.from_file(str(tok_file))
    tcfg_file = folder / "tokenizer_config.json"
    tcfg = json.loads(tcfg_file.read_text()) if tcfg_file.is_file() else {}
    template = tcfg.get("chat_template")
    if isinstance(template, list):  # some configs carry named templates
        template = next((t["template"] for t in template if t.get("name") == "default"), None)
    if not template:
        raise ModelLoadError(f"{tcfg_file}: expected a chat_template (the planner uses the model's own)")
    eos = config.get("eos_token_id")
    eos_ids = tuple(eos) if isinstance(eos, list) else ((eos,) if eos is not None else ())
    eos_token = tcfg.get("eos_token")
    if isinstance(eos_token, dict):
        eos_token = eos_token.get("content")
    if eos_token and tk.token_to_id(eos_token) is not None:
        eos_ids = tuple(dict.fromkeys((*eos_ids, tk.token_to_id(eos_token))))
    if not eos_ids:
        raise ModelLoadError(
            f"{folder}: expected eos_token_id in config.json or eos_token in tokenizer_config.json")
    return TextTokenizer(tk, eos_ids, template)
