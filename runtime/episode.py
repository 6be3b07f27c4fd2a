"""The paper's Algorithm 1: extract -> observe -> plan -> execute, with the person in the loop.

Rounds repeat until the plan executes, the person says stop, the round limit or the timeout.
A message from the planner is shown to the person and their guidance becomes the next input; an
execution failure is written into the history and the person is asked how to continue.
The person is `persons.Person`, what is written down `trace`, the answer to a round the
planner's (`planner.answer`), and whether a plan did what was asked `judgement`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

from inteliplan.runtime import contract as C
from inteliplan.runtime.choice import Closest, check_policy, choose_candidates
from inteliplan.runtime.contract.request import (
    Parts,
    Request,
    alternatives,
    correct_typos,
    named_among,
    partly_named,
    parts_in_view,
    read,
    read_cues,
)
from inteliplan.runtime.errors import UserInputError
from inteliplan.runtime.grounding import as_asked
from inteliplan.runtime.judgement import (
    NO_PARTS,
    PARTIAL,
    knocked,
    moved_nothing_asked,
    msg_left,
    partial_status,
    what_is_left,
)
from inteliplan.runtime.language import Language
from inteliplan.runtime.persons import Person
from inteliplan.runtime.planner import Planner, PlanResult, answer
from inteliplan.runtime.robot_interface import Robot
from inteliplan.runtime.similarity import Guesser, may_guess
from inteliplan.runtime.skills import Hand, after, problem, skill
from inteliplan.runtime.symbolic_world import base_name
from inteliplan.runtime.template import Template
from inteliplan.runtime.trace import Episode, RoundRecorder, RoundTrace, Steps, end_recording, recorded_task


def hand_problems(lang: Language, plan: C.Plan, holding: str | None, unreachable: frozenset[str] = frozenset(),
                  opened: frozenset[str] = frozenset(), containers: frozenset[str] = frozenset()) -> list[str]:
    """The skills' checks (`runtime.skills`) on what the robot itself knows: its hand, the
    containers standing open, and what the feasibility module found out of reach this round."""
    problems, hand = [], Hand(holding, frozenset(opened))
    for i, a in enumerate(plan.actions, 1):
        if skill(a.skill).grasps and a.args[0] in unreachable:
            problems.append(lang.say("problem_unreachable", index=i, action=a.render(), obj=a.args[0]))
        reason = problem(hand, a, frozenset(containers))
        if reason:
            problems.append(lang.say("problem", index=i, action=a.render(), reason=reason))
        hand = after(hand, a)
    return problems


def _accept(text: str, say, template: Template) -> str | None:
    """The person's text, neutralised, with slips of the template's words mended (and the person
    told how it was read); None (after telling them why) when it cannot be used."""
    text, forged = C.strip_forged_fields(text)
    if forged:
        say("robot: " + template.lang.say("forged", text=C.sanitize_text(forged)))
    try:
        clean = C.check_user_text(text)
    except UserInputError as e:
        say(f"robot: {e}")
        return None
    clean, fixes = correct_typos(clean, template)
    if fixes:
        lang = template.lang
        read_as = [lang.say("mended_item", typed=a, read=b) for a, b in fixes]
        say("robot: " + lang.say("mended", fixes=lang.join(read_as)))
    return clean


def run_episode(planner: Planner, robot: Robot, request: str, person: Person, max_rounds: int = 3,
                timeout_s: float = 300.0, say: Callable[[str], None] = print,
                recorder: RoundRecorder | None = None, ambiguity: str | None = None,
                guesser: Guesser | None = None) -> Episode:
    """`ambiguity`: ask | choose (`runtime.choice`); None: the template's own policy. `guesser`:
    reads a request that names nothing the template's words hold (`runtime.similarity`)."""
    policy = check_policy(ambiguity or planner.template.ambiguity)
    episode = Episode(request)
    start = time.perf_counter()
    user = _accept(request, say, planner.template)
    if user is None:
        episode.status = "refused"
        return episode
    request = read(user, planner.template)
    episode.reading = request.to_dict()
    excluded = request.excluded
    mentions, parts = _first_reading(robot, request, guesser, say)
    history: list[C.Turn] = []
    index, limit = 0, max_rounds
    while index < limit:
        index += 1
        if time.perf_counter() - start > timeout_s:
            episode.status = "timeout"
            return episode
        outcome = _round(planner, robot, user, mentions, history, index, episode, say, recorder, excluded, parts,
                         policy, guesser.closest if guesser is not None else None)
        own = episode.rounds[-1].planned_by == "runtime"  # its own look: the planner's rounds are all to come
        opened = _opened(episode.rounds[-1]) if outcome == "done" and not history and (index < limit or own) else None
        if opened is not None:  # what it asked for may lie in there: plan the request anew from what is seen now
            say("robot: " + planner.template.lang.say("look_inside", place=opened.replace("_", " ")))
            _back_to(robot, opened, say)
            limit += own
            if not mentions and parts.some_thing:  # "what's in the drawer? hand it to me": what lies there
                mentions = _inside(robot, opened, planner.template)
            continue
        if outcome in ("success", "done", "planner_failure") or outcome.startswith(PARTIAL):
            episode.status = outcome
            return episode
        guidance = person.guidance(history[-1].result or history[-1].robot)
        if guidance is None:
            episode.status = "needs_guidance"
            return episode
        say(f"person: {guidance}")
        episode.alone = len(episode.rounds) if episode.alone is None else episode.alone
        episode.guided += 1
        if read_cues(guidance, planner.template.lang).stop:
            episode.status = "stopped"
            return episode
        user = _read_answer(guidance, history[-1], planner.template, guesser, say)
        if user is None:
            episode.status = "refused"
            return episode
        more = read(user, planner.template)
        mentions += [m for m in more.mentions if m not in mentions]
        excluded |= more.excluded
        parts = parts.answered(more)
    episode.status = "round_limit"
    return episode


