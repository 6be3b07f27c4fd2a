"""A damaged adapter folder is a one-line ModelLoadError, checked before its weights are read."""

import json
import shutil

import pytest
from hypothesis import HealthCheck, given, settings

from inteliplan.runtime.errors import ModelLoadError
from inteliplan.runtime.llm.adapter import default_adapter_dir, read_adapter
from tests.fuzz import mutate, mutations


@pytest.fixture(scope="module")
def lm():
    from inteliplan.runtime.llm.loading import load_model

    return load_model(None)


@pytest.fixture
def folder(tmp_path):
    return shutil.copytree(default_adapter_dir(), tmp_path / "adapter")


def test_the_shipped_adapter_reads(lm, folder):
    assert read_adapter(folder, lm).rank > 0


@pytest.mark.parametrize("damage,pattern", [
    (lambda f: (f / "manifest.json").write_text("[1, 2]"), r"manifest.json: expected a JSON object, not list"),
    (lambda f: (f / "manifest.json").write_text("{oops"), r"manifest.json: line 1: expected valid JSON"),
    (lambda f: (f / "adapter_config.json").unlink(), r"adapter_config.json: expected the adapter's LoRA config"),
    (lambda f: (f / "adapter_config.json").write_text(json.dumps({"r": "16"})), r"a positive integer 'r'"),
    (lambda f: (f / "adapter_model.safetensors").write_bytes(
        (f / "adapter_model.safetensors").read_bytes()[:1000]), r"sha256 differs from the manifest's"),
    (lambda f: (f / "adapter_model.safetensors").write_bytes(b"\x00" * 64), r"sha256 differs"),
])
def test_damaged_adapters_are_one_line_errors(lm, folder, damage, pattern):
    damage(folder)
    with pytest.raises(ModelLoadError, match=pattern) as e:
        read_adapter(folder, lm)
    assert "\n" not in str(e.value)


def _manifest(folder) -> dict:
    return json.loads((folder / "manifest.json").read_text())


def _set(folder, raw) -> None:
    (folder / "manifest.json").write_text(raw if isinstance(raw, str) else json.dumps(raw, indent=1))


@pytest.mark.parametrize("change,pattern", [
    (lambda m: {**m, "tokeniser": m["tokenizer"]},
     r"manifest.json: tokeniser: expected one of the keys .*did you mean 'tokenizer'"),
    (lambda m: {k: v for k, v in m.items() if k != "files"}, r"files: expected this key"),
    (lambda m: {**m, "format_version": 2}, r"format_version: expected 1, the version this toolkit reads"),
    (lambda m: {**m, "base": {**m["base"], "sha": "x"}}, r"base.sha: expected one of the keys .*did you mean 'sha256'"),
    (lambda m: {**m, "base": {k: v for k, v in m["base"].items() if k != "sha256"}}, r"base.sha256: expected this key"),
    (lambda m: {**m, "tokenizer": {**m["tokenizer"], "vocab_size": "49152"}}, r"tokenizer.vocab_size: expected a int"),
    (lambda m: json.dumps(m, indent=1).replace('"kind"', '"format_version": 1,\n "kind"', 1),
     r"manifest.json: line \d+: expected the key 'format_version' once per object"),
])
def test_a_manifest_outside_its_schema_is_named(lm, folder, change, pattern):
    _set(folder, change(_manifest(folder)))
    with pytest.raises(ModelLoadError, match=pattern) as e:
        read_adapter(folder, lm)
    assert "\n" not in str(e.value)


@pytest.fixture(scope="module")
def fuzz_folder(tmp_path_factory):
    return shutil.copytree(default_adapter_dir(), tmp_path_factory.mktemp("fuzz") / "adapter")


MANIFEST_PATHS = ("kind", "format_version", "base", "tokenizer", "files", "datasets", "sha256", "eos_ids",
                  "vocab_size", "adapter_model.safetensors", "drafts.json", 0)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutation=mutations(MANIFEST_PATHS))
def test_fuzzed_manifests_load_or_give_the_typed_error(lm, fuzz_folder, mutation):
    good = json.loads((default_adapter_dir() / "manifest.json").read_text())
    (fuzz_folder / "manifest.json").write_text(mutate(good, *mutation), encoding="utf-8", errors="surrogateescape")
    try:
        read_adapter(fuzz_folder, lm)
    except ModelLoadError as e:
        assert "\n" not in str(e)
