"""Tokenizers built with `tokenizers` (0.21.1 to 1.x), from GGUF metadata or from a tokenizer.json.

Every tokenizer is written as a tokenizer.json document, which `tokenizers` 0.x and 1.x both read,
and loaded from it. The calls whose names changed in 1.0 (an editable `Tokenizer` compiled into
a `CompiledTokenizer`, `DecodeStream` bound to its tokenizer, no `pre_tokenize_str`) are wrapped
here, so no other module imports `tokenizers`. 1.0 has no Python pre-tokenizer to ask where a
text's words start; `pretokenize.py` reads that from the document, for both versions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tokenizers

from inteliplan.runtime.errors import ModelLoadError
from inteliplan.runtime.llm.pretokenize import Splitter, splitter

CONTROL_TOKEN = 3  # llama.cpp's token_type for control tokens (<|im_start|> ...)
BYTE_LEVEL = {"type": "ByteLevel", "add_prefix_space": False, "trim_offsets": True, "use_regex": True}
# GGUF `tokenizer.ggml.pre` values whose pre-tokenizer we know how to rebuild (tokenizer.json form).
PRE_TOKENIZERS: dict[str, dict] = {
    "smollm": {"type": "Sequence", "pretokenizers": [{"type": "Digits", "individual_digits": True}, BYTE_LEVEL]},
    "gpt2": BYTE_LEVEL,
    "default": BYTE_LEVEL,
}
_COMPILES = hasattr(tokenizers.Tokenizer, "compile")  # 1.x: load, then compile to encode


def load_document(text: str, source: str) -> Any:
    """A tokenizer that encodes and decodes, from a tokenizer.json document."""
    try:
        tk = tokenizers.Tokenizer.from_str(text)
        return tk.compile() if _COMPILES else tk
    except Exception as e:  # the library's own message says what it could not read
        raise ModelLoadError(f"{source}: not a tokenizer.json that tokenizers {tokenizers.__version__} reads: "
                             f"{str(e).splitlines()[0] if str(e) else type(e).__name__}") from None


class TextStream:
    """Incremental decoding that keeps multi-byte characters whole: `step(id)` returns the new
    text, or None while a character is still incomplete."""

    def __init__(self, tk: Any):
        if _COMPILES:
            self._stream = tokenizers.decoders.DecodeStream(tk, skip_special_tokens=True)
            self._args: tuple = ()
        else:
            self._stream = tokenizers.decoders.DecodeStream(skip_special_tokens=True)
            self._args = (tk,)

    def step(self, token: int) -> str | None:
        return self._stream.step(*self._args, token)


@dataclass(eq=False)  # hashable by identity: per-tokenizer tables are cached on it
class TextTokenizer:
    """The tokenizer, its end-of-turn ids and the model's chat template, in one place."""

    document: str  # the tokenizer.json it was loaded from, which `save` writes again
    eos_ids: tuple[int, ...]
    chat_template: str
    source: str = "tokenizer"
    tk: Any = field(init=False, repr=False)
    split: Splitter = field(init=False, repr=False)
    specials: frozenset[int] = field(init=False, repr=False)

    def __post_init__(self):
        self.tk = load_document(self.document, self.source)
        document = json.loads(self.document)
        self.split = splitter(document.get("pre_tokenizer"), self.source)
        self.specials = frozenset(t["id"] for t in document.get("added_tokens") or [] if t.get("special"))

    @property
    def vocab_size(self) -> int:
        return self.tk.get_vocab_size(with_added_tokens=True)

    def encode(self, text: str) -> list[int]:
        return self.tk.encode(text, add_special_tokens=False).ids

    def decode(self, ids: list[int], skip_special: bool = False) -> str:
        return self.tk.decode(ids, skip_special_tokens=skip_special)

    def id_to_token(self, token: int) -> str:
        return self.tk.id_to_token(token)

    def word_starts(self, text: str) -> list[int]:
        """Where the pre-tokenizer's words start in `text`: no token spans one of these."""
        return self.split(text)

    def stream(self) -> TextStream:
        return TextStream(self.tk)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.document)

    def special_ids(self) -> set[int]:
        return set(self.specials)


