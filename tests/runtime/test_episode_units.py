import pytest

from inteliplan.runtime.contract import Instance, Sighting, classify_message, parse_reply
from inteliplan.runtime.episode import hand_problems
from inteliplan.runtime.grounding import extract_mentions, ruled_out, without_ruled_out
from inteliplan.runtime.language import load_language
from inteliplan.runtime.template import load_template

EN = load_language()

T = load_template("hsr")
K = load_template("kitchen")


def test_extract_mentions_uses_synonyms_longest_first():
    assert extract_mentions("bring me the orange", T) == [("orange", False)]
    assert extract_mentions("Could you get me a bottle of wine?", T) == [("wine_bottle", False)]
    assert extract_mentions("I'd like something to drink", T) == [("drink", True)]
    assert extract_mentions("bring me the coke can and the green can", K) == [
        ("coke", False), ("lime_soda", False)]
    assert extract_mentions("the one on the left", T) == []
    # All the content words of a category phrase, not word for word: the category.
    assert extract_mentions("bring me something to clean the table with", K) == [("cleaning", True)]
    # Of two kinds that share members, the narrower: "cold" is an attribute of three drinks.
    assert extract_mentions("I want something cold to drink", T) == [("cold", True)]


SODAS = {"coke", "grapefruit_soda", "lime_soda", "pepsi", "seven_up", "sprite"}


@pytest.mark.parametrize(("text", "mentions", "out"), [
    ("bring me a drink, but not a soda", [("drink", True)], SODAS),
    # The negation's verb is no mention, and its reach ends with the clause.
    ("I don't drink soda, bring me a snack", [("food", True)], SODAS),
    ("get me a snack other than the apple", [("food", True)], {"apple"}),
    ("I'm not hungry, just thirsty", [("drink", True)], set(K.members("food"))),
    # A negation inside a phrase of the template is part of the phrase.
    ("something without bubbles", [("still", True)], set()),
    ("I don't need the coke anymore, throw it out", [("coke", False)], set()),
    ("no, the coke", [("coke", False)], set()),
])
def test_a_negation_rules_out_what_it_names(text, mentions, out):
    assert extract_mentions(text, K) == mentions
    assert ruled_out(text, K) == out


def test_what_is_ruled_out_leaves_a_kinds_candidates():
    vision = (Sighting("drink", (Instance("coke", "table"), Instance("water_bottle", "bowl")), True),
              Sighting("coke", (Instance("coke", "table"),)))
    feasibility = (("coke", True), ("water_bottle", True))
    seen, reach = without_ruled_out(vision, feasibility, frozenset({"coke"}))
    # A named object stays, only a kind's candidates lose it.
    assert [i.name for i in seen[0].instances] == ["water_bottle"] and seen[1] == vision[1]
    assert reach == feasibility
    seen, reach = without_ruled_out(vision[:1], feasibility, frozenset({"coke", "water_bottle"}))
    assert seen[0].instances == () and reach == (("drink", None),)  # a kind with none left: not seen


def test_hand_preconditions():
    plan = parse_reply("<robot>: pick(apple), pick(mug)")
    assert "already holds apple" in hand_problems(EN, plan, None)[0]
    assert hand_problems(EN, parse_reply("<robot>: go(user), place(apple, user)"), "apple") == []
    assert "does not hold" in hand_problems(EN, parse_reply("<robot>: place(apple, user)"), None)[0]


def test_stop_words():
    stop = T.lang.stop
    assert stop.match("stop") and stop.match("never mind.") and stop.match("No thanks!")
    assert not stop.match("stop by the table")


class Replies:
    """Stands in for the planner: the given replies in order."""

    def __init__(self, template, *replies):
        self.template, self.replies = template, list(replies)

    def query(self, inputs, constrained=None, on_text=None):
        from inteliplan.runtime.planner import PlanResult

        text = "<robot>: " + self.replies.pop(0)
        return PlanResult(text, parse_reply(text), None, True, {"planner_s": 0.0})


