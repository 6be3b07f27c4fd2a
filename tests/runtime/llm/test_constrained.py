import json
import random
from contextlib import contextmanager
from dataclasses import replace

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from inteliplan.runtime import contract as C
from inteliplan.runtime.contract.gbnf import accepts as accepts_gbnf
from inteliplan.runtime.contract.gbnf import round_gbnf
from inteliplan.runtime.contract.grammar import action_calls
from inteliplan.runtime.contract.round import Preconditions, RoundRules
from inteliplan.runtime.errors import ReplyParseError
from inteliplan.runtime.language import load_language
from inteliplan.runtime.llm.constrained import ReplyConstraint
from inteliplan.runtime.llm.generate import SamplingConfig, generate
from inteliplan.runtime.llm.loading import load_model
from inteliplan.runtime.planner import reply_constraint
from inteliplan.runtime.planner import round_constraint as planner_constraint
from inteliplan.runtime.template import load_template

EN = load_language()

TEMPLATES = {name: load_template(name) for name in ("hsr", "kitchen")}


def random_vocab(rng: random.Random) -> C.Vocabulary:
    t = TEMPLATES[rng.choice(sorted(TEMPLATES))]
    objs = rng.sample(sorted(t.objects), rng.randint(1, 5))
    objs += [f"{objs[0]}_1", f"{objs[0]}_2"] if rng.random() < 0.3 else []
    return C.Vocabulary.for_scene(t, tuple(objs))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), budget=st.integers(12, 120))
def test_constrained_output_always_parses_and_validates(tiny, seed, budget):
    """A random model, sampling hot, in random scenes: every reply parses and fits the scene."""
    rng = random.Random(seed)
    vocab = random_vocab(rng)
    required = tuple(rng.sample(vocab.objects, rng.randint(0, min(3, len(vocab.objects)))))
    messages = random_messages(rng, vocab) if rng.random() < 0.7 else None
    cons = reply_constraint(tiny.tokenizer, vocab, budget, required, messages)
    cfg = SamplingConfig(temperature=rng.choice([0.0, 1.0, 2.0]), max_new_tokens=budget, seed=seed)
    g = generate(tiny.model, tiny.tokenizer, [5, 6, 7, 8], cfg, cons)
    assert g.stopped == "end", g.text
    reply = C.parse_reply(g.text)
    if isinstance(reply, C.Plan):
        C.validate_plan(reply, vocab)
    else:
        assert "\n" not in reply.text
        # Free text only as the way out of a budget too small for any listed reply.
        assert messages is None or reply.text in messages or budget < cons.longest + 12, reply.text


def random_messages(rng: random.Random, vocab: C.Vocabulary) -> tuple[str, ...]:
    objs = list(vocab.objects)
    forms = [C.msg_not_seen(EN, rng.choice(objs)), C.msg_unreachable(EN, rng.choice(objs)),
             C.msg_candidates(EN, tuple(rng.sample(objs, min(2, len(objs))))),
             C.msg_several(EN, objs[0], (C.Instance(f"{objs[0]}_1", "x", "left"),
                                     C.Instance(f"{objs[0]}_2", "x", "right")))]
    return tuple(rng.sample(forms, rng.randint(0, len(forms))))


@contextmanager
def one_second_per_forward():
    """The decoder's clock moved one second by each forward: a time budget counted in forwards."""
    import inteliplan.runtime.llm.generate as G

    clock = [0.0]
    real_feed, real_clock = G.feed, G.time.perf_counter

    def ticking_feed(*args, **kwargs):
        clock[0] += 1.0
        return real_feed(*args, **kwargs)

    G.feed, G.time.perf_counter = ticking_feed, lambda: clock[0]
    try:
        yield
    finally:
        G.feed, G.time.perf_counter = real_feed, real_clock


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
def test_messages_come_from_the_list_and_are_mostly_forced(tiny, seed):
    """With a message list, a random model sampling hot writes a plan or one listed message, and
    the constraint feeds most of a message's tokens without sampling. With one message listed,
    the choice of its last free token settles the rest, end included: no forward runs after it."""
    rng = random.Random(seed)
    vocab = random_vocab(rng)
    messages = random_messages(rng, vocab)[:1] or (C.msg_not_seen(EN, vocab.objects[0]),)
    cons = reply_constraint(tiny.tokenizer, vocab, 160, (), messages)
    g = generate(tiny.model, tiny.tokenizer, [5, 6, 7, 8], SamplingConfig(2.0, max_new_tokens=160, seed=seed), cons)
    reply = C.parse_reply(g.text)
    if isinstance(reply, C.Message):
        assert reply.text in messages
        assert g.sampled <= 3 < g.forced, (g.sampled, g.forced)
        assert g.forwards == g.sampled - 1, (g.sampled, g.forwards)  # none after the last choice


def rules(vocab: C.Vocabulary, **kw) -> Preconditions:
    return Preconditions(containers=frozenset(vocab.containers), **kw)


def accepts(cons: ReplyConstraint, text: str) -> bool:
    return cons.walk(cons.state, text) is not None


