"""What a round's inputs imply for its reply: the objects a plan must act on, the instances the
person chose, where there is reason to go. Rules over what the reader (`contract.request`)
read off the person's text; every datagen reply keeps them (tests/runtime/test_contract.py)."""

from __future__ import annotations

from dataclasses import dataclass

from inteliplan.runtime.contract.inputs import PromptInputs, Sighting
from inteliplan.runtime.contract.request import read, read_cues, sent_to
from inteliplan.runtime.language import Language, load_language
from inteliplan.runtime.template import Template


def plan_objects(inputs: PromptInputs) -> tuple[str, ...]:
    """The object names a plan may use in this round: what vision reports, what the
    conversation mentions (guidance may point at something unseen), and what the hand holds."""
    names: list[str] = []
    for s in inputs.vision:
        if not s.is_category:
            names.append(s.name)
        names += [i.name for i in s.instances]
    if inputs.state.holding:
        names.append(inputs.state.holding)
    return tuple(dict.fromkeys(names))


def unreachable_objects(inputs: PromptInputs) -> tuple[str, ...]:
    """What `<feasibility>` marks out of reach (unknown is not out of reach)."""
    return tuple(name for name, ok in inputs.feasibility if ok is False)


def required_objects(inputs: PromptInputs, template: Template | None = None) -> tuple[str, ...]:
    """Objects a plan in this round must act on: each one the request names that vision reports
    exactly once (or in the hand), or the instances the person chose, and nothing marks out of
    reach; and, with the template, what vision did not see where the round names a container
    (it may lie inside). Every plan in the training data acts on them all, and constrained
    decoding ends a plan only once it has: a plan that stops after the first of several
    requested objects is incomplete."""
    blocked = set(unreachable_objects(inputs))
    chosen = chosen_instances(inputs, template)
    inside = bool(template) and any(loc in template.containers for text in round_texts(inputs)
                                    for loc in mentioned_locations(text, template))
    out = []
    for s in inputs.vision:
        if s.name in chosen:
            out += [name for name in chosen[s.name] if name not in blocked]
        elif not s.is_category and len(s.instances) == 1 and s.instances[0].name not in blocked:
            out.append(s.instances[0].name)
        elif not s.is_category and not s.instances and inside:
            out.append(s.name)  # "it's in the drawer": once the plan has opened it, it takes it
    return tuple(dict.fromkeys(out))


def named_side(text: str, lang: Language | None = None) -> str | None:
    """The one side `text` names ("the one on the left", "the left one"; bare "right" is not one:
    "I could use the cup right now"), or None where it names none or several."""
    return read_cues(text, lang or load_language()).side


def chosen_instances(inputs: PromptInputs, template: Template | None = None) -> dict[str, tuple[str, ...]]:
    """For what vision sees several of, the instances the person chose: an object's instance on
    the side named last (this turn first, then the history, newest first); all of its
    instances, or all of a category's candidates, where the task asks for all of them or for as
    many as are seen ("both cups", "two cans", "both fruits"); once the person answers a
    category's candidates with "any of them", the first one listed (as many as a count says:
    "any two"); and the one standing at the place a fetch or a disposal names as its source
    (with the template). No entry where nothing picks them out."""
    lang = template.lang if template else load_language()
    texts = [inputs.user, *(t.user for t in reversed(inputs.history))]
    side = next((s for s in (named_side(t, lang) for t in texts) if s), None)
    task = read_cues(first_request(inputs), lang)
    count, every = task.count, task.every
    any_answer = any(read_cues(t, lang).any_choice for t in round_texts(inputs)[1:])
    answer_count = next((c for t in reversed(round_texts(inputs)[1:]) if (c := read_cues(t, lang).count)), None)
    source = _named_source(inputs, template) if template else None
    # "the ones on the far counter": an answer that says where the one it wants stands
    answered = _answered_place(inputs, template) if template else None
    out = {}
    for s in inputs.vision:
        names = tuple(i.name for i in s.instances)
        if len(names) < 2:
            continue
        if not s.is_category and side:
            match = tuple(i.name for i in s.instances if i.side == side)
            if len(match) == 1:
                out[s.name] = match
        elif every or count == len(names):  # "both cans", "all the drinks", "two fruits" of two
            out[s.name] = names
        elif s.is_category and any_answer:  # as many as the task or the answer counts ("any two")
            out[s.name] = names[:answer_count or count or 1]
        elif len(there := _standing_at(s, source)) == 1 or len(there := _standing_at(s, answered)) == 1:
            out[s.name] = there
    return out


