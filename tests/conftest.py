import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; read when mujoco is first imported

import pytest  # noqa: E402

from inteliplan.runtime.torchvision_ops import ensure_torchvision_ops  # noqa: E402

ensure_torchvision_ops()  # transformers imports torchvision where it is installed (setup installs it)

from inteliplan.datagen.generate import DatagenConfig, generate  # noqa: E402

# SmolLM2's ChatML template, as the GGUF carries it; the LLM tests read the real one.
CHATML = (
    "{% for message in messages %}{% if loop.first and messages[0]['role'] != 'system' %}"
    "{{ '<|im_start|>system\nYou are a helpful AI assistant named SmolLM, trained by Hugging Face"
    "<|im_end|>\n' }}{% endif %}{{'<|im_start|>' + message['role'] + '\n' + message['content']"
    " + '<|im_end|>' + '\n'}}{% endfor %}{% if add_generation_prompt %}"
    "{{ '<|im_start|>assistant\n' }}{% endif %}"
)


@pytest.fixture(scope="session")
def chatml() -> str:
    return CHATML


@pytest.fixture(scope="session", params=["hsr", "kitchen"])
def dataset(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"data_{request.param}") / "ds"
    generate(DatagenConfig(request.param, out, seed=0))
    return out


def _mount_tmpfs(target, options: str) -> bool:
    import subprocess

    return subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(target)],
                          capture_output=True).returncode == 0


@pytest.fixture
def read_only_dir(tmp_path):
    """A folder nobody can write into, root included (CI runs as root, for whom mode bits do not
    count): a read-only tmpfs mount, or, where mounting is not allowed, a path under /proc, where
    nothing can be created."""
    import subprocess
    from pathlib import Path

    target = tmp_path / "read-only"
    target.mkdir()
    if _mount_tmpfs(target, "ro,size=64k"):
        yield target
        subprocess.run(["umount", str(target)], check=False)
    else:
        yield Path("/proc/self/inteliplan-read-only")
