"""The MuJoCo side of the loop: poses in, camera images and clearances out.

:class:`CourseSim` owns one ``MjModel``/``MjData`` built from a
:class:`~looming.sim.world.World`.  The vehicle and the cylinders are mocap
bodies moved kinematically; the head's pan and tilt are joints set directly.
Nothing here knows about perception or control.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .backend import load_mujoco, make_renderer
from .config import CameraConfig, VehicleConfig
from .vehicle import integrate_twist, quat_from_yaw
from .world import World, obstacle_distances_m, world_mjcf

__all__ = ["CourseSim", "clearances_m"]


def clearances_m(vehicle_xy_m: np.ndarray, centers_xy_m: np.ndarray, radii_m: np.ndarray, vehicle_radius_m: float) -> np.ndarray:
    """Free space between the vehicle's sphere and each cylinder, metres (negative: overlap).

    The vehicle flies below the cylinder tops, so the distance is the planar one:
    ``|p - c_i| - r_i - r_vehicle``.
    """
    if len(centers_xy_m) == 0:
        return np.zeros(0)
    d = np.linalg.norm(np.asarray(centers_xy_m) - np.asarray(vehicle_xy_m)[None, :2], axis=1)
    return d - np.asarray(radii_m) - vehicle_radius_m


class CourseSim:
    """A world in MuJoCo with the vehicle, its head and (lazily) a renderer."""

    def __init__(self, world: World, vehicle: VehicleConfig = VehicleConfig(), camera: CameraConfig = CameraConfig()) -> None:
        self.mujoco = mj = load_mujoco()
        self.world, self.vehicle_cfg, self.camera_cfg = world, vehicle, camera
        parts = world_mjcf(world, vehicle.radius_m, vehicle.height_m, math.radians(camera.fovy_deg), camera.width_px, camera.height_px)
        try:
            self.model = mj.MjModel.from_xml_string(parts.xml, assets=parts.assets)
        except ValueError as exc:  # pragma: no cover - the generator writes valid MJCF
            raise RuntimeError(f"MuJoCo rejected the generated course: {exc}") from exc
        self.data = mj.MjData(self.model)
        m = self.model
        self._veh_mocap = int(m.body_mocapid[mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "vehicle")])
        self._cyl_mocap = [int(m.body_mocapid[mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, f"cyl{i}")]) for i in range(len(world.cylinders))]
        self._pan_q = int(m.jnt_qposadr[mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, "pan")])
        self._tilt_q = int(m.jnt_qposadr[mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, "tilt")])
        self._cam_id = mj.mj_name2id(m, mj.mjtObj.mjOBJ_CAMERA, "eye")
        self._renderer: Any = None
        self._opt: Any = None
        self.reset()

    # --- state -----------------------------------------------------------------
    def reset(self, yaw_rad: float | None = None) -> None:
        w = self.world
        gx, gy = w.goal_xy_m
        sx, sy = w.start_xy_m
        yaw = math.atan2(gy - sy, gx - sx) if yaw_rad is None else yaw_rad
        self.t_s = 0.0
        self._noise_rng = np.random.default_rng([int(w.texture_seed), 1])  # camera noise: seeded by the world
        self.pos_m = np.array([sx, sy, self.vehicle_cfg.height_m], dtype=float)
        self.quat = quat_from_yaw(yaw)
        self.pan_rad = 0.0
        self.tilt_rad = 0.0
        self._sync()

    def _sync(self) -> None:
        d = self.data
        d.mocap_pos[self._veh_mocap] = self.pos_m
        d.mocap_quat[self._veh_mocap] = self.quat
        for i, c in zip(self._cyl_mocap, self.world.centers_at(self.t_s)):
            d.mocap_pos[i] = (c[0], c[1], 0.0)
        d.qpos[self._pan_q] = self.pan_rad
        d.qpos[self._tilt_q] = self.tilt_rad
        d.time = self.t_s
        self.mujoco.mj_kinematics(self.model, d)
        self.mujoco.mj_camlight(self.model, d)

    def set_head(self, pan_rad: float, tilt_rad: float) -> None:
        self.pan_rad, self.tilt_rad = float(pan_rad), float(tilt_rad)
        self._sync()

    def step(self, twist_body: np.ndarray, dt_s: float, pan_rad: float | None = None, tilt_rad: float | None = None) -> None:
        """Advance time by ``dt_s`` holding the body twist; set the head angles if given."""
        self.pos_m, self.quat = integrate_twist(self.pos_m, self.quat, np.asarray(twist_body, dtype=float), dt_s)
        self.t_s += dt_s
        if pan_rad is not None:
            self.pan_rad = float(pan_rad)
        if tilt_rad is not None:
            self.tilt_rad = float(tilt_rad)
        self._sync()

    # --- sensing ---------------------------------------------------------------
    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Camera centre (3,) and its world-from-camera rotation (3, 3) in MuJoCo's
        camera convention (looking along ``-z``, ``y`` up)."""
        d = self.data
        return d.cam_xpos[self._cam_id].copy(), d.cam_xmat[self._cam_id].reshape(3, 3).copy()

    def render(self) -> np.ndarray:
        """The camera image, ``(H, W, 3)`` uint8 RGB."""
        if self._renderer is None:
            self._renderer = make_renderer(self.model, self.camera_cfg.height_px, self.camera_cfg.width_px)
            self._opt = self.mujoco.MjvOption()
            self._opt.geomgroup[3] = 0
        self._renderer.update_scene(self.data, camera=self._cam_id, scene_option=self._opt)
        rgb = self._renderer.render()
        cam = self.camera_cfg
        if cam.noise_grey_levels > 0 or cam.blur_sigma_px > 0:
            import cv2

            img = rgb.astype(np.float32)
            if cam.blur_sigma_px > 0:
                img = cv2.GaussianBlur(img, (0, 0), sigmaX=float(cam.blur_sigma_px), borderType=cv2.BORDER_REFLECT)
            if cam.noise_grey_levels > 0:
                img = img + self._noise_rng.normal(0.0, cam.noise_grey_levels, img.shape[:2]).astype(np.float32)[..., None]
            rgb = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        return rgb

    def cylinder_centers_m(self) -> np.ndarray:
        return self.world.centers_at(self.t_s)

    def clearances_m(self) -> np.ndarray:
        """Free space between the vehicle's sphere and each obstacle's solid (3-D: a low box
        flown over is that far below), metres (negative: overlap)."""
        return obstacle_distances_m(self.pos_m, self.world, self.t_s) - self.vehicle_cfg.radius_m

    def geom_distances_m(self) -> np.ndarray:
        """Clearances from MuJoCo's own distance query (``mj_geomDistance``) between the
        vehicle sphere and each hidden primitive cylinder; an independent check of
        :func:`clearances_m`."""
        mj = self.mujoco
        m, d = self.model, self.data
        vid = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, "vehicle")
        out = []
        for i in range(len(self.world.cylinders)):
            gid = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"cyl{i}")
            out.append(mj.mj_geomDistance(m, d, vid, gid, 50.0, None))
        return np.array(out)

    def close(self) -> None:
        if self._renderer is not None:
            try:
                self._renderer.close()
            except Exception:  # pragma: no cover - best effort at teardown
                pass
            self._renderer = None

    def __del__(self) -> None:  # pragma: no cover
        try:
            self.close()
        except Exception:
            pass
