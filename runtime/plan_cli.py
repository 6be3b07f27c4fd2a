"""`inteliplan plan "bring me an orange"`: the planner loop with the person in the loop."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

SHIPPED = object()  # a flag left out: the planner's own default


def _seconds(text: str) -> float | None:
    if text.lower() in ("off", "none"):
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds (a number >= 0) or 'off', not {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected seconds (a number >= 0) or 'off', not {text!r}")
    return value


def add_weights_flag(p: argparse.ArgumentParser) -> None:
    """--weights, --search-seconds and --reply-seconds for plan and eval (the choices are runtime.planner.WEIGHTS,
    which imports torch)."""
    p.add_argument("--weights", choices=("auto", "int4", "fp32"), default="auto",
                   help="int4: packed 4-bit projections (fast on CPU); fp32: dense, adapter merged; "
                        "auto (default): int4 where the base is 4-bit already (SmolLM2), else fp32")
    p.add_argument("--search-seconds", type=_seconds, default=SHIPPED, metavar="S|off",
                   help="stop the search for a likelier reply this long into a query (default: 1); "
                        "'off': no time limit, so the replies depend only on the inputs")
    p.add_argument("--reply-seconds", type=_seconds, default=SHIPPED, metavar="S|off",
                   help="give up on a reply not finished this long into a query, and say so "
                        "(default: 10); 'off': no limit")
    p.add_argument("--guess", choices=("off", "minilm"), default=SHIPPED,
                   help="a request that names nothing the template's words hold: minilm (the default) reads "
                        "it as the kind or object a sentence encoder finds closest, where it is sure; "
                        "off: the lists alone")


def add_ambiguity_flag(p: argparse.ArgumentParser) -> None:
    from inteliplan.runtime.template import AMBIGUITY

    p.add_argument("--ambiguity", choices=AMBIGUITY, default=None,
                   help="where a request fits several things in view: ask which one (the paper), or "
                        "choose one and say which (default: the template's policy.json, else ask)")


def planner_options(args: argparse.Namespace) -> dict:
    """The PlannerConfig fields the flags set beyond --weights (none where left out)."""
    keys = ("search_seconds", "reply_seconds", "guess")
    return {k: getattr(args, k) for k in keys if getattr(args, k) is not SHIPPED}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("request", help='what the person asks, e.g. "bring me an orange"')
    p.add_argument("--template", default="hsr")
    p.add_argument("--scene", type=Path, default=None,
                   help="a scene file (default: the template's scenes/default.json)")
    p.add_argument("--base", default=None,
                   help="a .gguf file, an HF folder, or a name: smollm2-135m (the default), gemma3-270m")
    p.add_argument("--adapter", default="default", help="adapter folder, 'default' or 'none'")
    p.add_argument("--guidance", action="append", default=[], help="scripted replies of the person")
    add_ambiguity_flag(p)
    p.add_argument("--rounds", type=int, default=3, help="round limit")
    p.add_argument("--timeout", type=float, default=300.0, help="seconds")
    add_weights_flag(p)
    p.add_argument("--unconstrained", action="store_true", help="switch constrained decoding off")
    p.add_argument("--fault", action="append", default=[], metavar="SKILL=REASON",
                   help="inject an execution failure the first time SKILL runs")
    p.add_argument("--json", type=Path, default=None, help="write the full trace here (a new file, or --force)")
    p.add_argument("--world", choices=("mujoco", "symbolic"), default="mujoco",
                   help="mujoco: the simulated HSR (camera vision, placo reach, physics skills); "
                        "symbolic: the skills' preconditions and effects only")
    p.add_argument("--seed", type=int, default=None,
                   help="without --scene: a scene generated from this seed (see `inteliplan scene`); "
                        "with it: the seed for object placement and random faults")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="save PNG frames of the episode (MuJoCo world) and an mp4 when OpenCV can write one")
    p.add_argument("--viewer", action="store_true", help="open MuJoCo's viewer (needs a display)")
    p.add_argument("--lerobot", type=Path, default=None, metavar="DIR",
                   help="add each executed plan as a LeRobotDataset episode here (MuJoCo world; "
                        "a folder this toolkit did not write is refused); see `inteliplan episodes DIR`")
    p.add_argument("--force", action="store_true",
                   help="replace an existing --json file, or a --record / --lerobot folder this toolkit did not write")


def run(args: argparse.Namespace) -> int:
    from inteliplan.runtime.symbolic_robot import load_robot
    from inteliplan.runtime.template import load_template

    _check_outputs(args)  # before the episode: a bad path must not lose its trace or its frames
    template = load_template(args.template)
    scene = args.scene or template.folder / "scenes" / "default.json"
    if args.scene is None and args.seed is not None:
        scene = _generated_scene(template, args.seed)
    robot = load_robot(args.world, scene, template, args.seed or 0, record=args.record, viewer=args.viewer)
    for f in args.fault:
        skill, _, reason = f.partition("=")
        robot.faults[skill] = reason or "the action failed"
    recorder = _recorder(args, robot, scene)  # before the model loads: a bad folder fails at once
    try:
        episode = _run(args, template, robot, scene, recorder)
    finally:  # Ctrl-C or an error included: an unfinalised dataset cannot be reopened
        if recorder is not None:
            recorder.close()
            print(f"lerobot: {recorder.episodes} episode(s) in {recorder.root}")
    for r in episode.rounds:
        t = r.timings
        print(f"[round {r.index} timings] vision {t['vision_s'] * 1000:.1f} ms, "
              f"feasibility {t['feasibility_s'] * 1000:.1f} ms, planner {t['planner_s']:.2f} s"
              + (f", execution {t['execution_s']:.2f} s" if "execution_s" in t else ""))
    print(f"final status: {episode.status}")
    if args.json:
        from inteliplan.runtime.outputs import write_atomic

        write_atomic(args.json, json.dumps(episode.to_dict(), indent=2))
    for line in robot.finish():
        print(line)
    return 0 if episode.status == "success" else 1  # "done" and "partial: ..." too


def _check_outputs(args: argparse.Namespace) -> None:
    """Every output the run writes, checked before it starts: what it would replace, and that it
    can write there. Recording needs the MuJoCo world's camera."""
    from inteliplan.runtime.errors import ConfigError
    from inteliplan.runtime.outputs import prepare_output, prepare_output_file

    if args.json:
        args.json = prepare_output_file(args.json, args.force, "--json")
    for flag, path in (("--record", args.record), ("--lerobot", args.lerobot)):
        if path is not None and args.world != "mujoco":
            raise ConfigError(f"{flag} records the MuJoCo world's camera: use --world mujoco (the default)")
    if args.record:
        from inteliplan.runtime.sim.video import KIND

        args.record = prepare_output(args.record, KIND, args.force, flag="--record")


