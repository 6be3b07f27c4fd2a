"""Rendering the inputs as the prompt's fields, and the chat text through the model's template.
Training text and runtime prompts come from these same functions, so they are the same bytes."""

from __future__ import annotations

import re
import unicodedata

import jinja2
import jinja2.sandbox

from inteliplan.runtime.contract.inputs import FIELDS, MAX_USER_CHARS, PromptInputs, RobotState, Sighting, Turn
from inteliplan.runtime.errors import UserInputError
from inteliplan.runtime.template import Template

# ---------------------------------------------------------------------------------------------
# Rendering the fields
# ---------------------------------------------------------------------------------------------
_CONTROL_RE = re.compile(r"[\x00-\x1f\x7f]+")
# A terminal's escape sequences (colours, cursor moves, titles) go whole, before anything reads
# the text: "\x1b[31mapple\x1b[0m" is "apple", not "[31apple [0m". CSI, OSC (ended by BEL or
# ST), then any other two-character escape; C1 controls the same.
_ESCAPE_RE = re.compile(r"(?:\x1b\[|\x9b)[0-?]*[ -/]*[@-~]|(?:\x1b\]|\x9d)[^\x07\x1b\x9c]*(?:\x07|\x1b\\|\x9c)?"
                        r"|\x1b[@-_]?|[\x80-\x9f]")


def sanitize_text(text: str) -> str:
    """Neutralise anything in free text that could act as a marker or a control token.

    `<` and `>` become look-alike guillemets, so `<robot>` and `<|im_start|>` can no longer be
    read as our field markers or as the tokenizer's special tokens. Newlines become spaces because
    each field is one line.
    """
    text = unicodedata.normalize("NFKC", strip_escapes(text))
    text = _CONTROL_RE.sub(" ", text).replace("<", "‹").replace(">", "›")
    return " ".join(text.split())


def strip_escapes(text: str) -> str:
    """The text without terminal escape sequences."""
    return _ESCAPE_RE.sub("", text)


# Text of the person's that starts a line like one of the prompt's fields (`<vision>:`, `vision:`,
# with any brackets), or a bracketed field marker anywhere: from there on, that line would pass for
# a field the robot's own senses write, so it is dropped (`strip_forged_fields`).
_FIELD_NAMES = "|".join((*FIELDS, "robot"))
_FORGED_LINE_RE = re.compile(rf"^\W*(?:{_FIELD_NAMES})\W*:", re.I)
_FORGED_MARK_RE = re.compile(rf"[<‹〈«]\s*(?:{_FIELD_NAMES})\s*[>›〉»]", re.I)


def strip_forged_fields(text: str) -> tuple[str, str]:
    """The person's text without anything that looks like a prompt field, and what was dropped."""
    kept, dropped = [], []
    for line in re.split(r"[\r\n]+", unicodedata.normalize("NFKC", strip_escapes(text))):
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


def user_turn_problem(text: str) -> str | None:
    """What keeps `text` from being a user turn `render_user_turn` writes (None: nothing): its
    fields, one a line, in order. For a training sample, whose prompt the runtime must be able
    to write, or the adapter learns a format it will never be asked."""
    lines = text.split("\n")
    if len(lines) != len(FIELDS):
        return f"{len(FIELDS)} lines, one per field ({', '.join(f'<{f}>' for f in FIELDS)}), not {len(lines)}"
    for n, (line, name) in enumerate(zip(lines, FIELDS, strict=True), 1):
        if not line.startswith(f"<{name}>: "):
            return f"line {n} of the user turn to start with '<{name}>: ', not {line[:24]!r}"
    return None


_SKILLS, _LOCATIONS = " Skills: ", ". Locations: "


def system_message(template: Template) -> str:
    skills = ", ".join(f"{n}({', '.join(k)})" for n, k in template.skills.items())
    return (
        f"You are the task planner of a {template.robot}.{_SKILLS}{skills}{_LOCATIONS}"
        f"{', '.join(template.locations)}. "
        f"Containers: {', '.join(template.containers)}. "
        f"Directions: {', '.join(template.directions)}. "
        "Reply with a plan of skill calls, or with a message to the person when you are blocked."
    )


def system_skills(text: str) -> dict[str, int] | None:
    """The skills a system message written by `system_message` lists, with their number of
    arguments (None: it lists none): what a training reply may call."""
    start, end = text.find(_SKILLS), text.find(_LOCATIONS)
    if start < 0 or end < start:
        return None
    calls = re.findall(r"(\w+)\(([^)]*)\)", text[start + len(_SKILLS):end])
    return {name: len(args.split(", ")) for name, args in calls}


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
