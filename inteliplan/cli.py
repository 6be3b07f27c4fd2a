"""The `inteliplan` command: one subcommand per job.

Each job's module is imported only when its subcommand runs, so `inteliplan plan` on the robot
loads the runtime alone and never the data generator or the trainer.
"""

from __future__ import annotations

import _thread
import argparse
import errno
import importlib
import os
import signal
import sys

from inteliplan.runtime.threads import quiet_openmp

quiet_openmp()  # before any job imports torch: see runtime/threads.py

from inteliplan.runtime.errors import InteLiPlanError  # noqa: E402

# subcommand -> (module with `add_arguments(parser)` and `run(args)`, one-line help)
JOBS = {
    "plan": ("inteliplan.runtime.plan_cli", "plan and execute a request, asking the person when blocked"),
    "episodes": ("inteliplan.runtime.episodes_cli", "summarise a recorded LeRobot dataset and write its contact sheet"),
    "scene": ("inteliplan.runtime.scene_cli", "write a seeded MuJoCo scene file (objects, distractors, hidden, twins)"),
    "datagen": ("inteliplan.datagen.cli", "generate the fine-tuning set and the evaluation splits"),
    "train": ("inteliplan.train.cli", "LoRA fine-tune the base model on datagen's train.jsonl"),
    "export": ("inteliplan.train.export_cli", "export an adapter as a llama.cpp GGUF or merged safetensors"),
    "eval": ("inteliplan.evaluation.cli", "score planners on the evaluation splits (the paper's tables)"),
    "chat": ("inteliplan.runtime.chat_cli", "talk to the base model, for debugging"),
}


WRITE_FAILURES = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """Only the job named in `argv` gets its flags, and so only its module is imported (all of
    them without `argv`)."""
    parser = argparse.ArgumentParser(prog="inteliplan", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="job", required=True, metavar="JOB")
    chosen = next((a for a in argv if not a.startswith("-")), None) if argv is not None else None
    for name, (module, help_text) in JOBS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        if argv is None or name == chosen:
            importlib.import_module(module).add_arguments(p)
    return parser


def _interrupt_again(unraisable) -> None:
    """A Ctrl-C that lands in a callback the interpreter runs for itself (a weakref's, while a
    module is imported) is "ignored", with a traceback, and the job goes on: it is the person's
    Ctrl-C all the same, so it stops the job as any other (once the job is over, SIGINT is
    ignored and so is this)."""
    if issubclass(unraisable.exc_type, KeyboardInterrupt):
        _thread.interrupt_main()
        return
    sys.__unraisablehook__(unraisable)


def main(argv: list[str] | None = None) -> int:
    if argv is None:  # the program itself, not a caller in the same process
        sys.unraisablehook = _interrupt_again
        try:
            return _main(sys.argv[1:])
        finally:  # the job is over: a Ctrl-C while the interpreter shuts down is no crash
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    return _main(argv)


def _main(argv: list[str]) -> int:
    try:  # a Ctrl-C while the job's module is imported is an interruption too, not a traceback
        args = build_parser(argv).parse_args(argv)
    except KeyboardInterrupt:
        print("inteliplan: interrupted", file=sys.stderr)
        return 130
    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except InteLiPlanError as e:
        print(f"inteliplan {args.job}: error: {e}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:
        if e.name != "torch":
            raise
        # pyproject does not name torch, so that a plain install never pulls a CUDA build
        print(f"inteliplan {args.job}: error: torch is not installed; install a CPU build of torch 2.x "
              "(scripts/setup.sh installs torch==2.13.0+cpu from requirements/runtime.txt)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"inteliplan {args.job}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`inteliplan episodes DIR | head`): stop quietly
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - the interpreter's final flush goes here, not to the pipe
        return 141
    except OSError as e:
        if e.errno not in WRITE_FAILURES:
            raise
        # A full disk or a folder gone read-only mid-run: the outputs are written beside and
        # swapped in, so what was there before is still whole; say so in one line.
        where = f" ({e.filename})" if e.filename else ""
        print(f"inteliplan {args.job}: error: could not write{where}: {e.strerror}; "
              "earlier outputs are kept as they were", file=sys.stderr)
        return 2
