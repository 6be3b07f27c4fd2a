"""What a recorded dataset's metadata must say and lerobot 0.4.4 gets wrong or leaves out.

- **Image statistics.** lerobot 0.4.4 computes them on uint8 arrays, whose squares overflow
  (upstream issue 3682, fixed by PR 3697 after 0.4.4): each episode's image std comes out 0 and the
  dataset's about 0.02, where the pixels' is about 0.23, so code that normalises with
  `meta.stats` scales images about 40x. Here they are computed again from every frame's pixels,
  exactly (a 256-bin histogram per channel of the PNG bytes the dataset holds), in lerobot's
  layout: per channel, (3, 1, 1), in [0, 1]. The dataset's are lerobot's own `aggregate_stats` of
  the episodes'.
- **Success and outcome per episode**, as columns of `meta/episodes/`, so that
  `LeRobotDatasetMetadata.episodes[i]["success"]` shows them (they were in `episodes.jsonl` only).

`mend` runs on the recorder's staging copy after lerobot's `finalize()`, before the copy is
checked and swapped in. Episode files written before this module (no `success` column) are
mended too when a run appends to them, so that every file has the same columns.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}  # lerobot's keys
STATS = ("min", "max", "mean", "std", "count", *QUANTILES)


def channel_histograms(pngs) -> tuple[np.ndarray, int]:
    """(3, 256) pixel counts over the frames (PNG bytes, RGB) and the number of frames."""
    from PIL import Image

    hist, frames = np.zeros((3, 256), dtype=np.int64), 0
    for data in pngs:
        pixels = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
        for c in range(3):
            hist[c] += np.bincount(pixels[..., c].ravel(), minlength=256)
        frames += 1
    return hist, frames


def stats_of(hist: np.ndarray, frames: int) -> dict[str, np.ndarray]:
    """lerobot's image statistics from per-channel histograms, in float64: min, max, mean, std and
    quantiles of the pixel values / 255, each (3, 1, 1), and the frame count."""
    values = np.arange(256, dtype=np.float64) / 255.0
    n = hist.sum(axis=1, keepdims=True).astype(np.float64)
    mean = (hist * values).sum(axis=1) / n[:, 0]
    var = (hist * (values[None, :] - mean[:, None]) ** 2).sum(axis=1) / n[:, 0]
    cdf = np.cumsum(hist, axis=1) / n
    out = {"min": values[np.argmax(hist > 0, axis=1)], "max": values[255 - np.argmax(hist[:, ::-1] > 0, axis=1)],
           "mean": mean, "std": np.sqrt(var)}
    for key, q in QUANTILES.items():
        out[key] = values[np.argmax(cdf >= q, axis=1)]  # the smallest value with at least q below or at it
    out = {k: v.reshape(3, 1, 1) for k, v in out.items()}
    out["count"] = np.array([frames], dtype=np.int64)
    return out


def episode_column(root: Path, key: str, episodes) -> dict[int, list]:
    """{episode index: [the feature's value per frame, in frame order]} for these episodes, read
    from `data/` (only their rows leave parquet)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    wanted = pa.array(sorted(episodes), type=pa.int64())
    out: dict[int, list] = {}
    for path in sorted(root.glob("data/*/*.parquet")):
        table = pq.read_table(path, columns=[key, "episode_index", "frame_index"])
        table = table.filter(pc.is_in(table.column("episode_index"), value_set=wanted))
        rows = zip(table.column("episode_index").to_pylist(), table.column("frame_index").to_pylist(),
                   table.column(key).to_pylist(), strict=True)
        for e, _, value in sorted(rows, key=lambda r: (r[0], r[1])):
            out.setdefault(e, []).append(value)
    return out


def mend(root: Path, side: list[dict], new_from: int) -> None:
    """Image statistics recomputed for episodes from `new_from` on (and for any file written
    before this module), outcome and success columns from the side file's lines, stats.json's
    image entries aggregated again over every episode."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from lerobot.datasets.compute_stats import aggregate_stats

    info = json.loads((root / "meta" / "info.json").read_text(encoding="utf-8"))
    keys = [k for k, f in info["features"].items() if f["dtype"] == "image"]
    outcome = {line["episode_index"]: line["outcome"] for line in side}
    files = [(path, pq.read_table(path)) for path in sorted(root.glob("meta/episodes/*/*.parquet"))]
    redo = {e for _, table in files for e in table.column("episode_index").to_pylist()
            if "success" not in table.column_names or e >= new_from}  # new, or from a file before this module
    fresh = {key: {e: stats_of(*channel_histograms(image["bytes"] for image in frames))
                   for e, frames in episode_column(root, key, redo).items()} for key in keys}
    per_episode: list[dict[str, dict[str, np.ndarray]]] = []
    for path, table in files:
        episodes = table.column("episode_index").to_pylist()
        for key in keys:
            for stat in STATS:
                name = f"stats/{key}/{stat}"
                column = [fresh[key][e][stat].tolist() if e in fresh[key] else v
                          for e, v in zip(episodes, table.column(name).to_pylist(), strict=True)]
                table = table.set_column(table.schema.get_field_index(name), name,
                                         pa.array(column, type=table.schema.field(name).type))
        for name, column in (("outcome", pa.array([outcome.get(e, "") for e in episodes], type=pa.string())),
                             ("success", pa.array([outcome.get(e) == "success" for e in episodes], type=pa.bool_()))):
            at = table.schema.get_field_index(name)
            table = table.append_column(name, column) if at < 0 else table.set_column(at, name, column)
        pq.write_table(table, path)
        for row in range(len(episodes)):
            per_episode.append({key: {stat: np.asarray(table.column(f"stats/{key}/{stat}")[row].as_py())
                                      for stat in STATS} for key in keys})
    stats_path = root / "meta" / "stats.json"
    stats = json.loads(stats_path.read_text(encoding="utf-8"))
    for key, value in aggregate_stats(per_episode).items():
        stats[key] = {stat: v.tolist() for stat, v in value.items()}
    stats_path.write_text(json.dumps(stats, indent=4), encoding="utf-8")