def _first_reading(robot: Robot, request: Request, guesser: Guesser | None,
                   say) -> tuple[list[tuple[str, bool]], Parts]:
    """The request's mentions and parts before the first round: the thing in hand where it points
    at it ("throw these away"), what lies at a place it asks all of, a thing named in part, or
    the encoder's guess, where it names none itself."""
    held = robot.robot_state().holding
    mentions, groups = list(request.mentions), alternatives(request)
    seen = _seen(robot, request, bool(groups))
    parts = parts_in_view(request, base_name(held) if held else None, seen)
    if not mentions and parts.some_thing and (request.cues.every or request.source):
        mentions, parts = _everything_at(robot, request, parts)  # "move everything from the counter to the table"
    if not mentions:
        mentions = _partly(request, held, say)
    if guesser is not None and not mentions:
        mentions = _guessed(guesser, request, held, say)
    if mentions and not request.mentions:  # read in part or guessed: the words it did not know name it
        parts = replace(parts, unknown=())
    for names, words in groups:
        mentions, parts = _one_of(names, words, mentions, parts, seen, request.template.lang, say)
    # "don't bring the coke, bring the sprite": what not to move is not looked for, so no plan
    # can name it; a request that names only such things gets its question (`planner.answer`)
    allowed = [m for m in mentions if m[1] or m[0] not in parts.prohibited]
    return (allowed or mentions), parts


def _one_of(names: tuple[str, ...], words: str, mentions: list[tuple[str, bool]], parts: Parts,
            seen: dict[str, frozenset[str]], lang: Language, say) -> tuple[list[tuple[str, bool]], Parts]:
    """Of things the request names as alternatives ("an apple or a banana"), the first the robot
    sees is what it asks for; the robot says so where it sees another too. Where it sees none,
    all stay asked about."""
    asked = {n for n, _ in mentions}
    found = [n for n in names if n in asked and seen.get(n)]
    if not found:
        return mentions, parts
    taken, others = found[0], [n for n in names if n != found[0]]
    if len(found) > 1:
        say("robot: " + lang.say("chose", kind=words, taken=taken, others=lang.join(found[1:])))
    moves = tuple(m for m in parts.moves if m[0] not in others)
    targets = {n: t for n, t in parts.targets.items() if n not in others}
    return [m for m in mentions if m[0] not in others], replace(parts, moves=moves, targets=targets)


def _seen(robot: Robot, request: Request, alternatives: bool) -> dict[str, frozenset[str]]:
    """Where vision sees each thing the request names (its instances' places; none where it is
    not seen), looked at once and only where the reading needs it: a place other than the
    person that may say which thing the request means (`parts_in_view`), or alternatives."""
    user = request.template.user
    if not alternatives and all(t == user for t in request.parts.targets.values()):
        return {}
    vision, _ = robot.glance(request.mentions)
    return {s.name: frozenset(i.location for i in s.instances) for s in vision}


