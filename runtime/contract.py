"""The one conversation contract shared by datagen, train and the runtime.

Inputs are the fields `<history>`, `<user>`, `<vision>`, `<feasibility>` and `<state>` (the robot's
own location and what it holds), in one user turn. The output is the assistant turn `<robot>: R`,
where R is either a plan in API syntax (`go(dining_table), pick(apple)`) or a message to the
person. Everything here is pure text manipulation, so that training text and runtime prompts are
the same bytes by construction.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass, field
from typing import Any

import jinja2
import jinja2.sandbox

from runtime.errors import PlanValidationError, ReplyParseError, UserInputError
from runtime.language import Language, load_language
from runtime.template import Template

FIELDS = ("history", "user", "vision", "feasibility", "state")
REPLY_PREFIX = "<robot>: "
MAX_USER_CHARS = 300
IDENT_RE = re.compile(r"[a-z0-9_]+")


# ---------------------------------------------------------------------------------------------
# Prompt inputs
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Instance:
    """One detected instance: `apple_2`, where it stands, and its side relative to the robot."""

    name: str
    location: str
    side: str | None = None  # "left" | "middle" | "right" when there are several


@dataclass(frozen=True)
class Sighting:
    """What vision says about one mentioned object or category."""

    name: str
    instances: tuple[Instance, ...] = ()
    is_category: bool = False


@dataclass(frozen=True)
class RobotState:
    location: str
    holding: str | None = None
    open: tuple[str, ...] = ()  # containers standing open (most rounds: none, and it is not said)


@dataclass(frozen=True)
class Turn:
    """One earlier round: what the person said, what the robot replied, and how execution went."""

    user: str
    robot: str
    result: str | None = None


@dataclass(frozen=True)
class PromptInputs:
    user: str
    vision: tuple[Sighting, ...]
    feasibility: tuple[tuple[str, bool | None], ...]
    state: RobotState
    history: tuple[Turn, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        return {
            "user": self.user,
            "vision": [
                {"name": s.name, "is_category": s.is_category,
                 "instances": [[i.name, i.location, i.side] for i in s.instances]}
                for s in self.vision
            ],
            "feasibility": [[n, f] for n, f in self.feasibility],
            "state": {"location": self.state.location, "holding": self.state.holding,
                      **({"open": list(self.state.open)} if self.state.open else {})},
            "history": [[t.user, t.robot, t.result] for t in self.history],
        }

    @staticmethod
    def from_dict(d: dict[str, Any]) -> PromptInputs:
        return PromptInputs(
            user=d["user"],
            vision=tuple(
                Sighting(s["name"], tuple(Instance(*i) for i in s["instances"]), s["is_category"])
                for s in d["vision"]
            ),
            feasibility=tuple((n, f) for n, f in d["feasibility"]),
            state=RobotState(d["state"]["location"], d["state"]["holding"],
                             tuple(d["state"].get("open", ()))),
            history=tuple(Turn(*t) for t in d["history"]),
        )


# ---------------------------------------------------------------------------------------------
# Rendering the fields
# ---------------------------------------------------------------------------------------------
_CONTROL_RE = re.compile(r"[\x00-\x1f\x7f]+")


def sanitize_text(text: str) -> str:
    """Neutralise anything in free text that could act as a marker or a control token.

    `<` and `>` become look-alike guillemets, so `<robot>` and `<|im_start|>` can no longer be
    read as our field markers or as the tokenizer's special tokens. Newlines become spaces because
    each field is one line.
    """
    text = unicodedata.normalize("NFKC", text)
    text = _CONTROL_RE.sub(" ", text).replace("<", "‹").replace(">", "›")
    return " ".join(text.split())


# Text of the person's that starts a line like one of the prompt's fields (`<vision>:`, `vision:`,
# with any brackets), or a bracketed field marker anywhere: from there on, that line would pass for
# a field the robot's own senses write, so it is dropped (`strip_forged_fields`).
_FIELD_NAMES = "|".join((*FIELDS, "robot"))
_FORGED_LINE_RE = re.compile(rf"^\W*(?:{_FIELD_NAMES})\W*:", re.I)
_FORGED_MARK_RE = re.compile(rf"[<‹〈«]\s*(?:{_FIELD_NAMES})\s*[>›〉»]", re.I)


def strip_forged_fields(text: str) -> tuple[str, str]:
    """The person's text without anything that looks like a prompt field, and what was dropped."""
    kept, dropped = [], []
    for line in re.split(r"[\r\n]+", unicodedata.normalize("NFKC", text)):
        if _FORGED_LINE_RE.match(line):
            dropped.append(line.strip())
            continue
        mark = _FORGED_MARK_RE.search(line)
        if mark:
            dropped.append(line[mark.start():].strip())
            line = line[:mark.start()]
        kept.append(line)
    return "\n".join(kept), " ".join(d for d in dropped if d)


