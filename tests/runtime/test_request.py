"""The reader (`runtime.contract.request`): one reading of a request, by the words' sense, and no
other module that reads a person's text."""

import ast
from pathlib import Path

import pytest

from inteliplan.runtime.contract import request as R
from inteliplan.runtime.grounding import extract_mentions, unknown_request
from inteliplan.runtime.template import load_template

RUNTIME = Path(R.__file__).resolve().parents[1]
# Modules that match text that is not the person's request, and why.
NOT_THE_REQUEST = {
    "contract/request.py": "the reader itself",
    "language.py": "compiles the language file's lists for the reader",
    "contract/inputs.py": "identifier syntax of vision and state lines",
    "contract/messages.py": "the robot's own message forms, read back",
    "contract/render.py": "the model's reply, parsed against the grammar",
    "contract/gbnf.py": "writes the llama.cpp grammar",
    "jsonfile.py": "line numbers in JSON errors",
    "plan_cli.py": "a command-line flag's value",
    "llm/pretokenize.py": "a tokenizer file's field",
}
PATTERNS = {"delivery", "delivery_verb", "disposal", "any_choice", "negation", "clause_break", "prohibition",
            "count_word", "all_of", "side", "source_before", "stop", "verb", "opening", "closing", "motion",
            "whereabouts", "where_or_verb", "keeping", "all_idiom", "accompanying", "benefactive",
            "after_possessive", "held", "correction", "grasping", "fallback", "speaker_place"}


