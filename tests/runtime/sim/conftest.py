import json

import pytest

from inteliplan.runtime.template import load_template

HSR = load_template("hsr")
KITCHEN = load_template("kitchen")


@pytest.fixture
def scene_file(tmp_path):
    """Write a scene file and return its path: scene_file({...})."""

    def write(scene: dict, name: str = "scene.json"):
        path = tmp_path / name
        path.write_text(json.dumps(scene))
        return path

    return write


def hsr_robot(scene_file, objects, **robot):
    from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene

    scene = {"robot": {"at": "home", "holding": None} | robot.pop("start", {}), "objects": objects, **robot}
    return load_mujoco_scene(scene_file(scene), HSR)
