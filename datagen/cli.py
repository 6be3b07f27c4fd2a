"""Arguments of `inteliplan datagen`."""

from __future__ import annotations

import argparse
from pathlib import Path

from datagen.generate import DatagenConfig, generate


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--template", default="hsr", help="robot_templates/<name> or a folder")
    p.add_argument("--out", type=Path, required=True, help="output folder (replaced atomically)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--size", type=int, default=400, help="train.jsonl samples")
    p.add_argument("--eval-size", type=int, default=40, help="samples per evaluation part")


def run(args: argparse.Namespace) -> int:
    cfg = DatagenConfig(args.template, args.out, args.seed, args.size, args.eval_size)
    out = generate(cfg)
    print((out / "dataset_card.md").read_text(encoding="utf-8"))
    print(f"wrote {out}")
    return 0
