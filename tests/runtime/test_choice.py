"""The ambiguity policy: `choose` takes one candidate of an undecided kind and says which."""

import json
from dataclasses import replace

import pytest

from inteliplan.runtime.choice import choose_candidates
from inteliplan.runtime.contract import Instance, PromptInputs, RobotState, Sighting, Turn, parse_reply
from inteliplan.runtime.errors import TemplateError
from inteliplan.runtime.language import load_language
from inteliplan.runtime.template import load_template

EN = load_language()

K = load_template("kitchen")
DRINKS = Sighting("drink", (Instance("coke", "far_counter"), Instance("water_bottle", "table")), True)


def _inputs(text, at="table", feasibility=(("coke", True), ("water_bottle", True)), history=(), vision=(DRINKS,)):
    return PromptInputs(text, vision, feasibility, RobotState(at), tuple(history))


def _taken(inputs, counts=None):
    out, choices = choose_candidates(inputs, K, counts)
    return [i.name for s in out.vision for i in s.instances], [t for c in choices for t in c.taken]


def test_the_nearest_reachable_candidate_is_taken():
    assert _taken(_inputs("bring me a drink", at="table")) == (["water_bottle"], ["water_bottle"])
    # From the far counter, the coke stands where the robot does.
    assert _taken(_inputs("bring me a drink", at="far_counter")) == (["coke"], ["coke"])
    # Out of reach comes last, whatever the distance.
    assert _taken(_inputs("bring me a drink", feasibility=(("coke", True), ("water_bottle", False))))[1] == ["coke"]


def test_the_requests_words_come_before_the_distance():
    assert _taken(_inputs("bring me a caffeinated drink"))[1] == ["coke"]
    assert _taken(_inputs("bring me a still drink", at="far_counter"))[1] == ["water_bottle"]
    # Words that say what the thing is like, and no candidate is so: the robot asks.
    assert _taken(_inputs("bring me a spicy drink")) == (["coke", "water_bottle"], [])
    # A word before the kind that tells the template's objects apart ("yellow": the yellow
    # sponge) and describes none of them: none is known to fit, so the robot asks. One that
    # describes no object rules none out ("a quick drink"); one that describes one is a fit.
    assert _taken(_inputs("bring me the yellow drink")) == (["coke", "water_bottle"], [])
    assert _taken(_inputs("bring me a quick drink", at="far_counter"))[1] == ["coke"]
    assert _taken(_inputs("bring me a cold drink", at="far_counter"))[1] == ["coke"]


def test_what_the_request_means_ranks_the_candidates_its_words_fit_equally():
    """A sentence encoder's pick (`closest`) comes before the distance, where the request has
    words beside the kind's own; a bare "a drink" is left to reach and distance."""
    asked = []

    def closest(text, names):
        asked.append(sorted(names))
        return "coke"

    out, choices = choose_candidates(_inputs("something soothing to drink", at="table"), K, None, closest)
    assert [t for c in choices for t in c.taken] == ["coke"] and asked == [["coke", "water_bottle"]]
    asked.clear()
    out, choices = choose_candidates(_inputs("bring me a drink", at="table"), K, None, closest)
    assert [t for c in choices for t in c.taken] == ["water_bottle"] and asked == []
    # The words' own fit comes first: only the candidates fitting best are the encoder's to rank.
    out, choices = choose_candidates(_inputs("a still drink that soothes", at="far_counter"), K, None, closest)
    assert [t for c in choices for t in c.taken] == ["water_bottle"] and asked == []


def test_a_word_the_person_ruled_out_is_no_word_of_what_they_want():
    """"I'm hungry but I don't want anything salty": `salty` describes no candidate left, yet the
    request asks for none salty, so the robot takes one rather than asking."""
    food = Sighting("food", (Instance("apple", "far_counter"), Instance("banana", "table")), True)
    inputs = _inputs("I'm hungry but I don't want anything salty", vision=(food,),
                     feasibility=(("apple", True), ("banana", True)))
    assert _taken(inputs)[1] == ["banana"]
    assert _taken(replace(inputs, user="I'm hungry, something salty"))[1] == []  # none is: it asks


