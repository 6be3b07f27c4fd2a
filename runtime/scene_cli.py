"""`inteliplan scene`: write a seeded scene file for `plan --scene`, and render it."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--template", default="hsr")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--objects", type=int, default=4, help="objects from the training set")
    p.add_argument("--distractors", type=int, default=2, help="held-out objects added as distractors")
    p.add_argument("--out", type=Path, required=True, help="the scene JSON to write")
    p.add_argument("--png", type=Path, default=None, help="also render an overview and the head camera here")
    p.add_argument("--mjcf", type=Path, default=None, help="also write the compiled scene as MJCF XML here")


def run(args: argparse.Namespace) -> int:
    from inteliplan.runtime.sim.scene_setup import generate_scene
    from inteliplan.runtime.template import load_template

    template = load_template(args.template)
    scene = generate_scene(template, args.seed, args.objects, args.distractors)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(scene, indent=2) + "\n")
    print(f"scene: {args.out} ({len(scene['objects'])} objects)")
    if args.mjcf:
        from inteliplan.runtime.sim.build import build_spec
        from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene

        robot = load_mujoco_scene(args.out, template, args.seed)
        spec = build_spec(robot.layout, robot.spec, robot.setup.placements)
        spec.compile()
        args.mjcf.write_text(spec.to_xml())
        print(f"mjcf: {args.mjcf}")
    if args.png:
        import cv2
        import numpy as np

        from inteliplan.runtime.sim.mujoco_robot import load_mujoco_scene
        from inteliplan.runtime.sim.vision import capture

        robot = load_mujoco_scene(args.out, template, args.seed)
        head = capture(robot.sim, rgb=True).rgb
        cv2.imwrite(str(args.png), np.concatenate([robot.sim.render_overview(), head], axis=1)[:, :, ::-1])
        print(f"render: {args.png}")
    return 0
