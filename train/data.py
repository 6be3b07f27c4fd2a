"""Training examples from datagen's JSONL, rendered through the contract.

The prompt part comes from `contract.split_training_text`, the same call the runtime makes, so
the loss covers exactly the tokens the runtime will ask the model to write (the `<robot>` reply
and its end token).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch

from inteliplan.runtime import jsonfile
from inteliplan.runtime.contract import Plan, parse_reply, split_training_text, system_skills, user_turn_problem
from inteliplan.runtime.errors import DataError, ReplyParseError, closest
from inteliplan.runtime.llm.model import Packing
from inteliplan.runtime.llm.tokenizer import TextTokenizer

IGNORE = -100


@dataclass(frozen=True)
class Example:
    ids: tuple[int, ...]
    n_prompt: int  # tokens before the supervised reply
    group: int = 0  # which dataset it came from: samples of one dataset share their system prompt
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


ROW_KEYS = ("messages", "meta")  # meta: datagen's record of how the sample was made; not trained on
MESSAGE_KEYS = ("role", "content")


def read_jsonl(path: Path) -> list[dict]:
    """The samples of a dataset file, each checked against the contract (`_check_row`): a sample
    the runtime could never prompt for or parse teaches the adapter nothing it will use."""
    rows = [_check_row(row, path, n) for n, row in jsonfile.read_jsonl(path, "dataset file")]
    if not rows:
        raise DataError(str(path), 0, "at least one sample")
    return rows


def _check_row(row, path: Path, n: int) -> dict:
    def fail(expected: str):
        return DataError(str(path), n, expected)

    if not isinstance(row, dict):
        raise fail(f'an object with a non-empty "messages" list, not {type(row).__name__}')
    for key in row:
        if key not in ROW_KEYS:
            raise fail(f"the keys {', '.join(ROW_KEYS)}, not {key!r}{closest(key, ROW_KEYS)}")
    msgs = row.get("messages")
    if not isinstance(msgs, list) or not msgs:
        raise fail('an object with a non-empty "messages" list')
    for k, m in enumerate(msgs):
        if not isinstance(m, dict) or set(m) != set(MESSAGE_KEYS) or not isinstance(m["content"], str) \
                or m["role"] not in ("system", "user", "assistant"):
            raise fail(f"messages[{k}]: an object with a role (system, user or assistant) and a string content")
    if msgs[-1]["role"] != "assistant":
        raise fail("the last message to be the assistant's reply")
    skills = system_skills(msgs[0]["content"]) if msgs[0]["role"] == "system" else None
    for k, m in enumerate(msgs):
        problem = _contract_problem(m, skills)
        if problem:
            raise fail(f"messages[{k}] ({m['role']}): {problem}")
    return row


def _contract_problem(message: dict, skills: dict[str, int] | None) -> str | None:
    """What keeps a message from being one the contract writes: a user turn of the five fields,
    a reply in the action grammar that calls only the skills its system message lists."""
    if message["role"] == "user":
        return user_turn_problem(message["content"])
    if message["role"] != "assistant":
        return None
    try:
        reply = parse_reply(message["content"])
    except ReplyParseError as e:
        return f"a reply in the action grammar ({e.expected} at {e.pos})"
    for action in reply.actions if isinstance(reply, Plan) and skills is not None else ():
        if skills.get(action.skill) != len(action.args):
            listed = ", ".join(f"{n}/{a}" for n, a in skills.items())
            return f"only the skills the system message lists ({listed}), not {action.render()}"
    return None


def encode(rows: list[dict], tok: TextTokenizer, max_len: int, source: str, group: int = 0) -> list[Example]:
    out = []
    for n, row in enumerate(rows, 1):
        prompt, completion = split_training_text(row["messages"], tok.chat_template)
        p_ids, c_ids = tok.encode(prompt), tok.encode(completion)
        if len(p_ids) + len(c_ids) > max_len:
            raise DataError(source, n, f"a sample of at most max_len={max_len} tokens, "
                            f"got {len(p_ids) + len(c_ids)}; raise --max-len")
        out.append(Example(tuple(p_ids + c_ids), len(p_ids), group))
    return out


@dataclass(frozen=True)
class Batch:
    """Rows of tokens for one forward: the samples padded to one width (`pad`), or all packed into
    a single row behind their shared prefix (`pack`)."""

    ids: torch.Tensor  # [rows, T]
    labels: torch.Tensor  # [rows, T], IGNORE outside the replies
    bottoms: torch.Tensor | None  # [rows, T, dim]: the cached frozen bottom, if any
    packing: Packing | None  # None: one sample a row, causal from position 0
    members: tuple[Example, ...] = ()  # the samples, in row (padded) or packing (packed) order

    @property
    def prefix(self) -> int:
        """The shared prefix's width: 0 when padded."""
        return 0 if self.packing is None else self.packing.prefix

    @property
    def spans(self) -> list[tuple[int, slice]]:
        """Where each sample's own tokens after the prefix lie: (row, columns)."""
        if self.packing is None:
            return [(i, slice(0, len(e.ids))) for i, e in enumerate(self.members)]
        spans, o = [], self.prefix
        for n in self.packing.lengths:
            spans.append((0, slice(o, o + n)))
            o += n
        return spans

    @property
    def sample_tokens(self) -> int:
        """The samples' own tokens: no padding, a shared prefix counted per sample."""
        return sum(len(e.ids) for e in self.members)

    @property
    def supervised(self) -> int:
        return int((self.labels != IGNORE).sum())

    def per_sample(self, hidden: torch.Tensor) -> list[torch.Tensor]:
        """Each sample's rows of `hidden` ([rows, T, dim] from this batch): [len(ids), dim]."""
        return [torch.cat([hidden[row, : self.prefix], hidden[row, cols]]) for row, cols in self.spans]