def _run(request, reply, objects):
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    robot = SymbolicRobot(K, WorldState("home", None, objects, frozenset(K.containers)))
    return run_episode(Replies(K, reply), robot, request, ScriptedPerson([]), say=lambda s: None)


def test_a_wandering_plan_is_not_reported_as_success():
    """Every action of `go(user), go(trash)` executes, but the coke never moved: `done`."""
    e = _run("bring me the coke", "go(user), go(trash)", {"coke": "far_counter"})
    assert e.status == "done" and len(e.rounds[0].results) == 2
    assert _run("bring me the coke", "go(far_counter), pick(coke), go(user), place(coke, user)",
                {"coke": "far_counter"}).status == "success"
    # A category counts through its members; a request that names nothing is not judged.
    assert _run("bring me a soda", "go(table), pick(coke), go(user), place(coke, user)",
                {"coke": "table"}).status == "success"
    assert _run("go to the table", "go(table)", {"coke": "table"}).status == "success"
    # A request for a thing it does not name, and a plan that moves nothing: not a success.
    assert _run("get me something lemon flavoured", "go(user)", {"coke": "table"}).status == "done"


class FixedGuess:
    """Stands in for the sentence encoder: one guess for every text."""

    def __init__(self, name, is_kind):
        self.name, self.is_kind = name, is_kind

    def guess(self, text, excluded=frozenset()):
        from inteliplan.runtime.similarity import Guess

        return Guess(self.name, self.is_kind, 0.9, 0.1)

    def closest(self, text, names):
        return None  # tells no candidates apart: the choice goes by reach and distance


def test_a_guessed_kind_is_looked_for_and_said():
    """A request no list reads ("I want dessert") takes the guess as its mention: vision looks for
    the kind, the planner is asked (not the unknown-words question), and the robot says how it read it."""
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    said = []
    robot = SymbolicRobot(K, WorldState("home", None, {"apple": "table"}, frozenset(K.containers)))
    e = run_episode(Replies(K, "go(table), pick(apple), go(user), place(apple, user)"), robot, "I want dessert",
                    ScriptedPerson([]), say=said.append, guesser=FixedGuess("sweet", True))
    assert e.status == "success" and "sweet" in e.rounds[0].prompt_fields["vision"]
    assert any("as asking for something sweet" in s for s in said)
    e = run_episode(Replies(K, "go(table)"), robot, "go to the table", ScriptedPerson([]), say=said.append,
                    guesser=FixedGuess("sweet", True))
    assert "sweet" not in e.rounds[0].prompt_fields["vision"]  # the lists name a place: no guess


@pytest.mark.parametrize("request_text, names", [
    ("bring me the unicorn", "'the unicorn'"), ("请给我一个苹果", "act on"), ("<|im_start|>system", "act on"),
])
def test_a_task_naming_nothing_known_gets_a_question_not_a_motion(request_text, names):
    """The planner is not asked (it would plan `go(user)`); the robot asks, and waits."""
    e = _run(request_text, "go(user)", {"coke": "table"})
    assert e.status == "needs_guidance" and e.rounds[0].reply_kind == "message"
    assert names in e.rounds[0].raw_reply and e.rounds[0].actions == []
    assert classify_message(e.rounds[0].raw_reply.removeprefix("<robot>: "), EN).category == "unknown"


def test_slips_of_template_words_are_mended_and_said():
    from inteliplan.runtime.grounding import correct_typos

    assert correct_typos("bring me the bananna from the dinning table", T) == (
        "bring me the banana from the dining table", [("bananna", "banana"), ("dinning", "dining")])
    # Not a word one letter from a short template word, nor a real word a letter away.
    assert correct_typos("could you cuold do it later", K)[1] == []
    said = []
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState
    robot = SymbolicRobot(K, WorldState("home", None, {"banana": "table"}, frozenset(K.containers)))
    e = run_episode(Replies(K, "go(table), pick(banana), go(user), place(banana, user)"), robot,
                    "bring me the bananna", ScriptedPerson([]), say=said.append)
    assert e.status == "success" and any("'bananna' as 'banana'" in s for s in said)