def _standing_at(s: Sighting, place: str | None) -> tuple[str, ...]:
    return tuple(i.name for i in s.instances if i.location == place) if place else ()


def _answered_place(inputs: PromptInputs, template: Template) -> str | None:
    """The one place, but the person's and the bin, that the last answer names and that names no
    thing ("the ones on the far counter"): where the candidate it chooses stands."""
    if not inputs.history:
        return None
    answer = read(inputs.user, template)
    named = [p for p in answer.places if template.locations[p].kind not in ("user", "disposal")]
    return named[0] if len(named) == 1 and not answer.mentions else None


def _named_source(inputs: PromptInputs, template: Template) -> str | None:
    """Where a task that brings something to the person or to the bin says it is: the one
    other place it names ("throw away the chips on the table", "the coke from the counter").
    A task that puts things somewhere names their destination instead, and gives no source."""
    task = first_request(inputs)
    cues = read_cues(task, template.lang)
    if not (cues.disposal or cues.delivery):
        return None
    request = read(task, template)
    sent = sent_to(request)  # "bring the chips to the table": where they go
    named = [loc for loc in request.places
             if template.locations[loc].kind not in ("user", "disposal") and loc not in sent]
    return named[0] if len(named) == 1 else None


def closed_source(inputs: PromptInputs, template: Template) -> str | None:
    """The closed container the first round's request says its things come from ("get a bag
    out of the drawer"): what it holds is out of view until the robot opens it, so a thing not
    seen there is looked for, not asked about (every datagen round of the kind plans so)."""
    if inputs.history:
        return None
    source = read(inputs.user, template).source
    return source if source in template.containers and source not in inputs.state.open else None


def undecided_candidates(inputs: PromptInputs, template: Template | None = None) -> tuple[str, ...]:
    """Where vision finds several things of a category the person asked for, the ones the round
    does not require: the person has not said which, so a plan takes none of them (every
    datagen reply asks which one)."""
    required = set(required_objects(inputs, template))
    return tuple(dict.fromkeys(i.name for s in inputs.vision if s.is_category and len(s.instances) > 1
                               for i in s.instances if i.name not in required))


def unchosen_instances(inputs: PromptInputs, template: Template | None = None) -> tuple[str, ...]:
    """Instances a plan may not pick: where vision sees several of one object, all but the ones
    the person chose (all of them while nobody has chosen). Every datagen reply keeps this: it
    plans for the chosen ones or asks which one. The object's own name is no instance at all:
    `pick(lime_soda)` where vision sees lime_soda_1 and lime_soda_2 says neither (the decoder's
    strict-world rule bars it already; the llama.cpp grammar, which leaves that rule out, needs this)."""
    chosen = chosen_instances(inputs, template)
    return tuple(n for s in inputs.vision if not s.is_category and len(s.instances) > 1
                 for n in (*(i.name for i in s.instances if i.name not in chosen.get(s.name, ())), s.name))


def mentioned_locations(text: str, template: Template, sources: bool = True) -> tuple[str, ...]:
    """Locations `text` names (`Request.places`); without `sources`, not one named as where
    something comes from ("from the table": `Request.destinations`)."""
    request = read(text, template)
    return request.places if sources else request.destinations


