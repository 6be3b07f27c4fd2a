"""The sentence encoder (runtime/similarity.py) on the real all-MiniLM-L6-v2 weights."""

import pytest
import torch

from inteliplan.runtime.contract.request import read
from inteliplan.runtime.errors import ConfigError
from inteliplan.runtime.similarity import GuessConfig, Guesser, SentenceEncoder, may_guess
from inteliplan.runtime.template import load_template


@pytest.fixture(scope="module")
def kitchen():
    return load_template("kitchen")


@pytest.fixture(scope="module")
def guesser(kitchen):
    return Guesser(kitchen, SentenceEncoder())


def test_sentence_vectors_are_unit_and_ordered_by_meaning(guesser):
    a, b, c = guesser.encoder.encode(["a bit of protein", "something with protein", "put it on the table"])
    assert torch.allclose(a.norm(), torch.tensor(1.0), atol=1e-5)
    assert a @ b > a @ c + 0.3
    padded = guesser.encoder.encode(["a bit of protein", "a much longer sentence than the first one is"])[0]
    assert torch.allclose(padded, a, atol=1e-5)  # padding changes nothing


def test_a_sure_guess_and_an_unsure_one(guesser):
    g = guesser.guess("I could go for a bit of protein")
    assert g is not None and g.name == "with_protein" and g.is_kind and g.score - g.runner_up >= 0.08
    for text in ("bring me the unicorn", "bring me something", "hmm", "what can you do?"):
        assert guesser.guess(text) is None, text


def test_the_same_answer_in_other_words_is_no_rival(guesser):
    """"Chips" and "salty" hold the same things: the margin is to a different answer."""
    g = guesser.guess("I'm craving something with salt")
    assert g is not None and g.name in ("chips", "salty")


def test_a_guess_is_none_of_what_the_request_rules_out(guesser, kitchen):
    """The encoder is blind to negation: the things a request rules out are no guess."""
    text = "something to settle my stomach, not fizzy"
    fizzy = frozenset(kitchen.members("fizzy"))
    assert guesser.guess(text) is not None and guesser.guess(text).name in ("soda", "fizzy")
    g = guesser.guess(text, read(text, kitchen).excluded)
    assert g is None or not guesser._things(g.name, g.is_kind) <= fizzy
    assert read(text, kitchen).excluded >= fizzy


def test_a_need_said_in_one_clause_is_guessed_where_the_whole_text_is_unsure(guesser):
    text = "I have a long drive ahead and need to stay alert"
    assert guesser._sure(text, frozenset(), guesser.cfg.threshold) is None
    g = guesser.guess(text)
    assert g is not None and g.name == "caffeinated"
    # clauses that name different things give no guess; nor does a clause of one word
    assert guesser.guess("I think I'm coming down with a cold, some vitamin c would help") is None
    assert guesser.guess("I want something warm and calming") is None


def test_the_closest_of_some_objects(guesser):
    assert guesser.closest("I've got a sore throat, something soothing to drink", ["tea", "coke"]) == "tea"
    assert guesser.closest("bring me one of them", ["tea", "coke"]) is None  # nothing tells them apart
    assert guesser.closest("something soothing", ["tea"]) is None  # no choice to make


def test_what_a_guess_is_for(kitchen):
    assert may_guess(read("I want dessert", kitchen), None)
    assert not may_guess(read("I want dessert", kitchen), "apple")  # the hand holds something
    assert not may_guess(read("come back to me", kitchen), None)  # moving about
    assert not may_guess(read("go to the table then the bowl", kitchen), None)
    assert not may_guess(read("bring me the coke", kitchen), None)  # the lists name it


def test_bad_config():
    with pytest.raises(ConfigError):
        GuessConfig(threshold=2.0)


def test_an_answer_that_leaves_the_choice_in_other_words(guesser, kitchen):
    """Words `any_choice` lacks still leave the choice; an answer that declines does not."""
    from inteliplan.runtime.contract.request import read_cues

    for text in ("makes no difference to me", "both are good, just pick"):
        assert guesser.leaves_choice(text) and not read_cues(text, kitchen.lang).any_choice, text
    for text in ("neither of those", "no, not that", "actually I want something else"):
        assert not guesser.leaves_choice(text), text
    # The language's own answer for it is one its cues read.
    assert read_cues(kitchen.lang.say("choice_answer"), kitchen.lang).any_choice


def test_the_episode_reads_such_an_answer_as_the_choice(kitchen):
    from inteliplan.runtime import contract as C
    from inteliplan.runtime.episode import _as_choice

    class Sure:
        def leaves_choice(self, text):
            return True

    said = []
    asked = C.Turn("bring me a drink", C.msg_candidates(kitchen.lang, ("coke", "water_bottle")))
    assert _as_choice(Sure(), "makes no difference to me", asked, kitchen, said.append) == "you choose"
    assert said == ["robot: I read 'makes no difference to me' as 'you choose'"]
    # Not after another question, nor for an answer that names a thing.
    other = C.Turn("bring me the coke", C.msg_not_seen(kitchen.lang, "coke"))
    assert _as_choice(Sure(), "makes no difference to me", other, kitchen, said.append) == "makes no difference to me"
    assert _as_choice(Sure(), "the coke", asked, kitchen, said.append) == "the coke"
