"""Training examples from datagen's JSONL, rendered through the contract.

The prompt part comes from `contract.split_training_text`, the same call the runtime makes, so
the loss covers exactly the tokens the runtime will ask the model to write (the `<robot>` reply
and its end token).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch

from runtime import jsonfile
from runtime.contract import Plan, parse_reply, split_training_text, system_skills, user_turn_problem
from runtime.errors import DataError, ReplyParseError, closest
from runtime.llm.tokenizer import TextTokenizer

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
    ids: torch.Tensor  # [B, T]
    labels: torch.Tensor  # [B, T], IGNORE outside the replies
    bottoms: torch.Tensor | None  # [B, T, dim]: the cached frozen bottom, if any
    sample_tokens: int = 0  # the samples' own tokens: no padding, a shared prefix counted per sample
    members: tuple[Example, ...] = ()  # the samples of the rows, in order


@dataclass(frozen=True)
class Shared:
    """Samples that start with the same tokens (a template's system prompt): the prefix once, then
    the remainders right-padded, which attend to the prefix's keys and values and their own."""

    prefix: Batch  # [1, P]: no supervised labels
    rests: tuple[Batch, ...]  # [B_i, R_i] at positions P..P+R_i-1: samples of similar length

    @property
    def sample_tokens(self) -> int:
        return sum(r.sample_tokens for r in self.rests)


def _padded(batch: list[Example], pad_id: int, a: int) -> Batch:
    """Tokens a.. of each sample, right-padded, with next-token labels inside the reply only."""
    width = max(len(e.ids) for e in batch) - a
    ids = torch.full((len(batch), width), pad_id, dtype=torch.long)
    labels = torch.full((len(batch), width), IGNORE, dtype=torch.long)
    bottoms = None
    if batch[0].bottom is not None:
        bottoms = torch.zeros(len(batch), width, batch[0].bottom.shape[-1], dtype=batch[0].bottom.dtype)
    for i, e in enumerate(batch):
        ids[i, : len(e.ids) - a] = torch.tensor(e.ids[a:])
        # position t predicts token t+1: supervise predictions of reply tokens only
        labels[i, e.n_prompt - 1 - a: len(e.ids) - 1 - a] = torch.tensor(e.ids[e.n_prompt:])
        if bottoms is not None:
            bottoms[i, : len(e.ids) - a] = e.bottom[a:]
    return Batch(ids, labels, bottoms, sum(len(e.ids) for e in batch), tuple(batch))


def collate(batch: list[Example], pad_id: int) -> Batch:
    """Right-padded inputs, next-token labels (IGNORE outside the reply) and cached bottoms."""
    return _padded(batch, pad_id, 0)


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


def by_length(batch: list[Example], slack: int = 16) -> list[list[Example]]:
    """Runs of samples, shortest first, whose lengths are within `slack` tokens of the run's first:
    padded to the run's longest, they waste little (padding all to the longest wasted 40%)."""
    runs: list[list[Example]] = []
    for e in sorted(batch, key=lambda e: len(e.ids)):
        if runs and len(e.ids) - len(runs[-1][0].ids) <= slack:
            runs[-1].append(e)
        else:
            runs.append([e])
    return runs


def _prefix(e: Example, p: int) -> Batch:
    """The first p tokens of `e` as a [1, p] batch with no supervised labels."""
    bottom = None if e.bottom is None else e.bottom[None, :p]
    return Batch(torch.tensor([e.ids[:p]], dtype=torch.long), torch.full((1, p), IGNORE), bottom)


def share(batch: list[Example], pad_id: int) -> list[Shared]:
    """One `Shared` per prefix group. Same loss as `collate`, fewer tokens and a smaller attention:
    the system prompt is more than half of a planner sample, and a remainder attends to it and to
    itself only, not to a whole packed row."""
    out = []
    for g in prefix_groups(batch):
        members = [batch[i] for i in g]
        p = shared_prefix(members)
        out.append(Shared(_prefix(members[0], p), tuple(_padded(run, pad_id, p) for run in by_length(members))))
    return out


def unshared(batch: list[Example], pad_id: int) -> list[Shared]:
    """The whole batch right-padded behind an empty prefix (`--no-packing`)."""
    return [Shared(_prefix(batch[0], 0), (collate(batch, pad_id),))]