def names_destination(inputs: PromptInputs, template: Template) -> bool:
    """Does the task (the round's first request) say where something goes, other than to the
    person? Then a plan does not end holding what it picked up: every datagen plan puts it
    there."""
    return any(template.locations[loc].kind != "user"
               for loc in mentioned_locations(first_request(inputs), template, sources=False))


def asks_disposal(text: str, lang: Language | None = None) -> bool:
    """Does `text` ask for something to be thrown away? Where the task does not, the bin is no
    destination; where it does, the plan does not end holding what it picked."""
    return read_cues(text, lang or load_language()).disposal


def asks_delivery(inputs: PromptInputs, lang: Language | None = None) -> bool:
    """Does anything the person said this round ask for something to come to them? Where not,
    the person is no place to go or put things ("snatch the bottle" asks the robot to hold it).
    Permissive by design: a cue only allows. But in a request to throw something away, a word
    for the speaker alone is no delivery ("toss the sponge for me", "I don't need the coke,
    bin it"): it takes a verb or word of bringing there ("..., and get me a drink")."""
    lang = lang or load_language()
    return any((c := read_cues(text, lang)).delivery and not c.for_speaker for text in round_texts(inputs))


def binned_for_speaker(text: str, lang: Language) -> bool:
    """A request to throw something away whose only words of delivery are for the speaker ("toss
    the sponge for me"): the person is neither a destination nor a place to go."""
    return read_cues(text, lang).for_speaker


@dataclass(frozen=True)
class RoundPlaces:
    """Where a plan in this round has reason to take the robot, from what the inputs say.
    Every datagen plan keeps to them, and so does constrained decoding: a plan goes and puts
    things only where the person, the task or vision gave a reason."""

    destinations: frozenset[str]  # place(x, L): the person if asked, the bin, a place the task names
    stops: frozenset[str]  # go(L): those, and where vision saw an object of the request
    openable: frozenset[str]  # open / close(C): a container named or one vision saw into


def round_texts(inputs: PromptInputs) -> tuple[str, ...]:
    """What the person said this round, in order: the task first, the latest turn last."""
    return (*(t.user for t in inputs.history), inputs.user)


def first_request(inputs: PromptInputs) -> str:
    """What the person asked for in the round's first turn: the task."""
    return round_texts(inputs)[0]


def round_places(inputs: PromptInputs, template: Template) -> RoundPlaces:
    """The bin counts only where the task asks for something to be thrown away or names the bin:
    "put the can on the coffee table" gives no reason to go there. Guidance says where things
    are, the task where they go: "I moved it to the close counter" is no destination for a fetch.
    With something in hand, a
    task that names no place may put it down where the robot stands ("put it down here": "here"
    is a cue of delivery too, so the person stays a place as well). The place the request's last
    clause sends the robot to is one too ("..., then come back": the plan must end there)."""
    texts = round_texts(inputs)
    mentions = [set(mentioned_locations(text, template)) for text in texts]
    for i, text in enumerate(texts):
        if binned_for_speaker(text, template.lang):  # "toss it for me": "me" is no place
            mentions[i] = {n for n in mentions[i] if template.locations[n].kind != "user"}
    task, named = mentions[0], set().union(*mentions)
    # a request that only names a thing ("a coke, please") asks for it to come to the person too
    kinds = {"user"} if asks_delivery(inputs, template.lang) or read(texts[0], template).bare else set()
    kinds |= {"disposal"} if asks_disposal(texts[0], template.lang) else set()
    always = {n for n, loc in template.locations.items() if loc.kind in kinds}
    end_at = read(texts[0], template).parts.end_at  # "..., then come back": where the plan must end
    always |= {end_at} if end_at else set()
    if inputs.state.holding and not task:
        always.add(inputs.state.location)  # "put down the can": where the robot stands
    seen = {i.location for s in inputs.vision for i in s.instances}
    return RoundPlaces(frozenset(task | always), frozenset(named | always | seen),
                       frozenset((named | seen) & set(template.containers)))
