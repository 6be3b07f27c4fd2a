"""Grammar-constrained decoding of the `<robot>` reply, at the token level.

A reply grammar becomes a character automaton: a forced prefix, then either a plan (calls
from a fixed set, separated by ", "), or one of a list of messages. Without a message list, a
message is free text that starts with an upper-case letter and runs to the end token without a
newline. The allowed tokens in a state are found by walking the tokenizer's vocabulary trie and
the automaton together. Stretches with a single legal continuation are returned by `forced()` and
fed without sampling (jump-forward): a message is mostly forced. Length budgets guarantee the
reply finishes: with the constraint on, every output parses.

The decoder knows no domain: what a call means, which calls may come next and when a plan may
end are the caller's `PlanRules` (the planner hands it the round's `contract.round.Preconditions`).
"""

from __future__ import annotations

import copy
from collections.abc import Hashable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Protocol

import torch

from inteliplan.runtime.errors import ConfigError
from inteliplan.runtime.llm.tokenizer import TextTokenizer

PLAN_ALPHABET = frozenset("abcdefghijklmnopqrstuvwxyz0123456789_(), <>:")
# The contract's message forms add capitals and sentence punctuation.
REPLY_ALPHABET = PLAN_ALPHABET | frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZ.?")
MAX_MESSAGE_CHARS = 240
class PlanRules(Protocol):
    """What the decoder asks of the rules a plan keeps, call by call. A call is a value of the
    `calls` mapping the constraint was built with (call text -> call); rules are immutable and
    hashable (the decoder memoises by them)."""

    max_steps: int  # the most calls the plan may have

    def legal(self, calls: Mapping[str, Hashable]) -> tuple[str, ...]:
        """The texts of the calls that may come next."""
        ...

    def advance(self, call: Hashable) -> PlanRules:
        """The rules once `call` is in the plan."""
        ...

    def may_end(self) -> bool:
        """Whether the plan is complete here."""
        ...

    def unbounded(self) -> PlanRules:
        """The same rules without `max_steps` (`ReplyConstraint.scope`)."""
        ...


# Added to the log-probability of a plan that ends before it is complete (a required object not
# acted on, or the rules' end conditions unmet), where a dead end or a bound forces the end: as if
# its completion were very unlikely, so that the search prefers any complete plan it finds: about
# what a plan that wanders to the token budget loses.
INCOMPLETE_END = -30.0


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
    trie: Node  # tokens made only of REPLY_ALPHABET characters
    message: torch.Tensor  # bool [V]: tokens allowed inside a message (no newline, not special)
    message_start: torch.Tensor  # bool [V]: tokens that may start a message (upper-case first)
    spaced_start: torch.Tensor  # bool [V]: " X..." tokens that end the prefix and start a message


@lru_cache(maxsize=4)
def token_table(tokenizer: TextTokenizer) -> TokenTable:
    n = tokenizer.vocab_size
    special = tokenizer.special_ids()
    strings = [tokenizer.decode([i]) for i in range(n)]
    trie = Node()
    message = torch.zeros(n, dtype=torch.bool)
    start = torch.zeros(n, dtype=torch.bool)
    spaced = torch.zeros(n, dtype=torch.bool)
    for i, s in enumerate(strings):
        if i in special or not s:
            continue
        if set(s) <= REPLY_ALPHABET:
            trie.insert(s).ids.append(i)
        if "\n" not in s and "\r" not in s and "<" not in s and ">" not in s:
            message[i] = True
            start[i] = s[0].isupper()
            spaced[i] = len(s) > 1 and s[0] == " " and s[1].isupper()
    return TokenTable(strings, trie, message, start, spaced)


@lru_cache(maxsize=256)
def _trie(strings: tuple[str, ...]) -> Node:
    """Cached: the hand rule asks for the same few subsets of a scene's actions again and again."""
    root = Node()
    for s in strings:
        root.insert(s).terminal = True
    return root


