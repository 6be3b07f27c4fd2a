"""Draft continuations for speculative decoding, taken from the replies an adapter was trained on.

Why: a fine-tuned planner's greedy replies follow its training replies closely (after
"pick(cup)," comes " go(user), place(cup, user)"), and on a CPU a forward of four tokens costs
about 1.4 times a forward of one. So the decoder feeds the next token together with the
continuation that most often followed the last few tokens in training, and keeps the longest
part of it that the model itself would have chosen (generate.decode). The reply is the one
greedy decoding gives without drafts; it only takes fewer forwards.

The table is written by the trainer into the adapter folder (`drafts.json`, listed in the
manifest), so it always matches the tokenizer and the data of the adapter it ships with.
"""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from inteliplan.runtime.errors import ConfigError, ModelLoadError

KIND = "inteliplan-drafts"


@dataclass(frozen=True)
class DraftTable:
    context: int  # the longest context looked up, in tokens
    horizon: int  # the longest continuation proposed
    table: dict[tuple[int, ...], tuple[int, ...]]

    def __post_init__(self):
        if self.context < 1 or self.horizon < 1:
            raise ConfigError("drafts: context and horizon must be >= 1")

    def propose(self, tokens: Sequence[int], limit: int) -> list[int]:
        """The continuation after the longest known suffix of `tokens`, at most `limit` long."""
        for n in range(min(self.context, len(tokens)), 0, -1):
            hit = self.table.get(tuple(tokens[-n:]))
            if hit:
                return list(hit[:limit])
        return []


def build_drafts(replies: Iterable[Sequence[int]], context: int = 4, horizon: int = 6) -> DraftTable:
    """For every suffix of up to `context` tokens in the replies (each given with a few tokens
    of its prompt in front), the continuation that followed it most often; ties go to the
    smallest token ids, so the table does not depend on the order of the samples."""
    seen: dict[tuple[int, ...], Counter] = defaultdict(Counter)
    for seq in replies:
        for i in range(1, len(seq)):
            for n in range(1, min(context, i) + 1):
                seen[tuple(seq[i - n:i])][tuple(seq[i:i + horizon])] += 1
    table = {ctx: min(c.items(), key=lambda kv: (-kv[1], kv[0]))[0] for ctx, c in seen.items()}
    return DraftTable(context, horizon, table)


def drafts_json(drafts: DraftTable) -> bytes:
    """The table as JSON (the trainer writes it atomically)."""
    entries = sorted([list(k), list(v)] for k, v in drafts.table.items())
    return (json.dumps({"kind": KIND, "context": drafts.context, "horizon": drafts.horizon,
                        "entries": entries}, separators=(",", ":")) + "\n").encode()


def read_drafts(path: Path, vocab_size: int) -> DraftTable:
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ModelLoadError(f"{path}: line {e.lineno}: expected valid JSON") from None
    if not isinstance(raw, dict) or raw.get("kind") != KIND:
        raise ModelLoadError(f"{path}: kind: expected {KIND!r}")
    table = {}
    for n, entry in enumerate(raw.get("entries", []), 1):
        ok = (isinstance(entry, list) and len(entry) == 2 and all(isinstance(p, list) and p for p in entry)
              and all(isinstance(t, int) and 0 <= t < vocab_size for p in entry for t in p))
        if not ok:
            raise ModelLoadError(f"{path}: entry {n}: expected [context ids, continuation ids] "
                                 f"with ids below {vocab_size}")
        table[tuple(entry[0])] = tuple(entry[1])
    try:
        return DraftTable(int(raw["context"]), int(raw["horizon"]), table)
    except (KeyError, TypeError, ValueError, ConfigError) as e:
        raise ModelLoadError(f"{path}: context and horizon: expected integers >= 1 ({e})") from None