def _everything_at(robot: Robot, request: Request, parts: Parts) -> tuple[list[tuple[str, bool]], Parts]:
    """What a request for all that lies at one place asks for: the things the robot sees there,
    each to go where the request sends them (the bin, or the one other place it names); for a
    thing it does not name ("hand me whatever is on the close counter"), the one thing there. The
    place is the request's source ("from the close counter"), or, where it throws things away,
    the one place it names that is no bin ("throw out everything on the table")."""
    template = request.template
    bins = [n for n, loc in template.locations.items() if loc.kind == "disposal"]
    named = [p for p in request.places if template.locations[p].kind != "user"]
    source = request.source
    if source is None and request.cues.disposal and len(set(named) - set(bins)) == 1:
        source = next(p for p in named if p not in bins)
    if source is None or source in template.containers:  # a closed drawer shows nothing yet: opened, it will
        return [], parts
    there = _inside(robot, source, template)
    if not there or not request.cues.every and len(there) > 1:  # "whatever is on the counter": the one thing there
        return [], parts
    others = [p for p in request.destinations if p != source and template.locations[p].kind != "disposal"]
    to = (bins[0] if len(bins) == 1 else None) if request.cues.disposal else others[0] if len(others) == 1 else None
    moved = replace(parts, moves=tuple(there), to=to, targets={n: to for n, _ in there} if to else {}, unknown=())
    return there, moved


def _back_to(robot: Robot, container: str, say) -> None:
    """Go back to the container the plan opened, where the plan went on elsewhere ("go(drawer),
    open(drawer), go(user)"): the camera sees into it only from in front of it."""
    if robot.robot_state().location == container:
        return
    action = C.Action("go", (container,))
    say(_result_line(action, robot.execute(action)))


def _inside(robot: Robot, container: str, template: Template) -> list[tuple[str, bool]]:
    """What the robot sees at a place (a container it opened), as mentions: the things a request
    that named none asked for from there."""
    vision, _ = robot.glance(tuple((name, False) for name in template.objects))
    return [(s.name, False) for s in vision if any(i.location == container for i in s.instances)]


def _opened(trace: RoundTrace) -> str | None:
    """The last container the round's executed plan opened, if any: a plan that opened one and
    moved nothing asked for ("grab whatever soda is in the drawer": no soda was in view) is
    followed by a round of the same request, from what the robot then sees (the first round's
    only: a round after guidance has the person's words to go by)."""
    plan = C.parse_reply(trace.raw_reply)
    actions = plan.actions if isinstance(plan, C.Plan) else ()
    opened = [a.args[0] for a, r in zip(actions, trace.results, strict=False) if r["ok"] and a.skill == "open"]
    return opened[-1] if opened else None


def _partly(request: Request, holding: str | None, say) -> list[tuple[str, bool]]:
    """The one object the request names in part ("the towel roll": `partly_named`), where the
    hand is empty; the robot says how it read it."""
    name = None if holding else partly_named(request)
    if name is None:
        return []
    lang = request.template.lang
    say("robot: " + lang.say("guessed", text=request.text, what=lang.say("the_thing", obj=name.replace("_", " "))))
    return [(name, False)]


def _guessed(guesser: Guesser, request: Request, holding: str | None, say) -> list[tuple[str, bool]]:
    """The one kind or object the encoder finds the request closest to, where it names no place
    but the person's and the hand is empty ("I could use something to perk me up"), and the
    encoder is sure; the robot says how it read it."""
    template = request.template
    guess = guesser.guess(request.text, request.excluded) if may_guess(request, holding) else None
    if guess is None:
        return []
    lang = template.lang
    said = template.kinds()[guess.name].phrases[0] if guess.is_kind else lang.say(
        "the_thing", obj=guess.name.replace("_", " "))
    say("robot: " + lang.say("guessed", text=request.text, what=said))
    return [(guess.name, guess.is_kind)]


def _read_answer(guidance: str, asked: C.Turn, template: Template, guesser: Guesser | None, say) -> str | None:
    """The person's answer to `asked` as the robot reads it: accepted (None: refused), a candidate
    named in part read as its name, and a choice left to the robot in any words as the language's."""
    user = _accept(guidance, say, template)
    if user is None:
        return None
    user = _as_candidate(user, asked, template, say)
    return _as_choice(guesser, user, asked, template, say) if guesser is not None else user