# Automaton states: ("P", i) inside the forced prefix; ("A", node) inside an action (the root
# at a body or action start); ("E",) after a complete action; ("S",) after a comma; ("M", node)
# inside one of the round's messages; ("T",) in a free-text message.
class ReplyConstraint:
    def __init__(self, tokenizer: TextTokenizer, prefix: str, calls: Mapping[str, Hashable], rules: PlanRules,
                 budget: int, messages: tuple[str, ...] | None = None, max_actions: int = 16):
        """`prefix`: forced before the body; `calls`: every call a plan may hold (text -> call);
        `rules`: which of them may come next, and when the plan may end; `messages`: the replies
        other than a plan (None: any one-line text); `max_actions`: the grammar's own bound."""
        self.tokenizer, self.table = tokenizer, token_table(tokenizer)
        self.prefix, self.max_actions = prefix, max_actions
        self.action = ""  # the action being written
        self.calls = dict(calls)
        self._legal_memo: dict[PlanRules, tuple[str, ...]] = {}  # shared by forks: same calls
        self.full = _trie(tuple(self.calls))  # the grammar alone, without the rules
        self.pre = rules
        self.root = self._legal_trie()
        self.longest = max(map(len, self.calls))
        self.free = messages is None  # no list: any one-line message
        self.mroot = _trie(tuple(messages or ()))
        self.longest_message = max((len(m) for m in messages or ()), default=0)
        self.state: tuple = ("P", 0)
        self.actions = 0
        self.message_chars = 0
        if budget < len(prefix) + 2:
            raise ConfigError(f"a budget of {budget} tokens cannot hold a reply")
        self.budget = budget
        self.used = 0
        self.eos = tokenizer.eos_ids[0]

    # --- what may start the body (a budget in characters: a token holds at least one) ------
    def _plan_fits(self) -> bool:
        # ... and the rules leave a first action (with nothing to act on, none may be).
        return self.budget - self.used >= self.longest + 3 and bool(self.root.children)

    def _message_fits(self) -> bool:
        # Where no plan may start (Preconditions.blocked), a listed message is the only reply, whatever
        # the budget: the length budget may cut a long one, as it would cut free text.
        fits = self.budget - self.used >= self.longest_message + 2 or not self.root.children
        return bool(self.mroot.children) and fits

    def _free_ok(self) -> bool:
        """Free text: without a message list, or as the way out when nothing listed fits."""
        return self.free or not self._plan_fits() and not self._message_fits()

    def _at_start(self) -> bool:
        return self.state[0] == "P" or self.state == ("A", self.root) and self.actions == 0

    # --- the character automaton -----------------------------------------------------------
    def step(self, state: tuple, ch: str) -> tuple | None:
        kind = state[0]
        if kind == "P":
            if self.prefix[state[1]] != ch:
                return None
            nxt = state[1] + 1
            return ("A", self.root) if nxt == len(self.prefix) else ("P", nxt)
        if kind == "A":
            if state[1] is self.root and self.actions == 0:
                return self._step_start(ch)
            return self._step_action(state[1], ch)
        if kind == "E":
            return ("S",) if ch == "," else None
        if kind == "S":
            return ("A", self.root) if ch == " " else None
        if kind == "M":
            child = state[1].children.get(ch)
            return None if child is None else ("M", child)
        return None if ch in "\n\r<>" else ("T",)

    def walk(self, state: tuple, text: str) -> tuple | None:
        """The state after `text` from `state`, or None where the grammar refuses it."""
        for ch in text:
            state = self.step(state, ch)
            if state is None:
                return None
        return state

    def _step_start(self, ch: str) -> tuple | None:
        if ch in self.mroot.children and self._message_fits():
            return ("M", self.mroot.children[ch])
        if ch.isupper():
            return ("T",) if self._free_ok() else None
        return self._step_action(self.root, ch) if self._plan_fits() else None

    def _step_action(self, node: Node, ch: str) -> tuple | None:
        child = node.children.get(ch)
        if child is None:
            return None
        return ("E",) if child.terminal else ("A", child)

    def _may_continue(self) -> bool:
        """May a comma and another action follow? (The rules must leave one.)"""
        return self._room_for_another(self.actions, self.pre) and bool(self.root.children)

    def _room_for_another(self, actions: int, pre: PlanRules) -> bool:
        """Within the length bound after `actions`, and room for ", " + the longest action + the
        end token after one more token?"""
        return actions < min(self.max_actions - 1, pre.max_steps) and self.budget - self.used - 1 >= self.longest + 3

    def _must_end(self) -> bool:
        left = self.budget - self.used
        if self.state[0] == "E":
            return self.actions >= self.max_actions - 1 or left < self.longest + 3
        if self.state[0] == "M":
            return _message_ends(self.state)
        return self.state[0] == "T" and (self.message_chars >= MAX_MESSAGE_CHARS or left <= 1)

    def done(self) -> bool:
        """Only the end token may follow: its log-probability under the constraint is 0, so the
        decoder can stop here without another forward."""
        return self._must_end()

    def end_penalty(self) -> float:
        """What ending here costs beyond the end token's own log-probability (INCOMPLETE_END)."""
        return INCOMPLETE_END if self.state[0] == "E" and not self.pre.may_end() else 0.0

    def _may_end(self) -> bool:
        """A plan: once the rules let it end, or when the budget leaves no room for another
        action. A listed message: once it is complete."""
        if self.state[0] == "M":
            return self.state[1].terminal
        return self.state[0] == "E" and (self.pre.may_end() or not self._may_continue())

    # --- tokens ---------------------------------------------------------------------------
    def allowed_tokens(self) -> list[int]:
        """Tokens the automaton accepts from here (walking the token trie with it)."""
        found: list[int] = []
        stack = [(self.table.trie, self.state, self.action)]
        while stack:
            tnode, g, act = stack.pop()
            for ch, child in tnode.children.items():
                g2 = self.step(g, ch)
                if g2 is None:
                    continue
                if g2 == ("S",) and not self._continues_after(act):
                    continue  # a token that crosses an action's end must leave room for the next
                found += child.ids
                if child.children:
                    grown = act + ch if g2[0] == "E" or g2[0] == "A" and g2[1] is not self.root else act
                    stack.append((child, g2, grown))
        return found

    def _continues_after(self, act: str) -> bool:
        """May a comma follow where the action `act` ends inside the token being walked ("" where
        it ended before: the constraint's own state says)? The rules after it must leave an
        action to write, or the plan would be stranded after the comma."""
        if not act:
            return self._may_continue()
        pre = self.pre.advance(self.calls[act])
        return self._room_for_another(self.actions + 1, pre) and bool(self._legal(pre))

    def candidates(self) -> torch.Tensor | None:
        """The allowed ids when they are a short list, so that the LM head runs on those rows
        only; None where free text is possible and the full mask is needed."""
        if self._must_end():
            return torch.tensor([self.eos])
        if self.state[0] == "T" or self._at_start() and self._free_ok():
            return None
        ids = self.allowed_tokens()
        if self._may_end():
            ids.append(self.eos)
        return torch.tensor(sorted(set(ids)), dtype=torch.long)

    def scope(self, ids: torch.Tensor) -> torch.Tensor:
        """`ids` and the tokens that only the preconditions rule out here. A plan's score is
        normalised over these, so that what the rules cut still counts against it: a plan that
        survives only because the rules steered it (the unreachable apple's fetch turned into
        `go(kitchen_counter), open(cupboard), ...`) scores what the model gave it, and loses to
        the message the round called for."""
        if self._must_end() or self.state[0] not in "AES" or self.root is self.full:
            return ids  # nothing the rules cut here (no rule narrows the trie: the same node)
        cut = set(self._unruled().allowed_tokens()) - set(ids.tolist())
        return torch.cat([ids, torch.tensor(sorted(cut), dtype=torch.long)]) if cut else ids

    def _unruled(self) -> ReplyConstraint:
        """This point of the reply under the grammar alone, the preconditions off."""
        twin = copy.copy(self)
        twin.root = self.full
        twin.pre = self.pre.unbounded()  # the length bound is a rule too
        if self.state[0] == "A":
            twin.state = ("A", _node_at(self.full, self.action))
        return twin

    def mask(self, logits: torch.Tensor) -> torch.Tensor:
        allowed = torch.zeros_like(logits, dtype=torch.bool)
        if self._must_end():
            allowed[self.eos] = True
        elif self.state[0] == "T":
            allowed |= self.table.message
            allowed[self.eos] = True
        else:
            ids = self.allowed_tokens()
            if ids:
                allowed[torch.tensor(ids)] = True
            if self._at_start() and self._free_ok():
                if self.state == ("A", self.root):
                    allowed |= self.table.message_start
                if self.state == ("P", len(self.prefix) - 1):
                    allowed |= self.table.spaced_start
            if self._may_end():
                allowed[self.eos] = True
        return logits.masked_fill(~allowed, float("-inf"))

    def advance(self, token: int) -> None:
        for ch in self.table.strings[token]:
            nxt = self.step(self.state, ch)
            if nxt is None:
                raise ValueError(f"token {token} ({self.table.strings[token]!r}) breaks the grammar")
            if nxt[0] == "E" or nxt[0] == "A" and nxt[1] is not self.root:
                self.action += ch
            if nxt[0] == "E":
                self._finish_action()
            if nxt[0] == "T":
                self.message_chars += 1
            self.state = nxt
        self.used += 1

    def _finish_action(self) -> None:
        call = self.calls[self.action]
        self.actions += 1
        self.action = ""
        pre = self.pre.advance(call)
        if pre != self.pre:
            self.pre = pre
            self.root = self._legal_trie()  # between actions: no state points into the old trie

    def _legal_trie(self) -> Node:
        return _trie(self._legal(self.pre))

    def _legal(self, pre: PlanRules) -> tuple[str, ...]:
        # Memoised: the token walk asks again at every step for the tokens that end an action.
        if pre not in self._legal_memo:
            self._legal_memo[pre] = pre.legal(self.calls)
        return self._legal_memo[pre]

    def fork(self) -> ReplyConstraint:
        """An independent copy (the tries, the token table and the immutable rules are shared)."""
        return copy.copy(self)

    def start_kinds(self) -> dict[str, list[int]]:
        """Before the body's first character: the allowed tokens grouped by the kind of reply
        they begin ("plan" or "message"); empty elsewhere, and where free text is allowed."""
        if not self._at_start() or self._free_ok():
            return {}
        groups: dict[str, list[int]] = {}
        for token in self.allowed_tokens():
            state = self.walk(self.state, self.table.strings[token])
            if state[0] == "P" or state == ("A", self.root):
                continue  # the prefix's last space alone: the kind is still open
            groups.setdefault("message" if state[0] in "MT" else "plan", []).append(token)
        return groups

    def forced(self) -> list[int]:
        """Tokens for the single legal continuation, up to a safe token boundary."""
        text, end = self._forced_text()
        if not text:
            return []
        # (A SentencePiece vocabulary has no pre-tokenizer: its words start at a space, where a
        # piece spanning a space makes the split merely non-canonical.)
        starts = self.tokenizer.word_starts(text)
        # The last word could merge with what the model writes next, so leave it; unless the
        # text ends the reply (only the end token can follow, and it merges with nothing).
        safe = text if _message_ends(end) else text[: starts[-1]] if len(starts) > 1 else ""
        if not safe:
            return []
        ids = self.tokenizer.encode(safe)
        for t in ids:
            self.advance(t)
        return ids

    def _forced_text(self) -> tuple[str, tuple]:
        """The single legal continuation from here, and the state after it. Inside an action,
        only where the grammar alone leaves one way on: where the preconditions narrowed it to
        one, the token is sampled, so that its score counts what they cut (see `scope`)."""
        out, state = [], self.state
        full = _node_at(self.full, self.action) if state[0] == "A" else None
        while True:
            if state[0] == "P":
                ch = self.prefix[state[1]]
            elif state[0] == "S":
                ch = " "
            elif state[0] in "AM" and state[1] is not self.root and _single(state[1]) \
                    and (state[0] == "M" or _single(full)):
                ch = next(iter(state[1].children))
            else:
                return "".join(out), state
            out.append(ch)
            full = full.children[ch] if full is not None and state[0] == "A" else full
            state = self.step(state, ch)
            if state[0] == "E":
                return "".join(out), state


def _node_at(root: Node, text: str) -> Node:
    for ch in text:
        root = root.children[ch]
    return root


def _single(node: Node) -> bool:
    """One way on, and not the end of an action."""
    return len(node.children) == 1 and not node.terminal


def _message_ends(state: tuple) -> bool:
    """A listed message is complete here, and no longer one continues it."""
    return state[0] == "M" and state[1].terminal and not state[1].children