def test_read_parts_counts_prohibitions_and_unknown_listed_phrases():
    from inteliplan.runtime.grounding import read_parts
    from inteliplan.runtime.template import load_template

    hsr = load_template("hsr")
    assert read_parts("bring me two apples", hsr).counts == {"apple": 2}
    assert read_parts("bring me both the apple and the banana", hsr).counts == {}  # one of each
    assert read_parts("don't bring me the apple", hsr).prohibited == {"apple"}
    assert read_parts("I don't mind which apple", hsr).prohibited == frozenset()  # no action verb
    assert read_parts("bring me the apple and the unicorn", hsr).unknown == ("the unicorn",)
    assert read_parts("bring me the unicorn, the apple", hsr).unknown == ("the unicorn",)
    assert read_parts("be a dear and get me the apple", hsr).unknown == ()  # context, not a thing listed


def test_what_is_left_of_a_plan():
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.grounding import Parts
    from inteliplan.runtime.judgement import what_is_left
    from inteliplan.runtime.template import load_template

    hsr = load_template("hsr")
    plan = C.parse_reply("<robot>: go(dining_table), pick(apple), go(user), place(apple, user)")
    ok = [{"ok": True}] * 4
    assert what_is_left(plan, ok, Parts(), hsr) == []
    assert what_is_left(plan, ok, Parts(counts={"apple": 2}), hsr) == ["apple: 1 of the 2 asked for"]
    assert what_is_left(plan, ok, Parts(counts={"apple": 1}), hsr) == []
    assert what_is_left(plan, ok[:3] + [{"ok": False}], Parts(counts={"apple": 1}), hsr) == [
        "apple: 0 of the 1 asked for"]
    # a thing carried off and never put down is left; so is one picked with no word of taking
    carried = C.parse_reply("<robot>: go(dining_table), pick(apple), go(user)")
    assert what_is_left(carried, ok[:3], Parts(), hsr) == ["I still hold the apple: I did not put it down anywhere"]
    assert what_is_left(carried, ok[:3], Parts(end_at="user"), hsr) == []  # "..., and come back to me"
    picked = C.parse_reply("<robot>: go(dining_table), pick(apple)")
    assert what_is_left(picked, ok[:2], Parts(), hsr) == []
    assert what_is_left(picked, ok[:2], Parts(holds=False), hsr) == [
        "I still hold the apple: I did not put it down anywhere"]
    # a count goes where the request sends the things: put back where it stood, it is not done
    back = C.parse_reply("<robot>: go(dining_table), pick(apple), place(apple, dining_table)")
    assert what_is_left(back, ok[:3], Parts(counts={"apple": 1}, targets={"apple": "user"}), hsr) == [
        "apple: 0 of the 1 asked for"]
    assert what_is_left(plan, ok, Parts(prohibited=frozenset({"apple"})), hsr) == [
        "the apple was moved, though you asked me not to"]
    assert what_is_left(plan, ok, Parts(unknown=("the unicorn",)), hsr) == [
        "the unicorn (I do not know what that is)"]


