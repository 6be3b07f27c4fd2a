from inteliplan.runtime.contract import parse_reply
from inteliplan.runtime.symbolic_world import Goal, WorldState, evaluate_plan, observe
from inteliplan.runtime.template import load_template

T = load_template("hsr")


def start(**kw) -> WorldState:
    objects = kw.pop("objects", {"apple": "dining_table", "mug": "shelf", "orange": "cupboard"})
    return WorldState(kw.pop("robot_at", "home"), kw.pop("holding", None), objects,
                      frozenset(T.containers), **kw)


def ok(plan: str, goal: Goal, state: WorldState | None = None) -> bool:
    return evaluate_plan(T, state or start(), parse_reply("<robot>: " + plan), goal).ok


FETCH_APPLE = Goal(at=(("apple", "user"),), touches=("apple",))
BOTH = Goal(at=(("apple", "user"), ("mug", "user")), touches=("apple", "mug"))


def test_equivalent_plans_pass():
    assert ok("go(dining_table), pick(apple), go(user), place(apple, user)", FETCH_APPLE)
    assert ok("pick(apple), place(apple, user)", FETCH_APPLE)  # without the explicit go
    a = "pick(apple), go(user), place(apple, user)"
    m = "go(shelf), pick(mug), go(user), place(mug, user)"
    assert ok(f"{a}, {m}", BOTH) and ok(f"{m}, {a}", BOTH)  # any order the goal allows


def test_wrong_and_invalid_plans_fail():
    assert not ok("go(dining_table), pick(apple)", FETCH_APPLE)  # goal not reached
    assert not ok("pick(mug), go(user), place(mug, user)", FETCH_APPLE)  # wrong object
    # reaches the goal, but through an invalid step (pick with a full hand)
    assert not ok("pick(mug), pick(apple), place(apple, user)", FETCH_APPLE)
    # the orange is inside the closed cupboard
    assert not ok("pick(orange), place(orange, user)", Goal(at=(("orange", "user"),), touches=("orange",)))
    assert ok("open(cupboard), pick(orange), place(orange, user)",
              Goal(at=(("orange", "user"),), touches=("orange",)))
    # an unrequested side effect: the mug moved too
    assert not ok("pick(mug), place(mug, living_table), pick(apple), place(apple, user)", FETCH_APPLE)
    # unreachable objects cannot be picked
    assert not ok("pick(apple), place(apple, user)", FETCH_APPLE, start(unreachable=frozenset({"apple"})))


def test_holding_and_drawer_goals():
    held = start(holding="apple", objects={"apple": "hand"})
    assert ok("go(user), place(apple, user)", FETCH_APPLE, held)
    assert not ok("pick(apple), go(user), place(apple, user)", FETCH_APPLE, held)
    goal = Goal(at=(("apple", "drawer"),), closed=("drawer",), touches=("apple",))
    assert ok("open(drawer), pick(apple), place(apple, drawer), close(drawer)", goal)
    assert not ok("open(drawer), pick(apple), place(apple, drawer)", goal)  # left open


def test_observe_partial_observability():
    s = start(objects={"apple_1": "dining_table", "apple_2": "shelf", "orange": "cupboard", "mug": "shelf"},
              unreachable=frozenset({"mug"}))
    vision, feas = observe(T, s, (("apple", False), ("orange", False), ("mug", False), ("fruit", True)),
                           out_of_view=frozenset())
    by = {v.name: v for v in vision}
    assert [i.side for i in by["apple"].instances] == ["left", "right"]
    assert by["orange"].instances == ()  # inside the closed cupboard
    assert ("mug", False) in feas and ("orange", None) in feas
    assert {i.name for i in by["fruit"].instances} == {"apple_1", "apple_2"}
