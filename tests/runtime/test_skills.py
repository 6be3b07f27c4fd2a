"""The skill registry is the one place a skill's meaning lives: the symbolic world, the decoder's
preconditions and the episode's plan check agree on every datagen plan and on broken variants of
them, and a new skill is a definition, a MuJoCo motion and the template's data."""

import dataclasses
import json
import random
import shutil

import pytest

from inteliplan.runtime import contract as C
from inteliplan.runtime import skills
from inteliplan.runtime.contract.round import Preconditions
from inteliplan.runtime.episode import hand_problems
from inteliplan.runtime.errors import TemplateError
from inteliplan.runtime.language import load_language
from inteliplan.runtime.symbolic_world import StepError, WorldState, step
from inteliplan.runtime.template import load_template, templates_root

EN = load_language()


def _broken(plan: C.Plan, rng: random.Random) -> list[C.Plan]:
    """Variants that break the hand or the containers: an action repeated, two swapped, one dropped."""
    acts = list(plan.actions)
    out = []
    for _ in range(3):
        a = acts.copy()
        i = rng.randrange(len(a))
        kind = rng.choice(("repeat", "swap", "drop"))
        if kind == "repeat":
            a.insert(i, a[i])
        elif kind == "swap" and len(a) > 1:
            j = min(i + 1, len(a) - 1) if i < len(a) - 1 else i - 1
            a[i], a[j] = a[j], a[i]
        elif len(a) > 1:
            a.pop(i)
        out.append(C.Plan(tuple(a)))
    return out


RAN, REFUSED, WORLD_STOPPED = 0, 1, 2


def _agree(template, start: WorldState, inputs: C.PromptInputs, plan: C.Plan) -> int:
    """Walk the plan; where the table finds a problem, the other two layers must refuse the same
    step. Returns RAN (every step ran), REFUSED (the table refused a step, and so did the
    others) or WORLD_STOPPED (a reason only the world knows stopped it part-way)."""
    containers = frozenset(template.containers)
    hand = skills.Hand(inputs.state.holding, frozenset(inputs.state.open), inputs.state.location)
    pre = Preconditions.for_round(inputs, template, progress=False)
    world = start
    reported = hand_problems(EN, plan, inputs.state.holding, frozenset(), frozenset(inputs.state.open), containers)
    for i, action in enumerate(plan.actions, 1):
        reason = skills.problem(hand, action, containers)
        if reason:
            with pytest.raises(StepError):
                step(template, world, action)
            assert not pre.keeps_preconditions(action.skill, list(action.args)), (plan.render(), i)
            assert any(r.startswith(f"action {i} ") and reason in r for r in reported), (plan.render(), reported)
            return REFUSED
        try:
            world = step(template, world, action)
        except StepError:
            return WORLD_STOPPED  # a reason only the world knows (not in the scene, out of reach)
        pre, hand = pre.after(action.skill, list(action.args)), skills.after(hand, action)
        assert world.holding == hand.holding and containers - world.closed == hand.open
    assert reported == [], (plan.render(), reported)  # the whole plan ran: nothing to report
    return RAN


@pytest.mark.parametrize("template_name", ["hsr", "kitchen"])
def test_the_three_layers_agree_on_every_datagen_plan_and_its_broken_variants(template_name, tmp_path):
    from inteliplan.datagen.generate import DatagenConfig, generate

    template = load_template(template_name)
    out = generate(DatagenConfig(template_name, tmp_path / template_name, size=200, eval_size=4))
    rng, plans, refused = random.Random(0), 0, 0
    for path in [out / "train.jsonl", *sorted((out / "eval").glob("*/*.jsonl"))]:
        for line in path.read_text().splitlines():
            meta = json.loads(line)["meta"]
            reply = C.parse_reply(meta["expected"])
            if not isinstance(reply, C.Plan):
                continue
            inputs, start = C.PromptInputs.from_dict(meta["inputs"]), WorldState.from_dict(meta["start"])
            assert _agree(template, start, inputs, reply) == RAN, reply.render()  # datagen's plans run whole
            plans += 1
            refused += sum(_agree(template, start, inputs, p) == REFUSED for p in _broken(reply, rng))
    assert plans > 150 and refused > 50  # the broken variants did break the hand or a container


PUSH = skills.Skill(  # shut a container with a push: the hand may be full
    ("container",),
    lambda h, a, containers: None if a[0] in h.open else f"the {a[0]} is already closed",
    lambda h, a: dataclasses.replace(h, open=h.open - {a[0]}, at=a[0]), bound=("openable", 0))