def base_chat_template(bos: str, eos: str) -> str:
    """The turn format for a base model without a chat template (Gemma 3 270M base): the model's
    BOS, then each message as `role:` and its content, closed by the model's EOS and a newline;
    the generation prompt is `assistant:` and a space. So a reply ends at EOS, as it does in a
    chat model's own format, and training and runtime render it with the same call. Documented in
    docs/templates.md."""
    for name, token in (("bos", bos), ("eos", eos)):
        if "{" in token or "%" in token:
            raise ModelLoadError(f"the {name} token {token!r} cannot go into a template")
    return (bos + "{% for message in messages %}{{ message['role'] }}: {{ message['content'] }}"
            + eos + "\n{% endfor %}{% if add_generation_prompt %}assistant: {% endif %}")


USER_DEFINED_TOKEN = 4  # llama.cpp's token_type for pieces matched whole ("\n\n" in Gemma's vocabulary)
SPACE = "\u2581"  # SentencePiece's visible space


def sentencepiece_bpe(fields: dict, path: str) -> dict:
    """A SentencePiece BPE vocabulary (`tokenizer.ggml.model` 'llama': pieces and scores, no merge
    list) as a tokenizer.json BPE: a piece's merges are its splits into two pieces of the
    vocabulary, ranked by the merged piece's score, as SentencePiece merges; bytes it lacks fall
    back to <0xNN> pieces."""
    tokens, scores = fields["tokenizer.ggml.tokens"], fields.get("tokenizer.ggml.scores")
    types = fields.get("tokenizer.ggml.token_type", [1] * len(tokens))
    if scores is None or len(scores) != len(tokens):
        raise ModelLoadError(f"{path}: a SentencePiece GGUF needs tokenizer.ggml.scores, one per token")
    vocab = {t: i for i, t in enumerate(tokens)}
    merges = []
    for i, piece in enumerate(tokens):
        if types[i] != 1 or len(piece) < 2:  # only normal pieces come from merges
            continue
        splits = [(piece[:k], piece[k:]) for k in range(1, len(piece)) if piece[:k] in vocab and piece[k:] in vocab]
        merges += [(scores[i], vocab[a], vocab[b], a, b) for a, b in splits]
    merges.sort(key=lambda m: (-m[0], m[1], m[2]))
    unk = fields.get("tokenizer.ggml.unknown_token_id")
    prefix = fields.get("tokenizer.ggml.add_space_prefix", False)
    replace = {"type": "Replace", "pattern": {"String": " "}, "content": SPACE}
    normalizer = {"type": "Sequence", "normalizers": ([{"type": "Prepend", "prepend": SPACE}] if prefix else [])
                  + [replace]}
    decoder = {"type": "Sequence", "decoders": [
        {"type": "Replace", "pattern": {"String": SPACE}, "content": " "}, {"type": "ByteFallback"},
        {"type": "Fuse"}] + ([{"type": "Strip", "content": " ", "start": 1, "stop": 0}] if prefix else [])}
    whole = [added_token(i, tokens[i], special=False) for i, kind in enumerate(types) if kind == USER_DEFINED_TOKEN]
    return tokenizer_document(bpe_model(vocab, [[a, b] for *_, a, b in merges], byte_fallback=True, fuse_unk=True,
                          unk_token=tokens[unk] if unk is not None else None),
                     normalizer=normalizer, pre_tokenizer=None, decoder=decoder, added=whole)


def bpe_model(vocab: dict[str, int], merges: list[list[str]], **options) -> dict:
    return {"type": "BPE", "dropout": None, "unk_token": None, "continuing_subword_prefix": None,
            "end_of_word_suffix": None, "fuse_unk": False, "byte_fallback": False, "ignore_merges": False,
            **options, "vocab": vocab, "merges": merges}


