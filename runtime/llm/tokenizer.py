"""Tokenizers built with `tokenizers`, from GGUF metadata or from a tokenizer.json."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tokenizers import AddedToken, Tokenizer, decoders, models, normalizers, pre_tokenizers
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


def sentencepiece_bpe(fields: dict, path: str) -> Tokenizer:
    """A SentencePiece BPE vocabulary (`tokenizer.ggml.model` 'llama': pieces and scores, no merge
    list) as a `tokenizers` BPE: a piece's merges are its splits into two pieces of the vocabulary,
    ranked by the merged piece's score, as SentencePiece merges; bytes it lacks fall back to
    <0xNN> pieces."""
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
    tk = Tokenizer(models.BPE(vocab=vocab, merges=[(a, b) for *_, a, b in merges], byte_fallback=True,
                              unk_token=tokens[unk] if unk is not None else None, fuse_unk=True))
    prefix = fields.get("tokenizer.ggml.add_space_prefix", False)
    tk.normalizer = normalizers.Sequence(([normalizers.Prepend(SPACE)] if prefix else [])
                                         + [normalizers.Replace(" ", SPACE)])
    tk.decoder = decoders.Sequence([decoders.Replace(SPACE, " "), decoders.ByteFallback(), decoders.Fuse()]
                                   + ([decoders.Strip(" ", 1, 0)] if prefix else []))
    tk.add_tokens([AddedToken(tokens[i], normalized=False) for i, kind in enumerate(types)
                   if kind == USER_DEFINED_TOKEN])
    return tk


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
    merges = [tuple(m.split(" ", 1)) for m in fields["tokenizer.ggml.merges"]]
    tk = Tokenizer(models.BPE(vocab={t: i for i, t in enumerate(tokens)}, merges=merges))
    tk.pre_tokenizer = PRE_TOKENIZERS[pre]()
    tk.decoder = decoders.ByteLevel()
    return _finish(tk, fields, path)


def _finish(tk: Tokenizer, fields: dict, path: str) -> TextTokenizer:
    """The control tokens as special ones, the end-of-turn id and the chat template."""
    tokens, types = fields["tokenizer.ggml.tokens"], fields.get("tokenizer.ggml.token_type", [])
    tk.add_special_tokens([AddedToken(tokens[i], special=True, normalized=False)
                           for i, kind in enumerate(types) if kind == CONTROL_TOKEN])
    eos = fields.get("tokenizer.ggml.eos_token_id")
    if eos is None:
        raise ModelLoadError(f"{path}: the GGUF has no tokenizer.ggml.eos_token_id")
    template = fields.get("tokenizer.chat_template")
    if not template:  # a base model: the documented turn format
        bos = fields.get("tokenizer.ggml.bos_token_id")
        add_bos = fields.get("tokenizer.ggml.add_bos_token", bos is not None)
        template = base_chat_template(tokens[int(bos)] if add_bos and bos is not None else "", tokens[int(eos)])
    return TextTokenizer(tk, (int(eos),), template)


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
