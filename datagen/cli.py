"""Arguments of `inteliplan datagen`."""

from __future__ import annotations

import argparse
from dataclasses import fields
from pathlib import Path

from inteliplan.datagen.generate import DatagenConfig, generate

# The flags' defaults are the config's, so that the two cannot drift apart.
DEFAULTS = {f.name: f.default for f in fields(DatagenConfig)}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--template", default="hsr", help="robot_templates/<name> or a folder")
    p.add_argument("--out", type=Path, required=True,
                   help="output folder: new, empty or an earlier dataset (replaced atomically)")
    p.add_argument("--force", action="store_true", help="replace --out even if this toolkit did not write it")
    p.add_argument("--seed", type=int, default=DEFAULTS["seed"])
    p.add_argument("--size", type=int, default=DEFAULTS["size"], help="train.jsonl samples")
    p.add_argument("--eval-size", type=int, default=DEFAULTS["eval_size"], help="samples per evaluation part")
    p.add_argument("--unseen-share", type=float, default=DEFAULTS["unseen_share"],
                   help="share of aliases and kind phrases held out of training for the unseen_words split")


def run(args: argparse.Namespace) -> int:
    from inteliplan.runtime.outputs import prepare_output

    out = prepare_output(args.out, "inteliplan-dataset", args.force, also=("dataset_card.md",))
    cfg = DatagenConfig(args.template, out, args.seed, args.size, args.eval_size, args.unseen_share)
    out = generate(cfg)
    print((out / "dataset_card.md").read_text(encoding="utf-8"))
    print(f"wrote {out}")
    return 0
