"""Head-camera vision: render RGB/depth/segmentation headless and detect objects with OpenCV.

The default `SegmentationDetector` reads the simulator's segmentation image (pixel-exact labels),
then does what a detector on a real robot does downstream: connected components, a bounding box
and centroid, the median depth inside the mask, and back-projection to the map frame. A real
robot plugs in its own `Detector` (a YOLO/ONNX model through cv2.dnn or onnxruntime) that maps
an RGB-D `Frame` to the same `Detection`s; nothing else changes. What the camera cannot see
(outside the view, occluded, inside a closed container) is simply not in the image.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

import cv2
import mujoco
import numpy as np

from inteliplan.runtime.sim.sim import Sim

MIN_PIXELS = 6  # smaller blobs are noise at 640x480
MIN_VISIBLE = 0.1  # a sliver through a gap is not a detection a real detector would make


@dataclass(frozen=True)
class Frame:
    rgb: np.ndarray | None  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres along the camera axis
    segmentation: np.ndarray | None  # (H, W) int32 geom ids, -1 background (simulator only)
    cam_pos: np.ndarray  # (3,)
    cam_mat: np.ndarray  # (3, 3), MuJoCo convention: looks along -z, +y up
    fovy_deg: float
    base_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the robot's (x, y, yaw) in the map


@dataclass(frozen=True)
class Detection:
    label: str  # the object kind, e.g. "apple"
    instance: str  # e.g. "apple_2"
    position: tuple[float, float, float]  # map frame
    box: tuple[int, int, int, int]  # x0, y0, x1, y1 in pixels
    pixels: int
    visible_fraction: float  # seen pixels over the pixels the whole object would cover
    side: str = ""  # "left" or "right" of the robot's heading


class Detector(Protocol):
    def detect(self, frame: Frame) -> list[Detection]: ...


def lateral(base_pose, p) -> float:
    """How far left of the robot's heading a map point lies (negative: to the right)."""
    x, y, yaw = base_pose
    return -math.sin(yaw) * (p[0] - x) + math.cos(yaw) * (p[1] - y)


def side_of(frame: Frame, p) -> str:
    return "left" if lateral(frame.base_pose, p) > 0 else "right"


def back_project(frame: Frame, u: float, v: float, z: float) -> np.ndarray:
    h, w = frame.depth.shape
    f = (h / 2) / math.tan(math.radians(frame.fovy_deg) / 2)
    x, y = (u - (w - 1) / 2) * z / f, -(v - (h - 1) / 2) * z / f
    return frame.cam_pos + frame.cam_mat @ np.array([x, y, -z])


@dataclass
class SegmentationDetector:
    """Detect from the simulator's segmentation: geom id -> (instance, label, radius)."""

    geoms: dict[int, tuple[str, str, float]]

    def detect(self, frame: Frame) -> list[Detection]:
        out = []
        h, _ = frame.depth.shape
        f = (h / 2) / math.tan(math.radians(frame.fovy_deg) / 2)
        # The geom ids in view: a count over the ids is linear, np.unique sorts the whole image.
        counts = np.bincount(frame.segmentation.ravel() + 1)
        for gid in sorted(g for g in self.geoms if 0 <= g + 1 < len(counts) and counts[g + 1]):
            instance, label, radius = self.geoms[int(gid)]
            mask = (frame.segmentation == gid).astype(np.uint8)
            n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
            k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))  # the largest blob; label 0 is background
            area = int(stats[k, cv2.CC_STAT_AREA])
            if area < MIN_PIXELS:
                continue
            x0, y0, bw, bh = (int(stats[k, i]) for i in range(4))
            z = float(np.median(frame.depth[mask > 0])) + radius  # depth hits the front surface
            u, v = centroids[k]
            expected = math.pi * (radius * f / z) ** 2
            if area / expected < MIN_VISIBLE:
                continue
            p = tuple(back_project(frame, u, v, z).round(4))
            out.append(Detection(label, instance, p, (x0, y0, x0 + bw, y0 + bh), area,
                                 round(min(1.0, area / expected), 3), side_of(frame, p)))
        return out


def capture(sim: Sim, rgb: bool = False) -> Frame:
    """One head-camera frame: depth and segmentation from one render pass, RGB when asked for."""
    image = sim.head_camera.rgb(sim.data) if rgb else None
    return replace(start_capture(sim)(), rgb=image)


def start_capture(sim: Sim) -> Callable[[], Frame]:
    """Render the depth-and-segmentation frame of the camera's pose now; the returned call
    waits for the pixels. Stepping the physics in between overlaps it with the rasterising."""
    cam = sim.head_camera
    cam.start_segmentation(sim.data)
    c = cam.cam.fixedcamid
    pose = (sim.data.cam_xpos[c].copy(), sim.data.cam_xmat[c].reshape(3, 3).copy(),
            float(sim.model.cam_fovy[c]), sim.base_pose())

    def finish() -> Frame:
        depth, seg = cam.read_segmentation()
        return Frame(None, depth, seg, *pose)

    return finish


def object_geoms(sim: Sim, base_name) -> dict[int, tuple[str, str, float]]:
    out = {}
    for name, p in sim.objects.items():
        gid = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, name)
        out[gid] = (name, base_name(name), float(p.size[0]) if p.shape != "box" else float(min(p.size[:2])))
    return out
