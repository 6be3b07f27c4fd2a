"""A damaged adapter folder is a one-line ModelLoadError, checked before its weights are read."""

import json
import shutil

import pytest

from runtime.errors import ModelLoadError
from runtime.llm.adapter import default_adapter_dir, read_adapter


@pytest.fixture(scope="module")
def lm():
    from runtime.llm.loading import load_model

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
