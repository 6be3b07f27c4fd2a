"""The dataset loader: a sample the contract would never write is a one-line DataError naming the
file, the line and what was expected; fuzzed files never raise anything else."""

import json

import pytest
from hypothesis import HealthCheck, given, settings

from inteliplan.runtime.errors import DataError
from inteliplan.train import data as D
from tests.fuzz import mutate, mutations


@pytest.fixture(scope="module")
def good_row(small_data) -> dict:
    return json.loads((small_data / "train.jsonl").read_text().splitlines()[0])


def _with(row: dict, k: int, content: str) -> dict:
    msgs = [dict(m) for m in row["messages"]]
    msgs[k]["content"] = content
    return {**row, "messages": msgs}


def _file(tmp_path, *lines: str):
    p = tmp_path / "d.jsonl"
    p.write_text("".join(line + "\n" for line in lines), encoding="utf-8", errors="surrogateescape")
    return p


def test_datagen_output_loads(small_data):
    assert len(D.read_jsonl(small_data / "train.jsonl")) > 0


@pytest.mark.parametrize("change,pattern", [
    (lambda r: _with(r, 1, "hello there"), r"d.jsonl:2: expected messages\[1\] \(user\): 5 lines, one per field"),
    (lambda r: _with(r, 1, r["messages"][1]["content"].replace("<vision>", "<vision >")),
     r"line 3 of the user turn to start with '<vision>: '"),
    (lambda r: _with(r, 2, "<robot>: fly(moon)"),
     r"d.jsonl:2: expected messages\[2\] \(assistant\): only the skills the system message lists .*not fly\(moon\)"),
    (lambda r: _with(r, 2, "<robot>: place(apple)"), r"not place\(apple\)"),
    (lambda r: _with(r, 2, "go to the shelf"), r"a reply in the action grammar \('<robot>: ' at 0\)"),
    (lambda r: {**r, "mesages": r["messages"]}, r"not 'mesages'; did you mean 'messages'\?"),
    (lambda r: {**r, "messages": [{**r["messages"][0], "name": "x"}, *r["messages"][1:]]},
     r"messages\[0\]: an object with a role"),
])
def test_samples_outside_the_contract_are_named(tmp_path, good_row, change, pattern):
    path = _file(tmp_path, json.dumps(good_row), json.dumps(change(good_row)))
    with pytest.raises(DataError, match=pattern) as e:
        D.read_jsonl(path)
    assert "\n" not in str(e.value)


def test_a_key_given_twice_is_an_error(tmp_path, good_row):
    line = json.dumps(good_row).replace('{"messages"', '{"meta": {}, "messages"', 1)
    with pytest.raises(DataError, match=r"d.jsonl:1: expected the key 'meta' once per object"):
        D.read_jsonl(_file(tmp_path, line))


def test_an_unreadable_file_is_named(tmp_path):
    (tmp_path / "bin.jsonl").write_bytes(b"\xff\xfe\x00garbage\n")
    with pytest.raises(DataError, match="bin.jsonl:0: expected UTF-8 text"):
        D.read_jsonl(tmp_path / "bin.jsonl")


ROW_PATHS = ("messages", "meta", "role", "content", 0, 1, 2)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutation=mutations(ROW_PATHS))
def test_fuzzed_datasets_load_or_give_the_typed_error(tmp_path, good_row, mutation):
    text = mutate(good_row, *mutation).replace("\n", " ")
    try:
        D.read_jsonl(_file(tmp_path, json.dumps(good_row), text))
    except DataError as e:
        assert "\n" not in str(e)
