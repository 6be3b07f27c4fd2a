import json
import re
import shutil
from collections import Counter

import pytest

from inteliplan.datagen.generate import PARTS, SPLITS, DatagenConfig, generate, manifest_hash
from inteliplan.datagen.phrases import load_phrases
from inteliplan.runtime.contract import PromptInputs, parse_reply
from inteliplan.runtime.errors import ConfigError, TemplateError
from inteliplan.runtime.symbolic_world import Goal, WorldState, evaluate_plan
from inteliplan.runtime.template import load_template, templates_root

PHRASES = load_phrases("en")


def rows(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_same_seed_gives_identical_bytes(tmp_path):
    a, b, c = (generate(DatagenConfig("hsr", tmp_path / n, seed=s)) for n, s in
               (("a", 3), ("b", 3), ("c", 4)))
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files and all((a / f).read_bytes() == (b / f).read_bytes() for f in files)
    assert (a / "train.jsonl").read_bytes() != (c / "train.jsonl").read_bytes()
    assert manifest_hash(a) == manifest_hash(b)


def test_layout_and_sizes(dataset):
    assert len(rows(dataset / "train.jsonl")) == DatagenConfig.size
    for split in SPLITS:
        for part in PARTS:
            recs = rows(dataset / "eval" / split / f"{part}.jsonl")
            assert len(recs) == 40, (split, part)
            assert all(r["meta"]["part"] == part for r in recs)
    manifest = json.loads((dataset / "manifest.json").read_text())
    assert manifest["template_sha256"] == load_template(manifest["template"]).sha256
    assert "train.jsonl" in manifest["files"]
    assert "## Train: by family" in (dataset / "dataset_card.md").read_text()


def test_chat_messages_format(dataset):
    for r in rows(dataset / "train.jsonl"):
        assert [m["role"] for m in r["messages"]] == ["system", "user", "assistant"]
        meta = r["meta"]
        assert {"family", "category", "round", "objects", "expected", "goal"} <= set(meta)
        assert r["messages"][-1]["content"] == meta["expected"]


def test_expected_plans_reach_their_goal(dataset):
    """The expected plans are scored the way evaluation will score a model's plan."""
    for path in [dataset / "train.jsonl", *dataset.glob("eval/*/*.jsonl")]:
        for r in rows(path):
            m = r["meta"]
            if m["reply_kind"] != "plan":
                continue
            t = load_template(m["template"])
            outcome = evaluate_plan(t, WorldState.from_dict(m["start"]),
                                    parse_reply(m["expected"]), Goal.from_dict(m["goal"]))
            assert outcome.ok, (m["family"], outcome.reason)


def test_coverage_of_families_categories_and_rounds(dataset):
    meta = [r["meta"] for r in rows(dataset / "train.jsonl")]
    cats = Counter(m["category"] for m in meta)
    assert all(cats[c] > 0 for c in ("vision", "feasibility", "ambiguous_reference",
                                     "ambiguous_task", "execution", None))
    assert {1, 2, 3} <= {m["round"] for m in meta}
    families = {m["family"] for m in meta}
    assert {"fetch", "pick", "go", "put_away", "put_in", "multi_fetch", "fetch_held"} <= families
    recovery = {m["category"] for m in rows(dataset / "eval/unseen_cmd-unseen_obj/recovery.jsonl")
                for m in [m["meta"]]}
    assert recovery == {"vision", "feasibility", "ambiguous_reference", "ambiguous_task",
                        "execution"}


def test_phrase_inventories_at_least_the_papers():
    requests = PHRASES.requests["fetch"]
    assert len(requests["seen"]) >= 4 and len(requests["unseen"]) >= 23
    guidance = PHRASES.guidance.values()
    assert sum(len(g["seen"]) for g in guidance) >= 9
    assert sum(len(g["unseen"]) for g in guidance) >= 18
    seen = {p for fam in PHRASES.requests.values() for p in fam["seen"]}
    unseen = {p for fam in PHRASES.requests.values() for p in fam["unseen"]}
    assert not seen & unseen


def _pattern(template_text: str, slot_values: list[str]) -> re.Pattern:
    alt = "|".join(re.escape(v) for v in sorted(slot_values, key=len, reverse=True))
    parts = re.split(r"\{[a-z]\}", template_text)
    return re.compile("^" + f"(?:{alt})".join(re.escape(p) for p in parts) + "$")


def test_unseen_objects_and_phrasings_never_reach_train(dataset):
    t = load_template(rows(dataset / "train.jsonl")[0]["meta"]["template"])
    train = rows(dataset / "train.jsonl")
    text = "\n".join(m["content"] for r in train for m in r["messages"]).lower()
    seen_words = {p for o in t.objects_where(True) for p in t.objects[o].phrases}
    for o in t.objects_where(False):
        assert not re.search(rf"\b{re.escape(o)}\b", text), o
        for p in t.objects[o].phrases:
            if p not in seen_words:
                assert not re.search(rf"\b{re.escape(p.lower())}\b", text), p
    # Phrasings: no train user line matches an unseen request or guidance pattern.
    values = [*(f"{a} {p}" for o in t.objects.values() for p in o.phrases for a in ("the", "a", "an")),
              *(p for c in t.categories.values() for p in c.phrases),
              *(p for loc in t.locations.values() for p in loc.phrases), *t.directions,
              "left", "right", "middle"]
    unseen = [p for fam in (*PHRASES.requests.values(), *PHRASES.guidance.values(), PHRASES.multi)
              for p in (fam["unseen"] if isinstance(fam, dict) else ())]
    patterns = [_pattern(p, values) for p in unseen]
    users = [PromptInputs.from_dict(r["meta"]["inputs"]).user for r in train]
    for user in users:
        assert not any(p.match(user) for p in patterns), user
    assert all("/unseen/" not in pid for r in train for pid in r["meta"]["phrase_ids"])


def test_unseen_splits_use_unseen_material(dataset):
    t = load_template(rows(dataset / "train.jsonl")[0]["meta"]["template"])
    unseen = set(t.objects_where(False))
    for r in rows(dataset / "eval/unseen_cmd-unseen_obj/planning.jsonl"):
        assert set(r["meta"]["objects"]) & unseen or r["meta"]["family"] in (
            "go", "give_held", "put_held", "fetch_category")
        assert all("/unseen/" in pid for pid in r["meta"]["phrase_ids"])


def test_bad_arguments_fail_cleanly_without_partial_output(tmp_path):
    with pytest.raises(ConfigError, match="unknown template"):
        DatagenConfig("spaceship", tmp_path / "x")
    with pytest.raises(ConfigError):
        DatagenConfig("hsr", tmp_path / "x", size=0)
    broken = tmp_path / "tpl"
    shutil.copytree(templates_root() / "hsr", broken)
    (broken / "skills.json").write_text("{}")
    with pytest.raises(TemplateError, match="skills.json: robot: expected"):
        generate(DatagenConfig(str(broken), tmp_path / "out"))
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["tpl"]


def test_cli_datagen(tmp_path, capsys):
    from inteliplan.cli import main
    assert main(["datagen", "--template", "kitchen", "--out", str(tmp_path / "k"),
                 "--size", "40", "--eval-size", "5"]) == 0
    assert len(rows(tmp_path / "k" / "train.jsonl")) == 40
    assert main(["datagen", "--template", "nope", "--out", str(tmp_path / "n")]) == 2
    assert "unknown template" in capsys.readouterr().err


def _ctx(seed: int):
    import random

    from inteliplan.datagen.families.common import Ctx

    t = load_template("hsr")
    seen = t.objects_where(True)
    return Ctx(t, random.Random(seed), seen, "seen", seen)


def test_place_guidance_comes_with_its_minimal_pair():
    """"It's in the cupboard" (open it) and "check the table" (go and search) after the same
    request: the kind of place named decides the plan, so both kinds follow one request. Turning
    and searching by itself pair up the same way."""
    from inteliplan.datagen.families.failures import vision_failure

    ctx = _ctx(5)
    pairs = set()
    for _ in range(30):
        first, a, b = vision_failure(ctx)
        assert a.inputs.history[0].user == b.inputs.history[0].user == first.inputs.user
        pair = frozenset({a.family, b.family})
        assert pair in ({"vision_in_container", "vision_at_location"},
                        {"vision_turn", "vision_search_self"})
        if "vision_in_container" in pair:
            opened = a if a.family == "vision_in_container" else b
            assert "open" in [x.skill for x in opened.reply.actions]
        pairs.add(pair)
    assert len(pairs) == 2


def test_pick_comes_with_its_fetch_twin():
    """The same scene asked as a pick and as a fetch: only the request differs, and the plans
    differ in what follows the pick."""
    from inteliplan.datagen.families.planning import pick

    ctx = _ctx(3)
    for _ in range(10):
        p, f = pick(ctx)
        assert (p.family, f.family) == ("pick", "fetch")
        assert p.start == f.start and p.inputs.vision == f.inputs.vision
        assert p.reply.actions[-1].skill == "pick"
        assert p.reply.actions == f.reply.actions[: len(p.reply.actions)]
        assert f.reply.actions[-1].args[-1] == ctx.template.user


def test_side_choices_cover_every_side_in_one_phrasing():
    from inteliplan.datagen.families.choices import ambiguous_reference

    ctx = _ctx(4)
    for _ in range(10):
        rounds = ambiguous_reference(ctx)
        questions = [r for r in rounds if r.family == "ambiguous_reference"]
        sides = [r for r in rounds if r.family == "reference_choose_side"]
        assert len(questions) == 2 and all(r.reply.render().endswith("?") for r in questions)
        picked = {r.reply.actions[-1].args[0] for r in sides}
        n = len(next(s for s in sides[0].inputs.vision if s.instances).instances)
        assert len(sides) == len(picked) == n  # one plan per instance
        assert len({r.phrase_ids for r in sides}) == 1  # the same phrasing, another side word


def test_a_negation_sample_sees_what_the_runtime_would(dataset):
    """A request that rules something out: the training prompt's vision line is the one the
    runtime's episode writes for the same text and scene (mentions, then what is ruled out
    leaves the candidates), and the ruled-out object is never the one fetched."""
    from inteliplan.runtime.grounding import extract_mentions, ruled_out, without_ruled_out
    from inteliplan.runtime.symbolic_world import observe

    negations = [r for r in rows(dataset / "train.jsonl") if r["meta"]["family"] == "negation"]
    assert len(negations) >= 10
    for r in negations:
        t = load_template(r["meta"]["template"])
        inputs = PromptInputs.from_dict(r["meta"]["inputs"])
        start = WorldState.from_dict(r["meta"]["start"])
        excluded = ruled_out(inputs.user, t)
        assert excluded, inputs.user
        vision, _ = without_ruled_out(*observe(t, start, tuple(extract_mentions(inputs.user, t))), excluded)
        # (the start state's dict does not keep the scene's order of objects)
        assert [(s.name, sorted(map(repr, s.instances))) for s in vision] == \
            [(s.name, sorted(map(repr, s.instances))) for s in inputs.vision]
        reply = parse_reply(r["meta"]["expected"])
        assert not excluded & {arg for a in getattr(reply, "actions", ()) for arg in a.args}


@pytest.mark.parametrize(("text", "match"), [
    ('{"weights": {"fetch": 4, "fecth": 2}}', r"datagen.json: weights.fecth: expected a family of datagen \(fetch\?\)"),
    ('{"weights": {"fetch": -1}}', "weights.fetch: expected a whole number"),
    ('{"weights": {"fetch": 0}}', "at least one family above 0"),
    ('{"weigths": {"fetch": 1}}', "expected one key, weights"),
    ('{"weights": {"fetch": 1, "fetch": 2}}', "line 1"),
    ('{"weights": ', "valid JSON"),
])
def test_a_templates_family_shares_are_data_checked_on_load(tmp_path, text, match):
    """A template's datagen.json sets each family's share of train.jsonl; a bad one is one line
    naming the file and the key, before anything is written."""
    folder = tmp_path / "tpl"
    shutil.copytree(templates_root() / "kitchen", folder)
    (folder / "datagen.json").write_text(text)
    with pytest.raises(TemplateError, match=match):
        generate(DatagenConfig(str(folder), tmp_path / "out", size=20, eval_size=2))
    assert not (tmp_path / "out").exists()


def test_a_template_without_datagen_json_takes_the_default_shares(tmp_path):
    from inteliplan.datagen.generate import family_weights
    folder = tmp_path / "tpl"
    shutil.copytree(templates_root() / "kitchen", folder)
    assert family_weights(load_template(folder))["pick"] == 90  # the kitchen's own
    (folder / "datagen.json").unlink()
    assert family_weights(load_template(folder)) == family_weights(load_template("hsr"))


def test_held_out_words_only_in_their_split(dataset):
    """The manifest's held-out words: none in train.jsonl, one at least in every unseen_words
    query, and each a whole alias or kind phrase of the template that training keeps one of."""
    from inteliplan.datagen.generate import says_any

    manifest = json.loads((dataset / "manifest.json").read_text())
    held, t = manifest["unseen_words"], load_template(manifest["template"])
    words = tuple(p for key in ("aliases", "kind_phrases") for v in held[key].values() for p in v)
    assert words and held["share"] == DatagenConfig.unseen_share
    for name, aliases in held["aliases"].items():
        assert set(aliases) <= set(t.objects[name].aliases) and t.objects[name].seen
    for name, kind_phrases in held["kind_phrases"].items():
        assert set(kind_phrases) < set(t.kinds()[name].phrases)
    said = [PromptInputs.from_dict(r["meta"]["inputs"]) for r in rows(dataset / "train.jsonl")]
    assert not [i.user for i in said if says_any(i, words)]
    for part in PARTS:
        recs = rows(dataset / "eval/unseen_words" / f"{part}.jsonl")
        assert recs and all(says_any(PromptInputs.from_dict(r["meta"]["inputs"]), words) for r in recs)


def test_no_words_held_out_at_share_zero(tmp_path):
    out = generate(DatagenConfig("hsr", tmp_path / "d", size=40, eval_size=4, unseen_share=0.0))
    held = json.loads((out / "manifest.json").read_text())["unseen_words"]
    assert held["aliases"] == {} and held["kind_phrases"] == {}
    assert not (out / "eval/unseen_words/planning.jsonl").read_text()