def test_a_plan_never_picks_what_it_has_placed(tiny):
    t = TEMPLATES["hsr"]
    vocab = C.Vocabulary.for_scene(t, ("apple", "pear"))
    cons = reply_constraint(tiny.tokenizer, vocab, 160)
    for token in tiny.tokenizer.encode("<robot>: pick(apple), go(shelf), place(apple, shelf), "):
        cons.advance(token)
    assert cons.state == ("A", cons.root)
    assert not accepts(cons, "pick(apple)")
    assert accepts(cons, "pick(pear)") and accepts(cons, "go(user)")
    assert not any(cons.table.strings[i].startswith("pick(apple") for i in cons.allowed_tokens())


def test_the_hand_rule_follows_the_plan_from_the_state(tiny):
    """`pick` needs an empty hand and `place` the held object, from what `<state>` says is held."""
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple", "pear"))
    held = reply_constraint(tiny.tokenizer, vocab, 160, rules=rules(vocab, holding="apple"))
    for token in tiny.tokenizer.encode("<robot>: "):
        held.advance(token)
    assert not accepts(held, "pick(pear)") and not accepts(held, "pick(apple)")
    assert accepts(held, "place(apple, shelf)") and not accepts(held, "place(pear, shelf)")
    empty = reply_constraint(tiny.tokenizer, vocab, 160)
    for token in tiny.tokenizer.encode("<robot>: go(shelf), pick(pear), "):
        empty.advance(token)
    # the pick happened at the shelf: a place at the person waits for the drive there
    assert not accepts(empty, "pick(apple)") and not accepts(empty, "place(pear, user)")
    for token in tiny.tokenizer.encode("go(user), "):
        empty.advance(token)
    assert not accepts(empty, "place(apple, user)") and accepts(empty, "place(pear, user)")
    for token in tiny.tokenizer.encode("place(pear, user), "):
        empty.advance(token)
    assert accepts(empty, "pick(apple)") and not accepts(empty, "place(pear, shelf)")


def test_unreachable_objects_and_closed_containers(tiny):
    """No `pick` of what `<feasibility>` marks out of reach; a container starts closed: `place`
    into it only after this plan opens it, and `open`/`close` need an empty hand."""
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple", "pear"))
    cons = reply_constraint(tiny.tokenizer, vocab, 200, rules=rules(vocab, barred=frozenset({"apple"})))
    for token in tiny.tokenizer.encode("<robot>: "):
        cons.advance(token)
    assert not accepts(cons, "pick(apple)") and accepts(cons, "pick(pear)")
    assert not accepts(cons, "close(drawer)") and accepts(cons, "open(drawer)")
    for token in tiny.tokenizer.encode("go(shelf), pick(pear), "):
        cons.advance(token)
    assert not accepts(cons, "place(pear, drawer)") and accepts(cons, "place(pear, shelf)")
    assert not accepts(cons, "open(drawer)")  # the hand holds the pear
    opened = reply_constraint(tiny.tokenizer, vocab, 200)
    for token in tiny.tokenizer.encode("<robot>: go(drawer), open(drawer), go(shelf), pick(pear), go(drawer), "):
        opened.advance(token)
    assert accepts(opened, "place(pear, drawer)") and not accepts(opened, "place(pear, cupboard)")
    for token in tiny.tokenizer.encode("place(pear, drawer), "):
        opened.advance(token)
    assert accepts(opened, "close(drawer)") and not accepts(opened, "open(drawer)")


def test_a_plan_picks_only_what_the_round_requires(tiny):
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple", "pear"))
    cons = reply_constraint(tiny.tokenizer, vocab, 200, required=("pear",))
    for token in tiny.tokenizer.encode("<robot>: "):
        cons.advance(token)
    assert accepts(cons, "pick(pear)") and not accepts(cons, "pick(apple)")
    free = reply_constraint(tiny.tokenizer, vocab, 200)
    for token in tiny.tokenizer.encode("<robot>: "):
        free.advance(token)
    assert accepts(free, "pick(apple)") and accepts(free, "pick(pear)")


def fed_round(tiny, inputs: C.PromptInputs, prefix: str) -> ReplyConstraint:
    template = TEMPLATES["hsr"]
    vocab = C.Vocabulary.for_scene(template, C.plan_objects(inputs))
    cons = reply_constraint(tiny.tokenizer, vocab, 240, C.required_objects(inputs),
                           rules=Preconditions.for_round(inputs, template))
    for token in tiny.tokenizer.encode(prefix):
        cons.advance(token)
    return cons


def test_places_only_where_the_round_gives_a_reason(tiny):
    """`place` on the person, a location the person named, or the bin where the task names no
    other destination; `go` there or where vision saw an object of the request; `open` a
    container named or seen into."""
    inputs = C.PromptInputs("put the pear on the coffee table",
                            (C.Sighting("pear", (C.Instance("pear", "shelf"),)),), (("pear", True),),
                            C.RobotState("home"))
    cons = fed_round(tiny, inputs, "<robot>: ")
    assert accepts(cons, "go(shelf)") and not accepts(cons, "go(living_table)")  # the pear first
    assert not accepts(cons, "go(dining_table)") and not accepts(cons, "open(drawer)")
    for token in tiny.tokenizer.encode("go(shelf), pick(pear), "):
        cons.advance(token)
    assert accepts(cons, "go(living_table)") and not accepts(cons, "go(user)")
    assert accepts(fed_round(tiny, inputs, "<robot>: go(shelf), pick(pear), go(living_table), "),
                   "place(pear, living_table)")
    assert not accepts(cons, "place(pear, living_table)")  # a place happens at its target: the go first
    assert not accepts(cons, "go(dining_table)") and not accepts(cons, "place(pear, shelf)")
    assert not accepts(cons, "go(trash_bin)")  # the task names where it goes
    binned = fed_round(tiny, replace(inputs, user="throw away the pear from the shelf"),
                              "<robot>: go(shelf), pick(pear), ")
    assert accepts(binned, "go(trash_bin)") and not accepts(binned, "go(living_table)")
    assert accepts(fed_round(tiny, replace(inputs, user="throw away the pear from the shelf"),
                             "<robot>: go(shelf), pick(pear), go(trash_bin), "), "place(pear, trash_bin)")
    drawer = replace(inputs, user="put the pear in the drawer")
    assert accepts(fed_round(tiny, drawer, "<robot>: "), "open(drawer)")