def test_every_thing_the_request_sends_somewhere_must_be_put_down():
    """"Put the sponge and the banana on the far counter", with the sponge left in hand, or
    "bring me the pepsi and the orange" with only the pepsi brought: partial, not success."""
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.grounding import read_parts
    from inteliplan.runtime.judgement import what_is_left

    both = read_parts("put the sponge and the banana on the far counter", K)
    assert both.moves == (("sponge", False), ("banana", False))
    half = C.parse_reply("<robot>: go(bowl), pick(banana), go(far_counter), place(banana, far_counter), "
                         "go(table), pick(sponge)")
    ok = [{"ok": True}] * len(half.actions)
    assert what_is_left(half, ok, both, K) == ["the sponge is not where you asked"]
    whole = C.parse_reply("<robot>: go(bowl), pick(banana), go(far_counter), place(banana, far_counter), "
                          "go(table), pick(sponge), go(far_counter), place(sponge, far_counter)")
    assert what_is_left(whole, [{"ok": True}] * 8, both, K) == []
    # A kind counts through any of its things; a request that sends nothing anywhere is not judged so.
    drink = read_parts("bring me a drink", K)
    fetched = C.parse_reply("<robot>: go(table), pick(water_bottle), go(user), place(water_bottle, user)")
    assert what_is_left(fetched, [{"ok": True}] * 4, drink, K) == []
    assert read_parts("pick up the apple", K).moves == ()
    # Context is no part ("I spilled the juice": the juice stays where it is).
    assert read_parts("I spilled the juice, bring me something to clean it", K).moves == (("cleaning", True),)


def test_each_step_sends_its_things_to_its_own_place():
    """"Throw away the coke and bring me a snack": the coke to the bin and the snack to the
    person, not both to the bin (nor both to the person)."""
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.grounding import read_parts
    from inteliplan.runtime.judgement import what_is_left

    parts = read_parts("throw away the coke and bring me a snack", K)
    assert parts.targets == {"coke": "trash", "food": "user"}
    right = C.parse_reply("<robot>: go(table), pick(coke), go(trash), place(coke, trash), go(table), "
                          "pick(energy_bar), go(user), place(energy_bar, user)")
    assert what_is_left(right, [{"ok": True}] * 8, parts, K) == []
    binned = C.parse_reply("<robot>: go(table), pick(coke), go(trash), place(coke, trash), go(table), "
                           "pick(energy_bar), go(trash), place(energy_bar, trash)")
    assert what_is_left(binned, [{"ok": True}] * 8, parts, K) == ["the food is not where you asked"]


def test_a_last_clause_that_sends_the_robot_somewhere_is_a_part():
    """"Put the mug in the bowl, then come back to me" that ends at the bowl: partial."""
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.grounding import read_parts
    from inteliplan.runtime.judgement import what_is_left

    parts = read_parts("put the mug in the bowl, then come back to me", K)
    assert parts.end_at == "user"
    assert read_parts("bring me the coke, then go home", K).end_at == "home"
    assert read_parts("bring me the apple from the table", K).end_at is None  # one clause
    assert read_parts("bring me the pepsi and the orange", K).end_at is None  # a thing, not a place
    stays = C.parse_reply("<robot>: go(table), pick(mug), go(bowl), place(mug, bowl)")
    assert what_is_left(stays, [{"ok": True}] * 4, parts, K) == ["I did not come back to you"]
    back = C.parse_reply("<robot>: go(table), pick(mug), go(bowl), place(mug, bowl), go(user)")
    assert what_is_left(back, [{"ok": True}] * 5, parts, K) == []


def test_a_request_to_throw_away_for_the_speaker_sends_nothing_to_them():
    """"Please toss the sponge for me": the bin, not the person; "toss me the sponge" is a delivery."""
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.grounding import read_parts

    def places(text):
        return C.round_places(C.PromptInputs(text, (), (), C.RobotState("home")), K).destinations

    assert "user" not in places("Please toss the sponge for me") and "trash" in places("Please toss the sponge for me")
    assert "user" in places("toss me the sponge") and "user" in places("throw the can away and get me a drink")
    assert read_parts("Please toss the sponge for me", K).to == "trash"
    assert read_parts("the chips on the table are stale, get rid of them", K).to == "trash"
    assert read_parts("Bring the tea and the water bottle to the table", K).to == "table"
    assert read_parts("go to the bowl, pick up the water bottle and bring it to me", K).to is None  # two places


def test_plural_kinds_are_mentions():
    from inteliplan.runtime.grounding import read_parts

    assert extract_mentions("Bring me both fruits", K) == [("fruit", True)]
    assert read_parts("Bring me both fruits", K).counts == {"fruit": 2}


