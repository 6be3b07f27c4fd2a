"""Write an episode's frames as PNGs and, when OpenCV has an mp4 encoder, as one video.

The folder is written whole beside its target and swapped in (`runtime.outputs.swap_in`): a
second recording replaces the first entirely, never frame by frame, and a crash leaves the old
one. Its `manifest.json` (kind `inteliplan-recording`) lists the files, so that a later
recording replaces only a folder this toolkit wrote.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np

from inteliplan.runtime.outputs import OutputError, swap_in

FPS = 10
KIND = "inteliplan-recording"


def write_recording(frames: list[np.ndarray], folder: Path) -> list[str]:
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        lines = _write(frames, tmp, folder)
        (tmp / "manifest.json").write_text(json.dumps(
            {"kind": KIND, "frames": len(frames), "files": sorted(p.name for p in tmp.iterdir())}, indent=2) + "\n")
        swap_in(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return [line.replace(str(tmp), str(folder)) for line in lines]


def _write(frames: list[np.ndarray], folder: Path, target: Path) -> list[str]:
    for i, f in enumerate(frames):
        path = folder / f"frame_{i:05d}.png"
        if not cv2.imwrite(str(path), f[:, :, ::-1]):  # OpenCV reports a failed write by its result only
            raise OutputError(f"{target}: could not write frame {i} of {len(frames)} (disk full or not "
                              "writable?); what was there before is kept")
    lines = [f"recording: {len(frames)} frames in {folder}"]
    h, w = frames[0].shape[:2]
    video = folder / "episode.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (w, h))
    if writer.isOpened():
        for f in frames:
            writer.write(f[:, :, ::-1])
        writer.release()
        lines.append(f"recording: {video}")
    return lines