def test_the_person_is_a_destination_only_when_asked(tiny):
    """"Snatch the bottle": nothing asks for it to come to the person, so the plan neither goes
    to them nor puts it in their hand; a word for the speaker or a verb of bringing, in this
    request or an earlier one of the round, allows both."""
    bottle = C.Sighting("bottle", (C.Instance("bottle", "shelf"),))
    inputs = C.PromptInputs("snatch the bottle of water", (bottle,), (("bottle", True),),
                            C.RobotState("home"))
    assert not C.asks_delivery(inputs)
    cons = fed_round(tiny, inputs, "<robot>: go(shelf), pick(bottle), ")
    assert not accepts(cons, "go(user)") and not accepts(cons, "place(bottle, user)")
    held = fed_round(tiny, inputs, "<robot>: go(shelf), pick(bottle)")
    assert held.eos in held.candidates().tolist()
    for text in ("snatch the bottle for me", "I need the bottle", "fetch the bottle",
                 "bring the bottle here", "could you get the bottle"):
        asked = replace(inputs, user=text)
        assert C.asks_delivery(asked), text
        assert accepts(fed_round(tiny, asked, "<robot>: go(shelf), pick(bottle), "), "go(user)")
        assert accepts(fed_round(tiny, asked, "<robot>: go(shelf), pick(bottle), go(user), "),
                       "place(bottle, user)")
    retry = replace(inputs, user="try again", history=(C.Turn("hand me the bottle", "go(shelf)"),))
    assert C.asks_delivery(retry)


def test_the_bin_only_for_a_disposal_which_ends_there(tiny):
    """"Please grab the lemon" gives no reason for the bin; "chuck the lemon" does, and its plan
    may not end holding the lemon."""
    lemon = C.Sighting("lemon", (C.Instance("lemon", "shelf"),))
    grab = C.PromptInputs("please grab the lemon", (lemon,), (("lemon", True),), C.RobotState("home"))
    cons = fed_round(tiny, grab, "<robot>: go(shelf), pick(lemon)")
    assert cons.eos in cons.candidates().tolist() and not accepts(cons, ", go(trash_bin)")
    chuck = replace(grab, user="chuck the lemon")
    assert C.asks_disposal(chuck.user) and not C.asks_disposal(grab.user)
    cons = fed_round(tiny, chuck, "<robot>: go(shelf), pick(lemon)")
    assert cons.eos not in cons.candidates().tolist()
    assert accepts(cons, ", go(trash_bin)")
    assert accepts(fed_round(tiny, chuck, "<robot>: go(shelf), pick(lemon), go(trash_bin), "),
                   "place(lemon, trash_bin)")


def test_guidance_says_where_things_are_not_where_they_go(tiny):
    """"I moved it to the kitchen counter": go there and pick, then hand it over; the counter is
    no destination, since the task ("bring me the cup") named none."""
    cup = C.Sighting("cup", (C.Instance("cup", "kitchen_counter"),))
    moved = C.PromptInputs("I moved it to the kitchen counter, try again", (cup,), (("cup", True),),
                           C.RobotState("home"),
                           (C.Turn("bring me the cup", C.msg_unreachable(EN, "cup")),))
    cons = fed_round(tiny, moved, "<robot>: ")
    assert accepts(cons, "go(kitchen_counter)")
    assert accepts(fed_round(tiny, moved, "<robot>: go(kitchen_counter), "), "pick(cup)")
    cons = fed_round(tiny, moved, "<robot>: go(kitchen_counter), pick(cup), ")
    assert accepts(cons, "go(user)")
    assert accepts(fed_round(tiny, moved, "<robot>: go(kitchen_counter), pick(cup), go(user), "), "place(cup, user)")
    assert not accepts(cons, "place(cup, kitchen_counter)")  # where it stands, but no destination
    task = replace(moved, user="put the cup on the kitchen counter", history=())
    assert accepts(fed_round(tiny, task, "<robot>: go(kitchen_counter), pick(cup), "),
                   "place(cup, kitchen_counter)")