def added_token(token_id: int, content: str, special: bool) -> dict:
    return {"id": token_id, "content": content, "single_word": False, "lstrip": False, "rstrip": False,
            "normalized": False, "special": special}


def tokenizer_document(model: dict, normalizer: dict | None, pre_tokenizer: dict | None, decoder: dict,
              added: list[dict]) -> dict:
    return {"version": "1.0", "truncation": None, "padding": None, "added_tokens": added,
            "normalizer": normalizer, "pre_tokenizer": pre_tokenizer, "post_processor": None,
            "decoder": decoder, "model": model}


def tokenizer_from_gguf(fields: dict, path: str) -> TextTokenizer:
    model = fields.get("tokenizer.ggml.model")
    if model not in ("gpt2", "llama"):
        raise ModelLoadError(
            f"{path}: tokenizer.ggml.model is {model!r}; supported: BPE ('gpt2') and SentencePiece "
            "('llama'); use a Hugging Face folder with tokenizer.json for this model")
    if model == "llama":
        return _finish(sentencepiece_bpe(fields, path), fields, path)
    pre = fields.get("tokenizer.ggml.pre", "default")
    if pre not in PRE_TOKENIZERS:
        raise ModelLoadError(f"{path}: unsupported tokenizer.ggml.pre {pre!r}; known: {list(PRE_TOKENIZERS)}")
    tokens = fields["tokenizer.ggml.tokens"]
    merges = [m.split(" ", 1) for m in fields["tokenizer.ggml.merges"]]
    return _finish(tokenizer_document(bpe_model({t: i for i, t in enumerate(tokens)}, merges), normalizer=None,
                             pre_tokenizer=PRE_TOKENIZERS[pre], decoder=dict(BYTE_LEVEL, add_prefix_space=True),
                             added=[]), fields, path)


def _finish(document: dict, fields: dict, path: str) -> TextTokenizer:
    """The control tokens as special ones, the end-of-turn id and the chat template."""
    tokens, types = fields["tokenizer.ggml.tokens"], fields.get("tokenizer.ggml.token_type", [])
    control = [added_token(i, tokens[i], special=True) for i, kind in enumerate(types) if kind == CONTROL_TOKEN]
    document["added_tokens"] = sorted(document["added_tokens"] + control, key=lambda t: t["id"])
    eos = fields.get("tokenizer.ggml.eos_token_id")
    if eos is None:
        raise ModelLoadError(f"{path}: the GGUF has no tokenizer.ggml.eos_token_id")
    template = fields.get("tokenizer.chat_template")
    if not template:  # a base model: the documented turn format
        bos = fields.get("tokenizer.ggml.bos_token_id")
        add_bos = fields.get("tokenizer.ggml.add_bos_token", bos is not None)
        template = base_chat_template(tokens[int(bos)] if add_bos and bos is not None else "", tokens[int(eos)])
    return TextTokenizer(json.dumps(document, ensure_ascii=False), (int(eos),), template, path)


def tokenizer_from_folder(folder: Path, config: dict) -> TextTokenizer:
    tok_file = folder / "tokenizer.json"
    if not tok_file.is_file():
        raise ModelLoadError(f"{tok_file}: expected a tokenizer.json in the model folder")
    tokenizer = TextTokenizer(tok_file.read_text(), (), "", str(tok_file))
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
    eos_token_id = tokenizer.tk.token_to_id(eos_token) if eos_token else None
    if eos_token_id is not None:
        eos_ids = tuple(dict.fromkeys((*eos_ids, eos_token_id)))
    if not eos_ids:
        raise ModelLoadError(
            f"{folder}: expected eos_token_id in config.json or eos_token in tokenizer_config.json")
    tokenizer.eos_ids, tokenizer.chat_template = eos_ids, template
    return tokenizer