def check_user_text(text: str) -> str:
    clean = sanitize_text(text)
    if not clean:
        raise UserInputError("the request is empty")
    if len(clean) > MAX_USER_CHARS:
        raise UserInputError(
            f"the request has {len(clean)} characters; at most {MAX_USER_CHARS} are accepted"
        )
    return clean


def render_vision(vision: tuple[Sighting, ...]) -> str:
    if not vision:
        return "nothing to look for"
    return "; ".join(_render_sighting(s) for s in vision)


def _render_sighting(s: Sighting) -> str:
    if s.is_category:
        # The count is spelled out: one candidate means "fetch it", several mean "ask which".
        n = len(s.instances)
        if not n:
            return f"{s.name}: no candidates"
        listed = ", ".join(f"{i.name} at {i.location}" for i in s.instances)
        return f"{s.name}: {n} candidate{'s' if n > 1 else ''}: {listed}"
    if not s.instances:
        return f"{s.name} not seen"
    if len(s.instances) == 1:
        return f"{s.name} seen at {s.instances[0].location}"
    parts = ", ".join(f"{i.name} {i.side} at {i.location}" for i in s.instances)
    return f"{s.name} seen {len(s.instances)} times: {parts}"


def render_feasibility(feasibility: tuple[tuple[str, bool | None], ...]) -> str:
    if not feasibility:
        return "none"
    # words, not 0/1: "out of reach" is what the reply then says ("I cannot reach it")
    mark = {True: "reachable", False: "out of reach", None: "unknown"}
    return ", ".join(f"{n} {mark[f]}" for n, f in feasibility)


def render_state(state: RobotState) -> str:
    opened = f", {' and '.join(state.open)} open" if state.open else ""
    return f"at {state.location}, holding {state.holding or 'nothing'}{opened}"


def render_history(history: tuple[Turn, ...]) -> str:
    if not history:
        return "none"
    turns = []
    for t in history:
        text = f"user: {sanitize_text(t.user)} | robot: {sanitize_text(t.robot)}"
        if t.result:
            text += f" | result: {sanitize_text(t.result)}"
        turns.append(text)
    return "'" + " || ".join(turns) + "'"


def render_user_turn(inputs: PromptInputs) -> str:
    return "\n".join([
        f"<history>: {render_history(inputs.history)}",
        f"<user>: {sanitize_text(inputs.user)}",
        f"<vision>: {render_vision(inputs.vision)}",
        f"<feasibility>: {render_feasibility(inputs.feasibility)}",
        f"<state>: {render_state(inputs.state)}",
    ])


def system_message(template: Template) -> str:
    skills = ", ".join(f"{n}({', '.join(k)})" for n, k in template.skills.items())
    return (
        f"You are the task planner of a {template.robot}. Skills: {skills}. "
        f"Locations: {', '.join(template.locations)}. "
        f"Containers: {', '.join(template.containers)}. "
        f"Directions: {', '.join(template.directions)}. "
        "Reply with a plan of skill calls, or with a message to the person when you are blocked."
    )


def build_messages(
    template: Template, inputs: PromptInputs, reply: str | None = None
) -> list[dict[str, str]]:
    """The chat messages for one planner call; with `reply`, the training sample."""
    messages = [
        {"role": "system", "content": system_message(template)},
        {"role": "user", "content": render_user_turn(inputs)},
    ]
    if reply is not None:
        messages.append({"role": "assistant", "content": reply})
    return messages


_JINJA = jinja2.sandbox.ImmutableSandboxedEnvironment(trim_blocks=True, lstrip_blocks=True)