def test_of_several_instances_only_the_chosen_side(tiny):
    """Two cups and no side named: no cup may be picked, and since nothing else is in view, no
    plan may start (the round calls for the question); "the one on the right" leaves only the
    right cup, and requires it."""
    cups = C.Sighting("cup", (C.Instance("cup_1", "shelf", "left"), C.Instance("cup_2", "shelf", "right")))
    asked = C.PromptInputs("bring me the cup", (cups,), (("cup", True),), C.RobotState("home"))
    cons = fed_round(tiny, asked, "<robot>: ")
    assert not accepts(cons, "go(shelf)") and not accepts(cons, "search(cup_1)") and accepts(cons, "Which one?")
    with_pear = replace(asked, vision=(cups, C.Sighting("pear", (C.Instance("pear", "shelf"),))),
                        feasibility=(("cup", True), ("pear", True)))
    cons = fed_round(tiny, with_pear, "<robot>: go(shelf), ")  # a pear that may be picked: plans stay open
    assert accepts(cons, "pick(pear)") and not accepts(cons, "pick(cup_1)") and not accepts(cons, "pick(cup_2)")
    question = C.msg_several(EN, "cup", cups.instances)
    answered = replace(asked, user="the one on the right", history=(C.Turn("bring me the cup", question),))
    assert C.required_objects(answered) == ("cup_2",)
    cons = fed_round(tiny, answered, "<robot>: go(shelf), ")
    assert accepts(cons, "pick(cup_2)") and not accepts(cons, "pick(cup_1)")
    assert not accepts(fed_round(tiny, answered, "<robot>: "), "pick(cup_2)")  # a pick where it stands
    assert C.named_side("I could use the cup right now") is None
    assert C.named_side("give me the left one") == "left"


def test_a_plan_for_a_destination_does_not_end_holding_and_candidates_wait_for_a_choice(tiny):
    """"Put the pear on the coffee table": the plan may not end right after `pick(pear)`; "grab
    the pear from the shelf" names where it comes from, not where it goes, and may. Several
    fruit seen for "a fruit": none may be picked until the person says which."""
    pear = C.Sighting("pear", (C.Instance("pear", "shelf"),))
    put = C.PromptInputs("put the pear on the coffee table", (pear,), (("pear", True),), C.RobotState("home"))
    cons = fed_round(tiny, put, "<robot>: go(shelf), pick(pear)")
    assert cons.eos not in cons.candidates().tolist()
    grab = replace(put, user="grab the pear from the shelf")
    assert C.mentioned_locations(grab.user, TEMPLATES["hsr"], sources=False) == ()
    cons = fed_round(tiny, grab, "<robot>: go(shelf), pick(pear)")
    assert cons.eos in cons.candidates().tolist()
    fruit = C.Sighting("fruit", (C.Instance("pear", "shelf"), C.Instance("apple", "shelf")), True)
    ask = C.PromptInputs("bring me a fruit", (fruit,), (("pear", True), ("apple", True)), C.RobotState("home"))
    cons = fed_round(tiny, ask, "<robot>: ")
    assert not accepts(cons, "go(shelf)") and not accepts(cons, "pick(pear)")  # only the question


def test_what_the_rules_cut_stays_in_the_score(tiny):
    """The tokens only the preconditions rule out are in `scope` (a plan's score is normalised
    over them) and are never forced over: a pick narrowed to one object is sampled."""
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple", "pear"))
    cons = reply_constraint(tiny.tokenizer, vocab, 200, rules=rules(vocab, barred=frozenset({"apple"})))
    for token in tiny.tokenizer.encode("<robot>: go(shelf), pick("):
        cons.advance(token)
    ids = cons.candidates()
    scope = cons.scope(ids)
    assert scope[: len(ids)].tolist() == ids.tolist() and len(scope) > len(ids)
    cut = [cons.table.strings[i] for i in scope[len(ids):].tolist()]
    assert cut and all("apple".startswith(s) or s.startswith("apple") for s in cut)
    assert cons.forced() == []  # the grammar alone would allow the apple here
    free = reply_constraint(tiny.tokenizer, vocab, 200)
    for token in tiny.tokenizer.encode("<robot>: go(shelf), pick("):
        free.advance(token)
    assert free.scope(free.candidates()).tolist() == free.candidates().tolist()


def test_unconstrained_random_model_does_not_parse(tiny):
    """The property above is the constraint's doing: without it the same model writes junk."""
    cfg = SamplingConfig(temperature=1.0, max_new_tokens=30, seed=3)
    g = generate(tiny.model, tiny.tokenizer, [5, 6, 7, 8], cfg)
    with pytest.raises(ReplyParseError):
        C.parse_reply(g.text)


def test_jump_forward_feeds_the_single_continuation(tiny):
    t = TEMPLATES["hsr"]
    vocab = C.Vocabulary(skills={"pick": ("object",)}, objects=("orange",), locations=tuple(t.locations),
                         containers=t.containers, directions=t.directions)
    cons = reply_constraint(tiny.tokenizer, vocab, 64)
    forced = cons.forced()
    assert tiny.tokenizer.decode(forced) == "<robot>:"
    assert list(action_calls(vocab)) == ["pick(orange)"]