def test_what_the_person_decided_is_left_alone():
    asked = Turn("bring me a drink", "I found coke and water_bottle. Which one would you like?")
    assert _taken(_inputs("any of them", history=[asked]))[1] == []  # chosen_instances takes the first
    assert _taken(_inputs("bring me all the drinks"))[1] == []
    assert _taken(_inputs("bring me two drinks"), counts={"drink": 2})[1] == []  # two of two: both
    from inteliplan.runtime.contract import required_objects

    assert set(required_objects(_inputs("bring me two drinks"), K)) == {"coke", "water_bottle"}
    both_far = (("coke", False), ("water_bottle", False))
    assert _taken(_inputs("bring me a drink", feasibility=both_far))[1] == []  # the planner says why


def test_the_others_leave_feasibility_and_the_choice_says_what_it_left():
    out, (choice,) = choose_candidates(_inputs("bring me a drink"), K)
    assert out.feasibility == (("water_bottle", True),)
    assert "water_bottle" in choice.message(EN) and "coke" in choice.message(EN)


def test_an_episode_under_choose_plans_for_the_one_taken_and_says_so():
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson
    from inteliplan.runtime.symbolic_robot import SymbolicRobot
    from inteliplan.runtime.symbolic_world import WorldState

    seen = []

    class Replies:
        template = K

        def query(self, inputs, constrained=None, on_text=None):
            from inteliplan.runtime.planner import PlanResult

            seen.append(inputs.vision)
            text = "<robot>: go(table), pick(water_bottle), go(user), place(water_bottle, user)"
            return PlanResult(text, parse_reply(text), None, True, {"planner_s": 0.0})

    def run(policy):
        robot = SymbolicRobot(K, WorldState("table", None, {"coke": "far_counter", "water_bottle": "table"},
                                            frozenset(K.containers)))
        said = []
        e = run_episode(Replies(), robot, "bring me a drink", ScriptedPerson([]), say=said.append, ambiguity=policy)
        return e, said

    e, said = run("choose")
    assert e.status == "success" and [i.name for i in seen[-1][0].instances] == ["water_bottle"]
    assert e.rounds[0].choices == [{"kind": "drink", "taken": ["water_bottle"], "others": ["coke"]}]
    assert any("taking the water_bottle" in s for s in said)
    e, said = run("ask")
    assert len(seen[-1][0].instances) == 2 and e.rounds[0].choices == []
    assert K.ambiguity == "choose" and load_template("hsr").ambiguity == "ask"
    assert K.unseen == "look" and load_template("hsr").unseen == "ask"


def test_a_bad_policy_file_names_the_file_and_key(tmp_path):
    import shutil

    folder = tmp_path / "kitchen"
    shutil.copytree(K.folder, folder)
    (folder / "policy.json").write_text(json.dumps({"ambiguity": "guess"}))
    with pytest.raises(TemplateError, match="policy.json.*ambiguity"):
        load_template(folder)
    (folder / "policy.json").write_text(json.dumps({"ambiguty": "ask"}))
    with pytest.raises(TemplateError, match="policy.json"):
        load_template(folder)
    (folder / "policy.json").write_text(json.dumps({"unseen": "search"}))
    with pytest.raises(TemplateError, match="policy.json.*unseen"):
        load_template(folder)
    (folder / "policy.json").write_text(json.dumps({"unseen": "look"}))
    assert (load_template(folder).ambiguity, load_template(folder).unseen) == ("ask", "look")