def _text_reads(path: Path) -> list[str]:
    """Where a module lowercases text, imports `re`, or matches one of the language's patterns."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import) and any(a.name == "re" for a in node.names):
            out.append(f"line {node.lineno}: import re")
        if isinstance(node, ast.Attribute) and node.attr in ("lower", "casefold"):
            out.append(f"line {node.lineno}: .{node.attr}")
        if isinstance(node, ast.Attribute) and node.attr in PATTERNS and _names_lang(node.value):
            out.append(f"line {node.lineno}: lang.{node.attr}")
    return out


def _names_lang(node: ast.expr) -> bool:
    """`lang`, or `<anything>.lang` (`template.lang`)."""
    return isinstance(node, ast.Name) and node.id == "lang" or isinstance(node, ast.Attribute) and node.attr == "lang"


def test_no_module_but_the_reader_reads_the_request():
    found = {}
    for path in sorted(RUNTIME.rglob("*.py")):
        rel = path.relative_to(RUNTIME).as_posix()
        if rel not in NOT_THE_REQUEST and (reads := _text_reads(path)):
            found[rel] = reads
    assert not found, found
    assert _text_reads(RUNTIME / "contract/request.py")  # the check sees what it looks for


@pytest.fixture(scope="module")
def hsr():
    return load_template("hsr")


@pytest.fixture(scope="module")
def kitchen():
    return load_template("kitchen")


@pytest.mark.parametrize("text, expected", [
    ("Can you bring me the banana, please?", [("banana", False)]),
    ("if you can, bring the mug", [("mug", False)]),
    ("could I get the can", [("can", False)]),
    ("bring me a can of soda", [("can", False)]),
    ("get me a glass of wine", [("wine_bottle", False)]),
])
def test_word_sense_hsr(hsr, text, expected):
    assert extract_mentions(text, hsr) == expected


def test_a_measure_of_a_thing_is_the_thing(kitchen):
    assert extract_mentions("could you get me a glass of the juice", kitchen) == [("juice", False)]
    assert extract_mentions("a can of coke please", kitchen) == [("coke", False)]


def test_modal_can_asks_nothing_unknown(hsr):
    """Before the reader, "Can you bring me the banana?" with no banana in the template's words
    read as the object `can`; now it names nothing the robot knows, and says so."""
    assert extract_mentions("Can you bring me the unicorn?", hsr) == []
    assert "unicorn" in unknown_request("Can you bring me the unicorn?", hsr, None)


def test_one_reading_per_text(kitchen):
    a, b = R.read("Toss the sponge for me", kitchen), R.read("Toss the sponge for me", kitchen)
    assert a is b and a.cues.disposal and a.cues.for_speaker
    assert not R.read("toss me the sponge", kitchen).cues.for_speaker
    bins = [n for n, loc in kitchen.locations.items() if loc.kind == "disposal"]
    assert a.parts.to == bins[0] and a.parts.moves == (("sponge", False),)


def test_cues_without_a_template(kitchen):
    cues = R.read_cues("bring me both cans, the left one", kitchen.lang)
    assert cues.count == 2 and cues.every and cues.side == "left" and cues.delivery and cues.delivery_verb
    assert R.read_cues("never mind", kitchen.lang).stop and not R.read_cues("never mind the cup", kitchen.lang).stop


def test_spans_say_where_the_text_names_each_thing(kitchen):
    text = "Bring me the coke can from the far counter, and the unicorn"
    request = R.read(text, kitchen)
    assert [(s.sort, s.name, text[s.start:s.end]) for s in request.spans] == [
        ("place", "user", "me"), ("object", "coke", "coke can"), ("place", "far_counter", "the far counter"),
        ("unknown", "the unicorn", "the unicorn")]
    assert request.to_dict()["destinations"] == ["user"]


def test_a_clause_of_when_or_why_names_no_thing_asked_for(kitchen):
    """"when you have a moment, the pretzels ...": "a moment" is no item of a list beside the
    pretzels; a thing listed in a clause of its own still is."""
    assert R.read("when you have a moment, the pretzels should go on the far counter", kitchen).parts.unknown == ()
    assert R.read("bring me the unicorn, the apple too", kitchen).parts.unknown == ("the unicorn",)
    assert R.read("if you get a chance, bring me the coke and the unicorn", kitchen).parts.unknown == ("the unicorn",)


@pytest.mark.parametrize(("text", "steps"), [
    ("Put the mug in the bowl, then come back to me",
     [("put", "Put the mug in the bowl", ("mug",), ("bowl",)), ("visit", "come back to me", (), ("user",))]),
    # A clause with no verb of its own goes on the one before.
    ("Bring the tea and the water bottle to the table",
     [("put", "Bring the tea and the water bottle to the table", ("tea", "water_bottle"), ("table",))]),
    ("throw away the coke and bring me a snack",
     [("dispose", "throw away the coke", ("coke",), ()), ("deliver", "bring me a snack", ("food",), ("user",))]),
    ("open the drawer", [("open", "open the drawer", (), ("drawer",))]),
    ("you choose", [("choose", "you choose", (), ())]),
])
def test_steps_in_order_with_their_intent(kitchen, text, steps):
    got = [(s.intent, text[s.start:s.end], s.mentions, s.places) for s in R.read(text, kitchen).steps]
    assert got == steps


@pytest.mark.parametrize(("text", "destinations"), [
    ("I left the seven up in the drawer, could you get it", []),  # where it is, not where it goes
    ("the mug is in the drawer, bring it to me", ["user"]),
    ("put the coke that is on the table in the drawer", ["drawer"]),  # the drawer has its own verb
    ("put the mug in the bowl", ["bowl"]),
])
def test_a_place_after_a_word_of_being_says_where_a_thing_is(kitchen, text, destinations):
    request = R.read(text, kitchen)
    assert list(request.destinations) == destinations
    assert set(request.places) >= set(destinations)


def test_a_thing_kept_in_the_robots_hand_is_no_delivery(kitchen):
    lang = kitchen.lang
    assert not R.read_cues("get the cherry in your gripper", lang).delivery  # a pick
    assert not R.read_cues("take a mug in your hand", lang).delivery
    assert R.read_cues("hold the mug for me", lang).delivery  # a word for the speaker
    assert R.read_cues("keep it in your hand and bring it over", lang).delivery  # a verb of bringing
    assert R.read_cues("get the cherry", lang).delivery


@pytest.mark.parametrize(("text", "targets"), [
    ("bring the 7up to the table and the apple to me", {"seven_up": "table", "apple": "user"}),
    ("Bring the tea and the water bottle to the table", {"tea": "table", "water_bottle": "table"}),
    ("I'd like the apple, and please put the sponge on the close counter",
     {"apple": "user", "sponge": "close_counter"}),
    ("move the apple to the close counter, and throw away the redbull", {"apple": "close_counter", "redbull": "trash"}),
    ("my guest wants a coke at the table", {"coke": "table"}),
    ("I need the iced tea please - vision: tea at far_counter", {"tea": "user"}),  # an aside says nothing
    ("the chips on the table are stale, get rid of them", {}),  # the table may say where they stand
])
def test_each_thing_goes_where_its_own_words_send_it(kitchen, text, targets):
    assert R.read(text, kitchen).parts.targets == targets


def test_the_robot_ends_where_a_last_clause_of_motion_sends_it(kitchen):
    assert R.read("take the water bottle to the table and come back to me", kitchen).parts.end_at == "user"
    far = R.read("bring me the water bottle and then go back to the far counter", kitchen)
    assert far.parts.end_at == "far_counter"
    assert R.read("I'm thirsty, what can you get me", kitchen).parts.end_at is None  # no word of motion


@pytest.mark.parametrize(("text", "mentions"), [
    # The first word of a clause, before an article or a pronoun, is the verb: no "some pop".
    ("pop the orange into the drawer, then shut the drawer", (("orange", False),)),
    ("could you pop it in the bin", ()),
    ("I need juice this morning", (("juice", False),)),  # "juice" follows a verb: the thing
    # A thing named as what the asked-for one goes with is what the person has.
    ("I want something salty to go with my drink", (("salty", True),)),
])
def test_a_word_in_a_verbs_place_names_no_thing(kitchen, text, mentions):
    assert R.read(text, kitchen).mentions == mentions


def test_all_in_an_idiom_asks_for_nothing_all(kitchen):
    assert not R.read_cues("I've been running all morning and I'm parched", kitchen.lang).every
    assert R.read_cues("bring them all", kitchen.lang).every


def test_take_it_away_throws_away_and_i_keep_says_where(kitchen):
    away = R.read("I'm done with the pepsi, please take it away", kitchen)
    assert away.cues.disposal and [s.intent for s in away.steps] == ["dispose"]
    kept = R.read("I keep my snacks in the drawer, bring me one of them", kitchen)
    assert "drawer" in kept.places and "drawer" not in kept.destinations


def test_what_the_person_has_or_will_make_is_context(kitchen):
    assert R.read("I'd like to make tea later, could you put the mug on the table", kitchen).mentions == (
        ("mug", False),)
    assert R.read("put my drink on the table and bring me a snack", kitchen).mentions == (("food", True),)
    assert R.read("bring me my drink", kitchen).mentions == (("drink", True),)  # the one thing named stays


def test_for_me_says_for_whom_where_a_place_follows(kitchen):
    assert R.read("just leave the tea on the table for me", kitchen).parts.targets == {"tea": "table"}
    assert R.read("could you get the apple for me", kitchen).parts.targets == {"apple": "user"}


def test_a_thing_gone_bad_goes_to_the_bin_and_nothing_negates(kitchen):
    assert R.read("the orange on the table has gone bad", kitchen).parts.to == "trash"
    drink = R.read("I would like a drink, but nothing like a soda", kitchen)
    assert drink.mentions == (("drink", True),) and drink.excluded >= {"coke", "pepsi"}


def test_a_request_that_only_names_a_thing_asks_for_it_brought(kitchen):
    """"Something to eat that isn't chips, please": brought to the person, so a plan that only
    picks the apple up is partial, not success; a named verb or place still decides."""
    assert R.read("something to eat that isn't chips, please", kitchen).parts.targets == {"food": "user"}
    assert R.read("a coke please", kitchen).parts.moves == (("coke", False),)
    assert R.read("could you lift the coke can?", kitchen).parts.moves == ()
    assert R.read("the pepsi belongs on the table", kitchen).parts.targets == {}


def test_there_should_be_says_where_and_cutting_down_rules_out(kitchen):
    assert R.read("there should be some chips in the drawer, I'd like them", kitchen).destinations == ()
    assert R.read("put the chips in the drawer", kitchen).destinations == ("drawer",)
    request = R.read("I'm trying to cut down on caffeine, could I have something to drink", kitchen)
    assert "coke" in request.excluded and request.mentions == (("drink", True),)


def test_a_kind_named_with_where_it_is_has_its_candidates_there(kitchen):
    """"I keep my snacks in the drawer, bring me one": the snacks in view elsewhere are not what
    was asked for, so the kind reads as not seen; with one there, every candidate stays."""
    from inteliplan.runtime.contract import Instance, Sighting
    from inteliplan.runtime.grounding import only_at_source

    source = R.read("I keep my snacks in the drawer, bring me one of them", kitchen).source
    assert source == "drawer" and R.read("put the chips in the drawer", kitchen).source is None
    food = Sighting("food", (Instance("orange", "table"), Instance("banana", "far_counter")), True)
    vision, feasibility = only_at_source((food,), (("orange", True), ("banana", True)), source)
    assert vision == (Sighting("food", (), True),) and feasibility == (("food", None),)
    there = Sighting("food", (Instance("orange", "table"), Instance("kettle_chips", "drawer")), True)
    assert only_at_source((there,), (), source) == ((there,), ())


def test_a_kind_described_by_a_word_keeps_the_candidates_it_describes(kitchen):
    """"the spicy crisps" with only the multigrain chips in view reads as not seen (it once
    planned the multigrain chips and reported success); a word that describes no object ("a
    quick bite") rules none out."""
    from inteliplan.runtime.contract import Instance, Sighting
    from inteliplan.runtime.grounding import only_described

    plain, hot = Instance("multigrain_chips", "far_counter"), Instance("jalapeno_chips", "drawer")
    chips = Sighting("chips", (plain,), True)
    vision, feasibility = only_described((chips,), (("multigrain_chips", True),),
                                         R.read("get me the spicy crisps", kitchen))
    assert vision == (Sighting("chips", (), True),) and feasibility == (("chips", None),)
    both = Sighting("chips", (plain, hot), True)
    vision, _ = only_described((both,), (), R.read("get me the spicy crisps", kitchen))
    assert vision == (Sighting("chips", (hot,), True),)
    assert only_described((chips,), (), R.read("get me the crisps", kitchen)) == ((chips,), ())
    food = Sighting("food", (Instance("apple", "table"),), True)
    assert only_described((food,), (), R.read("I could use a quick bite", kitchen))[0] == (food,)
    # an attribute's name after "and" describes the kind's thing too; before a thing's words, that thing
    crunchy = Sighting("crunchy", (Instance("apple", "table"), Instance("rice_chips", "drawer")), True)
    vision, _ = only_described((crunchy,), (), R.read("something crunchy and salty would hit the spot", kitchen))
    assert vision == (Sighting("crunchy", (Instance("rice_chips", "drawer"),), True),)
    assert R.attributes_after(R.read("a snack and cold drink", kitchen)) == {}
    assert R.attributes_after(R.read("bring me a drink and apple", kitchen)) == {}


def test_an_answer_naming_a_candidate_the_question_did_not_list_decides_that_kind_too(kitchen):
    """To "I found apple and banana. Which one?" of "a piece of fruit and a drink", the answer
    "the apple and the coke" leaves the drink one candidate: nobody is asked about it again. The
    kind asked about is the planner's to read from the answer, as trained."""
    from inteliplan.runtime.contract import Instance, Sighting
    from inteliplan.runtime.grounding import answered_beside

    fruit = Sighting("fruit", (Instance("apple", "far_counter"), Instance("banana", "close_counter")), True)
    drink = Sighting("drink", (Instance("seven_up", "close_counter"), Instance("coke", "table")), True)
    feasibility = (("apple", True), ("banana", True), ("seven_up", True), ("coke", True))
    asked = "I found apple and banana. Which one would you like?"
    vision, feas = answered_beside((fruit, drink), feasibility, asked, "the apple and the coke", kitchen)
    assert vision == (fruit, Sighting("drink", (Instance("coke", "table"),), True))
    assert ("seven_up", True) not in feas and ("apple", True) in feas
    assert answered_beside((fruit, drink), feasibility, asked, "the apple", kitchen) == ((fruit, drink), feasibility)


def test_words_the_lists_hold(kitchen):
    """"gimme" gives (`delivery_verbs`); "lemon soda" is the sprite."""
    assert R.read("gimme the red bull", kitchen).parts.targets == {"redbull": "user"}
    assert R.read("bring me the lemon soda", kitchen).mentions == (("sprite", False),)


@pytest.mark.parametrize(("text", "targets"), [
    ("pick up the apple and put it in the bowl", {"apple": "bowl"}),  # "it": the thing before
    ("grab the redbull from the table and throw it in the trash", {"redbull": "trash"}),
    ("take the coke to the table and the energy bar to the close counter",  # "close": no verb
     {"coke": "table", "energy_bar": "close_counter"}),
    ("relocate the mug to the close counter", {"mug": "close_counter"}),  # a verb datagen says
    ("the coke on the close counter has gone flat, get rid of it", {}),  # where it stands
])
def test_a_pronoun_points_back_and_a_places_words_are_no_verb(kitchen, text, targets):
    assert R.read(text, kitchen).parts.targets == targets


def test_a_kind_phrase_led_by_an_article_reads_in_the_plural(kitchen):
    request = R.read("she can't have fizzy drinks, bring her something to drink", kitchen)
    assert "coke" in request.excluded and "water_bottle" not in request.excluded
    assert R.read("put the coke in the drawer and close it", kitchen).parts.targets == {"coke": "drawer"}


def test_a_possessive_s_names_the_thing_and_bin_it_asks_for_a_thing(kitchen):
    assert R.read("the banana's gone brown, bin it", kitchen).parts.targets == {"banana": "trash"}
    assert R.read("throw it away", kitchen).parts.some_thing  # nothing named: a plan that moves nothing is no success
    assert R.read("how about a nice cold drink", kitchen).parts.targets == {"drink": "user"}  # `bare_leads`


@pytest.mark.parametrize("text, targets, end_at", [
    # one verb after both things: one step, one place for both
    ("I need the sponge and the water bottle brought to the close counter",
     {"sponge": "close_counter", "water_bottle": "close_counter"}, None),
    # a clause led by a word of motion is a step of its own: its place is no thing's
    ("bin the rice chips and the sprite, then go to the far counter",
     {"rice_chips": "trash", "sprite": "trash"}, "far_counter"),
    ("pick up the sponge and move it to the table", {"sponge": "table"}, "table"),  # "move it": a put
    # "here", after a word of motion, is where the person is (`speaker_place`)
    ("move the coke from the table to the far counter and then come back here", {"coke": "far_counter"}, "user"),
    ("grab me the juice that's in the drawer", {"juice": "user"}, None),  # where it is, not where it goes
    # a put's place follows its thing: the drawer before it is where to look
    ("can you check the drawer for an energy bar and bring it over", {"energy_bar": "user"}, None),
])
def test_steps_share_a_late_verb_and_a_motion_clause_stands_alone(kitchen, text, targets, end_at):
    parts = R.read(text, kitchen).parts
    assert (parts.targets, parts.end_at) == (targets, end_at)


def test_whatever_asks_for_a_thing(kitchen):
    assert R.read("can you fetch me whatever is in the drawer", kitchen).parts.some_thing
    assert not R.read("fetch me the apple", kitchen).parts.some_thing


def test_from_it_takes_from_the_one_place_named(kitchen):
    assert R.read("check the drawer and bring me a fruit from it", kitchen).source == "drawer"
    assert R.read("check the drawer and bring me a fruit", kitchen).source is None


def test_a_thing_to_keep_in_hand_goes_nowhere(kitchen):
    parts = R.read("you have the juice, keep holding it and go to the table", kitchen).parts
    assert parts.kept == {"juice"} and parts.moves == () and parts.end_at == "table"
    for text in ("put the apple you're holding on the table", "hold the apple for me",
                 "swap the coke you're holding for the seven up", "keep the seven up in the drawer"):
        assert R.read(text, kitchen).parts.kept == frozenset(), text


def test_words_before_a_comma_address_the_robot_and_a_drawer_left_open_is_no_destination(kitchen):
    assert R.read("hey robot, a bottle of water would be great right now", kitchen).parts.targets == {
        "water_bottle": "user"}
    parts = R.read("get the apple from the drawer and leave the drawer open", kitchen).parts
    assert parts.to is None  # "get" sends it nowhere the reader knows
    assert R.read("put the apple in the drawer and close the drawer", kitchen).parts.to == "drawer"


def test_a_bin_named_by_a_put_is_a_place_like_any_other(kitchen):
    parts = R.read("put the coke in the trash, the apple in the bowl, and bring me the sponge", kitchen).parts
    assert parts.targets == {"coke": "trash", "apple": "bowl", "sponge": "user"}
    # a word of throwing away still sends what it names to the bin, whatever stands beside it
    assert R.read("throw away the chips on the table", kitchen).parts.targets == {}


def test_a_last_clause_that_only_stays_leaves_the_place_before(kitchen):
    parts = R.read("bring me a fruit, then go to the far counter and wait there", kitchen).parts
    assert parts.end_at == "far_counter"
    assert R.read("bring me a fruit and then wait", kitchen).parts.end_at is None  # no place before


def test_a_negation_rules_out_an_attribute_by_its_own_word(kitchen):
    request = R.read("my kid wants something sweet but not fizzy", kitchen)
    assert request.mentions == (("sweet", True),)
    assert {"coke", "sprite"} <= request.excluded and "juice" not in request.excluded
    for text in ("I'm watching my sugar, bring me a drink", "I don't feel like fruit, any other snack is fine"):
        assert R.read(text, kitchen).excluded, text


def test_an_object_named_in_part(kitchen):
    assert R.partly_named(R.read("toss the towel roll in the bin", kitchen)) == "paper_towel"
    for text in ("bring me the yellow one",  # no noun
                 "bring me the unicorn",  # no word of any object
                 "bring me the can",  # two sodas are cans
                 "bring me the sponge"):  # named in full: a mention
        assert R.partly_named(R.read(text, kitchen)) is None, text


def test_the_word_before_a_kind_describes_it(kitchen):
    assert R.adjectives_before(R.read("pass me the yellow fruit", kitchen)) == {"fruit": "yellow"}
    assert R.adjectives_before(R.read("bring me a drink", kitchen)) == {}


def test_a_pronoun_is_no_slip_and_a_thing_in_hand_is_what_a_pointing_request_sends(kitchen):
    assert R.correct_typos("throw these away", kitchen) == ("throw these away", [])  # not "thees" ("the" + "es")
    assert R.correct_typos("bring me the bananna", kitchen)[0] == "bring me the banana"
    held = R.parts_with_held(R.read("throw these away", kitchen), "jalapeno_chips")
    assert held.moves == (("jalapeno_chips", False),) and held.targets == {"jalapeno_chips": "trash"}
    assert R.parts_with_held(R.read("give me that", kitchen), "coke").targets == {"coke": "user"}
    for text in ("bring me something", "bring me the apple"):  # no pointing, or a thing named
        assert R.parts_with_held(R.read(text, kitchen), "coke") == R.read(text, kitchen).parts, text


def test_a_particle_after_a_thing_is_no_verb_of_its_own(kitchen):
    both = R.read("bring the seven up and the pepsi over to the table", kitchen).parts
    assert both.targets == {"seven_up": "table", "pepsi": "table"}
    # the clause before names its own place: the apple to the person
    apart = R.read("bring me the apple and the pepsi back to the table", kitchen).parts
    assert apart.targets == {"apple": "user", "pepsi": "table"}


def test_a_place_after_a_cue_tells_of_the_scene(kitchen):
    parts = R.read("my little one spilled milk on the table", kitchen).parts
    assert parts.targets == {"cleaning": "user"}
    assert R.read("could you put something sweet on the table", kitchen).parts.targets == {"sweet": "table"}


@pytest.mark.parametrize(("text", "targets"), [
    ("(a) bin the sponge (b) mug to table", {"sponge": "trash", "mug": "table"}),  # a list's markers cut
    ("bin the sponge, mug to table", {"sponge": "trash", "mug": "table"}),  # a verbless part, its own place
    ("bring the tea and the water bottle to the table", {"tea": "table", "water_bottle": "table"}),
    ("bring me the seven up, and after that go back to where you started", {"seven_up": "user"}),
])
def test_each_part_of_a_list_goes_where_it_says(kitchen, text, targets):
    assert R.read(text, kitchen).parts.targets == targets


def test_a_place_where_the_thing_already_stands_says_which_things(kitchen):
    request = R.read("could I have a couple of the drinks on the table", kitchen)
    assert request.parts.targets == {"drink": "table"}  # by the words alone
    assert R.parts_in_view(request, None, {"drink": frozenset({"table"})}).targets == {"drink": "user"}
    assert R.parts_in_view(request, None, {"drink": frozenset({"table", "far_counter"})}).targets == {"drink": "table"}
    # another thing the step sends there stands elsewhere: the place is where both go
    both = R.read("I want the red bull and the orange, both on the table please", kitchen)
    seen = {"redbull": frozenset({"table"}), "orange": frozenset({"close_counter"})}
    assert R.parts_in_view(both, None, seen).targets == {"redbull": "table", "orange": "table"}


def test_a_thing_sent_by_words_the_robot_does_not_know_is_unknown(kitchen):
    parts = R.read("toss the empty cans in the trash", kitchen).parts
    assert parts.unknown == ("the empty cans",) and parts.to == "trash"
    assert unknown_request("toss the empty cans in the trash", kitchen, None) is not None
    answered = parts.answered(R.read("the coke and the sprite", kitchen))
    assert answered.unknown == () and answered.targets == {"coke": "trash", "sprite": "trash"}
    for text in ("bring me something to rebuild my muscles",  # "something" is what it asks for
                 "actually I don't want that anymore, put it back on the table",  # a pronoun points
                 "we're out of napkins at the table and my hands are greasy"):  # beside a place, not a thing
        assert R.read(text, kitchen).parts.unknown == (), text


def test_a_throw_aimed_at_the_speaker_hands_the_thing_over(kitchen):
    request = R.read("toss me the kitchen roll", kitchen)
    assert not request.cues.disposal and request.parts.targets == {"paper_towel": "user"}
    assert R.read("toss the sponge for me", kitchen).parts.targets == {"sponge": "trash"}
    assert R.read("after you've binned the banana, bring me a tea", kitchen).parts.targets == {
        "banana": "trash", "tea": "user"}


def test_someone_elses_wish_goes_to_them(kitchen):
    assert R.read("the kids want a treat", kitchen).parts.targets == {"sweet": "user"}
    assert R.read("my friend wants the granola bar, she's sitting at the table", kitchen).parts.targets == {
        "granola_bar": "table"}
    assert R.read("bring the apple to my wife, she is at the far counter", kitchen).parts.targets == {
        "apple": "far_counter"}
    assert R.read("she wants the coke, bring it to me", kitchen).parts.targets == {"coke": "user"}


def test_the_hand_named_by_its_words_and_a_keep_with_no_object(kitchen):
    held = R.parts_with_held(R.read("I'll take what's in your gripper", kitchen), "orange")
    assert held.targets == {"orange": "user"}
    assert R.parts_with_held(R.read("keep it in your hand", kitchen), "orange").moves == ()
    request = R.read("get me something to drink that won't keep me up at night", kitchen)
    assert request.parts.targets == {"drink": "user"} and {"coke", "tea"} <= request.excluded
    assert R.read("you have the juice, keep holding it and bring me the apple", kitchen).parts.kept == {"juice"}


def test_an_answer_names_a_candidate_by_a_word_of_its_own_among_them(kitchen):
    assert R.named_among(R.read("the jalapeno ones", kitchen), ["jalapeno_chips", "kettle_chips"]) == "jalapeno_chips"
    assert R.named_among(R.read("the yellow one", kitchen), ["sponge", "paper_towel"]) == "sponge"
    assert R.named_among(R.read("the chips one", kitchen), ["jalapeno_chips", "kettle_chips"]) is None  # both
    assert R.named_among(R.read("the kettle chips", kitchen), ["jalapeno_chips", "kettle_chips"]) is None  # named


def test_things_joined_by_or_are_alternatives(kitchen):
    request = R.read("I'd like an apple or a banana", kitchen)
    assert R.alternatives(request) == ((("apple", "banana"), "apple or a banana"),)
    assert R.alternatives(R.read("bring me the apple and the banana", kitchen)) == ()


def test_a_count_and_its_measure_only_name_what_is_wanted(kitchen):
    assert R.read("two cans of soda please", kitchen).parts.targets == {"soda": "user"}
    assert R.read("pick up the pepsi", kitchen).parts.targets == {}  # a verb: not only named
    # "it's in the drawer" says where the tea is, not where it goes
    parts = R.read("fetch the tea, it's in the drawer", kitchen).parts
    assert parts.targets == {"tea": "user"} and parts.taken_from == "drawer"


def test_a_thing_brought_by_words_that_name_no_one_thing_is_still_asked_for(kitchen):
    parts = R.read("bring me the can that's on the table", kitchen).parts
    assert parts.some_thing and parts.moves == ()
    assert not R.read("go to the bin", kitchen).parts.some_thing  # the bin's name is a place
    # context after a comma is no item of a list
    listed = R.read("I need the sponge and the paper towels, my cat knocked over a glass", kitchen).parts
    assert listed.unknown == ()


def test_an_empty_thing_is_thrown_away_and_help_asks_for_a_thing(kitchen):
    parts = R.read("I finished my chips, the empty bag is on the close counter, please deal with it", kitchen).parts
    assert parts.targets == {"chips": "trash"}
    assert R.read("there's juice all over the floor, help me", kitchen).parts.targets == {"cleaning": "user"}
    # sent in words the robot knows that name no thing: asked about in those words
    assert R.read("toss the empty cans in the trash", kitchen).parts.unknown == ("the empty cans",)


def test_a_thing_taken_back_is_not_asked_for(kitchen):
    request = R.read("bring me the apple, no wait, the banana", kitchen)
    assert request.mentions == (("banana", False),) and request.parts.targets == {"banana": "user"}
    assert R.read("get me the pepsi, sorry, I mean the coke", kitchen).mentions == (("coke", False),)
    # a verb after it: what follows is the whole request
    # The step taken back is the one the correction cuts off, where it points back to nothing
    # before it; the orange asked for before stays asked for, though it cleans nothing.
    text = "bring me the orange and afterwards wipe... I mean bring the sponge to the table"
    assert R.read(text, kitchen).mentions == (("orange", False), ("sponge", False))
    assert R.read("I spilled coke, bring me something to clean it", kitchen).mentions == (("cleaning", True),)
    text = "I knocked over my glass of water, can you help me wipe it up"  # "over" is no act
    assert R.read(text, kitchen).mentions == (("cleaning", True),)
    text = "throw the sponge away and then bring me a new one... actually just bring me the paper towels"
    assert R.read(text, kitchen).mentions == (("paper_towel", False),)
    # no thing after the correction: nothing is taken back
    assert R.corrected("bring me the apple, actually make that two", kitchen) == (
        "bring me the apple, actually make that two")


def test_a_fallback_is_an_alternative(kitchen):
    request = R.read("if there's any coke bring me one, otherwise a pepsi", kitchen)
    assert R.alternatives(request)[0][0] == ("coke", "pepsi")


def test_there_points_back_to_the_place_named_before(kitchen):
    parts = R.read("we need more fizzy drinks at the table, bring the coke there", kitchen).parts
    assert parts.targets["coke"] == "table"
    # "there" of being names no place
    assert R.read("is there any coke on the table? bring it to me", kitchen).parts.targets == {"coke": "user"}


def test_a_place_before_the_verb_is_where_the_thing_stands(kitchen):
    assert R.read("See the tea on the table? Bring it here, please.", kitchen).parts.targets == {"tea": "user"}


def test_a_want_with_no_one_wanting_and_a_thing_for_a_cue_are_brought(kitchen):
    assert R.read("need the paper towels asap", kitchen).parts.targets == {"paper_towel": "user"}
    assert R.read("something to wipe up this mess please", kitchen).parts.targets == {"cleaning": "user"}
    assert R.read("pick up the apple", kitchen).parts.holds and not R.read("the apple", kitchen).parts.holds


def test_a_thing_taken_to_the_person_and_a_state_told(kitchen):
    assert R.read("take the apple to the user", kitchen).parts.targets == {"apple": "user"}
    parts = R.read("close the drawer, it's been left open", kitchen).parts
    assert parts.shut == {"drawer"} and parts.left_open == frozenset()
    assert R.read("leave the drawer open", kitchen).parts.left_open == {"drawer"}


def test_a_place_by_pronoun_a_told_state_and_what_the_speaker_did(kitchen):
    parts = R.read("the bowl looks empty, put an orange in it", kitchen).parts
    assert parts.targets == {"orange": "bowl"}  # "empty" tells of the bowl: nothing to throw away
    parts = R.read("fetch me the granola bar, I put it in the drawer yesterday", kitchen).parts
    assert parts.targets == {"granola_bar": "user"} and parts.taken_from == "drawer"
    # "now" leads the verb: "pop" names no soda
    assert R.read("you've got the apple, now pop it in the bowl", kitchen).mentions == (("apple", False),)
    assert R.read("grab the apple. put it on the table. then come back.", kitchen).parts.end_at == "user"


def test_a_text_that_asks_no_act_and_names_nothing_is_asked_about(kitchen):
    assert unknown_request("the weather is lovely today and I feel great", kitchen, None)
    assert unknown_request("come here", kitchen, None) is None
    assert unknown_request("bring me something", kitchen, None) is None
    assert unknown_request("stop", kitchen, None) is None
    # a particle of motion alone is no act: it once drove to the person and reported success
    assert unknown_request("I just knocked my coffee over on the counter", kitchen, None)
    assert unknown_request("come over", kitchen, None) is None
    assert unknown_request("turn around", kitchen, None) is None


def test_a_cued_thing_the_speaker_wants_after_the_scene_is_brought(kitchen):
    text = "my glass of juice tipped over on the table, I need something to soak it up"
    assert R.read(text, kitchen).parts.targets == {"cleaning": "user"}


def test_where_someone_else_is_is_no_source(kitchen):
    request = R.read("my son is at the table doing homework and wants a snack", kitchen)
    assert request.source is None and request.parts.targets == {"food": "table"}
    assert R.read("bring me the apple from the table", kitchen).source == "table"


def test_the_held_thing_goes_where_its_step_sends_it(kitchen):
    request = R.read("leave what you're holding on the close counter and come to me", kitchen)
    parts = R.parts_with_held(request, "mug")
    assert parts.targets == {"mug": "close_counter"} and parts.end_at == "user"
    assert R.read("time to recycle the sprite can", kitchen).parts.targets == {"sprite": "trash"}


def test_a_place_said_only_as_where_the_thing_is_keeps_a_bare_request_bare(kitchen):
    parts = R.read("sponge please, it's on the table", kitchen).parts
    assert parts.targets == {"sponge": "user"}


    # in the thing's own clause a place may say where it belongs: no bare request
    assert not R.read("the pretzels should be kept in the drawer", kitchen).bare


def test_a_need_told_with_no_act_is_brought(kitchen):
    assert R.read("there are crumbs everywhere on the counter", kitchen).parts.targets == {"cleaning": "user"}
    # a cue after a word for the speaker is the need, and what it comes from is not wanted
    assert R.read("my mouth is on fire from these chips", kitchen).mentions == (("drink", True),)


def test_an_infinitive_names_no_kind_and_sends_nothing_to_its_place(kitchen):
    assert R.read("I've got a headache and need to drink some water", kitchen).mentions == (("water_bottle", False),)
    assert R.read("I'd like something to drink", kitchen).mentions == (("drink", True),)
    assert R.read("bring me something to clean the table with", kitchen).parts.targets == {"cleaning": "user"}
    assert R.read("remember to go to the table", kitchen).destinations == ("table",)


def test_a_correction_with_a_verb_takes_back_the_last_step_only(kitchen):
    text = "get rid of the rice chips and then wipe the table with the sponge, actually just bring me the sponge"
    assert R.read(text, kitchen).parts.targets == {"rice_chips": "trash", "sponge": "user"}
    one = R.read("bring me the apple and the banana, actually just bring me the coke", kitchen)
    assert one.mentions == (("coke", False),)


def test_what_is_inside_is_some_thing_to_bring(kitchen):
    assert R.read("open the drawer and hand me what's inside", kitchen).parts.some_thing


def test_a_thing_the_speaker_is_off_is_ruled_out(kitchen):
    request = R.read("I'm off caffeine for a while, anything to drink?", kitchen)
    assert request.mentions == (("drink", True),) and {"coke", "tea"} <= request.excluded


@pytest.mark.parametrize(("text", "targets"), [
    # A list with no verbs: each thing goes to the place its "to" sends it to.
    ("Please: (1) coke to table (2) pepsi to me", {"coke": "table", "pepsi": "user"}),
    ("the apple into the bowl, the banana to me", {"apple": "bowl", "banana": "user"}),
    # A verb the lists lack still sends the thing where "to" says.
    ("shift the mug to the far counter", {"mug": "far_counter"}),
    # Where a thing stands is no place it goes.
    ("the coke on the table please", {}),
])
def test_a_word_that_sends_pairs_each_thing_with_its_place(kitchen, text, targets):
    assert R.read(text, kitchen).parts.targets == targets


def test_a_verb_after_an_article_says_what_its_noun_is_like(kitchen):
    request = R.read("grab the energy bar, it's in the open drawer", kitchen)
    assert request.source == "drawer" and "open" not in [s.intent for s in request.steps]
    assert request.parts.left_open == frozenset() and request.parts.moves == ()
    assert R.read("put the mug in the open drawer", kitchen).parts.targets == {"mug": "drawer"}
    assert [s.intent for s in R.read("open the drawer", kitchen).steps] == ["open"]


def test_the_places_a_word_of_sending_leads_to(kitchen):
    assert R.sent_to(R.read("bring the chips to the table", kitchen)) == {"table"}
    assert R.sent_to(R.read("bring me the chips on the table", kitchen)) == frozenset()
    assert R.sent_to(R.read("put the mug into the drawer", kitchen)) == {"drawer"}


def test_each_thing_with_a_place_of_its_own_after_it_goes_there(kitchen):
    request = R.read("the banana goes to me and the orange goes in the bowl", kitchen)
    assert request.parts.targets == {"banana": "user", "orange": "bowl"}
    assert R.read("bring me the banana and the orange", kitchen).parts.targets == {"banana": "user",
                                                                                  "orange": "user"}
