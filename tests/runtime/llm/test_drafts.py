"""Draft tables for speculative decoding (runtime/llm/drafts.py) and the decoder that checks them."""

import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from inteliplan.runtime.errors import ModelLoadError
from inteliplan.runtime.llm.drafts import DraftTable, build_drafts, drafts_json, read_drafts
from inteliplan.runtime.llm.generate import SamplingConfig, generate
from inteliplan.runtime.planner import reply_constraint
from tests.runtime.llm.test_constrained import random_messages, random_vocab


def test_the_longest_known_context_wins_and_ties_are_stable():
    d = build_drafts([[1, 2, 3, 4], [9, 2, 3, 5], [7, 2, 3, 5]], context=2, horizon=2)
    assert d.propose([9, 2, 3], 5) == [5]  # after (2, 3): 5 twice, 4 once
    assert d.propose([1, 2], 5) == [3, 4]  # ties in count go to the smallest continuation
    assert d.propose([8, 8], 5) == [] and d.propose([1, 2], 1) == [3]
    again = build_drafts([[7, 2, 3, 5], [9, 2, 3, 5], [1, 2, 3, 4]], context=2, horizon=2)
    assert again == d


def test_json_round_trip_and_errors(tmp_path):
    d = build_drafts([[1, 2, 3, 4, 5]], context=3, horizon=2)
    path = tmp_path / "drafts.json"
    path.write_bytes(drafts_json(d))
    assert read_drafts(path, vocab_size=10) == d
    with pytest.raises(ModelLoadError, match="entry 2: expected .* below 4"):
        read_drafts(path, vocab_size=4)
    path.write_text('{"kind": "other"}')
    with pytest.raises(ModelLoadError, match="drafts.json: kind"):
        read_drafts(path, 10)
    path.write_text('{"kind": "inteliplan-drafts",\n "context": 0, "horizon": 2, "entries": []}')
    with pytest.raises(ModelLoadError, match="context and horizon"):
        read_drafts(path, 10)
    path.write_text('{"kind": \n')
    with pytest.raises(ModelLoadError, match="line 2"):
        read_drafts(path, 10)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
def test_drafts_change_the_forwards_not_the_reply(tiny, seed):
    """Greedy decoding with drafts writes the reply it writes without them, whether the drafts
    are right (the reply itself), partly right, or noise; right drafts take fewer forwards."""
    rng = random.Random(seed)
    vocab = random_vocab(rng)
    messages = random_messages(rng, vocab) if rng.random() < 0.5 else None
    prompt = [rng.randrange(5, 200) for _ in range(6)]

    def run(drafts):
        cons = reply_constraint(tiny.tokenizer, vocab, 80, (), messages)
        return generate(tiny.model, tiny.tokenizer, prompt, SamplingConfig(max_new_tokens=80), cons,
                        drafts=drafts)

    plain = run(None)
    right = build_drafts([prompt[-4:] + plain.tokens], context=4, horizon=3)
    noise = [rng.randrange(0, 300) for _ in range(60)]
    mixed = build_drafts([prompt[-4:] + plain.tokens[: len(plain.tokens) // 2] + noise], 4, 3)
    for drafts in (right, mixed, build_drafts([noise], 2, 3), DraftTable(1, 1, {})):
        g = run(drafts)
        assert (g.tokens, g.stopped, g.alternatives and [a for a, _ in g.alternatives]) == \
            (plain.tokens, plain.stopped, plain.alternatives and [a for a, _ in plain.alternatives])
        assert abs(g.score - plain.score) < 1e-3
    assert run(right).forwards <= plain.forwards
