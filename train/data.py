"""Training examples from datagen's JSONL, rendered through the contract.

The prompt part comes from `contract.split_training_text`, the same call the runtime makes, so
the loss covers exactly the tokens the runtime will ask the model to write (the `<robot>` reply
and its end token).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import torch

from runtime.contract import split_training_text
from runtime.errors import DataError
from runtime.llm.tokenizer import TextTokenizer

IGNORE = -100


@dataclass(frozen=True)
class Example:
    ids: tuple[int, ...]
    n_prompt: int  # tokens before the supervised reply
    # The frozen bottom layers' output for these tokens, computed once (see recipe.cache_bottom).
    bottom: torch.Tensor | None = field(default=None, compare=False, repr=False)


def dataset_files(sources: list[str]) -> list[Path]:
    files = []
    for s in sources:
        p = Path(s)
        f = p / "train.jsonl" if p.is_dir() else p
        if not f.is_file():
            raise DataError(str(f), 0, "a dataset folder with train.jsonl, or a JSONL file")
        files.append(f)
    return files


def read_jsonl(path: Path) -> list[dict]:
    rows = []
    with path.open(encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError as e:
                raise DataError(str(path), n, f"one JSON object per line ({e.msg})") from None
            rows.append(_check_row(row, path, n))
    if not rows:
        raise DataError(str(path), 0, "at least one sample")
    return rows


def _check_row(row, path: Path, n: int) -> dict:
    msgs = row.get("messages") if isinstance(row, dict) else None
    if not isinstance(msgs, list) or not msgs:
        raise DataError(str(path), n, 'an object with a non-empty "messages" list')
    for m in msgs:
        if not isinstance(m, dict) or not isinstance(m.get("content"), str) or m.get("role") not in (
                "system", "user", "assistant"):
            raise DataError(str(path), n, "messages with role system/user/assistant and string content")
    if msgs[-1]["role"] != "assistant":
        raise DataError(str(path), n, "the last message to be the assistant's reply")
    return row


def encode(rows: list[dict], tok: TextTokenizer, max_len: int, source: str) -> list[Example]:
    out = []
    for n, row in enumerate(rows, 1):
        prompt, completion = split_training_text(row["messages"], tok.chat_template)
        p_ids, c_ids = tok.encode(prompt), tok.encode(completion)
        if len(p_ids) + len(c_ids) > max_len:
            raise DataError(source, n, f"a sample of at most max_len={max_len} tokens, "
                            f"got {len(p_ids) + len(c_ids)}; raise --max-len")
        out.append(Example(tuple(p_ids + c_ids), len(p_ids)))
    return out


def collate(batch: list[Example], pad_id: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Right-padded inputs, next-token labels (IGNORE outside the reply) and cached bottoms."""
    width = max(len(e.ids) for e in batch)
    ids = torch.full((len(batch), width), pad_id, dtype=torch.long)
    labels = torch.full((len(batch), width), IGNORE, dtype=torch.long)
    bottoms = None
    if batch[0].bottom is not None:
        bottoms = torch.zeros(len(batch), width, batch[0].bottom.shape[-1], dtype=batch[0].bottom.dtype)
    for i, e in enumerate(batch):
        ids[i, : len(e.ids)] = torch.tensor(e.ids)
        # position t predicts token t+1: supervise predictions of reply tokens only
        labels[i, e.n_prompt - 1: len(e.ids) - 1] = torch.tensor(e.ids[e.n_prompt:])
        if bottoms is not None:
            bottoms[i, : len(e.ids)] = e.bottom
    return ids, labels, bottoms
