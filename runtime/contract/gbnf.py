"""One round's reply grammar as GBNF, the grammar format of llama.cpp: what a user who runs the
exported adapter in llama.cpp passes as `grammar=`, so that its replies keep to the contract.

The grammar is a finite automaton written out as rules. Its states follow what the skills'
preconditions need through a plan (`round.Preconditions`): what the hand holds, which containers
stand open, whether the hand holds what this plan picked, whether it has put anything down or
opened a container yet, which of the round's required objects the plan has not acted on yet,
and, of the progress rules, those that look one action back: no
`go` to where the last `go` went, no two `go` in a row but between the places the task names in
turn, and a `turn` followed by a `search` (without them a greedy reply can repeat `go(user)` to
the token budget). From each state, the actions the rules allow lead on to the state after them;
a plan may end where the round lets it. Where the robot stands after other actions (and with it
the rules of where a pick, a place and a drive happen), what the plan has placed, the repeats
further back and the length bound are left out: they would multiply the
states by every place and every set of placed objects. So the grammar is a superset of what
`runtime/llm/constrained.py` allows, and every complete reply that decoder can write, it accepts.

The same structure is rendered to GBNF text and read by `accepts`, a small matcher that the tests
use to check the grammar against datagen's replies without llama.cpp.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace

from inteliplan.runtime.contract.grammar import action_calls
from inteliplan.runtime.contract.inputs import REPLY_PREFIX
from inteliplan.runtime.contract.round import Preconditions, RoundRules
from inteliplan.runtime.skills import SKILLS

# A free-text message, where the round lists none and no plan can start: one line that starts
# with an upper-case letter (the contract's messages; `grammar.parse_reply`).
FREE_FIRST = re.compile(r"[A-Z]")
FREE_REST = re.compile(r"[^\n\r<>]*")


@dataclass(frozen=True)
class Ref:
    """A rule's name inside an alternative."""

    name: str


Item = str | Ref  # a literal, or a rule
Alternative = tuple[Item, ...]


@dataclass(frozen=True)
class Gbnf:
    rules: dict[str, tuple[Alternative, ...]]  # "root" first; an empty alternative matches ""
    free: bool  # the body may be a free-text message ("free" is then one of body's rules)

    def text(self) -> str:
        lines = [f"{name} ::= {' | '.join(_alt(a) for a in alts)}" for name, alts in self.rules.items()]
        if self.free:
            lines.append('free ::= [A-Z] [^\\n\\r<>]*')
        return "\n".join(lines) + "\n"


def round_gbnf(rules: RoundRules) -> Gbnf:
    """The grammar of one round's reply: `<robot>: ` and a plan or one of the round's messages."""
    plan = _plan_rules(rules)
    body: list[Alternative] = [(Ref("s0"),)] if "s0" in plan else []
    body += [(m,) for m in rules.messages]
    free = not body
    if free:
        body = [(Ref("free"),)]
    return Gbnf({"root": ((REPLY_PREFIX, Ref("body")),), "body": tuple(body), **plan}, free)


@dataclass(frozen=True)
class _State:
    pre: Preconditions  # progress rules off (this grammar keeps the ones below); `missing` still tracked
    went: str | None = None  # where the plan's last action drove, if it drove (`Skill.drives`)
    owed: str | None = None  # the skill the next action must be (`Skill.then`: a search after a turn)


def _plan_rules(rules: RoundRules) -> dict[str, tuple[Alternative, ...]]:
    """`sN ::= call more | ...` per state that can reach an end; `mN ::= (", " sN)?` or `", " sN`."""
    calls = action_calls(rules.vocab)
    # Without `stands` and `end_at`: where things stand and where a plan ends tie the rules to
    # where the robot is, which is left out.
    start = _State(replace(rules.preconditions, progress=False, at=None, stands=(), end_at=None))
    edges: dict[_State, list[tuple[str, _State]]] = {}
    todo = [start]
    while todo:
        state = todo.pop()
        if state in edges:
            continue
        edges[state] = [(text, _next(state, call)) for text, call in calls.items()
                        if state.pre.allows(*call) and _one_back(state, call, rules.preconditions.visits)]
        todo += [s for _, s in edges[state] if s not in edges]
    live = _live(edges)
    if not _may_go_on(edges[start], live):
        return {}  # no first action leads to an end: a plan has at least one
    names = {s: i for i, s in enumerate(sorted(live, key=lambda s: s != start))}  # the start is s0
    out: dict[str, tuple[Alternative, ...]] = {}
    for state, i in names.items():
        more = _may_go_on(edges[state], live)
        if more:  # a state with no action on is only ever ended in (its m rule is "")
            out[f"s{i}"] = tuple((text, Ref(f"m{names[to]}")) for text, to in edges[state] if to in live)
        if _may_end(state):
            out[f"m{i}"] = ((", ", Ref(f"s{i}")), ()) if more else ((),)
        else:
            out[f"m{i}"] = ((", ", Ref(f"s{i}")),)
    return out


def _one_back(state: _State, call: tuple[str, tuple[str, ...]], visits: frozenset[str]) -> bool:
    """The progress rules that look at the last action only (Preconditions.progress_problem)."""
    skill, args = call
    if state.owed:
        return skill == state.owed
    if SKILLS[skill].drives and state.went is not None:
        return args[0] != state.went and {state.went, args[0]} <= visits
    return True


def _next(state: _State, call: tuple[str, tuple[str, ...]]) -> _State:
    skill, args = call
    after = state.pre.after(skill, args)
    return _State(replace(after, at=None, placed=frozenset()), args[0] if SKILLS[skill].drives else None,
                  SKILLS[skill].then)


def _may_end(state: _State) -> bool:
    return state.pre.may_end() and not state.owed


def _may_go_on(edges: list[tuple[str, _State]], live: set[_State]) -> bool:
    return any(to in live for _, to in edges)


def _live(edges: dict[_State, list[tuple[str, _State]]]) -> set[_State]:
    """The states from which a plan can still end: a rule for any other would be a dead end."""
    live = {s for s in edges if _may_end(s)}
    grew = True
    while grew:
        grew = False
        for s, out in edges.items():
            if s not in live and any(to in live for _, to in out):
                live.add(s)
                grew = True
    return live


def _alt(items: Alternative) -> str:
    if not items:
        return '""'
    return " ".join(i.name if isinstance(i, Ref) else _literal(i) for i in items)


def _literal(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\r", "\\r")
    return f'"{escaped}"'


def accepts(grammar: Gbnf, text: str) -> bool:
    """Whether the grammar derives `text` exactly (depth-first over the rules; they are small)."""
    return len(text) in _ends(grammar, (Ref("root"),), text, 0)


def _ends(grammar: Gbnf, items: Alternative, text: str, pos: int) -> set[int]:
    """The positions where `items`, read from `pos`, can end."""
    ends = {pos}
    for item in items:
        ends = {e for p in ends for e in _item_ends(grammar, item, text, p)}
        if not ends:
            break
    return ends


def _item_ends(grammar: Gbnf, item: Item, text: str, pos: int) -> set[int]:
    if isinstance(item, str):
        return {pos + len(item)} if text.startswith(item, pos) else set()
    if item.name == "free":
        if not FREE_FIRST.match(text, pos):
            return set()
        return {FREE_REST.match(text, pos + 1).end()}
    return {e for alt in grammar.rules[item.name] for e in _ends(grammar, alt, text, pos)}
