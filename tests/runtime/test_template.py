import json
import shutil

import pytest

from runtime.errors import TemplateError
from runtime.template import available_templates, load_template, templates_root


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