def test_real_tokenizer_masks(tmp_path):
    lm = load_model()
    t = TEMPLATES["hsr"]
    vocab = C.Vocabulary.for_scene(t, ("apple", "wine_bottle"))
    cons = reply_constraint(lm.tokenizer, vocab, 96)
    prompt = C.render_prompt(t, C.PromptInputs("bring me the apple", (), (), C.RobotState("home")),
                             lm.tokenizer.chat_template)
    for temperature in (0.0, 1.5):
        cons = reply_constraint(lm.tokenizer, vocab, 96)
        g = generate(lm.model, lm.tokenizer, lm.tokenizer.encode(prompt),
                     SamplingConfig(temperature=temperature, max_new_tokens=96, seed=1), cons)
        reply = C.parse_reply(g.text)  # raises where the mask let a token off the grammar through
        assert isinstance(reply, C.Plan | C.Message), g.text
        if isinstance(reply, C.Plan):
            assert C.validate_plan(reply, vocab) == reply  # only the scene's objects and places
            assert {a.args[0] for a in reply.actions if a.skill == "pick"} <= {"apple", "wine_bottle"}


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
def test_a_plan_ends_only_once_it_uses_every_required_object(tiny, seed):
    """A random model stops where it likes; with required objects, a plan ends only after all of
    them appear as arguments, or where the budget or the rules leave no next action (a dead end:
    "pick(tool_2), go(cupboard)", the hand full at a closed cupboard, where the end token pays
    the constraint's penalty)."""
    rng = random.Random(seed)
    vocab = random_vocab(rng)
    required = tuple(rng.sample(vocab.objects, min(2, len(vocab.objects))))
    cons = reply_constraint(tiny.tokenizer, vocab, 120, required)
    g = generate(tiny.model, tiny.tokenizer, [5, 6, 7, 8], SamplingConfig(1.0, max_new_tokens=120, seed=seed), cons)
    reply = C.parse_reply(g.text)
    if isinstance(reply, C.Plan):
        used = {arg for a in reply.actions for arg in a.args}
        forced_end = not cons._may_continue()  # no room, or no action the rules allow
        assert set(required) <= used or forced_end, g.text


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
def test_greedy_keeps_the_likelier_reply_kind(tiny, seed):
    """Where a round may get a plan or a message, greedy decoding finishes the best of each (the
    second only while it can still win) and keeps the likelier."""
    rng = random.Random(seed)
    vocab = random_vocab(rng)
    messages = random_messages(rng, vocab)[:2] or (C.msg_not_seen(EN, vocab.objects[0]),)
    prompt = [rng.randrange(5, 200) for _ in range(6)]

    def run(compare: bool):
        cons = reply_constraint(tiny.tokenizer, vocab, 160, (), messages)
        return generate(tiny.model, tiny.tokenizer, prompt, SamplingConfig(0.0, max_new_tokens=160,
                        compare_kinds=compare), cons)

    g, plain = run(True), run(False)
    assert len(g.alternatives) == 2
    (kept, best), (other, score) = sorted(g.alternatives, key=lambda a: -a[1])
    assert g.text == kept and score < best
    # Plain greedy is one of the two, the loser possibly cut short once it could not win.
    assert plain.text == kept or plain.text.startswith(other)


def rescored(tiny, prompt: list[int], cons: ReplyConstraint, tokens: list[int]) -> float:
    """A reply's score from one fresh forward over prompt + reply, scored the way generation
    scores a pick (over `scope`; forced tokens count 0): the check that a search which rewinds
    and re-feeds the KV cache scores what it returns."""
    import torch

    from inteliplan.runtime.llm.generate import feed

    m = tiny.model
    m.setup_caches(1, len(prompt) + len(tokens) + 8)
    with torch.inference_mode():
        rows = feed(m, prompt + tokens, 0, graph=False)
        weight = m.lm_head.weight.detach().clone()
    rows = rows.clone()
    total, i = 0.0, 0
    while i < len(tokens) + 1:
        forced = cons.forced()
        assert forced == tokens[i:i + len(forced)]
        i += len(forced)
        if cons.done():
            total += cons.end_penalty()
            break
        ids = cons.candidates()
        nxt = tokens[i] if i < len(tokens) else cons.eos
        logits = (weight[cons.scope(ids)] @ rows[len(prompt) + i - 1]).float()
        total += float(logits[ids.tolist().index(nxt)] - torch.logsumexp(logits, -1))
        total += cons.end_penalty() if nxt == cons.eos else 0.0
        if i == len(tokens):
            break
        cons.advance(nxt)
        i += 1
    m.caches = None
    return total


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
def test_the_search_scores_what_it_returns_and_never_below_greedy(tiny, seed):
    """Revisiting passed-over tokens (SamplingConfig.detours) returns a reply at least as likely
    as greedy's, and the score it reports is the reply's own, recomputed from scratch."""
    rng = random.Random(seed)
    vocab = random_vocab(rng)
    required = tuple(rng.sample(vocab.objects, rng.randint(0, min(2, len(vocab.objects)))))
    messages = random_messages(rng, vocab)
    prompt = [rng.randrange(3, 200) for _ in range(6)]

    def run(detours: int):
        cons = reply_constraint(tiny.tokenizer, vocab, 160, required, messages)
        return generate(tiny.model, tiny.tokenizer, prompt, SamplingConfig(0.0, max_new_tokens=160,
                        detours=detours), cons)

    greedy, searched = run(0), run(8)
    assert searched.score >= greedy.score - 1e-4
    C.parse_reply(searched.text)
    fresh = reply_constraint(tiny.tokenizer, vocab, 160, required, messages)
    assert abs(rescored(tiny, prompt, fresh, searched.tokens) - searched.score) < 1e-3


