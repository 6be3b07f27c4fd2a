"""Write an episode's frames as PNGs and, when OpenCV has an mp4 encoder, as one video."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

FPS = 10


def write_recording(frames: list[np.ndarray], folder: Path) -> list[str]:
    folder.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"frame_{i:05d}.png"), f[:, :, ::-1])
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