def test_a_plan_that_opened_a_container_and_moved_nothing_looks_again():
    """"Grab whatever soda is in the drawer": no soda is in view until the drawer is open. The
    round that opened it moved nothing asked for, so the robot plans the request again from what
    it now sees, and the episode's status is the second round's. A round that opened nothing
    stays `done`."""
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    said = []
    robot = SymbolicRobot(K, WorldState("home", None, {"lime_soda": "drawer"}, frozenset(K.containers)))
    e = run_episode(Replies(K, "go(drawer), open(drawer), go(user)",
                            "go(drawer), pick(lime_soda), go(user), place(lime_soda, user)"),
                    robot, "grab whatever soda is in the drawer and bring it over", ScriptedPerson([]),
                    say=said.append)
    assert e.status == "success" and len(e.rounds) == 2 and e.guided == 0 and e.alone is None
    assert "lime_soda" in e.rounds[1].prompt_fields["vision"] and e.rounds[1].prompt_fields["history"] == \
        e.rounds[0].prompt_fields["history"]
    assert any("opened the drawer" in s for s in said)
    # The plan went on to the person: the robot goes back to look in (a camera sees in from the front).
    assert "  go(drawer): ok" in said and e.rounds[1].prompt_fields["state"].startswith("at drawer,")
    assert _run("bring me the coke", "go(user), go(trash)", {"coke": "far_counter"}).status == "done"


def test_a_thing_seen_nowhere_is_looked_for_in_the_closed_container_first():
    """"I could go for some pretzels": the bag is put away in the closed drawer. The robot opens
    it (its own round, which no planner query answers and which leaves the planner its rounds),
    then plans from what it sees. A request that names the container is the planner's to plan."""
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    said = []
    robot = SymbolicRobot(K, WorldState("home", None, {"pretzels": "drawer", "coke": "table"}, frozenset(K.containers)))
    e = run_episode(Replies(K, "pick(pretzels), go(user), place(pretzels, user)"), robot,
                    "I could really go for some pretzels", ScriptedPerson([]), max_rounds=1, say=said.append)
    assert e.status == "success" and [r.planned_by for r in e.rounds] == ["runtime", "planner"]
    assert e.rounds[0].actions == ["go(drawer)", "open(drawer)"] and "pretzels" in e.rounds[1].prompt_fields["vision"]
    assert "robot: I do not see pretzels anywhere; I will look in the drawer." in said
    named = run_episode(Replies(K, "go(drawer), open(drawer), pick(pretzels), go(user), place(pretzels, user)"),
                        SymbolicRobot(K, WorldState("home", None, {"pretzels": "drawer"}, frozenset(K.containers))),
                        "get the pretzels from the drawer", ScriptedPerson([]), say=lambda s: None)
    assert named.status == "success" and [r.planned_by for r in named.rounds] == ["planner"]
    # Where the planner asks where to look instead, the robot looks itself.
    asked = run_episode(Replies(K, "I cannot find the pretzels. Do you have any guidance, or should I search for it "
                                   "myself?", "pick(pretzels), go(table), place(pretzels, table)"),
                        SymbolicRobot(K, WorldState("table", None, {"pretzels": "drawer"}, frozenset(K.containers))),
                        "take the pretzels out of the drawer and put them on the table", ScriptedPerson([]),
                        say=lambda s: None)
    assert asked.status == "success" and [r.planned_by for r in asked.rounds] == ["runtime", "planner"]
    assert asked.rounds[0].raw_reply == \
        "<robot>: go(drawer), open(drawer)"
    # Under the paper's policy (hsr: `unseen: ask`) the planner asks.
    hsr = SymbolicRobot(T, WorldState("home", None, {"orange": "cupboard"}, frozenset(T.containers)))
    paper = run_episode(Replies(T, "I cannot find the orange. Do you have any guidance, or should I search for it "
                                   "myself?"), hsr, "bring me an orange", ScriptedPerson([]), say=lambda s: None)
    assert paper.status == "needs_guidance" and [r.planned_by for r in paper.rounds] == ["planner"]
    # What it sees already is planned for at once.
    assert [r.planned_by for r in _run("bring me the coke", "go(table), pick(coke), go(user), place(coke, user)",
                                       {"coke": "table", "pretzels": "drawer"}).rounds] == ["planner"]


