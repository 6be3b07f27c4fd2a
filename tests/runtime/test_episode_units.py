from runtime.contract import parse_reply
from runtime.episode import STOP_WORDS, extract_mentions, hand_problems
from runtime.template import load_template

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
    assert extract_mentions("I want something cold to drink", T) == [("drink", True)]


def test_hand_preconditions():
    plan = parse_reply("<robot>: pick(apple), pick(mug)")
    assert "already holds apple" in hand_problems(plan, None)[0]
    assert hand_problems(parse_reply("<robot>: go(user), place(apple, user)"), "apple") == []
    assert "does not hold" in hand_problems(parse_reply("<robot>: place(apple, user)"), None)[0]


def test_stop_words():
    assert STOP_WORDS.match("stop") and STOP_WORDS.match("never mind.")
    assert not STOP_WORDS.match("stop by the table")