def test_a_new_skill_is_a_definition_and_template_data(tmp_path, monkeypatch):
    from inteliplan.runtime.sim.skill_motions import check_motions

    folder = tmp_path / "pushing_kitchen"
    shutil.copytree(templates_root() / "kitchen", folder)
    raw = json.loads((folder / "skills.json").read_text())
    raw["skills"]["push"] = ["container"]
    (folder / "skills.json").write_text(json.dumps(raw))
    with pytest.raises(TemplateError, match="skills.push: .*a skill defined in runtime/skills.py"):
        load_template(folder)  # data alone is not enough: the skill needs its definition
    monkeypatch.setitem(skills.SKILLS, "push", PUSH)
    raw["skills"]["push"] = ["location"]
    (folder / "skills.json").write_text(json.dumps(raw))
    with pytest.raises(TemplateError, match=r"skills.push: .*argument kinds defined .*\['container'\]"):
        load_template(folder)
    raw["skills"]["push"] = ["container"]
    (folder / "skills.json").write_text(json.dumps(raw))
    with pytest.raises(TemplateError, match="skills.push: .*a MuJoCo motion in runtime/sim/skill_motions.py"):
        check_motions(load_template(folder))  # the MuJoCo robot asks for its motion too
    t = load_template(folder)
    text = "<robot>: pick(apple), go(drawer), push(drawer), go(user), place(apple, user)"
    plan = C.validate_plan(C.parse_reply(text), C.Vocabulary.for_scene(t, ("apple",)))
    start = WorldState("table", None, {"apple": "table"}, frozenset(t.containers) - {"drawer"})
    seen = (C.Sighting("apple", (C.Instance("apple", "table"),)),)
    inputs = C.PromptInputs("bring me the apple and shut the drawer", seen, (("apple", True),),
                            C.RobotState("table", None, ("drawer",)))
    assert _agree(t, start, inputs, plan) == RAN
    world = start
    for action in plan.actions:
        world = step(t, world, action)
    assert "drawer" in world.closed and world.objects["apple"] == "user"
    # Pushed twice: the table refuses the second, and so do the world, the decoder and the check.
    twice = C.Plan(plan.actions[:3] + plan.actions[2:3])
    assert _agree(t, start, inputs, twice) == REFUSED


def test_no_search_for_what_the_hand_holds():
    """A search looks for what is not in hand: after pick(x), search(x) is barred in the
    decoder and fails in the symbolic world alike."""
    from inteliplan.runtime.skills import Hand, problem

    assert problem(Hand("seven_up", frozenset(), "bowl"), C.Action("search", ("seven_up",)), frozenset())
    assert problem(Hand(None, frozenset(), "bowl"), C.Action("search", ("seven_up",)), frozenset()) is None


def test_look_is_one_definition_and_one_motion(tmp_path):
    """The skill added as the registry's example: listed by a template, it plans, runs in the
    symbolic world (nothing moves) and in MuJoCo (the head turns to the place)."""
    import math

    from inteliplan.runtime.sim.mujoco_robot import mujoco_robot
    from inteliplan.runtime.symbolic_robot import SymbolicRobot

    folder = tmp_path / "looking_hsr"
    shutil.copytree(templates_root() / "hsr", folder)
    raw = json.loads((folder / "skills.json").read_text())
    raw["skills"]["look"] = ["location"]
    (folder / "skills.json").write_text(json.dumps(raw))
    t = load_template(folder)
    plan = C.validate_plan(C.parse_reply("<robot>: look(dining_table), go(dining_table), pick(apple)"),
                           C.Vocabulary.for_scene(t, ("apple",)))
    start = WorldState("home", None, {"apple": "dining_table"})
    symbolic = SymbolicRobot(t, start)
    assert symbolic.execute(plan.actions[0]).ok and symbolic.world == start
    assert all(symbolic.execute(a).ok for a in plan.actions[1:]) and symbolic.world.holding == "apple"
    scene = {"robot": {"at": "home", "holding": None}, "objects": [{"name": "apple", "at": "dining_table"}]}
    robot = mujoco_robot(scene, t)
    try:
        result = robot.execute(plan.actions[0])
        fx, fy, _ = robot.layout.furniture["dining_table"].pose
        x, y, yaw = robot.sim.base_pose()
        want = math.remainder(math.atan2(fy - y, fx - x) - yaw, 2 * math.pi)
        low, high = robot.sim.model.joint("head_pan_joint").range
        if low <= want <= high:
            assert result.ok and abs(robot.sim.qpos("head_pan_joint") - want) < 0.05
        else:
            assert result.kind == "unreachable"
    finally:
        robot.close()