def test_no_search_at_a_closed_container(tiny):
    """The camera cannot see into a closed container: at one, the plan opens it before a search.
    Where the robot stands follows the plan from `<state>`; after a pick it is not known."""
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple", "cup"))
    cons = reply_constraint(tiny.tokenizer, vocab, 200, rules=rules(vocab, at="home"))
    for token in tiny.tokenizer.encode("<robot>: "):
        cons.advance(token)
    assert accepts(cons, "search(cup)")
    for token in tiny.tokenizer.encode("go(cupboard), "):
        cons.advance(token)
    assert not accepts(cons, "search(cup)") and accepts(cons, "open(cupboard)")
    for token in tiny.tokenizer.encode("open(cupboard), "):
        cons.advance(token)
    assert accepts(cons, "search(cup)")
    start = reply_constraint(tiny.tokenizer, vocab, 200, rules=rules(vocab, at="drawer"))
    for token in tiny.tokenizer.encode("<robot>: "):
        start.advance(token)
    assert not accepts(start, "search(cup)")
    for token in tiny.tokenizer.encode("go(drawer), open(drawer), pick(apple), place(apple, drawer), "):
        start.advance(token)
    assert accepts(start, "search(cup)")


def fed(tiny, cons: ReplyConstraint, text: str) -> ReplyConstraint:
    for token in tiny.tokenizer.encode(text):
        cons.advance(token)
    return cons


def test_no_go_to_where_the_robot_stands_and_no_two_in_a_row(tiny):
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple",))
    cons = fed(tiny, reply_constraint(tiny.tokenizer, vocab, 200, rules=rules(vocab, at="home")), "<robot>: ")
    assert accepts(cons, "go(home)")  # a first go may re-approach where the robot stands
    fed(tiny, cons, "go(shelf), ")
    assert not accepts(cons, "go(shelf)") and not accepts(cons, "go(user)")
    assert accepts(cons, "search(apple)")
    fed(tiny, cons, "search(apple), ")
    assert accepts(cons, "go(user)") and not accepts(cons, "go(shelf)")
    off = fed(tiny, reply_constraint(tiny.tokenizer, vocab, 200, rules=rules(vocab, at="home", progress=False)),
              "<robot>: go(shelf), ")
    assert accepts(off, "go(user)")


def test_a_turn_is_followed_by_a_search(tiny):
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple",))
    cons = fed(tiny, reply_constraint(tiny.tokenizer, vocab, 200), "<robot>: turn(right), ")
    assert not accepts(cons, "go(user)") and not accepts(cons, "turn(left)") and accepts(cons, "search(apple)")
    ends = fed(tiny, reply_constraint(tiny.tokenizer, vocab, 200), "<robot>: turn(right)")
    assert cons.eos not in ends.candidates().tolist() and not ends.pre.may_end()


def test_no_action_twice_with_nothing_changed(tiny):
    """The wandering loop: with nothing picked, placed or opened since, the same look or the same
    drive is cut; once the world changes, it is new."""
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple", "pear"))
    cons = fed(tiny, reply_constraint(tiny.tokenizer, vocab, 300, rules=rules(vocab, at="home")),
               "<robot>: go(user), turn(right), search(apple), go(shelf), ")
    assert not accepts(cons, "search(apple)") and accepts(cons, "search(pear)")
    assert not accepts(cons, "turn(right)")  # done before, with nothing changed since
    fed(tiny, cons, "search(pear), ")
    assert not accepts(cons, "go(user)") and accepts(cons, "pick(apple)")
    fed(tiny, cons, "pick(apple), ")
    assert accepts(cons, "go(user)")  # the hand changed: going there again is new


def test_the_plan_length_is_bounded_by_what_the_round_needs(tiny):
    from inteliplan.runtime.contract import RoundPlaces
    from inteliplan.runtime.contract.round import step_bound

    places = RoundPlaces(frozenset({"user"}), frozenset({"user", "shelf"}), frozenset())
    assert step_bound(frozenset({"apple"}), places, None) == 6 + 4
    assert step_bound(frozenset(), places, "pear") == 6 + 4
    assert step_bound(frozenset({"apple", "pear", "cup"}), places, None) == 16  # MAX_ACTIONS
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple", "pear"))
    cons = fed(tiny, reply_constraint(tiny.tokenizer, vocab, 300, rules=rules(vocab, max_steps=3)),
               "<robot>: go(shelf), search(apple), pick(apple)")
    # The third of three actions: only the end token may follow, scored against the comma the bound cut.
    assert cons.candidates().tolist() == [cons.eos] and not cons.done()
    assert len(cons.scope(cons.candidates())) > 1


