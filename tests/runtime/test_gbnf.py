"""The round's GBNF grammar (runtime/contract/gbnf.py): it accepts every reply datagen trains on
and refuses what breaks the grammar, the scene or the preconditions it follows."""

import json
import re

import pytest

from inteliplan.runtime import contract as C
from inteliplan.runtime.contract.gbnf import Ref, accepts, round_gbnf
from inteliplan.runtime.contract.round import RoundRules
from inteliplan.runtime.language import load_language
from inteliplan.runtime.template import load_template

EN = load_language()


def rows(dataset):
    files = [dataset / "train.jsonl", *sorted((dataset / "eval").glob("*/*.jsonl"))]
    for f in files:
        for line in f.read_text().splitlines():
            yield json.loads(line)


def test_every_datagen_reply_is_accepted_by_its_rounds_grammar(dataset):
    template = load_template(json.loads((dataset / "manifest.json").read_text())["template"])
    seen = 0
    for row in rows(dataset):
        inputs = C.PromptInputs.from_dict(row["meta"]["inputs"])
        target = row["messages"][-1]["content"]
        grammar = round_gbnf(RoundRules.for_round(inputs, template))
        assert accepts(grammar, target), (inputs.user, target)
        assert_well_formed(grammar)
        seen += 1
    assert seen > 500


APPLE = (C.Sighting("apple", (C.Instance("apple", "table"),)),)


def assert_well_formed(grammar):
    """Every rule has an alternative and every name used is a rule (llama.cpp refuses the text
    otherwise, and llama-cpp-python then crashes on the grammar it could not make)."""
    used = {i.name for alts in grammar.rules.values() for alt in alts for i in alt if isinstance(i, Ref)}
    assert used <= set(grammar.rules) | ({"free"} if grammar.free else set()), used - set(grammar.rules)
    assert all(grammar.rules.values()), [k for k, v in grammar.rules.items() if not v]


def kitchen_round(user="bring me the apple", vision=APPLE, reach=(("apple", True),)):
    t = load_template("kitchen")
    inputs = C.PromptInputs(user, vision, reach, C.RobotState(t.home))
    return round_gbnf(RoundRules.for_round(inputs, t))


def test_the_grammar_follows_the_hand_and_the_required_objects():
    g = kitchen_round()
    assert accepts(g, "<robot>: go(table), pick(apple), go(user), place(apple, user)")
    assert not accepts(g, "<robot>: pick(apple), pick(apple)")  # the hand is full
    assert not accepts(g, "<robot>: place(apple, user)")  # nothing held
    assert not accepts(g, "<robot>: go(table)")  # ends before acting on the apple
    assert not accepts(g, "<robot>: go(table), pick(apple)")  # a delivery ends holding it
    assert not accepts(g, "<robot>: go(table), pick(banana)")  # not in the scene
    assert not accepts(g, "<robot>: go(table),pick(apple)")  # the contract's separator is ", "
    assert not accepts(g, "<robot> go(table)")


def test_the_grammar_keeps_the_progress_rules_that_look_one_action_back():
    g = kitchen_round()
    assert not accepts(g, "<robot>: go(table), go(table), pick(apple), go(user), place(apple, user)")
    assert not accepts(g, "<robot>: go(table), go(user), go(table), pick(apple), go(user), place(apple, user)")
    assert not accepts(g, "<robot>: turn(left), go(table), pick(apple), go(user), place(apple, user)")
    # a search is for what vision has not seen: the apple in view is not searched for
    assert not accepts(g, "<robot>: turn(left), search(apple), go(table), pick(apple), go(user), place(apple, user)")
    unseen = kitchen_round(vision=(C.Sighting("apple"),), reach=())
    assert accepts(unseen, "<robot>: turn(left), search(apple), pick(apple), go(user), place(apple, user)")
    # Between the places a task names in turn, one go may follow another.
    visits = kitchen_round("go to the table, then the far_counter", vision=(), reach=())
    assert accepts(visits, "<robot>: go(table), go(far_counter)")


def test_messages_are_the_rounds_and_free_text_only_where_nothing_else_fits():
    g = kitchen_round("bring me the apple", vision=(C.Sighting("apple"),), reach=())
    not_seen = C.msg_not_seen(EN, "apple")
    assert accepts(g, f"<robot>: {not_seen}")
    assert not accepts(g, "<robot>: Hello there.")
    assert not g.free
    # Nothing in view and no request the rules can act on: no plan starts, no message is listed.
    empty = round_gbnf(RoundRules(C.Vocabulary({}, (), (), (), ()), (), (), RoundRules.for_round(
        C.PromptInputs("hi", (), (), C.RobotState("home")), load_template("kitchen")).preconditions))
    assert empty.free and accepts(empty, "<robot>: Hello there.")
    assert not accepts(empty, "<robot>: hello") and not accepts(empty, "<robot>: Two\nlines")


def test_the_text_is_gbnf_with_every_rule_defined():
    g = kitchen_round()
    text = g.text()
    assert text.startswith('root ::= "<robot>: " body\n')
    defined = {line.split(" ::= ")[0] for line in text.splitlines()}
    bare = [re.sub(r'"(\\.|[^"\\])*"', " ", line.split(" ::= ")[1]) for line in text.splitlines()]
    used = {w for rhs in bare for w in rhs.replace("|", " ").split()} - {"[A-Z]", "[^\\n\\r<>]*"}
    assert used <= defined, used - defined


@pytest.mark.parametrize("quote", ['say "hi"', "back\\slash"])
def test_literals_are_escaped(quote):
    from inteliplan.runtime.contract.gbnf import _literal

    assert _literal(quote) == '"' + quote.replace("\\", "\\\\").replace('"', '\\"') + '"'