def _labels(e: Example, a: int) -> torch.Tensor:
    """Next-token labels for tokens a.. of `e`: position t predicts token t+1, supervised inside
    the reply only."""
    labels = torch.full((len(e.ids) - a,), IGNORE, dtype=torch.long)
    labels[e.n_prompt - 1 - a: len(e.ids) - 1 - a] = torch.tensor(e.ids[e.n_prompt:])
    return labels


def pad(batch: list[Example], pad_id: int) -> Batch:
    """One sample a row, right-padded (`--no-packing`, and the reference the packed rows match)."""
    width = max(len(e.ids) for e in batch)
    ids = torch.full((len(batch), width), pad_id, dtype=torch.long)
    labels = torch.full((len(batch), width), IGNORE, dtype=torch.long)
    for i, e in enumerate(batch):
        ids[i, : len(e.ids)] = torch.tensor(e.ids)
        labels[i, : len(e.ids)] = _labels(e, 0)
    bottoms = None
    if batch[0].bottom is not None:
        bottoms = torch.zeros(len(batch), width, batch[0].bottom.shape[-1], dtype=batch[0].bottom.dtype)
        for i, e in enumerate(batch):
            bottoms[i, : len(e.ids)] = e.bottom
    return Batch(ids, labels, bottoms, None, tuple(batch))


def shared_prefix(batch: list[Example]) -> int:
    """Tokens every sample starts with (the system prompt), stopping before any supervised label."""
    first = batch[0].ids
    n = min(e.n_prompt for e in batch) - 1  # the position predicting a reply's first token stays per sample
    for e in batch[1:]:
        k = 0
        while k < n and e.ids[k] == first[k]:
            k += 1
        n = k
    return max(n, 0)


def prefix_groups(batch: list[Example]) -> list[list[int]]:
    """Indices grouped by a shared prefix (samples of one template share their system prompt).

    A group of n samples with prefix p computes (n-1)*p fewer tokens than padding; a sample joins the
    group where that saving grows most, or starts its own."""
    groups: list[tuple[list[int], int]] = []  # (members, their shared prefix)
    for i, e in enumerate(batch):
        best, gain, joined = None, 0, 0
        for k, (members, p) in enumerate(groups):
            q = min(p, shared_prefix([batch[members[0]], e]))
            saving = len(members) * q - (len(members) - 1) * p
            if saving > gain:
                best, gain, joined = k, saving, q
        if best is None:
            groups.append(([i], e.n_prompt - 1))
        else:
            groups[best] = ([*groups[best][0], i], joined)
    return [members for members, _ in groups]


def _packed(members: list[Example]) -> Batch:
    """The shared prefix once, then each sample's remainder, in one row. Same loss as `pad`, with
    no padding and the system prompt (more than half of a planner sample) computed once."""
    p = shared_prefix(members)
    ids, labels = list(members[0].ids[:p]), [torch.full((p,), IGNORE)]
    for e in members:
        ids += e.ids[p:]
        labels.append(_labels(e, p))
    bottoms = None
    if members[0].bottom is not None:  # the prefix's rows are the same in every member's bottom
        bottoms = torch.cat([members[0].bottom[:p], *(e.bottom[p:] for e in members)])[None]
    return Batch(torch.tensor([ids], dtype=torch.long), torch.cat(labels)[None], bottoms,
                 Packing(p, tuple(len(e.ids) - p for e in members)), tuple(members))


def pack(batch: list[Example]) -> list[Batch]:
    """One packed row per group of samples that share a prefix (`prefix_groups`)."""
    return [_packed([batch[i] for i in g]) for g in prefix_groups(batch)]
