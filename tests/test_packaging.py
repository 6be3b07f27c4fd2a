"""What a plain `pip install -e .` would pull: never a CUDA torch, never lerobot's pins."""

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _names(requirements: list[str]) -> set[str]:
    return {re.split(r"[<>=!~\[; ]", r, maxsplit=1)[0].lower() for r in requirements}


def test_pyproject_names_neither_torch_nor_lerobot():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for requirements in [project["dependencies"], *project["optional-dependencies"].values()]:
        assert not _names(requirements) & {"torch", "torchvision", "lerobot"}, requirements


def test_setup_installs_the_cpu_torch_first_and_lerobot_without_its_dependencies():
    pins = dict(line.split("==") for line in (ROOT / "constraints.txt").read_text().splitlines()
                if "==" in line and not line.startswith("#"))
    assert pins["torch"] == "2.13.0" and pins["lerobot"] == "0.4.4" and pins["torchvision"] == "0.28.0"
    setup = (ROOT / "scripts" / "setup.sh").read_text()
    installs = [line for line in setup.splitlines() if line.startswith('"${pip[@]}"')]
    assert installs[0].split()[1] == "torch"  # before anything that depends on it
    assert any("--no-deps" in line and "lerobot" in line for line in installs)