@pytest.mark.parametrize("seed", range(6))
def test_the_progress_rules_never_strand_a_plan(tiny, seed):
    """A random model sampling hot, with the progress rules on and a required object: the reply
    always ends and parses, and a plan is no longer than its bound."""
    rng = random.Random(seed)
    vocab = random_vocab(rng)
    bound = rng.randint(2, 8)
    cons = reply_constraint(tiny.tokenizer, vocab, 200, (vocab.objects[0],), None,
                           rules(vocab, requested=frozenset({vocab.objects[0]}), max_steps=bound,
                                 at=rng.choice(vocab.locations)))
    g = generate(tiny.model, tiny.tokenizer, [5, 6, 7], SamplingConfig(2.0, max_new_tokens=200, seed=seed), cons)
    reply = C.parse_reply(g.text)
    assert g.stopped == "end"
    if isinstance(reply, C.Plan):
        assert len(reply.actions) <= bound


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), forwards=st.sampled_from([None, 0, 4, 48]))
def test_the_search_never_crashes_under_the_round_rules(tiny, seed, forwards):
    """A random model and a random scene with a round's rules (progress and length bound on): the
    search with any forward budget, end-token detours included, ends in a reply that parses and
    keeps the bound."""
    rng = random.Random(seed)
    vocab = random_vocab(rng)
    required = frozenset(rng.sample(vocab.objects, rng.randint(0, min(2, len(vocab.objects)))))
    bound = rng.randint(1, 10)
    pre = rules(vocab, requested=required, max_steps=bound, at=rng.choice(vocab.locations),
                holding=rng.choice([None, vocab.objects[0]]), release=rng.random() < 0.5)
    cons = reply_constraint(tiny.tokenizer, vocab, 160, tuple(required), random_messages(rng, vocab), pre)
    cfg = SamplingConfig(0.0, max_new_tokens=160, detours=8, search_forwards=forwards)
    g = generate(tiny.model, tiny.tokenizer, [rng.randrange(3, 200) for _ in range(5)], cfg, cons)
    reply = C.parse_reply(g.text)
    if isinstance(reply, C.Plan):
        C.validate_plan(reply, vocab)
        assert len(reply.actions) <= bound



@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), seconds=st.sampled_from([0.0, 10.0, 40.0, 100.0]))
@example(seed=1, seconds=60.0).via("a revisit of 167 forwards starts before the budget ends")
@example(seed=9, seconds=80.0).via("a revisit of 445 forwards")
def test_the_search_time_budget_is_hard(tiny, seed, seconds):
    """`search_seconds` bounds the revisits, a running one included. On a clock that moves one
    second per forward, the search spends no forward after the budget (the greedy reply always
    finishes); a budget of 0 leaves the greedy reply; a cut revisit never stands as the reply."""
    rng = random.Random(seed)
    vocab = random_vocab(rng)
    required = tuple(rng.sample(vocab.objects, rng.randint(0, min(2, len(vocab.objects)))))
    messages = random_messages(rng, vocab)
    prompt = [rng.randrange(3, 200) for _ in range(6)]

    def run(detours: int, budget: float | None):
        cons = reply_constraint(tiny.tokenizer, vocab, 160, required, messages)
        cfg = SamplingConfig(0.0, max_new_tokens=160, detours=detours, search_seconds=budget)
        return generate(tiny.model, tiny.tokenizer, prompt, cfg, cons)

    greedy = run(0, None)
    with one_second_per_forward():
        searched = run(8, seconds)
    assert searched.forwards <= max(greedy.forwards, seconds + 1)
    if seconds == 0:
        assert searched.tokens == greedy.tokens
    assert searched.stopped == "end" and searched.score >= greedy.score - 1e-4
    fresh = reply_constraint(tiny.tokenizer, vocab, 160, required, messages)
    assert abs(rescored(tiny, prompt, fresh, searched.tokens) - searched.score) < 1e-3


@pytest.mark.parametrize("detours", [0, 8])
def test_the_reply_time_budget_cuts_the_greedy_reply_too(tiny, detours):
    """`reply_seconds` bounds the whole reply: on a clock that moves one second per forward, no
    forward starts after the budget, and a cut reply says so ("timeout") instead of ending."""
    rng = random.Random(3)
    vocab = random_vocab(rng)
    messages = random_messages(rng, vocab)
    prompt = [rng.randrange(3, 200) for _ in range(6)]

    def run(budget: float | None):
        cons = reply_constraint(tiny.tokenizer, vocab, 160, (), messages)
        cfg = SamplingConfig(0.0, max_new_tokens=160, detours=detours, reply_seconds=budget)
        return generate(tiny.model, tiny.tokenizer, prompt, cfg, cons)

    free = run(None)
    assert free.stopped == "end" and free.forwards > 4
    with one_second_per_forward():
        cut = run(3.0)
        roomy = run(10_000.0)
    assert cut.stopped == "timeout" and cut.forwards <= 4
    assert roomy.stopped == "end" and (detours > 0 or roomy.tokens == free.tokens)


