import pytest

from inteliplan.datagen.generate import DatagenConfig, generate
from tests.runtime.llm.conftest import write_tiny_checkpoint


@pytest.fixture(scope="session")
def tiny_base(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiny_base") / "ckpt"
    write_tiny_checkpoint(folder, max_position_embeddings=1024)
    return folder


@pytest.fixture(scope="session")
def small_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("small_data") / "ds"
    generate(DatagenConfig("hsr", out, seed=1, size=16, eval_size=2))
    return out