def _as_candidate(answer: str, asked: C.Turn, template: Template, say) -> str:
    """An answer to a question about a kind's candidates that names one of them by a word of its
    own among them, and no thing in full ("the jalapeno ones"), reads as that candidate's name,
    and the robot says so; one that rules such a candidate out of two ("not the jalapeno ones"),
    as the other's; any other answer is as it was."""
    report = C.classify_message(asked.robot, template.lang)
    if asked.result is not None or report.category != "ambiguous_task":
        return answer
    request, offered = read(answer, template), list(dict.fromkeys(base_name(n) for n in report.objects))
    chosen = named_among(request, offered)
    if chosen is None:
        return answer
    if request.cues.negation:  # "not the jalapeno ones": of two offered, the other one
        others = [n for n in offered if n != chosen]
        if len(others) != 1:
            return answer
        chosen = others[0]
    lang = template.lang
    meant = lang.say("the_thing", obj=template.objects[chosen].phrases[0])
    say("robot: " + lang.say("mended", fixes=lang.say("mended_item", typed=answer, read=meant)))
    return meant


def _as_choice(guesser: Guesser, answer: str, asked: C.Turn, template: Template, say) -> str:
    """An answer to a question about a kind's candidates that leaves the choice to the robot in
    words the language's `any_choice` lacks ("makes no difference to me") reads as the language's
    own answer for it, and the robot says so; any other answer is as it was."""
    lang, request = template.lang, read(answer, template)
    if (asked.result is not None or C.classify_message(asked.robot, lang).category != "ambiguous_task"
            or request.mentions or any(template.locations[p].kind != "user" for p in request.places)
            or request.cues.any_choice or request.cues.side
            or request.cues.stop or not guesser.leaves_choice(answer)):
        return answer
    meant = lang.say("choice_answer")
    say("robot: " + lang.say("mended", fixes=lang.say("mended_item", typed=answer, read=meant)))
    return meant


def _round(planner, robot, user, mentions, history, index, episode, say, recorder=None,
           excluded: frozenset[str] = frozenset(), parts: Parts = NO_PARTS, policy: str = "ask",
           closest: Closest | None = None) -> str:
    t0 = time.perf_counter()
    task = history[0].user if history else user
    vision, feasibility = as_asked(*robot.observe(tuple(mentions)), excluded, task, user, tuple(history),
                                   planner.template)
    t1 = time.perf_counter()
    inputs = C.PromptInputs(user, vision, feasibility, robot.robot_state(), tuple(history))
    say(f"[round {index}] sees: {C.render_vision(vision)} | reach: {C.render_feasibility(feasibility)}")
    choices: tuple = ()
    if policy == "choose":
        inputs, choices = choose_candidates(inputs, planner.template, parts.counts, closest)
        vision, feasibility = inputs.vision, inputs.feasibility
        for choice in choices:
            say(f"robot: {choice.message(planner.template.lang)}")
    result, look = _reply(planner, inputs, mentions, parts, say)
    # A robot that times its vision and feasibility apart reports both; otherwise all is vision.
    split = robot.last_timings or {"vision_s": t1 - t0, "feasibility_s": 0.0}
    timings = {**split, "planner_s": result.timings["planner_s"]}
    trace = _trace(index, inputs, result, timings, choices, look)
    episode.rounds.append(trace)
    if result.reply is None:
        say("robot: " + planner.template.lang.say("planner_failure", error=result.error))
        return "planner_failure"
    if isinstance(result.reply, C.Message):
        trace.reply_kind = "message"
        say(f"robot: {result.reply.text}")
        history.append(C.Turn(user, result.reply.text))
        return "asked"
    unreachable = frozenset(n for n, f in feasibility if f is False)
    outcome, before = "interrupted", robot.placements()
    try:
        outcome = _execute(robot, result.reply, user, history, trace, say, unreachable,
                           Steps(recorder, robot, recorded_task(episode.request, history, user), index))
        if outcome == "success" and look:  # it looked in: the request is planned again from what it sees
            outcome = "done"
        if outcome == "success" and moved_nothing_asked(result.reply, mentions, planner.template, parts):
            # Every action ran, but none moved what the person asked about: not a success.
            say("robot: " + planner.template.lang.say("moved_nothing"))
            outcome = "done"
        if outcome == "success":
            moved = knocked(before, robot.placements(), result.reply, trace.results, robot.scene_name)
            left = what_is_left(result.reply, trace.results, parts, planner.template, moved,
                                frozenset(robot.robot_state().open))
        else:
            left = []
        if left:
            say(f"robot: {msg_left(planner.template.lang, left)}")
            outcome = partial_status(left)
        return outcome
    finally:  # a failed or interrupted plan is recorded too
        if recorder is not None:
            end_recording(recorder, trace, outcome, history)