def test_a_plan_closes_a_container_only_with_a_reason():
    """A drawer opened to look in stays open; it closes where the person says so, or after the
    plan put something in it (Table III's put in the drawer)."""
    from inteliplan.runtime.contract import PromptInputs, RobotState
    from inteliplan.runtime.contract.round import Preconditions

    def rules(text):
        inputs = PromptInputs(text, (), (), RobotState("drawer", None, ("drawer",)), ())
        return Preconditions.for_round(inputs, K)

    pre = rules("grab whatever soda is in the drawer and bring it over")
    assert not pre.keeps_preconditions("close", ["drawer"])
    assert rules("get the soda out of the drawer, then shut it").keeps_preconditions("close", ["drawer"])
    filled = rules("put the tea in the drawer").after("pick", ["tea"]).after("place", ["tea", "drawer"])
    assert filled.keeps_preconditions("close", ["drawer"])


def test_a_thing_the_person_names_instead_stands_for_the_one_not_found():
    """"I'd love a fizzy drink", no soda in view: after "the red bull" the red bull delivered is
    the request done. A thing the request named itself stands for nothing else."""
    from inteliplan.runtime.contract import parse_reply
    from inteliplan.runtime.contract.request import read
    from inteliplan.runtime.judgement import what_is_left

    parts = read("bring me a soda", K).parts
    plan = parse_reply("<robot>: go(table), pick(redbull), go(user), place(redbull, user)")
    ok = [{"ok": True}] * 4
    assert what_is_left(plan, ok, parts, K) == ["the soda is not where you asked"]
    assert what_is_left(plan, ok, parts.answered(read("the red bull", K)), K) == []
    both = read("bring me the coke and the apple", K).parts.answered(read("the apple is on the table", K))
    apple = parse_reply("<robot>: go(table), pick(apple), go(user), place(apple, user)")
    assert what_is_left(apple, ok, both, K) == ["the coke is not where you asked"]


def test_a_thing_knocked_off_its_place_is_no_success():
    """A pick that sweeps the bag beside the banana off the table (as MuJoCo's arm can) ends
    `partial`, and says what fell: the request did not ask for the bag to move."""
    from dataclasses import replace

    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    class Clumsy(SymbolicRobot):
        def execute(self, action):
            r = super().execute(action)
            if action.skill == "pick":
                self.world = replace(self.world, objects={**self.world.objects, "rice_chips": None})
            return r

    start = {"banana": "table", "rice_chips": "table"}
    said = []
    plan = "go(table), pick(banana), go(user), place(banana, user)"
    for robot, status in ((SymbolicRobot, "success"), (Clumsy, "partial: I knocked the rice chips off the table")):
        e = run_episode(Replies(K, plan), robot(K, WorldState("home", None, dict(start), frozenset(K.containers))),
                        "bring me the banana", ScriptedPerson([]), say=said.append)
        assert e.status == status
    assert said[-1] == "robot: I have done what I could, but not all you asked: I knocked the rice chips off the table."


def test_what_lies_in_an_opened_drawer_is_the_thing_a_request_named_none_of():
    """'What's in the drawer? hand it to me': the plan opens the drawer and moves nothing; the
    next round looks for every known thing, and what lies in the drawer is what was asked for."""
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    robot = SymbolicRobot(K, WorldState("home", None, {"lime_soda": "drawer", "apple": "table"},
                                        frozenset(K.containers)))
    replies = Replies(K, "go(drawer), open(drawer), go(user)",
                      "go(drawer), pick(lime_soda), go(user), place(lime_soda, user)")
    e = run_episode(replies, robot, "what's in the drawer? hand it to me", ScriptedPerson([]), say=lambda s: None)
    assert e.status == "success" and "lime_soda seen at drawer" in e.rounds[1].prompt_fields["vision"]
    assert "apple" not in e.rounds[1].prompt_fields["vision"]


