"""Grammar-constrained decoding of the `<robot>` reply, at the token level.

The contract's grammar becomes a character automaton: the forced prefix `<robot>: `, then either
a plan, whose every action is one of this scene's legal calls (skill names from the template,
arguments of the right kind that exist in this scene), or a message that starts with an
upper-case letter and runs to the end token without a newline. The allowed tokens in a state are
found by walking the tokenizer's vocabulary trie and the automaton together. Stretches with a
single legal continuation are returned by `forced()` and fed without sampling (jump-forward).
The end token is allowed only where a reply is complete (a plan: once it acts on every object
the round requires, `contract.required_objects`), and length budgets guarantee the reply
finishes: with the constraint on, every output parses.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import product

import torch

from runtime.contract import REPLY_PREFIX, Vocabulary
from runtime.errors import ConfigError
from runtime.llm.tokenizer import TextTokenizer

PLAN_ALPHABET = frozenset("abcdefghijklmnopqrstuvwxyz0123456789_(), <>:")
MAX_ACTIONS = 16
MAX_MESSAGE_CHARS = 240


class Node:
    """A trie node: children by character; `ids` are the tokens that end here."""

    __slots__ = ("children", "ids", "terminal")

    def __init__(self):
        self.children: dict[str, Node] = {}
        self.ids: list[int] = []
        self.terminal = False

    def insert(self, text: str) -> Node:
        node = self
        for ch in text:
            node = node.children.setdefault(ch, Node())
        return node


@dataclass
class TokenTable:
    """Per-tokenizer data, built once: token strings, the plan-alphabet trie, message masks."""

    strings: list[str]
    trie: Node
    message: torch.Tensor  # bool [V]: tokens allowed inside a message (no newline, not special)
    message_start: torch.Tensor  # bool [V]: tokens that may start a message (upper-case first)
    spaced_start: torch.Tensor  # bool [V]: " X..." tokens that end the prefix and start a message


@lru_cache(maxsize=4)
def token_table(tokenizer: TextTokenizer) -> TokenTable:
    n = tokenizer.vocab_size
    special = tokenizer.special_ids()
    strings = [tokenizer.tk.decode([i], skip_special_tokens=False) for i in range(n)]
    trie = Node()
    message = torch.zeros(n, dtype=torch.bool)
    start = torch.zeros(n, dtype=torch.bool)
    spaced = torch.zeros(n, dtype=torch.bool)
    for i, s in enumerate(strings):
        if i in special or not s:
            continue
        if set(s) <= PLAN_ALPHABET:
            trie.insert(s).ids.append(i)
        if "\n" not in s and "\r" not in s and "<" not in s and ">" not in s:
            message[i] = True
            start[i] = s[0].isupper()
            spaced[i] = len(s) > 1 and s[0] == " " and s[1].isupper()
    return TokenTable(strings, trie, message, start, spaced)


def action_strings(vocab: Vocabulary, max_len: int = 64) -> list[str]:
    """Every legal action call in this scene, e.g. `place(apple, drawer)`."""
    out = []
    for skill, kinds in vocab.skills.items():
        for args in product(*(vocab.names(k) for k in kinds)):
            out.append(f"{skill}({', '.join(args)})")
    return [s for s in out if len(s) <= max_len]


# Automaton states: ("P", i) inside the forced prefix; ("A", node) inside an action (the root
# at a body or action start); ("E",) after a complete action; ("S",) after a comma; ("M",) in a
# message.
class ReplyConstraint:
    def __init__(self, tokenizer: TextTokenizer, vocab: Vocabulary, budget: int,
                 required: tuple[str, ...] = ()):
        self.tokenizer, self.table = tokenizer, token_table(tokenizer)
        self.missing = set(required)  # objects the plan must still act on (contract.required_objects)
        self.action = ""  # the action being written
        self.root = Node()
        actions = action_strings(vocab)
        for s in actions:
            self.root.insert(s).terminal = True
        self.longest = max(len(s) for s in actions)
        self.state: tuple = ("P", 0)
        self.actions = 0
        self.message_chars = 0
        if budget < len(REPLY_PREFIX) + 2:
            raise ConfigError(f"a budget of {budget} tokens cannot hold a reply")
        self.budget = budget
        self.used = 0
        self.eos = tokenizer.eos_ids[0]

    # --- the character automaton -----------------------------------------------------------
    def step(self, state: tuple, ch: str) -> tuple | None:
        kind = state[0]
        if kind == "P":
            if REPLY_PREFIX[state[1]] != ch:
                return None
            nxt = state[1] + 1
            return ("A", self.root) if nxt == len(REPLY_PREFIX) else ("P", nxt)
        if kind == "A":
            if state[1] is self.root and ch.isupper() and self.actions == 0:
                return ("M",)
            child = state[1].children.get(ch)
            if child is None:
                return None
            return ("E",) if child.terminal else ("A", child)
        if kind == "E":
            return ("S",) if ch == "," else None
        if kind == "S":
            return ("A", self.root) if ch == " " else None
        return None if ch in "\n\r<>" else ("M",)

    def _may_continue(self) -> bool:
        """Is there room for ", " + the longest action + the end token after one more token?"""
        return self.actions + 1 < MAX_ACTIONS and self.budget - self.used - 1 >= self.longest + 3

    def _must_end(self) -> bool:
        left = self.budget - self.used
        if self.state[0] == "E":
            return self.actions >= MAX_ACTIONS or left < self.longest + 3
        return self.state[0] == "M" and (self.message_chars >= MAX_MESSAGE_CHARS or left <= 1)

    def _may_end_plan(self) -> bool:
        """After a complete action: once the plan acts on every required object, or when the
        budget leaves no room for another action."""
        return self.state[0] == "E" and (not self.missing or not self._may_continue())

    # --- tokens ---------------------------------------------------------------------------
    def allowed_plan_tokens(self, start_actions: bool) -> list[int]:
        """Tokens the automaton accepts from here; without `start_actions`, only those that do
        not enter an action (the prefix's last space)."""
        found: list[int] = []
        stack = [(self.table.trie, self.state)]
        while stack:
            tnode, g = stack.pop()
            for ch, child in tnode.children.items():
                g2 = self.step(g, ch)
                if g2 is None or not start_actions and g2[0] != "P" and g2 != ("A", self.root):
                    continue
                if g2 == ("S",) and not self._may_continue():
                    continue  # a token that crosses an action's end must respect the budget
                found += child.ids
                if child.children:
                    stack.append((child, g2))
        return found

    def candidates(self) -> torch.Tensor | None:
        """The allowed ids when they are a short list (inside a plan), so that the LM head runs
        on those rows only; None where free text is possible and the full mask is needed."""
        if self._must_end():
            return torch.tensor([self.eos])
        at_start = self.state[0] == "P" or self.state == ("A", self.root) and self.actions == 0
        if self.state[0] == "M" or at_start:
            return None
        ids = self.allowed_plan_tokens(start_actions=True)
        if self._may_end_plan():
            ids.append(self.eos)
        return torch.tensor(sorted(set(ids)), dtype=torch.long)

    def mask(self, logits: torch.Tensor) -> torch.Tensor:
        allowed = torch.zeros_like(logits, dtype=torch.bool)
        if self._must_end():
            allowed[self.eos] = True
        elif self.state[0] == "M":
            allowed |= self.table.message
            allowed[self.eos] = True
        else:
            # A first action is only started when the budget is sure to finish it.
            at_start = self.state[0] == "P" or self.state == ("A", self.root) and self.actions == 0
            fits = not at_start or self.budget - self.used >= self.longest + 3
            ids = self.allowed_plan_tokens(start_actions=fits)
            if ids:
                allowed[torch.tensor(ids)] = True
            if self.state == ("A", self.root) and self.actions == 0:
                allowed |= self.table.message_start
            if self.state == ("P", len(REPLY_PREFIX) - 1):
                allowed |= self.table.spaced_start
            if self._may_end_plan():
                allowed[self.eos] = True
        return logits.masked_fill(~allowed, float("-inf"))

    def advance(self, token: int) -> None:
        for ch in self.table.strings[token]:
            nxt = self.step(self.state, ch)
            if nxt is None:
                raise ValueError(f"token {token} ({self.table.strings[token]!r}) breaks the grammar")
            if nxt[0] in ("A", "E"):
                self.action += ch
            if nxt[0] == "E":
                self.actions += 1
                self.missing -= set(self.action[self.action.index("(") + 1:-1].split(", "))
                self.action = ""
            if nxt[0] == "M":
                self.message_chars += 1
            self.state = nxt
        self.used += 1

    def forced(self) -> list[int]:
        """Tokens for the single legal continuation, up to a safe token boundary."""
        text = self._forced_text()
        if not text:
            return []
        chunks = self.tokenizer.tk.pre_tokenizer.pre_tokenize_str(text)
        # The last pre-token chunk could merge with what the model writes next, so leave it.
        safe = text[: chunks[-1][1][0]] if len(chunks) > 1 else ""
        if not safe:
            return []
        ids = self.tokenizer.encode(safe)
        for t in ids:
            self.advance(t)
        return ids

    def _forced_text(self) -> str:
        out, state = [], self.state
        while True:
            if state[0] == "P":
                ch = REPLY_PREFIX[state[1]]
            elif state[0] == "S":
                ch = " "
            elif state[0] == "A" and state[1] is not self.root and len(state[1].children) == 1:
                ch = next(iter(state[1].children))
            else:
                return "".join(out)
            out.append(ch)
            state = self.step(state, ch)
            if state[0] == "E":
                return "".join(out)
