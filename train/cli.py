"""Arguments of `inteliplan train` and `inteliplan export`."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from inteliplan.train.config import add_arguments as add_train_arguments
from inteliplan.train.config import from_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_train_arguments(p)
    p.add_argument("--seeds", type=int, nargs="+", default=None, metavar="N",
                   help="train once per seed, one after the other, into OUT-seedN each (for the spread)")
    p.add_argument("--force", action="store_true", help="write into --out even if this toolkit did not write it")


def run(args: argparse.Namespace) -> int:
    from inteliplan.runtime.outputs import prepare_output
    from inteliplan.train.export import ADAPTER_EXTRAS
    from inteliplan.train.recipe import CHECKPOINT, train

    first = from_args(args)
    runs = [first] if args.seeds is None else \
        [dataclasses.replace(first, seed=s, out=f"{first.out}-seed{s}") for s in dict.fromkeys(args.seeds)]
    for cfg in runs:
        # Before any work: a folder of the user's is never written into, and a read-only one fails now.
        prepare_output(cfg.out, "inteliplan-adapter", args.force, own=(CHECKPOINT,), also=ADAPTER_EXTRAS)
    for cfg in runs:
        out = train(cfg)
        if out is None:
            print(f"stopped early; a checkpoint was saved in {cfg.out} (continue with --resume)")
            return 1
        print(f"wrote adapter {out}")
    return 0


def add_export_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("adapter", type=Path, help="an adapter folder written by `inteliplan train`")
    p.add_argument("--base", default=None,
                   help="the base it was trained on (default: smollm2-135m; gemma3-270m, a .gguf or an HF folder)")
    p.add_argument("--gguf", type=Path, help="write a llama.cpp LoRA GGUF here")
    p.add_argument("--merged", type=Path, help="write merged safetensors + HF config into this folder")
    p.add_argument("--force", action="store_true",
                   help="replace a --gguf file, or a --merged folder export did not write")


def run_export(args: argparse.Namespace) -> int:
    from inteliplan.runtime.errors import ConfigError
    from inteliplan.runtime.llm.loading import load_model
    from inteliplan.runtime.outputs import OutputError, check_writable, prepare_output
    from inteliplan.train.export import MERGED_KIND, export_gguf, export_merged

    if not args.gguf and not args.merged:
        raise ConfigError("export: give --gguf FILE and/or --merged DIR")
    if args.gguf:
        args.gguf = args.gguf.expanduser().resolve()
        if args.gguf.is_dir():
            raise OutputError(f"{args.gguf}: is a folder; give a file path for --gguf (such as adapter.gguf)")
        if args.gguf.exists() and not args.force:
            raise OutputError(f"{args.gguf}: exists; choose a new file, or pass --force to replace it")
        check_writable(args.gguf.parent)
    if args.merged:
        args.merged = prepare_output(args.merged, MERGED_KIND, args.force, flag="--merged")
    lm = load_model(args.base)
    if args.gguf:
        print(f"wrote {export_gguf(args.adapter, lm, args.gguf)}")
    if args.merged:
        print(f"wrote {export_merged(args.adapter, lm, args.merged)}")
    return 0
