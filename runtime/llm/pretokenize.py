r"""Where a tokenizer's pre-tokenizer splits a text into words, read from its tokenizer.json.

Constrained decoding forces the text that the grammar leaves no choice about, and must stop
before the last word of it: a token never spans two words, but the last one could still merge
with what the model writes next. `tokenizers` 0.x can say where the words start
(`pre_tokenize_str`); 1.x no longer can from Python. So this module applies the pre-tokenizer's
description (the `pre_tokenizer` object of a tokenizer.json) itself, with `regex` for the
patterns, which reads the Unicode classes (`\p{L}`) that the library's patterns use.
A tokenizer without a pre-tokenizer (SentencePiece) starts a word at each space.
One known difference: `\w` is the regex module's, which counts other numbers (½, ²) as word
characters where the library's Rust regex does not; the bases' patterns do not use `\w`.
"""

from __future__ import annotations

from collections.abc import Callable

import regex

from inteliplan.runtime.errors import ModelLoadError

Span = tuple[int, int]
Splitter = Callable[[str], list[int]]  # text -> the offsets where its words start
Pieces = Callable[[str, Span], list[Span]]  # one word -> the words it splits into

# GPT-2's word pattern, which a ByteLevel pre-tokenizer with use_regex splits by.
GPT2_PATTERN = r"'s|'t|'re|'ve|'m|'ll|'d| ?\p{L}+| ?\p{N}+| ?[^\s\p{L}\p{N}]+|\s+(?!\S)|\s+"
KINDS = ("Sequence", "ByteLevel", "Digits", "Split", "Metaspace", "Whitespace", "WhitespaceSplit", "Punctuation")


def splitter(spec: dict | None, source: str) -> Splitter:
    """The word starts for a tokenizer.json `pre_tokenizer` (None: SentencePiece's spaces)."""
    pieces = _pieces(spec, source) if spec is not None else _at_spaces

    def starts(text: str) -> list[int]:
        return [a for a, _ in pieces(text, (0, len(text)))] if text else []
    return starts


def _pieces(spec: dict, source: str) -> Pieces:
    kind = spec.get("type")
    if kind == "Sequence":
        steps = [_pieces(s, source) for s in spec.get("pretokenizers", [])]
        return lambda text, span: _chain(steps, text, span)
    if kind == "ByteLevel":
        return _regex(GPT2_PATTERN, "isolated") if spec.get("use_regex", True) else _whole
    if kind == "Digits":
        return _regex(r"\p{N}", "isolated") if spec.get("individual_digits") else _regex(r"\p{N}+", "isolated")
    if kind == "Split":
        pattern = spec.get("pattern", {})
        text = pattern.get("Regex") if "Regex" in pattern else regex.escape(pattern.get("String", ""))
        if isinstance(text, dict):  # 1.x writes a Regex as {"pattern": ..., "syntax": ...}
            text = text.get("pattern", "")
        return _regex(text, spec.get("behavior", "isolated"), spec.get("invert", False), source)
    if kind == "Metaspace":
        return _at_spaces if spec.get("split", True) else _whole
    if kind == "Whitespace":
        return _regex(r"\w+|[^\w\s]+", "removed", invert=True)
    if kind == "WhitespaceSplit":
        return _regex(r"\s+", "removed")
    if kind == "Punctuation":
        # the library counts ASCII symbols as punctuation too (Rust's is_ascii_punctuation)
        return _regex(r"[\p{P}\x21-\x2F\x3A-\x40\x5B-\x60\x7B-\x7E]", spec.get("behavior", "isolated"))
    raise ModelLoadError(f"{source}: pre-tokenizer {kind!r} is not supported; supported: {', '.join(KINDS)}")


def _chain(steps: list[Pieces], text: str, span: Span) -> list[Span]:
    spans = [span]
    for step in steps:
        spans = [piece for s in spans for piece in step(text, s)]
    return spans


def _whole(text: str, span: Span) -> list[Span]:
    return [span]


def _at_spaces(text: str, span: Span) -> list[Span]:
    """Each word starts at a space or a visible space, as Metaspace splits (merged with what
    follows)."""
    a, b = span
    cuts = [i for i in range(a + 1, b) if text[i] in " \u2581"]
    return list(zip([a, *cuts], [*cuts, b], strict=True))


def _regex(pattern: str, behavior: str, invert: bool = False, source: str = "") -> Pieces:
    try:
        compiled = regex.compile(pattern)
    except regex.error as e:
        raise ModelLoadError(f"{source}: the pre-tokenizer's pattern {pattern!r} does not compile: {e}") from None
    mode = behavior.replace("_", "").lower()  # 0.x writes "MergedWithNext", 1.x "merged_with_next"
    if mode not in ("removed", "isolated", "mergedwithprevious", "mergedwithnext", "contiguous"):
        raise ModelLoadError(f"{source}: unknown split behaviour {behavior!r}")

    def pieces(text: str, span: Span) -> list[Span]:
        a, b = span
        items, at = [], a  # (start, end, is a delimiter): each match, and each stretch between
        for m in compiled.finditer(text, a, b):
            if m.end() == m.start():
                continue
            if m.start() > at:
                items.append((at, m.start(), invert))
            items.append((m.start(), m.end(), not invert))  # inverted, the matches are the words
            at = m.end()
        if at < b:
            items.append((at, b, invert))
        return _apply(items, mode)
    return pieces


def _apply(items: list[tuple[int, int, bool]], mode: str) -> list[Span]:
    """The words, as the library's split behaviours make them of the delimiters and the rest: a
    delimiter merges into the word before (or after) it only where that is not a delimiter."""
    if mode == "mergedwithnext":  # the same as merging with the previous one, read backwards
        backwards = [(-e, -s, d) for s, e, d in reversed(items)]
        return [(-e, -s) for s, e in reversed(_apply(backwards, "mergedwithprevious"))]
    out: list[Span] = []
    previous = False  # the last item was a delimiter
    for s, e, delimiter in items:
        if mode == "removed" and delimiter:
            pass
        elif delimiter and out and (mode == "mergedwithprevious" and not previous
                                    or mode == "contiguous" and previous):
            out[-1] = (out[-1][0], e)
        else:
            out.append((s, e))
        previous = delimiter
    return out