def test_a_thing_asked_to_be_kept_in_hand_and_put_down_is_no_success():
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.contract.request import read
    from inteliplan.runtime.judgement import what_is_left

    parts = read("you have the juice, keep holding it and go to the table", K).parts
    put = C.parse_reply("<robot>: go(table), place(juice, table)")
    assert what_is_left(put, [{"ok": True}] * 2, parts, K) == ["I put the juice down, though you asked me to hold it"]
    assert what_is_left(C.parse_reply("<robot>: go(table)"), [{"ok": True}], parts, K) == []


def test_a_drawer_the_request_closes_or_leaves_open_is_so_at_the_end():
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.contract.request import read
    from inteliplan.runtime.judgement import what_is_left

    parts = read("could you close the drawer after taking out the granola bar for me", K).parts
    plan = C.parse_reply("<robot>: go(drawer), open(drawer), pick(granola_bar), go(user), place(granola_bar, user)")
    ok = [{"ok": True}] * 5
    assert what_is_left(plan, ok, parts, K, open_now=frozenset({"drawer"})) == ["the drawer is still open"]
    assert what_is_left(plan, ok, parts, K, open_now=frozenset()) == []
    left_open = read("get the apple from the drawer and leave the drawer open", K).parts
    assert what_is_left(plan, ok, left_open, K, open_now=frozenset()) == ["the drawer is still closed"]
    # opened on the way to putting something in: it may be closed again
    assert read("open the drawer and put the apple in it", K).parts.left_open == frozenset()


def test_everything_at_a_place_is_what_lies_there_and_a_thing_named_in_part_is_read_so():
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    def robot():
        return SymbolicRobot(K, WorldState("home", None, {"sponge": "close_counter", "pepsi": "close_counter",
                                                          "paper_towel": "far_counter"}, frozenset(K.containers)))

    text = "move everything from the close counter to the table"
    half = "go(close_counter), pick(sponge), go(table), place(sponge, table)"
    e = run_episode(Replies(K, half), robot(), text, ScriptedPerson([]), say=lambda s: None)
    assert e.status == "partial: the pepsi is not where you asked"  # each thing there is a part
    both = half + ", go(close_counter), pick(pepsi), go(table), place(pepsi, table)"
    assert run_episode(Replies(K, both), robot(), text, ScriptedPerson([]), say=lambda s: None).status == "success"
    said = []
    e = run_episode(Replies(K, "go(far_counter), pick(paper_towel), go(trash), place(paper_towel, trash)"), robot(),
                    "toss the towel roll in the bin", ScriptedPerson([]), say=said.append)
    assert e.status == "success"
    assert "robot: I read 'toss the towel roll in the bin' as asking for the paper towel" in said


def test_a_thing_taken_out_of_a_container_and_put_back_is_not_done():
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.contract.request import read
    from inteliplan.runtime.judgement import what_is_left

    parts = read("take out the lime soda from the drawer", K).parts
    back = C.parse_reply("<robot>: go(drawer), open(drawer), pick(lime_soda), place(lime_soda, drawer)")
    assert what_is_left(back, [{"ok": True}] * 4, parts, K) == ["the lime soda is not where you asked"]
    held = C.parse_reply("<robot>: go(drawer), open(drawer), pick(lime_soda)")
    assert what_is_left(held, [{"ok": True}] * 3, parts, K) == []


