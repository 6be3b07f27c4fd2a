"""Scoring by goal: a split query's reply, and a task file's episode.

A plan is right when the symbolic executor of the skills (the one the planner validates with)
reaches the sample's goal from its start state without an invalid step and without side effects
the request did not ask for. A message is right when the contract's classifier recovers the
expected failure category and names the expected object(s). A task is scored two ways: without a
person (its first round, or the rounds it planned alone) and with its scripted person (its last
plan), plan and execution.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from inteliplan.runtime import contract as C
from inteliplan.runtime.planner import Planner, PlanResult
from inteliplan.runtime.symbolic_world import Goal, WorldState, evaluate_plan, goal_problems, visited_places

# datagen's splits: the paper's four, and the words held out of training.
SPLITS = (*(f"{c}_cmd-{o}_obj" for c in ("seen", "unseen") for o in ("seen", "unseen")), "unseen_words")
PARTS = ("planning", "explanation", "recovery")


@dataclass
class Scored:
    split: str
    part: str
    family: str
    category: str | None
    ok: bool
    why: str
    expected: str
    got: str
    timings: dict = field(default_factory=dict)


def score(template, meta: dict, result: PlanResult) -> tuple[bool, str]:
    if result.reply is None:
        return False, f"planner failure: {result.error}"
    if meta["reply_kind"] == "plan":
        if not isinstance(result.reply, C.Plan):
            return False, "a message where a plan was expected"
        outcome = evaluate_plan(template, WorldState.from_dict(meta["start"]), result.reply,
                                Goal.from_dict(meta["goal"]))
        return outcome.ok, outcome.reason
    if not isinstance(result.reply, C.Message):
        return False, "a plan where a message to the person was expected"
    got = C.classify_message(result.reply.text, template.lang)
    want = C.classify_message(C.parse_reply(meta["expected"]).text, template.lang)
    if got.category != want.category:
        return False, f"category {got.category}, expected {want.category}"
    if set(got.objects) != set(want.objects):
        return False, f"names {list(got.objects)}, expected {list(want.objects)}"
    return True, ""


def rate(rows: list[Scored]) -> float | None:
    return 100.0 * sum(r.ok for r in rows) / len(rows) if rows else None


# --- task files (Table IV: plan and execute rates) ----------------------------------------------
class _Snapshots(list):
    """The symbolic state each round planned from, the names the world gave the task's objects
    in that round (MuJoCo's instances), and a way to read the final state."""

    def __init__(self, final):
        super().__init__()
        self.final = final
        self.names: list[dict[str, str]] = []

    def goal(self, i: int, goal: Goal) -> Goal:
        return _renamed(goal, self.names[i]) if i < len(self.names) else goal


def _renamed(goal: Goal, names: dict[str, str]) -> Goal:
    def n(o):
        return names.get(o, o) if o else o

    return replace(goal, at=tuple((n(o), loc) for o, loc in goal.at), holding=n(goal.holding),
                   touches=tuple(n(o) for o in goal.touches))


def _task_robot(template, task, world: str):
    from inteliplan.runtime.symbolic_robot import SymbolicRobot, scene_from_state

    if world == "symbolic":
        class Recording(SymbolicRobot):
            def observe(self, mentions):
                snapshots.append(self.world)  # the state each round plans from
                return super().observe(mentions)

            def glance(self, mentions):  # a look outside a round: no round's state
                return super().observe(mentions)

        robot = Recording(template, task.start, set(task.hidden))
        snapshots = _Snapshots(lambda: robot.world)
        return robot, snapshots
    from inteliplan.runtime.sim.layout import load_layout
    from inteliplan.runtime.sim.mujoco_robot import MujocoRobot
    from inteliplan.runtime.sim.scene_setup import setup_scene

    class Watched(MujocoRobot):
        def observe(self, mentions):
            out = super().observe(mentions)
            # Plans are scored against the task's own flags as well as what placo found.
            state = self.symbolic_state(shown=True)
            shown = {n: self.shown(n) for n in self.sim.objects}
            snapshots.append(replace(state, unreachable=state.unreachable | {shown.get(n, n) for n in
                                                                             task.start.unreachable}))
            snapshots.names.append(shown)
            return out

        def glance(self, mentions):  # a look outside a round: no round's state
            return super().observe(mentions)

    layout = load_layout(template.folder, tuple(template.locations))
    robot = Watched(template, setup_scene(scene_from_state(task.start, template, task.hidden), template, layout,
                                          f"task {task.id}", 0), 0)
    snapshots = _Snapshots(robot.symbolic_state)
    return robot, snapshots


ERROR = "error"  # the status of a task that raised: it failed, and the others still ran


@dataclass
class TaskScore:
    """One task, scored two ways: `solo_*` without a person (the first round, or the rounds
    before the person's first answer: `_plan_alone`; a question counts as no plan, as SayCan is
    scored), and `plan_ok`/`execute_ok` with the task's scripted person answering (the last plan)."""

    id: str
    family: str
    instruction: str
    plan_ok: bool
    execute_ok: bool
    solo_plan_ok: bool
    solo_execute_ok: bool
    status: str
    replies: list[str]
    why: str
    solo_why: str
    planner_s: float
    queries_s: list[float] = field(default_factory=list)  # each round's planner query
    solo_status: str = ""  # the status of the run without a person, where it was a run of its own (not ask)
    solo_replies: list[str] = field(default_factory=list)  # that run's replies, where it was a run of its own


def _best_outcome(template, state: WorldState, raw_reply: str, goals) -> tuple[bool, str]:
    """Right when the plan meets any one of the goals; else the first goal's reason."""
    plan = C.parse_reply(raw_reply)
    outcomes = [evaluate_plan(template, state, plan, g) for g in goals]
    return (True, "") if any(o.ok for o in outcomes) else (False, outcomes[0].reason)


def _executed_places(template, snapshots: _Snapshots, rounds) -> frozenset[str]:
    """Where the robot stood while executing: each round's executed actions, replayed."""
    places: set[str] = set()
    for i, r in enumerate(rounds):
        if r.reply_kind == "plan" and i < len(snapshots):
            done = sum(1 for x in r.results if x["ok"])
            plan = C.Plan(C.parse_reply(r.raw_reply).actions[:done])
            places |= visited_places(template, snapshots[i], plan)
    return frozenset(places)


def _execution(template, task, snapshots: _Snapshots, rounds, status: str) -> tuple[bool, str]:
    visited = _executed_places(template, snapshots, rounds)
    final = snapshots.final()
    problems = [goal_problems(task.start, final, g, visited) for g in task.goals]
    # "done": the plan ran but moved nothing the request named; a goal of places can still hold.
    if status in ("success", "done") and any(not p for p in problems):
        return True, ""
    return False, "; ".join(problems[0]) or f"episode ended: {status}"


def score_task(planner: Planner, task, world: str = "mujoco", ambiguity: str = "ask") -> TaskScore:
    """One task: the planner's loop with the scripted guidance, in MuJoCo or on the symbolic robot.

    A plan is scored by goal from the state it was planned in (read back from the physics in
    MuJoCo); execution counts when the episode succeeds and the final state meets the goal.
    Without a person the first round decides (`_plan_alone`), under the `ambiguity` policy; with
    one, the last plan, and the robot asks where a request fits several things (the person answers). Where the
    policies differ, the task runs twice: once with no person, once with the scripted one."""
    guided = _run_task(planner, task, world, list(task.guidance), "ask")
    alone = guided if ambiguity == "ask" else _run_task(planner, task, world, [], ambiguity)
    (episode, snapshots), (solo_episode, solo_snapshots) = guided, alone
    rounds, queries = episode.rounds, [r.timings["planner_s"] for r in episode.rounds]
    if alone is not guided:
        queries += [r.timings["planner_s"] for r in solo_episode.rounds]
    replies = [r.raw_reply for r in rounds]
    family = task.family or "tasks"
    if task.expect not in (None, "plan"):
        first = rounds[0] if rounds else None
        got = C.classify_message(C.parse_reply(first.raw_reply).text, planner.template.lang).category if (
            first and first.reply_kind == "message") else None
        ok = got == task.expect
        why = "" if ok else f"expected a {task.expect} message, got {got}"
        return TaskScore(task.id, family, task.instruction, ok, ok, ok, ok, episode.status, replies, why, why,
                         sum(queries), queries, "" if alone is guided else solo_episode.status)

    def planned(i: int, rounds, snapshots) -> tuple[bool, str]:  # round i's plan, from the state it planned in
        return _best_outcome(planner.template, snapshots[i], rounds[i].raw_reply,
                             [snapshots.goal(i, g) for g in task.goals])

    plans = [i for i, r in enumerate(rounds) if r.reply_kind == "plan"]
    plan_ok, why = planned(plans[-1], rounds, snapshots) if plans else (False, "no plan")
    execute_ok, exec_why = _execution(planner.template, task, snapshots, rounds, episode.status)
    solo_rounds = solo_episode.rounds
    alone_plan = _plan_alone(solo_rounds[:solo_episode.alone])
    solo_ok, solo_why = planned(alone_plan, solo_rounds, solo_snapshots) if alone_plan is not None else (
        False, "no plan")
    solo_execute, solo_exec_why = (execute_ok, exec_why) if alone is guided else _execution(
        planner.template, task, solo_snapshots, solo_rounds, solo_episode.status)
    # Without a person the episode ends before the person's first answer: it executes only if no
    # answer was needed.
    solo_execute = solo_execute and solo_episode.guided == 0
    return TaskScore(task.id, family, task.instruction, plan_ok, execute_ok, solo_ok, solo_execute,
                     episode.status, replies, why or exec_why, solo_why or ("" if solo_execute else solo_exec_why),
                     sum(queries), queries, *(("", []) if alone is guided else
                                              (solo_episode.status, [r.raw_reply for r in solo_rounds])))


def _plan_alone(rounds) -> int | None:
    """Of the rounds before the person's first answer, the one whose plan is scored without a
    person: the last plan before the robot's first message (a question counts as no plan). That
    is the first round, but where its plan opened a container to look in and the robot planned
    again from what it saw (`runtime.episode`)."""
    index = None
    for i, r in enumerate(rounds):
        if r.reply_kind != "plan":
            break
        index = i
    return index


def _run_task(planner: Planner, task, world: str, guidance: list[str], ambiguity: str):
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson

    robot, snapshots = _task_robot(planner.template, task, world)
    try:
        episode = run_episode(planner, robot, task.instruction, ScriptedPerson(guidance), say=lambda s: None,
                              ambiguity=ambiguity, guesser=planner.guesser)
    finally:
        robot.close()
    return episode, snapshots


def rate_tasks(rows: list[TaskScore], key: str) -> float:
    return 100.0 * sum(getattr(r, key) for r in rows) / len(rows) if rows else 0.0