def _run(args, template, robot, scene, recorder):
    from inteliplan.runtime.episode import run_episode
    from inteliplan.runtime.persons import ScriptedPerson, TerminalPerson
    from inteliplan.runtime.planner import Planner, PlannerConfig

    adapter = None if args.adapter == "none" else args.adapter
    cfg = PlannerConfig(constrained=not args.unconstrained, weights=args.weights, **planner_options(args))
    planner = Planner.load(template, args.base, adapter, cfg)
    scripted = args.guidance or not sys.stdin.isatty()  # no TTY: never wait on input()
    person = ScriptedPerson(list(args.guidance)) if scripted else TerminalPerson()
    print(f"scene: {scene}")
    return run_episode(planner, robot, args.request, person, args.rounds, args.timeout, recorder=recorder,
                       guesser=planner.guesser,
                       ambiguity=args.ambiguity)


def _recorder(args, robot, scene):
    if args.lerobot is None:
        return None
    from inteliplan.runtime.sim.dataset import LeRobotRecorder

    return LeRobotRecorder(args.lerobot, robot.spec, context={"scene_file": str(scene)}, force=args.force)


def _generated_scene(template, seed: int) -> Path:
    import tempfile

    from inteliplan.runtime.sim.scene_setup import generate_scene

    path = Path(tempfile.mkdtemp(prefix="inteliplan-scene-")) / f"{template.name}_seed{seed}.json"
    path.write_text(json.dumps(generate_scene(template, seed), indent=2) + "\n")
    return path