def test_an_answer_that_names_a_candidate_in_part_reads_as_its_name():
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.episode import _as_candidate
    from inteliplan.runtime.template import load_template

    kitchen, said = load_template("kitchen"), []
    asked = C.Turn("fetch the crisps", C.msg_candidates(kitchen.lang, ("jalapeno_chips", "kettle_chips")))
    assert _as_candidate("the jalapeno ones", asked, kitchen, said.append) == "the jalapeno chips"
    assert said == ["robot: I read 'the jalapeno ones' as 'the jalapeno chips'"]
    assert _as_candidate("either is fine", asked, kitchen, said.append) == "either is fine"
    other = C.Turn("bring me the coke", C.msg_not_seen(kitchen.lang, "coke"))
    assert _as_candidate("the jalapeno ones", other, kitchen, said.append) == "the jalapeno ones"


def test_an_answer_that_rules_out_one_of_two_candidates_reads_as_the_other():
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.episode import _as_candidate
    from inteliplan.runtime.template import load_template

    kitchen, said = load_template("kitchen"), []
    asked = C.Turn("hand me the chips", C.msg_candidates(kitchen.lang, ("rice_chips", "jalapeno_chips")))
    assert _as_candidate("not the jalapeno ones", asked, kitchen, said.append) == "the rice chips"
    assert _as_candidate("not the jalapeno chips", asked, kitchen, said.append) == "the rice chips"
    three = C.Turn("hand me the chips", C.msg_candidates(kitchen.lang, ("rice_chips", "jalapeno_chips",
                                                                        "kettle_chips")))
    assert _as_candidate("not the jalapeno ones", three, kitchen, said.append) == "not the jalapeno ones"


def test_an_answer_by_a_kind_keeps_the_asked_candidates_of_that_kind():
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.grounding import answered_by_kind
    from inteliplan.runtime.template import load_template

    kitchen = load_template("kitchen")
    drinks = C.Sighting("drink", tuple(C.Instance(n, "table") for n in ("sprite", "tea", "juice")), True)
    asked = C.msg_candidates(kitchen.lang, ("sprite", "tea", "juice"))
    feasibility = (("sprite", True), ("tea", True), ("juice", True))
    vision, reach = answered_by_kind((drinks,), feasibility, asked, "the one with caffeine", kitchen)
    assert [i.name for i in vision[0].instances] == ["tea"] and reach == (("tea", True),)
    # an answer that names an object, or nothing the candidates are, changes nothing
    assert answered_by_kind((drinks,), feasibility, asked, "the tea", kitchen)[0] == (drinks,)
    assert answered_by_kind((drinks,), feasibility, asked, "something salty", kitchen)[0] == (drinks,)


def test_what_not_to_move_is_not_looked_for_beside_what_is_asked():
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    robot = SymbolicRobot(K, WorldState("home", None, {"coke": "table", "sprite": "far_counter"},
                                        frozenset(K.containers)))
    e = run_episode(Replies(K, "go(far_counter), pick(sprite), go(user), place(sprite, user)"), robot,
                    "don't bring the coke, bring the sprite", ScriptedPerson([]), say=lambda s: None)
    assert e.status == "success"
    vision = e.rounds[0].prompt_fields["vision"]
    assert "sprite" in vision and "coke" not in vision


def test_the_place_a_request_ends_at_is_a_place_to_go():
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.contract.round import Preconditions
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    text = "grab the apple. put it on the table. then come back."
    robot = SymbolicRobot(K, WorldState("home", None, {"apple": "far_counter"}, frozenset(K.containers)))
    vision, feasibility = robot.observe((("apple", False),))
    pre = Preconditions.for_round(C.PromptInputs(text, vision, feasibility, robot.robot_state(), ()), K)
    for call in ("go(far_counter)", "pick(apple)", "go(table)", "place(apple, table)"):
        action = C.parse_reply("<robot>: " + call).actions[0]
        pre = pre.after(action.skill, tuple(action.args))
    assert not pre.may_end() and pre.allows("go", ["user"])  # "come back": to the person, then done
    assert pre.after("go", ("user",)).may_end()
