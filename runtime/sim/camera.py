"""The head camera's offscreen renderer: depth and segmentation from one pass.

mujoco.Renderer renders once per image kind; with the segment flags on, one pass fills both the
colour buffer (segment ids) and the depth buffer, so reading them together halves the work of a
vision scan. RGB, when asked for, is a second, ordinary pass.
"""

from __future__ import annotations

import mujoco
import numpy as np
from OpenGL import GL  # mujoco's own GL binding (a mujoco dependency)


class HeadCamera:
    def __init__(self, model: mujoco.MjModel, camera: str, width: int, height: int):
        self.model, self.width, self.height = model, width, height
        self.gl = mujoco.GLContext(width, height)
        self.gl.make_current()
        self.ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.ctx)
        self.ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR  # reversed Z: precise far away
        self.scene = mujoco.MjvScene(model, maxgeom=10000)
        self.opt = mujoco.MjvOption()
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), dtype=np.uint8)
        self._depth = np.empty((height, width), dtype=np.float32)
        self._rgba = np.zeros((height, width, 4), dtype=np.uint8)  # the 4th byte stays 0

    def _render(self, data: mujoco.MjData, segment: bool) -> None:
        self.gl.make_current()  # another robot's camera may have been current
        mujoco.mjv_updateScene(self.model, data, self.opt, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segment
        self.scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segment
        mujoco.mjr_render(self.rect, self.scene, self.ctx)

    def rgb(self, data: mujoco.MjData) -> np.ndarray:
        self._render(data, segment=False)
        mujoco.mjr_readPixels(self._rgb, None, self.rect, self.ctx)
        return np.flipud(self._rgb).copy()  # OpenGL rows run bottom to top

    def start_segmentation(self, data: mujoco.MjData) -> None:
        """Send the depth-and-segmentation pass and return while it rasterises: the software
        renderer works in its own threads, so the caller can step the physics meanwhile. The
        scene is copied out of `data` here; what `data` does next does not change the image."""
        self._render(data, segment=True)
        GL.glFlush()  # start rasterising now, not at the read

    def read_segmentation(self) -> tuple[np.ndarray, np.ndarray]:
        """Wait for the pass `start_segmentation` sent: metres along the camera axis, and geom
        ids (-1 where no geom is)."""
        self.gl.make_current()
        mujoco.mjr_readPixels(self._rgb, self._depth, self.rect, self.ctx)
        return np.flipud(self._metres(self._depth)), np.flipud(self._geom_ids(self._rgb))

    def _metres(self, z: np.ndarray) -> np.ndarray:
        extent = self.model.stat.extent
        near, far = np.float32(self.model.vis.map.znear * extent), np.float32(self.model.vis.map.zfar * extent)
        # Undo the reversed-Z perspective projection MuJoCo renders with.
        c = np.float32(-0.5) * (-(far + near) / (far - near)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * far * near) / (far - near))
        return (d / (z.astype(np.float64) + c)).astype(np.float32)

    def _geom_ids(self, rgb: np.ndarray) -> np.ndarray:
        # The colour is the segment id plus one (0: no geom), little-endian R, G, B.
        ngeom = self.scene.ngeom
        lookup = np.full(ngeom + 1, -1, dtype=np.int32)
        for g in self.scene.geoms[:ngeom]:
            if g.segid != -1 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lookup[g.segid + 1] = g.objid
        if ngeom < 256:
            # Every id fits the red byte (green and blue are 0): a 256-entry table over one
            # channel, 8x faster than joining three bytes into a word and looking that up.
            return np.take(lookup[np.minimum(np.arange(256), ngeom)], rgb[:, :, 0])
        self._rgba[:, :, :3] = rgb  # padded to 4 bytes, a pixel reads as one uint32
        return lookup[np.minimum(self._rgba.view(np.uint32)[:, :, 0], ngeom)]

    def close(self) -> None:
        """Free the GL resources in this camera's own context: freeing them while another
        context is current would delete that context's buffers instead."""
        if self.gl is None:
            return
        self.gl.make_current()
        self.ctx.free()
        self.gl.free()
        self.gl = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - at interpreter exit EGL may already be torn down
            self.gl = None
