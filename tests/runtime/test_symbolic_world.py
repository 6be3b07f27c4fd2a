from inteliplan.runtime.contract import parse_reply
from inteliplan.runtime.symbolic_world import Goal, WorldState, evaluate_plan, observe
from inteliplan.runtime.template import load_template

T = load_template("hsr")


def start(**kw) -> WorldState:
    objects = kw.pop("objects", {"apple": "dining_table", "mug": "shelf", "orange": "cupboard"})
    return WorldState(kw.pop("robot_at", "home"), kw.pop("holding", None), objects,
                      frozenset(T.containers), **kw)


def ok(plan: str, goal: Goal, state: WorldState | None = None, strict: bool = True) -> bool:
    return evaluate_plan(T, state or start(), parse_reply("<robot>: " + plan), goal, strict).ok


FETCH_APPLE = Goal(at=(("apple", "user"),), touches=("apple",))
BOTH = Goal(at=(("apple", "user"), ("mug", "user")), touches=("apple", "mug"))


def test_equivalent_plans_pass():
    assert ok("go(dining_table), pick(apple), go(user), place(apple, user)", FETCH_APPLE)
    a = "go(dining_table), pick(apple), go(user), place(apple, user)"
    m = "go(shelf), pick(mug), go(user), place(mug, user)"
    assert ok(f"{a}, {m}", BOTH) and ok(f"{m}, {a}", BOTH)  # any order the goal allows


def test_the_strict_world_picks_where_the_object_is_and_places_at_the_target():
    """A person would not count a plan that drives to one place and picks from another."""
    assert not ok("pick(apple), place(apple, user)", FETCH_APPLE)
    assert ok("pick(apple), place(apple, user)", FETCH_APPLE, strict=False)  # the default world
    wrong = "go(shelf), pick(apple), go(user), place(apple, user)"
    assert not ok(wrong, FETCH_APPLE) and ok(wrong, FETCH_APPLE, strict=False)
    assert not ok("go(dining_table), pick(apple), go(shelf), place(apple, user)", FETCH_APPLE)
    # A search walks to what it finds: the pick after it happens there.
    assert ok("search(apple), pick(apple), go(user), place(apple, user)", FETCH_APPLE)


def test_wrong_and_invalid_plans_fail():
    assert not ok("go(dining_table), pick(apple)", FETCH_APPLE)  # goal not reached
    assert not ok("go(shelf), pick(mug), go(user), place(mug, user)", FETCH_APPLE)  # wrong object
    # reaches the goal, but through an invalid step (pick with a full hand)
    assert not ok("go(shelf), pick(mug), go(dining_table), pick(apple), go(user), place(apple, user)", FETCH_APPLE)
    # the orange is inside the closed cupboard
    orange = Goal(at=(("orange", "user"),), touches=("orange",))
    assert not ok("go(cupboard), pick(orange), go(user), place(orange, user)", orange)
    assert ok("open(cupboard), pick(orange), go(user), place(orange, user)", orange)
    # an unrequested side effect: the mug moved too
    assert not ok("go(shelf), pick(mug), go(living_table), place(mug, living_table), go(dining_table), "
                  "pick(apple), go(user), place(apple, user)", FETCH_APPLE)
    # unreachable objects cannot be picked
    assert not ok("pick(apple), place(apple, user)", FETCH_APPLE, start(unreachable=frozenset({"apple"})))


def test_holding_and_drawer_goals():
    held = start(holding="apple", objects={"apple": "hand"})
    assert ok("go(user), place(apple, user)", FETCH_APPLE, held)
    assert not ok("pick(apple), go(user), place(apple, user)", FETCH_APPLE, held)
    goal = Goal(at=(("apple", "drawer"),), closed=("drawer",), touches=("apple",))
    fill = "open(drawer), go(dining_table), pick(apple), go(drawer), place(apple, drawer)"
    assert ok(f"{fill}, close(drawer)", goal)
    assert not ok(fill, goal)  # left open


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