def test_a_reply_out_of_time_is_a_planner_failure_never_a_plan(tiny_ckpt):
    """A cut reply may parse (a plan's first actions): the planner runs none of it and says why."""
    from inteliplan.runtime.planner import Planner, PlannerConfig

    lm = load_model(tiny_ckpt(max_position_embeddings=1024))  # the hsr prompt is ~400 tokens
    planner = Planner.load(load_template("hsr"), adapter=None, lm=lm, cfg=PlannerConfig(reply_seconds=2.0))
    inputs = C.PromptInputs("bring me the cup", (), (), C.RobotState("home"))
    with one_second_per_forward():
        result = planner.query(inputs)
    assert result.reply is None and result.error == "the reply did not end within its time budget (2 s)"
    assert result.stopped == "timeout"
    assert result.tokens["forwards"] <= 3


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
def test_the_rounds_gbnf_accepts_every_complete_reply_of_the_decoder(tiny, dataset, seed):
    """llama.cpp under the exported grammar (runtime/contract/gbnf.py) may write whatever this
    decoder writes: a random model sampling hot, on datagen's rounds. Only a plan the decoder had
    to end incomplete (a dead end or the budget: INCOMPLETE_END), or a listed message the token
    budget cut (the only reply of a round where no plan may start), is outside the grammar."""
    rng = random.Random(seed)
    template = load_template(json.loads((dataset / "manifest.json").read_text())["template"])
    lines = (dataset / "train.jsonl").read_text().splitlines()
    rules = RoundRules.for_round(C.PromptInputs.from_dict(json.loads(rng.choice(lines))["meta"]["inputs"]), template)
    cons = planner_constraint(tiny.tokenizer, rules, 160)
    g = generate(tiny.model, tiny.tokenizer, [5, 6, 7, 8], SamplingConfig(1.0, max_new_tokens=160, seed=seed), cons)
    incomplete = cons.state[0] == "E" and not cons.pre.may_end() or cons.state[0] == "M" and g.stopped == "length"
    assert accepts_gbnf(round_gbnf(rules), g.text) or incomplete, g.text


def test_drives_go_where_the_work_is(tiny):
    """With an empty hand a drive goes where a thing to pick stands (not to the destination
    first); with what the plan picked in hand, where the round puts things."""
    pear = C.Sighting("pear", (C.Instance("pear", "shelf"),))
    put = C.PromptInputs("put the pear on the coffee table", (pear,), (("pear", True),), C.RobotState("home"))
    cons = fed_round(tiny, put, "<robot>: ")
    assert accepts(cons, "go(shelf)") and not accepts(cons, "go(living_table)")
    held = fed_round(tiny, put, "<robot>: go(shelf), pick(pear), ")
    assert accepts(held, "go(living_table)") and not accepts(held, "go(shelf)")
    unseen = replace(put, vision=(C.Sighting("pear"),), feasibility=(("pear", None),))
    assert accepts(fed_round(tiny, unseen, "<robot>: "), "go(living_table)")  # where is it? a search may tell


def test_a_thing_vision_did_not_see_is_picked_where_the_request_says_it_is(tiny):
    """"I left a strawberry in the drawer": vision has not seen it, but the pick happens at the
    drawer, not at the person (a plan that opened the drawer and picked at the person ran before);
    after guidance (a history), the rule waits for vision again."""
    unseen = C.PromptInputs("I left a strawberry in the drawer, could you get it", (C.Sighting("strawberry"),),
                            (("strawberry", None),), C.RobotState("home"))
    cons = fed_round(tiny, unseen, "<robot>: go(drawer), open(drawer), ")
    assert accepts(cons, "pick(strawberry)") and not accepts(cons, "go(user)")
    assert Preconditions.for_round(unseen, TEMPLATES["hsr"]).stands == (("strawberry", "drawer"),)
    later = replace(unseen, user="try again", history=(C.Turn(unseen.user, "<robot>: go(drawer)", "failed"),))
    assert Preconditions.for_round(later, TEMPLATES["hsr"]).stands == ()


def test_each_thing_is_placed_where_the_request_sends_it_and_the_plan_ends_where_it_says(tiny):
    """"The apple to the shelf and the pear to me": the apple is placed on the shelf only; "...,
    then come back to me": the plan may not end at the shelf, and after the drive back it ends."""
    seen = (C.Sighting("apple", (C.Instance("apple", "living_table"),)),
            C.Sighting("pear", (C.Instance("pear", "living_table"),)))
    both = C.PromptInputs("bring the apple to the shelf and the pear to me", seen, (("apple", True), ("pear", True)),
                          C.RobotState("home"))
    cons = fed_round(tiny, both, "<robot>: go(living_table), pick(apple), ")
    assert not accepts(cons, "go(user)") and accepts(cons, "go(shelf)")
    back = C.PromptInputs("put the apple on the shelf, then come back to me", seen[:1], (("apple", True),),
                          C.RobotState("home"))
    cons = fed_round(tiny, back, "<robot>: go(living_table), pick(apple), go(shelf), place(apple, shelf)")
    assert cons.eos not in cons.candidates().tolist()
    cons = fed_round(tiny, back, "<robot>: go(living_table), pick(apple), go(shelf), place(apple, shelf), go(user)")
    assert cons.candidates().tolist() == [cons.eos]  # done where the request ends: nothing more


def test_no_search_for_what_vision_sees(tiny):
    """A search finds what vision has not: with a full hand, one for a thing in view was the
    plan's way past the pick it could not make yet ("you have the tea, bring it to me and then
    get me the granola bar")."""
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple", "cup"))
    seen = fed(tiny, reply_constraint(tiny.tokenizer, vocab, 200, rules=rules(vocab, seen=frozenset({"cup"}))),
               "<robot>: ")
    assert not accepts(seen, "search(cup)") and accepts(seen, "search(apple)")


def test_a_container_the_request_says_to_close_is_not_left_open(tiny):
    vocab = C.Vocabulary.for_scene(TEMPLATES["hsr"], ("apple",))
    pre = rules(vocab, shut=frozenset({"cupboard"}), opened=frozenset({"cupboard"}), at="cupboard")
    assert not pre.may_end() and pre.after("close", ["cupboard"]).may_end()