def render_chat(
    messages: list[dict[str, str]], chat_template: str, add_generation_prompt: bool
) -> str:
    """Render messages through the base model's own (Jinja) chat template, in a sandbox."""
    tpl = _JINJA.from_string(chat_template)
    return tpl.render(messages=messages, add_generation_prompt=add_generation_prompt)


def render_prompt(template: Template, inputs: PromptInputs, chat_template: str) -> str:
    """The exact text the planner model sees; the reply follows it."""
    return render_chat(build_messages(template, inputs), chat_template, add_generation_prompt=True)


def split_training_text(messages: list[dict[str, str]], chat_template: str) -> tuple[str, str]:
    """(prompt, completion) for a training sample whose last message is the assistant reply.

    The prompt is produced by the same call the runtime makes, so the loss mask covers exactly
    the tokens the runtime will ask the model to generate.
    """
    if not messages or messages[-1]["role"] != "assistant":
        raise ValueError("a training sample must end with the assistant message")
    prompt = render_chat(messages[:-1], chat_template, add_generation_prompt=True)
    full = render_chat(messages, chat_template, add_generation_prompt=False)
    if not full.startswith(prompt):
        raise ValueError("the chat template does not render the prompt as a prefix of the sample")
    return prompt, full[len(prompt):]


# ---------------------------------------------------------------------------------------------
# The reply: a plan or a message
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Action:
    skill: str
    args: tuple[str, ...]

    def render(self) -> str:
        return f"{self.skill}({', '.join(self.args)})"


@dataclass(frozen=True)
class Plan:
    actions: tuple[Action, ...]

    def render(self) -> str:
        return ", ".join(a.render() for a in self.actions)


@dataclass(frozen=True)
class Message:
    text: str

    def render(self) -> str:
        return self.text


Reply = Plan | Message


def render_reply(reply: Reply) -> str:
    return REPLY_PREFIX + reply.render()


def parse_reply(text: str) -> Reply:
    """Parse `<robot>: ...` into a Plan or a Message; the grammar lives only here.

    A plan starts with a lower-case skill name; a message starts with an upper-case letter.
    """
    if not text.startswith(REPLY_PREFIX):
        raise ReplyParseError(text, 0, repr(REPLY_PREFIX))
    body, pos = text[len(REPLY_PREFIX):], len(REPLY_PREFIX)
    if not body:
        raise ReplyParseError(text, pos, "a plan or a message")
    if body[0].isupper():
        if "\n" in body:
            raise ReplyParseError(text, pos + body.index("\n"), "a one-line message")
        return Message(body)
    return Plan(tuple(_parse_actions(text, pos)))


def _parse_actions(text: str, pos: int) -> list[Action]:
    actions = []
    while True:
        skill, pos = _expect_ident(text, pos, "a skill name")
        pos = _expect(text, pos, "(")
        args = []
        while True:
            arg, pos = _expect_ident(text, pos, "an argument name")
            args.append(arg)
            if text.startswith(", ", pos):
                pos += 2
                continue
            pos = _expect(text, pos, ")")
            break
        actions.append(Action(skill, tuple(args)))
        if pos == len(text):
            return actions
        pos = _expect(text, pos, ", ")


def _expect_ident(text: str, pos: int, what: str) -> tuple[str, int]:
    m = IDENT_RE.match(text, pos)
    if not m:
        raise ReplyParseError(text, pos, what)
    return m.group(0), m.end()


