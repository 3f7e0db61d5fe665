"""Camera images of a terrain from MuJoCo's offscreen renderer, matching :class:`CameraRig`.

The scene is the terrain alone (``vamos_sim.terrain.to_mjspec``, a checker texture for visual
texture, a gradient sky, a light) with one camera placed at the rig's optical centre for each
robot pose: a first-person view from the robot's camera. The robot itself is not drawn (a
camera on its front does not see it); beyond the map's edge there is only sky. Optional marker
spheres help check the geometry.

MuJoCo picks its OpenGL platform from ``MUJOCO_GL`` when its renderer module is first imported,
which another module may already have done; this module creates the context itself instead: the
backend named by ``MUJOCO_GL`` if set (``egl`` or ``osmesa``), else EGL, then OSMesa. Where none
works, :func:`open_renderer` returns ``None`` and the reason, and callers write no image.

MuJoCo cameras are pinholes with square pixels and a centred principal point, so the rig's
camera must be one (:meth:`PinholeCamera.from_fov`); MuJoCo's camera looks along its -z with y
up, i.e. ``R_world_mujoco = R_world_optical @ diag(1, -1, -1)``.
"""

from __future__ import annotations

import logging
import os
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vamos_sim._closing import Closing
from vamos_sim.outputs import atomic_path
from vamos_sim.planner.camera import CameraRig, RobotPose
from vamos_sim.terrain import Terrain, to_mjspec

log = logging.getLogger(__name__)

_OPTICAL_TO_MUJOCO = np.diag([1.0, -1.0, -1.0])


def _gl_context(width: int, height: int) -> tuple[Any, str]:
    """An OpenGL context for offscreen rendering and the backend name; raises if none works."""
    wanted = os.environ.get("MUJOCO_GL", "").lower().strip()
    order = [wanted] if wanted in ("egl", "osmesa") else ["egl", "osmesa"]
    errors = []
    for name in order:
        try:
            if name == "egl":
                from mujoco.egl import GLContext
            else:
                from mujoco.osmesa import GLContext
            ctx = GLContext(width, height)
            ctx.make_current()
            return ctx, name
        except Exception as e:  # the platform libraries raise many kinds; report them all
            errors.append(f"{name}: {type(e).__name__}: {e}")
    raise RuntimeError("no offscreen OpenGL backend works here (" + "; ".join(errors) + ")")


class TerrainCamera(Closing):
    """Renders ``terrain`` as seen by ``rig`` from robot poses. Use as a context manager."""

    def __init__(
        self, terrain: Terrain, rig: CameraRig, *, markers: ArrayLike | None = None
    ) -> None:
        """markers: optional (M, 3) world points drawn as red spheres of 4 cm radius."""
        cam = rig.camera
        if abs(cam.fx - cam.fy) > 1e-6 * cam.fy or (cam.cx, cam.cy) != (
            cam.width / 2.0,
            cam.height / 2.0,
        ):
            raise ValueError(
                f"MuJoCo renders square pixels with a centred principal point; got {cam}. "
                "Build the camera with PinholeCamera.from_fov(width=..., height=..., fovy_deg=...)."
            )
        self.rig = rig
        spec = to_mjspec(terrain)
        tex = spec.add_texture(
            name="vlm_checker",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
            rgb1=[0.55, 0.5, 0.42],
            rgb2=[0.42, 0.4, 0.36],
            width=256,
            height=256,
        )
        spec.add_texture(  # a sky, so the horizon looks like one (the default is black)
            name="vlm_sky",
            type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
            builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
            rgb1=[0.55, 0.7, 0.9],
            rgb2=[0.9, 0.92, 0.95],
            width=64,
            height=384,
        )
        mat = spec.add_material(name="vlm_ground", texrepeat=[terrain.size[0], terrain.size[1]])
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
        for g in spec.geoms:
            if g.type == mujoco.mjtGeom.mjGEOM_HFIELD:
                g.material = mat.name
        if markers is not None:
            # Emissive, so the sphere is uniformly red whatever the light (its centroid is then
            # the projection of its centre, to well under a pixel at these sizes).
            spec.add_material(name="vlm_marker", emission=1.0, rgba=[1, 0, 0, 1])
            for i, p in enumerate(np.asarray(markers, dtype=np.float64).reshape(-1, 3)):
                spec.worldbody.add_geom(
                    name=f"marker{i}",
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[0.04, 0, 0],
                    pos=p.tolist(),
                    material="vlm_marker",
                    contype=0,
                    conaffinity=0,
                )
        spec.worldbody.add_camera(name="vlm", fovy=rig.camera.fovy_deg)
        spec.visual.global_.offwidth = max(640, cam.width)
        spec.visual.global_.offheight = max(480, cam.height)
        spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, "vlm")
        self._gl, self.backend = _gl_context(cam.width, cam.height)
        self._con = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scene = mujoco.MjvScene(self.model, maxgeom=1000)
        # Software GL (llvmpipe) is the common case off a GPU: shadows and reflections cost
        # more than the rest of the frame and a planner image does not need them.
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self._opt = mujoco.MjvOption()
        self._mjv_cam = mujoco.MjvCamera()
        self._mjv_cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._mjv_cam.fixedcamid = self._cam_id
        self._rect = mujoco.MjrRect(0, 0, cam.width, cam.height)

    def render(self, pose: RobotPose) -> NDArray[np.uint8]:
        """(height, width, 3) uint8 RGB, row 0 at the top, from the camera of a robot at pose."""
        rot, t = self.rig.world_from_optical(pose)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, (rot @ _OPTICAL_TO_MUJOCO).ravel())
        self.model.cam_pos[self._cam_id] = t
        self.model.cam_quat[self._cam_id] = quat
        mujoco.mj_forward(self.model, self.data)
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self.model,
            self.data,
            self._opt,
            None,
            self._mjv_cam,
            mujoco.mjtCatBit.mjCAT_ALL,
            self._scene,
        )
        mujoco.mjr_render(self._rect, self._scene, self._con)
        h, w = self.rig.camera.height, self.rig.camera.width
        img = np.empty((h, w, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(img, None, self._rect, self._con)
        return np.ascontiguousarray(img[::-1])  # OpenGL reads bottom row first

    def close(self) -> None:
        """Free the OpenGL resources (idempotent).

        The MuJoCo render context is freed with this camera's own GL context current: freed
        under another one (which is what garbage collection of an unclosed camera would do), it
        deletes that context's buffers and corrupts every image the other camera renders.
        """
        gl = getattr(self, "_gl", None)
        if getattr(self, "_con", None) is not None:
            if gl is not None:
                gl.make_current()
            self._con.free()
            self._con = None
        if gl is not None:
            gl.free()
            self._gl = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: the GL libraries may be gone already
            pass


def open_renderer(
    terrain: Terrain, rig: CameraRig, *, markers: ArrayLike | None = None
) -> tuple[TerrainCamera | None, str]:
    """A :class:`TerrainCamera`, or None and why not (no OpenGL backend works here)."""
    try:
        tc = TerrainCamera(terrain, rig, markers=markers)
    except RuntimeError as e:
        log.warning("camera images unavailable: %s", e)
        return None, str(e)
    return tc, f"mujoco offscreen ({tc.backend})"


def save_png(path: str | os.PathLike[str], image: NDArray[np.uint8]) -> None:
    """Write an RGB uint8 image as PNG, atomically (temporary file, then ``os.replace``)."""
    from PIL import Image  # pillow: a dependency of matplotlib, so always installed

    with atomic_path(path) as tmp:
        Image.fromarray(image).save(tmp, format="PNG")