def _trace(index: int, inputs: C.PromptInputs, result: PlanResult, timings: dict, choices: tuple,
           look: bool) -> RoundTrace:
    """The round as the trace records it: the prompt's fields as the planner saw them, its reply,
    the alternatives it weighed, what the robot chose itself, and who planned."""
    fields = {"history": C.render_history(inputs.history), "user": inputs.user,
              "vision": C.render_vision(inputs.vision), "feasibility": C.render_feasibility(inputs.feasibility),
              "state": C.render_state(inputs.state)}
    return RoundTrace(index, inputs.user, fields, result.text, "none", [], [], timings,
                      [[text, round(score, 4)] for text, score in result.alternatives],
                      [{"kind": c.kind, "taken": list(c.taken), "others": list(c.others)} for c in choices],
                      "runtime" if look else "planner")


def _reply(planner, inputs: C.PromptInputs, mentions, parts: Parts, say) -> tuple[PlanResult, bool]:
    """The round's reply, and whether it is the robot's own look into a closed container
    (`_closed_to_look_in`). Where the request names the container, the planner plans its
    opening; where it asks where the thing is instead, the robot looks itself."""
    template = planner.template
    look = None if inputs.history else _closed_to_look_in(inputs.vision, inputs.state, template)
    early = look is not None and not _names_container(inputs.user, template)
    result = None if early else answer(planner, inputs, mentions, parts)
    if look is None or not (result is None or _asks_where(result, template.lang)):
        return result, False
    unseen = template.lang.join([s.name.replace("_", " ") for s in inputs.vision if not s.instances])
    say("robot: " + template.lang.say("look_for", things=unseen, place=look.replace("_", " ")))
    return _looking_in(look, result), True


def _closed_to_look_in(vision, state: C.RobotState, template: Template) -> str | None:
    """The closed container to open first, where the request asks for a thing vision sees
    nowhere ("I could go for some pretzels", the bag put away in the drawer): what is put away
    is looked for where things are put away, before the person is asked (the template's policy
    `unseen: look`; the paper asks). None where every thing is seen or every container stands
    open."""
    if template.unseen != "look" or all(s.instances for s in vision):
        return None
    return next((c for c in template.containers if c not in state.open), None)


def _names_container(user: str, template: Template) -> bool:
    return any(p in template.containers for p in read(user, template).places)


def _asks_where(result: PlanResult, lang: Language) -> bool:
    """Is the planner's reply the question of a thing vision does not see?"""
    return isinstance(result.reply, C.Message) and C.classify_message(result.reply.text, lang).category == "vision"


def _looking_in(container: str, asked: PlanResult | None = None) -> PlanResult:
    """The runtime's own plan to look into a container: go there and open it (the planner's
    question, where it asked one, timed with it)."""
    plan = C.Plan((C.Action("go", (container,)), C.Action("open", (container,))))
    return PlanResult(C.REPLY_PREFIX + plan.render(), plan, None, True,
                      {"planner_s": asked.timings["planner_s"] if asked else 0.0})


def _execute(robot, plan: C.Plan, user, history, trace, say, unreachable=frozenset(),
             steps: Steps | None = None) -> str:
    trace.reply_kind, trace.actions = "plan", [a.render() for a in plan.actions]
    say(f"robot plans: {plan.render()}")
    state = robot.robot_state()
    lang = robot.template.lang
    problems = hand_problems(lang, plan, state.holding, unreachable, frozenset(state.open),
                             frozenset(robot.template.containers))
    if problems:
        message = lang.say("not_executable", problem=problems[0])
        say(f"robot: {message}")
        history.append(C.Turn(user, plan.render(), message))
        return "asked"
    t0 = time.perf_counter()
    if steps is not None:
        steps.start(trace.actions)
    for i, action in enumerate(plan.actions):
        if steps is not None:
            steps.step(i)
        r = robot.execute(action)
        trace.results.append({"action": action.render(), "ok": r.ok, "reason": r.reason, **r.info})
        say(_result_line(action, r))
        if not r.ok:
            message = C.msg_action_failed(lang, action, r.reason)
            say(f"robot: {message}")
            history.append(C.Turn(user, plan.render(), message))
            trace.timings["execution_s"] = time.perf_counter() - t0
            return "asked"
    trace.timings["execution_s"] = time.perf_counter() - t0
    return "success"


def _result_line(action: C.Action, r) -> str:
    """How an executed action went, as the episode says it."""
    return f"  {action.render()}: {'ok' if r.ok else 'FAILED, ' + r.reason}"