def _expect(text: str, pos: int, literal: str) -> int:
    if not text.startswith(literal, pos):
        raise ReplyParseError(text, pos, repr(literal))
    return pos + len(literal)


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
    (it may lie inside). Every plan in the training data does; constrained decoding ends a plan only once they
    all appear, because the 135M model otherwise stopped after the first of several requested
    objects."""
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
    sides = {a or b for a, b in (lang or load_language()).side.findall(text.lower())}
    return sides.pop() if len(sides) == 1 else None


def chosen_instances(inputs: PromptInputs, template: Template | None = None) -> dict[str, tuple[str, ...]]:
    """For what vision sees several of, the instances the person chose: an object's instance on
    the side named last (this turn first, then the history, newest first); all of its
    instances where the task asks for all of them or for as many as are seen ("both cups",
    "two cans"); once the person answers a category's candidates with "any of them", the first
    one listed; and the one standing at the place a fetch or a disposal names as its source
    (with the template). No entry where nothing picks them out."""
    lang = template.lang if template else load_language()
    texts = [inputs.user, *(t.user for t in reversed(inputs.history))]
    side = next((s for s in (named_side(t, lang) for t in texts) if s), None)
    task = first_request(inputs)
    count = lang.count(task)
    every = lang.all_of.search(task) is not None
    any_answer = any(lang.any_choice.search(t) for t in round_texts(inputs)[1:])
    source = _named_source(inputs, template) if template else None
    out = {}
    for s in inputs.vision:
        names = tuple(i.name for i in s.instances)
        if len(names) < 2:
            continue
        if not s.is_category and side:
            match = tuple(i.name for i in s.instances if i.side == side)
            if len(match) == 1:
                out[s.name] = match
        elif not s.is_category and (every or count == len(names)):
            out[s.name] = names
        elif s.is_category and any_answer:
            out[s.name] = names[:1]
        elif source and len(there := tuple(i.name for i in s.instances if i.location == source)) == 1:
            out[s.name] = there
    return out


def _named_source(inputs: PromptInputs, template: Template) -> str | None:
    """Where a task that brings something to the person or to the bin says it is: the one
    other place it names ("throw away the chips on the table", "the coke from the counter").
    A task that puts things somewhere names their destination instead, and gives no source."""
    task = first_request(inputs)
    if not (asks_disposal(task, template.lang) or template.lang.delivery.search(task)):
        return None
    named = [loc for loc in mentioned_locations(task, template)
             if template.locations[loc].kind not in ("user", "disposal")]
    return named[0] if len(named) == 1 else None


def undecided_candidates(inputs: PromptInputs, template: Template | None = None) -> tuple[str, ...]:
    """Where vision finds several things of a category the person asked for, the ones the round
    does not require: the person has not said which, so a plan takes none of them (the 135M
    model fetched all the fruit it saw, where every datagen reply asks which one)."""
    required = set(required_objects(inputs, template))
    return tuple(dict.fromkeys(i.name for s in inputs.vision if s.is_category and len(s.instances) > 1
                               for i in s.instances if i.name not in required))


def unchosen_instances(inputs: PromptInputs, template: Template | None = None) -> tuple[str, ...]:
    """Instances a plan may not pick: where vision sees several of one object, all but the ones
    the person chose (all of them while nobody has chosen). Every datagen reply keeps this: it
    plans for the chosen ones or asks which one (the 135M model took `_1` for "the one on the
    right", and planned for `cup_1` where the round called for the question)."""
    chosen = chosen_instances(inputs, template)
    return tuple(i.name for s in inputs.vision if not s.is_category and len(s.instances) > 1
                 for i in s.instances if i.name not in chosen.get(s.name, ()))


def mentioned_locations(text: str, template: Template, sources: bool = True) -> tuple[str, ...]:
    """Locations `text` names through the template's phrases, with or without the article, or
    by their own name ("the far counter", "far counter", "far_counter"); longest first, so "the
    kitchen counter" is not also "the counter". Without `sources`, a location named as where
    something comes from ("from the table", "out of the drawer") does not count."""
    lowered = " " + re.sub(r"[^a-z0-9_' ]+", " ", text.lower()) + " "
    phrases = []
    for name, loc in template.locations.items():
        for p in (*loc.phrases, name, name.replace("_", " ")):
            p = p.lower()
            phrases += [(p, name), (p.removeprefix("the "), name)]
    found: list[str] = []
    for phrase, name in sorted(set(phrases), key=lambda x: -len(x[0])):
        pattern = rf"(?<=[ ])(?:the )?{re.escape(phrase)}(?=[ ])"
        if any(sources or not template.lang.source_before.search(lowered[: m.start()])
               for m in re.finditer(pattern, lowered)):
            found.append(name)
        lowered = re.sub(pattern, "#", lowered)
    return tuple(dict.fromkeys(found))


def names_destination(inputs: PromptInputs, template: Template) -> bool:
    """Does the task (the round's first request) say where something goes, other than to the
    person? Then a plan does not end holding what it picked up: every datagen plan puts it
    there, and the 135M model stopped after `pick(apple)` on "park an apple on the table"."""
    return any(template.locations[loc].kind != "user"
               for loc in mentioned_locations(first_request(inputs), template, sources=False))


def asks_disposal(text: str, lang: Language | None = None) -> bool:
    """Does `text` ask for something to be thrown away? Where the task does not, the bin is no
    destination (the 135M model binned the lemon of "please grab the lemon" once it could not
    hand it over); where it does, the plan does not end holding (it stopped after
    `pick(banana)` on "chuck the banana")."""
    return (lang or load_language()).disposal.search(text) is not None


def asks_delivery(inputs: PromptInputs, lang: Language | None = None) -> bool:
    """Does anything the person said this round ask for something to come to them? Where not,
    the person is no place to go or put things: the 135M model handed over what "snatch the
    bottle" and "could you take the sponge" asked it to hold, and carried to the person what
    "throw away the rice chips" asked it to bin. Permissive by design: a cue only allows."""
    cue = (lang or load_language()).delivery
    return any(cue.search(text) for text in round_texts(inputs))


@dataclass(frozen=True)
class RoundPlaces:
    """Where a plan in this round has reason to take the robot, from what the inputs say.
    Every datagen plan keeps to them; constrained decoding does too, because the 135M model
    put objects on a surface next to the one the person named, and drove to the wrong one."""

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
    "put the can on the coffee table" gives no reason to go there (the 135M model binned it).
    Guidance says where things are, the task where they go: after "I moved it to the close
    counter" the model put the soda there instead of handing it over. With something in hand, a
    task that names no place and nobody to bring it to puts it down where the robot stands."""
    texts = round_texts(inputs)
    mentions = [set(mentioned_locations(text, template)) for text in texts]
    task, named = mentions[0], set().union(*mentions)
    kinds = {"user"} if asks_delivery(inputs, template.lang) else set()
    kinds |= {"disposal"} if asks_disposal(texts[0], template.lang) else set()
    always = {n for n, loc in template.locations.items() if loc.kind in kinds}
    if inputs.state.holding and not task and not kinds:
        always.add(inputs.state.location)  # "put down the can": where the robot stands
    seen = {i.location for s in inputs.vision for i in s.instances}
    return RoundPlaces(frozenset(task | always), frozenset(named | always | seen),
                       frozenset((named | seen) & set(template.containers)))


# ---------------------------------------------------------------------------------------------
# Validation against a scene
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Vocabulary:
    """The names a plan may use in one scene, by argument kind."""

    skills: dict[str, tuple[str, ...]]
    objects: tuple[str, ...]
    locations: tuple[str, ...]
    containers: tuple[str, ...]
    directions: tuple[str, ...]

    @staticmethod
    def for_scene(template: Template, objects: tuple[str, ...]) -> Vocabulary:
        return Vocabulary(
            skills=dict(template.skills), objects=tuple(objects),
            locations=tuple(template.locations), containers=template.containers,
            directions=template.directions,
        )

    def names(self, kind: str) -> tuple[str, ...]:
        # A container is also a location: you can go to it or place into it.
        return {"object": self.objects, "location": self.locations,
                "container": self.containers, "direction": self.directions}[kind]

    def kind_of(self, name: str) -> str | None:
        for kind in ("container", "location", "object", "direction"):
            if name in self.names(kind):
                return kind
        return None


def plan_problems(plan: Plan, vocab: Vocabulary) -> list[str]:
    """Every way the plan disagrees with the grammar's skills and this scene's names."""
    problems = []
    for i, action in enumerate(plan.actions, 1):
        where = f"action {i} {action.render()}"
        kinds = vocab.skills.get(action.skill)
        if kinds is None:
            problems.append(f"{where}: unknown skill {action.skill!r}")
            continue
        if len(action.args) != len(kinds):
            problems.append(f"{where}: wrong arity, {action.skill} takes {len(kinds)} argument(s)")
            continue
        for arg, kind in zip(action.args, kinds, strict=True):
            if arg in vocab.names(kind):
                continue
            actual = vocab.kind_of(arg)
            if actual is None:
                problems.append(f"{where}: unknown {kind} {arg!r}")
            else:
                problems.append(f"{where}: wrong argument kind, {arg!r} is a {actual}, not a {kind}")
    return problems


def validate_plan(plan: Plan, vocab: Vocabulary) -> Plan:
    problems = plan_problems(plan, vocab)
    if problems:
        raise PlanValidationError(problems)
    return plan


# ---------------------------------------------------------------------------------------------
# Messages to the person, and the classifier that recovers the failure category from them
# ---------------------------------------------------------------------------------------------
FAILURE_CATEGORIES = ("vision", "feasibility", "ambiguous_reference", "ambiguous_task", "execution")


def msg_not_seen(obj: str) -> str:
    return f"I cannot find the {obj}. Do you have any guidance, or should I search for it myself?"


def msg_nothing_in_category(category: str) -> str:
    return f"I cannot find any {category} here. Can you tell me where to look?"


def msg_unreachable(obj: str) -> str:
    return f"I found the {obj} but I cannot reach it. Any guidance?"


def msg_several(obj: str, instances: tuple[Instance, ...]) -> str:
    listed = _join_and([f"{i.name} on the {i.side}" for i in instances])
    return f"I see {len(instances)} of the {obj}: {listed}. Which one do you mean?"


def msg_candidates(names: tuple[str, ...]) -> str:
    return f"I found {_join_and(list(names))}. Which one would you like?"


def msg_unknown(phrase: str | None) -> str:
    """A request that names nothing the robot knows: it asks, and does not move."""
    if phrase:
        return f"I don't know what you mean by '{phrase}'. Which object or place do you mean?"
    return "I don't know what you want me to act on. Which object or place do you mean?"


def msg_action_failed(action: Action, reason: str) -> str:
    return f"The action {action.render()} failed: {reason}. How should I continue?"


def _join_and(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


_CLASSIFIERS = (
    ("vision", re.compile(r"^I cannot find the ([a-z0-9_]+)\.")),
    ("vision", re.compile(r"^I cannot find any ([a-z0-9_]+) here\.")),
    ("feasibility", re.compile(r"^I found the ([a-z0-9_]+) but I cannot reach it\.")),
    ("ambiguous_reference", re.compile(r"^I see \d+ of the ([a-z0-9_]+): ")),
    ("ambiguous_task", re.compile(r"^I found (.+)\. Which one would you like\?$")),
    ("execution", re.compile(r"^The action ([a-z]+\([a-z0-9_, ]*\)) failed: ")),
    ("unknown", re.compile(r"^I don't know what (?:you mean by '.+'|you want me to act on)\.()")),
)


_LIST_WORDS = frozenset({"and", "the", "a", "an"})


@dataclass(frozen=True)
class FailureReport:
    category: str | None  # None when the message follows no known pattern
    objects: tuple[str, ...]


def classify_message(text: str) -> FailureReport:
    """Recover the failure category and the object(s) a robot message is about."""
    for category, pattern in _CLASSIFIERS:
        m = pattern.match(text)
        if m:
            names = IDENT_RE.findall(m.group(1))
            if category == "execution":
                names = names[1:]  # drop the skill name, keep its arguments
            # "I found the remote and the phone" names the same objects as "I found remote and phone"
            return FailureReport(category, tuple(n for n in names if n not in _LIST_WORDS))
    return FailureReport(None, ())


def reply_messages(inputs: PromptInputs, template: Template | None = None) -> tuple[str, ...]:
    """Every message the robot may send in this round: each form above, filled with what this
    round's inputs make true (an object vision did not see, one marked out of reach, the
    instances or candidates it lists). Constrained decoding writes only these, so a message is
    always one the classifier reads and never names what the inputs contradict. What the robot
    said in earlier rounds is left out: the person has answered it, and asking again word for
    word tells them nothing (the 135M model repeated "Which one would you like?" after "I'll
    take the plum", and the first question after the second was answered; no datagen reply
    repeats a message)."""
    out = [msg_unreachable(name) for name in unreachable_objects(inputs)]
    chosen = chosen_instances(inputs, template)
    for s in inputs.vision:
        if s.name in chosen:
            continue  # the person has said which ("both", "any of them"): nothing to ask
        if s.is_category and not s.instances:
            out.append(msg_nothing_in_category(s.name))
        elif s.is_category and len(s.instances) > 1:
            out.append(msg_candidates(tuple(i.name for i in s.instances)))
        elif not s.is_category and not s.instances:
            out.append(msg_not_seen(s.name))
        elif not s.is_category and len(s.instances) > 1:
            out.append(msg_several(s.name, s.instances))
    asked = {t.robot for t in inputs.history}
    return tuple(m for m in dict.fromkeys(out) if m not in asked)