def test_a_counted_kind_takes_that_many_and_requires_them():
    three = Sighting("drink", (*DRINKS.instances, Instance("tea", "bowl")), True)
    feas = (("coke", True), ("water_bottle", True), ("tea", True))
    out, choices = choose_candidates(_inputs("bring me two drinks", vision=(three,), feasibility=feas), K,
                                     {"drink": 2})
    from inteliplan.runtime.contract import required_objects

    assert [c.taken for c in choices] == [("water_bottle", "tea")]  # the one here, then the bowl: nearer
    assert set(required_objects(out, K)) == {"water_bottle", "tea"}


def test_any_two_after_the_question_takes_two():
    """"Get me two of the snacks", asked which, "any two": two of the three are chosen; "any of
    them" takes as many as the task counts."""
    from inteliplan.runtime.contract import chosen_instances

    names = ("rice_chips", "energy_bar", "kettle_chips")
    snacks = (Sighting("food", tuple(Instance(n, "table") for n in names), True),)
    asked = Turn("get me two of the snacks", "I found rice_chips, energy_bar and kettle_chips. Which one?")
    assert chosen_instances(_inputs("any two", history=[asked], vision=snacks), K)["food"] == names[:2]
    assert chosen_instances(_inputs("any of them", history=[asked], vision=snacks), K)["food"] == names[:2]
    one = Turn("get me a snack", asked.robot)
    assert chosen_instances(_inputs("any of them", history=[one], vision=snacks), K)["food"] == names[:1]


def test_a_candidate_already_where_the_request_sends_it_is_taken_last():
    # the water bottle stands on the table already: bringing it there moves nothing
    assert _taken(_inputs("bring a drink to the table", at="table"))[1] == ["coke"]
    # "the drink on the table" says where it stands, not where it goes
    assert _taken(_inputs("bring me a drink", at="table"))[1] == ["water_bottle"]


def test_a_place_the_request_sends_things_to_is_no_source():
    from inteliplan.runtime.contract import chosen_instances, reply_messages

    chips = Sighting("chips", (Instance("rice_chips", "table"), Instance("jalapeno_chips", "far_counter")), True)
    reach = (("rice_chips", True), ("jalapeno_chips", True))
    sent = _inputs("bring the chips to the table", at="home", feasibility=reach, vision=(chips,))
    assert chosen_instances(sent, K) == {} and len(reply_messages(sent, K)) == 1  # which chips?
    there = replace(sent, user="throw away the chips on the table")
    assert chosen_instances(there, K) == {"chips": ("rice_chips",)}


def test_a_container_the_request_says_to_close_is_closed_at_the_end():
    from inteliplan.runtime.contract.round import Preconditions

    bar = Sighting("energy_bar", (Instance("energy_bar", "drawer"),))
    inputs = PromptInputs("get the energy bar from the drawer and put it on the table, then close the drawer",
                          (bar,), (("energy_bar", True),), RobotState("home", None, ("drawer",)))
    pre = Preconditions.for_round(inputs, K)
    for call in ("go drawer", "pick energy_bar", "go table", "place energy_bar table"):
        skill, *args = call.split()
        assert pre.allows(skill, args), call
        pre = pre.after(skill, args)
    assert not pre.may_end()  # the drawer stands open
    for call in ("go drawer", "close drawer"):
        skill, *args = call.split()
        assert pre.allows(skill, args), call
        pre = pre.after(skill, args)
    assert pre.may_end()


def test_an_answer_that_says_where_the_one_it_wants_stands_chooses_it():
    from inteliplan.runtime.contract import chosen_instances, msg_candidates

    chips = Sighting("chips", (Instance("rice_chips", "table"), Instance("jalapeno_chips", "far_counter")), True)
    asked = Turn("bring the chips to the table", msg_candidates(K.lang, ("rice_chips", "jalapeno_chips")))
    answer = _inputs("the ones on the far counter", at="home", history=[asked], vision=(chips,),
                     feasibility=(("rice_chips", True), ("jalapeno_chips", True)))
    assert chosen_instances(answer, K) == {"chips": ("jalapeno_chips",)}
    assert chosen_instances(replace(answer, user="the ones on the close counter"), K) == {}
