"""`inteliplan episodes DIR`: what a recorded LeRobotDataset holds, and a contact sheet of it.

It reopens the folder with lerobot's own `LeRobotDataset` (offline), prints the episodes, frames,
tasks and outcomes (success by case where the recorder was told the case), and writes a PNG with
a row of evenly spaced head-camera frames per episode. `--replay N` instead drives the MuJoCo HSR
through episode N's recorded actions and says how far the objects end from where the recording
left them (runtime/sim/replay.py).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import statistics
from pathlib import Path

from inteliplan.runtime.errors import ConfigError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", type=Path, help="a dataset written by `plan --lerobot` or `bench/plan.py --lerobot`")
    p.add_argument("--sheet", type=Path, default=None, help="the contact sheet PNG (default: FOLDER/contact_sheet.png)")
    p.add_argument("--frames", type=int, default=6, help="frames per episode on the sheet")
    p.add_argument("--max-episodes", type=int, default=12, help="episodes on the sheet (the first ones)")
    p.add_argument("--replay", type=int, default=None, metavar="N",
                   help="drive the MuJoCo robot through episode N's recorded actions and compare where the objects end")


def run(args: argparse.Namespace) -> int:
    from inteliplan.runtime.sim.dataset import KIND, import_lerobot, read_side

    manifest = _manifest(args.folder, KIND)
    if args.frames < 1 or args.max_episodes < 1:
        raise ConfigError("--frames and --max-episodes must be at least 1")
    os.environ["HF_HUB_OFFLINE"] = "1"  # never the Hub: the folder is the dataset
    LeRobotDataset = import_lerobot()
    try:
        dataset = LeRobotDataset(manifest["repo_id"], root=args.folder)
    except Exception as e:  # noqa: BLE001 - lerobot's errors vary (a Hub lookup offline, a missing file)
        raise ConfigError(f"{args.folder}: the dataset does not read back ({type(e).__name__}: "
                          f"{str(e).splitlines()[0] if str(e) else ''}); record it again into a new folder") from None
    side = read_side(args.folder)
    if args.replay is not None:
        return _replay(args.folder, side, args.replay, manifest)
    for line in summary(dataset, side):
        print(line)
    sheet = args.sheet or args.folder / "contact_sheet.png"
    contact_sheet(dataset, side, sheet, args.frames, args.max_episodes)
    print(f"contact sheet: {sheet}")
    return 0


def _replay(folder: Path, side: list[dict], n: int, manifest: dict) -> int:
    from inteliplan.runtime.sim.replay import replay

    line = next((e for e in side if e.get("episode_index") == n), None)
    if line is None:
        raise ConfigError(f"{folder}: no episode {n} in episodes.jsonl (it holds {len(side)}: 0 to {len(side) - 1})")
    for text in replay(folder, line, manifest["joints"]).lines():
        print(text)
    return 0


def _manifest(folder: Path, kind: str) -> dict:
    try:
        manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    except OSError as e:
        raise ConfigError(f"{folder}: no recorded episodes here ({e.strerror or e}: manifest.json)") from None
    except ValueError as e:
        raise ConfigError(f"{folder / 'manifest.json'}: expected JSON ({e})") from None
    if not isinstance(manifest, dict) or manifest.get("kind") != kind:
        raise ConfigError(f"{folder / 'manifest.json'}: expected kind {kind!r}, a folder `--lerobot` wrote")
    return manifest


def summary(dataset, side: list[dict]) -> list[str]:
    meta = dataset.meta
    lengths = [meta.episodes[i]["length"] for i in range(meta.total_episodes)]
    own = ("timestamp", "frame_index", "episode_index", "index", "task_index")  # lerobot's bookkeeping
    tasks = list(meta.tasks.index)
    lines = [f"{meta.total_episodes} episodes, {meta.total_frames} frames at {dataset.fps} fps "
             f"(frames per episode: min {min(lengths, default=0)}, median "
             f"{statistics.median(lengths) if lengths else 0}, max {max(lengths, default=0)})",
             f"features: {', '.join(k for k in meta.features if k not in own)}",
             f"tasks ({len(tasks)}): " + "; ".join(tasks[:5]) + (" ..." if len(tasks) > 5 else "")]
    outcomes = collections.Counter(e["outcome"] for e in side)
    lines.append("outcomes: " + ", ".join(f"{k} {v}" for k, v in outcomes.most_common()))
    by_case: dict[str, list[bool]] = {}
    for e in side:
        if "case" in e:
            by_case.setdefault(e["case"], []).append(e["outcome"] == "success")
    if by_case:
        lines.append("success by case: " + ", ".join(
            f"{c} {100 * sum(v) / len(v):.0f}% of {len(v)}" for c, v in sorted(by_case.items())))
    return lines


def contact_sheet(dataset, side: list[dict], path: Path, per_row: int, rows: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meta = dataset.meta
    n = min(rows, meta.total_episodes)
    if n == 0:
        raise ConfigError(f"{dataset.root}: the dataset has no episodes to show")
    fig, axes = plt.subplots(n, per_row, figsize=(1.6 * per_row, 1.45 * n), squeeze=False)
    for e in range(n):
        first, last = meta.episodes[e]["dataset_from_index"], meta.episodes[e]["dataset_to_index"] - 1
        picks = [round(first + k * (last - first) / max(1, per_row - 1)) for k in range(per_row)]
        info = side[e] if e < len(side) else {}
        for k, index in enumerate(picks):
            frame = dataset[index]
            ax = axes[e][k]
            ax.imshow(frame["observation.images.head"].permute(1, 2, 0).numpy())
            ax.set_xticks([])
            ax.set_yticks([])
            steps = info.get("steps", [])
            step = int(frame["plan_step"].reshape(-1)[0])
            ax.set_title(steps[step] if step < len(steps) else f"step {step}", fontsize=5)
        axes[e][0].set_ylabel(f"ep {e}, round {info.get('round', '?')}: {info.get('outcome', '')}\n"
                              f"{_short(frame['task'], 34)}", fontsize=5)
    fig.tight_layout(rect=(0, 0, 1, 0.99))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)


def _short(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."
