"""All of one round's rules in one object: the scene's vocabulary, the objects a plan must act
on, the messages the robot may send, and the preconditions the plan keeps step by step. Pure
Python (no torch): the token layer (`runtime/llm/constrained.py`) walks it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from inteliplan.runtime.contract.grammar import Action, Vocabulary
from inteliplan.runtime.contract.inputs import PromptInputs
from inteliplan.runtime.contract.messages import reply_messages
from inteliplan.runtime.contract.request import parts_in_view, read, read_cues
from inteliplan.runtime.contract.rules import (
    RoundPlaces,
    asks_disposal,
    chosen_instances,
    first_request,
    mentioned_locations,
    names_destination,
    plan_objects,
    required_objects,
    round_places,
    round_texts,
    unchosen_instances,
    undecided_candidates,
    unreachable_objects,
)
from inteliplan.runtime.skills import SKILLS, Hand, after, misplaced, problem
from inteliplan.runtime.template import Template

MAX_ACTIONS = 16


@dataclass(frozen=True)
class RoundRules:
    vocab: Vocabulary
    required: tuple[str, ...]
    messages: tuple[str, ...]
    preconditions: Preconditions

    @staticmethod
    def for_round(inputs: PromptInputs, template: Template, progress: bool = True) -> RoundRules:
        pre = Preconditions.for_round(inputs, template, progress)
        messages = reply_messages(inputs, template)
        if pre.blocked and not messages:  # nothing left to say (said in an earlier turn): a plan may try
            pre = replace(pre, blocked=False)
        return RoundRules(Vocabulary.for_scene(template, plan_objects(inputs)), tuple(pre.requested), messages, pre)


@dataclass(frozen=True)
class Preconditions:
    """The skills' preconditions that the prompt lets the decoder know, and where the plan has
    got to with them (each rule, and what it fixed in evaluation, is a row of docs/decoding.md):
    - the skills' own checks (`runtime/skills.py`): `pick` only with an empty hand, `place`
      only of what the hand holds;
    - an object this plan has placed is not picked again;
    - no `pick` of an object `<feasibility>` marks out of reach;
    - a container is closed unless `<state>` says it stands open: `place` into it only while
      open, `open` only when closed, `close` only when open, and both with an empty hand (the
      gripper works the handle);
    - where the round requires objects (`contract.required_objects`, and the one candidate of a
      kind the request sends somewhere: `_sole_candidates`), `pick` only those: the robot
      fetches nothing the person did not ask for;
    - of several instances, `pick` only the one the person chose by side
      (`contract.unchosen_instances`);
    - `place`, `go`, `open` and `close` only where the round gives a reason
      (`contract.round_places`); the person is one only where they asked for something to come
      to them (`contract.asks_delivery`), or where the request's last clause sends the robot
      back ("..., then come back": `Parts.end_at`);
    - of several candidates for a category, `pick` none the person has not chosen
      (`contract.undecided_candidates`);
    - a thing the request sends to one place (`Parts.targets`: "the 7up to the table and the
      apple to me") is placed there only, and carried only there; nothing is placed in the
      container the request takes things out of ("take out the lime soda from the drawer"); a plan ends where the
      request's last clause sends the robot (`Parts.end_at`: "..., then come back to me");
    - where the task names a destination (`contract.names_destination`), asks for something to
      be thrown away (`contract.asks_disposal`) or to be brought (a verb of bringing, the
      language file's `delivery_verbs`), or sends a thing somewhere (`Parts.moves`: "go grab the
      granola bar for me", "a bottle of water would be great"), the plan does not end holding
      what it picked; nor, held before the plan, a thing the request sends to a place ("bring it
      to me": `Parts.targets` by `parts_in_view`); and where the request sends things
      (`Parts.moves`), a plan that put none down and opened no container to look in is not done;
    - no `search` where the robot stands at a container this plan has not opened: the camera
      cannot see into it; and none of a thing vision sees: it is picked where it stands;
    - a `close` only where the person said to close something, or of a container this plan put
      something in (Table III's put in the drawer): a drawer opened to look in stays open;
    - a container the request says to close (`Parts.shut`: "..., then close the drawer") is
      not left open at the end;
    - a `pick` where its object stands (by `<vision>`) and a `place` at its target, as the
      strict world scores a plan (`skills.misplaced`): a pick leaves the robot where its
      object stood, a search where it found it; where that is not known, the rule waits for a
      `go`. A drive with an empty hand goes where a thing to pick stands (or a container, or a
      place the task names in turn; anywhere where vision did not place such a thing), and with
      what the plan picked in hand, where the round puts things (`_drives_to_work`).

    And the progress rules (`progress`), so that a plan cannot wander to the token budget:
    - no `go` to where the robot already stands (but as the first action: a recovery may
      re-approach the surface it looked at), and no two `go` in a row, but from one place the
      task names to the next (`visit_places`);
    - no `go` with a full hand to a closed container: the hand can neither open it nor place
      into it (a plan that drove there had no next action);
    - a `turn` is followed by a `search` (a plan does not end on one either);
    - no action twice with nothing changed in the world in between (the hand, what is placed,
      what is open): driving back to look again where nothing moved is a loop;
    - at most `max_steps` actions (`step_bound`: what the round's objects and places can need);
    - nothing more once the plan may end where the request's last clause sends the robot;
    - no drive, look or pick once every thing the round asks for is placed, where the round asks
      for nothing else (`asks_only_for`), but a drive to where the request ends: a plan that has
      done it all can only wander on (it drove back to search for the energy bar it had just
      put down).
    Where the rules leave no next action (a dead end: the hand holds what may be placed nowhere
    yet), or the bound is reached, the plan may end there; its end token then scores against the
    continuations the rules cut (`ReplyConstraint.scope`), plus INCOMPLETE_END, so that such a
    plan cannot outscore a complete one the search finds. It is incomplete, never wandering.
    """

    holding: str | None = None
    containers: frozenset[str] = frozenset()
    barred: frozenset[str] = frozenset()  # never picked: out of reach, or an instance not chosen
    requested: frozenset[str] = frozenset()  # empty: the round names nothing it requires
    places: RoundPlaces | None = None  # None: anywhere the grammar allows
    release: bool = False  # the plan may not end holding what it picked
    placed: frozenset[str] = frozenset()
    opened: frozenset[str] = frozenset()
    fresh: bool = False  # the hand holds what this plan picked
    at: str | None = None  # where the robot stands; None: not known (after a pick)
    progress: bool = True  # the progress rules on
    last: str | None = None  # the skill of the plan's last action
    tried: frozenset[tuple] = frozenset()  # (action, world state) pairs this plan has done
    visits: frozenset[str] = frozenset()  # places the task names in turn: go from one to the next
    steps: int = 0
    max_steps: int = MAX_ACTIONS
    missing: frozenset[str] = frozenset()  # required objects no action of the plan has named yet
    stands: tuple[tuple[str, str], ...] = ()  # (object, where vision saw it): picks happen there
    blocked: bool = False  # all vision sees of something asked about is barred: only a message
    targets: tuple[tuple[str, str], ...] = ()  # (object, the one place the request sends it): placed only there
    end_at: str | None = None  # where the request sends the robot last ("..., then come back to me")
    may_shut: bool = True  # the person said to close something: any open container may be closed
    filled: frozenset[str] = frozenset()  # containers this plan placed something in
    only_requested: bool = False  # the round asks for nothing beyond `requested` (`asks_only_for`)
    kept: frozenset[str] = frozenset()  # never put down: the request asks to keep them in hand (`Parts.kept`)
    taken_from: str | None = None  # the container the request takes things out of: nothing goes back in
    sends: bool = False  # the request sends things somewhere (`Parts.moves`): a plan puts one down
    looked_in: bool = False  # this plan opened a container (the episode looks at what is inside)
    released: bool = False  # this plan put something down (a flag, not `placed`: the GBNF keeps it)
    shut: frozenset[str] = frozenset()  # containers the request says to close (`Parts.shut`): closed at the end
    seen: frozenset[str] = frozenset()  # what vision reports where it stands: never searched for

    @staticmethod
    def for_round(inputs: PromptInputs, template: Template, progress: bool = True) -> Preconditions:
        """The rules as this round's inputs set them."""
        lang = template.lang
        barred = {*unreachable_objects(inputs), *unchosen_instances(inputs, template),
                  *undecided_candidates(inputs, template)}
        targets, places = _targets(inputs, template), round_places(inputs, template)
        requested = frozenset(required_objects(inputs, template)) | _sole_candidates(inputs, targets, frozenset(barred))
        return Preconditions(inputs.state.holding, frozenset(template.containers), frozenset(barred),
                             requested, places,
                             names_destination(inputs, template) or asks_disposal(first_request(inputs), lang)
                             or read_cues(first_request(inputs), lang).delivery_verb
                             or bool(read(first_request(inputs), template).parts.moves),
                             opened=frozenset(inputs.state.open), at=inputs.state.location,
                             progress=progress, visits=visit_places(inputs, template),
                             max_steps=step_bound(requested, places, inputs.state.holding) if progress else MAX_ACTIONS,
                             missing=requested,
                             stands=_stands(inputs, template, requested),
                             blocked=all_barred(inputs, frozenset(barred)), targets=targets,
                             end_at=_end_at(inputs, template),
                             only_requested=asks_only_for(inputs, template, requested),
                             kept=_kept(inputs, template), taken_from=_taken_from(inputs, template),
                             sends=_sends(inputs, template), shut=_shut(inputs, template),
                             seen=frozenset(i.name for s in inputs.vision for i in s.instances),
                             may_shut=any(s.intent == "close" for t in round_texts(inputs)
                                          for s in read(t, template).steps))

    @staticmethod
    def hand_only(containers: frozenset[str], required: frozenset[str] = frozenset()) -> Preconditions:
        """Without a round: the hand and container rules, picks only of `required`."""
        return Preconditions(containers=containers, requested=required, missing=required)

    # --- what the decoder asks (`llm.constrained.PlanRules`) ----------------------------------
    def legal(self, calls: dict[str, tuple[str, tuple[str, ...]]]) -> tuple[str, ...]:
        """The calls of `calls` (text -> (skill, args)) that may come next; a skill whose
        definition names a `then` only where such a call may follow it (a turn before a search)."""
        return tuple(text for text, call in calls.items() if self.allows(*call)
                     and (not self.progress or not SKILLS[call[0]].then or self._then_follows(calls, call)))

    def _then_follows(self, calls: dict, call: tuple) -> bool:
        nxt, after = SKILLS[call[0]].then, self.after(*call)
        return any(c[0] == nxt and after.allows(*c) for c in calls.values())

    def advance(self, call: tuple[str, tuple[str, ...]]) -> Preconditions:
        return self.after(*call)

    def unbounded(self) -> Preconditions:
        """The same rules without the length bound (the bound is a rule too: `ReplyConstraint.scope`)."""
        return replace(self, max_steps=MAX_ACTIONS)

    def may_end(self) -> bool:
        """Every required object acted on, nothing left in hand that must go, no `then` owed."""
        owed = self.progress and self.last is not None and SKILLS[self.last].then is not None
        there = self.end_at is None or self.at == self.end_at
        # a thing held before the plan that the request sends somewhere ("bring it to me") goes there too
        sent = self.holding is not None and self.holding in dict(self.targets)
        # a request that sends things is not done by a plan that put none down ("help me clean up
        # the spill": a drive to the sponge, and an end), but one that opened a container to look in
        idle = self.sends and not self.released and not self.looked_in
        return (not self.missing and not (self.release and self.fresh) and not sent and not idle and not owed
                and there and not self._left_open())

    def allows(self, skill: str, args: Sequence[str]) -> bool:
        if self.blocked:
            return False
        return self.keeps_preconditions(skill, args) and (not self.progress or self.makes_progress(skill, args))

    def makes_progress(self, skill: str, args: Sequence[str]) -> bool:
        return self.progress_problem(skill, args) is None

    def progress_problem(self, skill: str, args: Sequence[str]) -> str | None:
        """Which progress rule the action would break, or None."""
        if self.steps >= self.max_steps:
            return "longer than the round needs"
        if self.end_at is not None and self.steps > 0 and self.holding is None and self.may_end():
            return "done where the request ends"
        if (skill, tuple(args), self._state()) in self.tried:
            return "a repeat with nothing changed"
        definition = SKILLS[skill]
        # but a drive to where the request ends ("..., then come back here")
        wanders = definition.drives and args[0] != self.end_at or definition.looks or definition.grasps
        if wanders and self._all_placed():
            return "every thing asked for is placed"
        then = SKILLS[self.last].then if self.last else None
        if then and skill != then:
            return f"a {self.last} no {then} follows"
        drives = SKILLS[skill].drives
        if drives and self.last is not None and SKILLS[self.last].drives and not {self.at, args[0]} <= self.visits:
            return f"two {skill} in a row"
        if drives and args[0] == self.at and self.steps > 0:  # a first drive may re-approach
            return f"a {skill} to where it stands"
        if drives and self.holding is not None and args[0] in self.containers - self.opened:
            return f"a {skill} with a full hand to a closed container"  # it can neither open nor fill it
        return None

    def _state(self) -> tuple:
        return self.holding, self.placed, self.opened  # the world, not where the robot stands

    def keeps_preconditions(self, skill: str, args: Sequence[str]) -> bool:
        """The skill's own check of the hand and the containers, and the round's rules that bound it."""
        if problem(self._hand(), Action(skill, tuple(args)), self.containers):
            return False
        definition = SKILLS[skill]
        if definition.grasps and not (args[0] not in self.placed | self.barred and self._requested(args[0])
                                      and not self._shut_destinations()):
            return False
        if definition.bound and not self._may(definition.bound[0], args[definition.bound[1]]):
            return False
        if definition.releases and (dict(self.targets).get(args[0], args[-1]) != args[-1] or args[0] in self.kept
                                    or args[-1] == self.taken_from):
            return False
        if definition.shuts and not (self.may_shut or args[0] in self.filled):
            return False
        # a place's target is known wherever the robot stands; a pick's place only from vision
        if (self.stands or definition.releases) and misplaced(Action(skill, tuple(args)), self.at,
                                                             dict(self.stands).get(args[0])):
            return False
        if self.stands and definition.drives and not self._drives_to_work(args[0]):
            return False
        if definition.reveals == "object" and args[0] in self.seen:
            return False  # a search finds what vision has not: one it sees is picked where it stands
        return not (definition.looks and self.at in self.containers - self.opened)

    def _drives_to_work(self, place: str) -> bool:
        """With an empty hand, a drive goes where a thing the plan may still pick stands, to a
        container, or to a place the task names in turn; anywhere where one of those things
        stands somewhere vision did not say (a search may be needed). With what the plan picked
        in hand, it goes where the round puts things."""
        if place in self.visits:
            return True
        if self.holding is not None:  # what this plan picked goes where the round puts things
            target = dict(self.targets).get(self.holding)
            if self.fresh and target is not None:
                return place == target
            return not self.fresh or self.places is None or place in self.places.destinations
        if place in self.containers:
            return True
        where = dict(self.stands)
        todo = (self.missing or frozenset(where) - self.barred) - self.placed
        return not todo or any(where.get(o) in (None, place) for o in todo)

    def _all_placed(self) -> bool:
        # a tour's places (`visits`) are those of its things here: each thing placed, it is done
        return (self.only_requested and self.requested <= self.placed and self.holding is None
                and not self._left_open())

    def _left_open(self) -> bool:
        # "..., then close the drawer": a plan that leaves it open has not done the last part
        return bool(self.shut & self.opened)

    def _requested(self, obj: str) -> bool:
        return not self.requested or obj in self.requested

    def _shut_destinations(self) -> frozenset[str]:
        """Containers the task names that stand closed: a pick waits until they are open, since
        the hand that holds something cannot open them (every datagen plan opens them first)."""
        if self.places is None:
            return frozenset()
        return (self.places.destinations & self.containers) - self.opened

    def _hand(self) -> Hand:
        return Hand(self.holding, self.opened, self.at)

    def _may(self, kind: str, where: str) -> bool:
        return self.places is None or where in getattr(self.places, kind)

    def after(self, skill: str, args: Sequence[str]) -> Preconditions:
        moved = self._after(skill, args)
        if not self.progress:
            return moved
        return replace(moved, last=skill, steps=self.steps + 1,
                       tried=self.tried | {(skill, tuple(args), self._state())})

    def _after(self, skill: str, args: Sequence[str]) -> Preconditions:
        moved = after(self._hand(), Action(skill, tuple(args)))
        new = replace(self, holding=moved.holding, opened=moved.open, at=moved.at, missing=self.missing - set(args),
                      looked_in=self.looked_in or bool(moved.open - self.opened))
        definition = SKILLS[skill]
        if self.stands and (definition.grasps or definition.reveals == "object"):  # where the object stood
            new = replace(new, at=dict(self.stands).get(args[0], new.at))
        if definition.grasps:  # the hand holds what this plan took; the strict world picks where the robot stands
            return replace(new, fresh=True, at=new.at or self.at)
        if definition.releases:
            filled = self.filled | ({args[-1]} & self.containers)
            return replace(new, placed=self.placed | {args[0]}, fresh=False, filled=filled, released=True)
        return new


def _stands(inputs: PromptInputs, template: Template, requested: frozenset[str]) -> tuple[tuple[str, str], ...]:
    """Where each thing to pick stands: where vision saw it, or, for a required thing vision did
    not see, the one place the request names as where it is ("I left the seven up in the
    drawer, could you get it": the pick happens at the drawer), else the one container it names
    that it sends nothing to ("close the drawer after taking out the granola bar"). Only in a
    round with no history: guidance may have moved it since ("I put it on the table")."""
    seen = {(i.name, i.location) for s in inputs.vision for i in s.instances}
    request = read(first_request(inputs), template)
    parts = request.parts
    sent = {parts.to, *parts.targets.values()}
    inside = [p for p in request.places if p in template.containers and p not in sent]
    where = request.source or (inside[0] if len(inside) == 1 else None)
    if not inputs.history and where is not None:
        placed = {name for name, _ in seen} | {inputs.state.holding}
        seen |= {(o, where) for o in requested - placed}
    return tuple(sorted(seen))


def _later_place(inputs: PromptInputs, template: Template) -> bool:
    """Did the person name a destination after the task, in this round ("no, on the far counter")?"""
    return any(read(text, template).destinations for text in round_texts(inputs)[1:])


def _end_at(inputs: PromptInputs, template: Template) -> str | None:
    """The place the request's last clause sends the robot to (`Parts.end_at`): the plan ends
    there. Where the person named a place later in the round, the rule waits (as `_targets`)."""
    if _later_place(inputs, template):
        return None
    return read(first_request(inputs), template).parts.end_at


def _targets(inputs: PromptInputs, template: Template) -> tuple[tuple[str, str], ...]:
    """Where the request sends each thing it names (`Parts.targets`: "bring the 7up to the table
    and the apple to me"), for each object vision reports of it: such a thing is placed there
    only. Where the person named a place later in the round ("no, on the far counter"), the
    request's places may no longer hold, and the rule waits."""
    if _later_place(inputs, template):
        return ()
    seen: dict[str, set[str]] = {}
    for sighting in inputs.vision:
        seen.setdefault(sighting.name, set()).update(i.location for i in sighting.instances)
    targets = parts_in_view(read(first_request(inputs), template), inputs.state.holding,
                            {n: frozenset(p) for n, p in seen.items()}).targets
    out = {name: place for name, place in targets.items()}
    for s in inputs.vision:
        if s.name in targets:
            out |= {i.name: targets[s.name] for i in s.instances}
    return tuple(sorted(out.items()))


def _sole_candidates(inputs: PromptInputs, targets: tuple[tuple[str, str], ...],
                     barred: frozenset[str]) -> frozenset[str]:
    """The one thing vision sees of a kind the request sends somewhere ("take the chips to the
    far counter, then bring me the paper towels", one bag in view): required with the objects
    the request names, or a named object's requirement would leave it no pick."""
    sent = dict(targets)
    return frozenset(s.instances[0].name for s in inputs.vision if s.is_category and len(s.instances) == 1
                     and s.instances[0].name in sent and s.instances[0].name not in barred)


def _taken_from(inputs: PromptInputs, template: Template) -> str | None:
    """The container the request takes its things out of (`Request.source`: "take out the lime
    soda from the drawer"): a plan that put one back in has undone the task. Where the person
    named a place later in the round, the rule waits (as `_targets`)."""
    source = None if _later_place(inputs, template) else read(first_request(inputs), template).source
    return source if source in template.containers else None


def _sends(inputs: PromptInputs, template: Template) -> bool:
    """Does the request send things somewhere (`Parts.moves`), or a thing it names by no one name
    ("bring me the can that's on the table": `Parts.some_thing`)?"""
    parts = read(first_request(inputs), template).parts
    return bool(parts.moves) or parts.some_thing


def _shut(inputs: PromptInputs, template: Template) -> frozenset[str]:
    """The containers the request says to close (`Parts.shut`)."""
    return read(first_request(inputs), template).parts.shut & frozenset(template.containers)


def _kept(inputs: PromptInputs, template: Template) -> frozenset[str]:
    """The objects the request asks to keep in hand (`Parts.kept`), by the names of the round's
    vision and hand."""
    kept = read(first_request(inputs), template).parts.kept
    seen = {i.name for s in inputs.vision if s.name in kept for i in s.instances}
    return frozenset(kept | seen | ({inputs.state.holding} & kept))


def all_barred(inputs: PromptInputs, barred: frozenset[str]) -> bool:
    """Is everything vision sees of what the round asks about a thing a plan may not pick (out
    of reach, an instance nobody chose, a candidate nobody decided on), with the hand empty?
    Then no plan can do what was asked, and every datagen reply to such a round is a message:
    a plan could only search for what is in view (three searches for three bags of chips
    nobody chose between). One thing in view that may be picked leaves plans open ("never
    mind, bring me the apple instead" after the coke was out of reach)."""
    seen = [s for s in inputs.vision if s.instances]
    return bool(seen) and inputs.state.holding is None and all({i.name for i in s.instances} <= barred for s in seen)


def asks_only_for(inputs: PromptInputs, template: Template, requested: frozenset[str]) -> bool:
    """Does the round ask for nothing beyond the `requested` objects: each thing vision reports
    is one of them (the one instance it sees, or those the person chose), none is a kind or
    several things to choose among, and no count? Then a plan that has placed them all is done."""
    if not requested or read(first_request(inputs), template).parts.counts:
        return False
    chosen = chosen_instances(inputs, template)
    for s in inputs.vision:
        sole = len(s.instances) == 1 and (not s.is_category or s.instances[0].name in requested)
        one = [s.instances[0].name] if sole else []  # a kind's one candidate, where it is required
        names = list(chosen.get(s.name, ())) or one
        if not names or not set(names) <= requested:
            return False
    return True


def visit_places(inputs: PromptInputs, template: Template) -> frozenset[str]:
    """The places a task names to go to, where it names two or more ("the counter, then the
    table"): a plan may drive from one straight on to the next, and on to the person where the
    task has a cue of delivery ("..., and come back here")."""
    task = first_request(inputs)
    named = [loc for loc in mentioned_locations(task, template, sources=False)
             if template.locations[loc].kind != "user"]
    if len(named) < 2:
        return frozenset()
    cued = read_cues(task, template.lang).delivery
    back = [n for n, loc in template.locations.items() if loc.kind == "user" and cued]
    return frozenset(named + back)


def step_bound(requested: frozenset[str], places: RoundPlaces, holding: str | None) -> int:
    """The most actions a plan of this round can need: for each object it must move (the
    required ones and the one in hand, or one where the round names none) a look (turn,
    search), a drive, a pick, a drive and a place (6); for each place the round gives a reason
    to go (`RoundPlaces.stops`), a drive there and an open or a close (2). Every datagen plan
    fits, most with room to spare (tested)."""
    objects = len(requested | ({holding} if holding else set())) or 1
    return min(MAX_ACTIONS, 6 * objects + 2 * len(places.stops))


