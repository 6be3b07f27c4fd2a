import contextlib
import json
import shutil

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from inteliplan.runtime.errors import TemplateError
from inteliplan.runtime.template import available_templates, load_template, templates_root
from tests.fuzz import json_paths


def test_shipped_templates_load_with_required_content():
    assert {"hsr", "kitchen"} <= set(available_templates())
    hsr = load_template("hsr")
    assert set(hsr.skills) == {"go", "pick", "place", "open", "close", "search", "turn"}
    assert len(hsr.objects_where(True)) >= 10 and len(hsr.objects_where(False)) >= 20
    assert {"cupboard", "drawer"} <= set(hsr.containers)
    assert hsr.locations["shelf"].height > hsr.locations["dining_table"].height
    kitchen = load_template("kitchen")
    saycan = {"seven_up", "apple", "tea", "multigrain_chips", "kettle_chips", "jalapeno_chips",
              "rice_chips", "coke", "grapefruit_soda", "pepsi", "redbull", "energy_bar",
              "lime_soda", "sponge", "water_bottle"}
    assert saycan <= set(kitchen.objects)
    assert {"close_counter", "far_counter", "table", "trash", "drawer", "user"} <= set(
        kitchen.locations)


def _copy(tmp_path):
    dst = tmp_path / "bad"
    shutil.copytree(templates_root() / "hsr", dst)
    return dst


@pytest.mark.parametrize(
    "file,mutate,key",
    [
        ("skills.json", lambda d: d["skills"].__setitem__("go", ["place"]), "skills.go"),
        ("locations.json", lambda d: d["locations"]["shelf"].__setitem__("kind", "roof"),
         "locations.shelf.kind"),
        ("objects.json", lambda d: d["objects"]["apple"].pop("phrases"), "objects.apple.phrases"),
        ("objects.json", lambda d: d["objects"]["apple"].__setitem__("categories", ["nope"]),
         "objects.apple.categories"),
        ("locations.json", lambda d: d.__setitem__("user", "moon"), "user"),
    ],
)
def test_bad_template_names_file_and_key(tmp_path, file, mutate, key):
    folder = _copy(tmp_path)
    data = json.loads((folder / file).read_text())
    mutate(data)
    (folder / file).write_text(json.dumps(data))
    with pytest.raises(TemplateError) as e:
        load_template(folder)
    assert e.value.file.endswith(file) and e.value.key == key
    assert file in str(e.value) and "expected" in str(e.value)


def test_broken_json_gives_line(tmp_path):
    folder = _copy(tmp_path)
    (folder / "objects.json").write_text('{\n "objects": {,\n}')
    with pytest.raises(TemplateError, match=r"objects.json: line 2: expected valid JSON"):
        load_template(folder)


def test_unknown_template_lists_known():
    with pytest.raises(TemplateError, match="hsr"):
        load_template("no_such_robot")


@pytest.mark.parametrize("file, mutate, key, pattern", [
    ("objects.json", lambda d: d["objects"]["apple"].__setitem__("size", []), "objects.apple.size",
     "1 positive number"),
    ("objects.json", lambda d: d["objects"]["apple"].__setitem__("size", ["big"]), "objects.apple.size", "positive"),
    ("objects.json", lambda d: d["objects"]["mug"].__setitem__("size", [0.04, -0.05]), "objects.mug.size", "positive"),
    ("objects.json", lambda d: d["objects"]["apple"].__setitem__("phrase", ["x"]), "objects.apple.phrase",
     "did you mean 'phrases'"),
    ("locations.json", lambda d: d["locations"]["shelf"].__setitem__("heigth", 1.0), "locations.shelf.heigth",
     "did you mean 'height'"),
    ("skills.json", lambda d: d["skills"].__setitem__("pour", ["object"]), "skills.pour",
     "a skill defined in runtime/skills.py"),
])
def test_bad_sizes_unknown_keys_and_skills_without_a_definition(tmp_path, file, mutate, key, pattern):
    folder = _copy(tmp_path)
    data = json.loads((folder / file).read_text())
    mutate(data)
    (folder / file).write_text(json.dumps(data))
    with pytest.raises(TemplateError, match=pattern) as e:
        load_template(folder)
    assert e.value.key == key


def test_a_template_without_containers_generates_data(tmp_path):
    """Families that need a container are not drawn where there is none (datagen crashed)."""
    from inteliplan.datagen.generate import DatagenConfig, generate

    folder = _copy(tmp_path)
    locs = json.loads((folder / "locations.json").read_text())
    for c in [n for n, loc in locs["locations"].items() if loc["kind"] == "container"]:
        del locs["locations"][c]
    (folder / "locations.json").write_text(json.dumps(locs))
    out = generate(DatagenConfig(str(folder), tmp_path / "ds", size=40, eval_size=2))
    assert len((out / "train.jsonl").read_text().splitlines()) == 40


_VALUES = st.one_of(st.none(), st.booleans(), st.integers(-3, 3), st.floats(-1, 1), st.text(max_size=4),
                    st.lists(st.text(max_size=3), max_size=2),
                    st.dictionaries(st.text(max_size=3), st.integers(), max_size=1))


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(["skills.json", "locations.json", "objects.json"]), st.data())
def test_mutated_templates_load_or_give_a_template_error(tmp_path_factory, file, data):
    """Dropped keys, wrong types, strings for lists, truncation: success or the typed error, never
    another exception."""
    folder = tmp_path_factory.mktemp("fuzz") / "t"
    shutil.copytree(templates_root() / "kitchen", folder)
    raw = json.loads((folder / file).read_text())
    kind = data.draw(st.sampled_from(["drop", "replace", "truncate"]))
    if kind == "truncate":
        text = json.dumps(raw)
        (folder / file).write_text(text[: data.draw(st.integers(0, len(text) - 1))])
    else:
        path = data.draw(st.sampled_from([p for p in json_paths(raw) if p]))
        parent = raw
        for k in path[:-1]:
            parent = parent[k]
        if kind == "drop":
            del parent[path[-1]]
        else:
            parent[path[-1]] = data.draw(_VALUES)
        (folder / file).write_text(json.dumps(raw))
    with contextlib.suppress(TemplateError):
        load_template(folder)
