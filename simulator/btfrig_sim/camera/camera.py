"""`SyntheticCamera`: the rig's fixed camera, tethered to a watched folder.

Each `capture` renders what the camera sees at a rig pose, runs it through the sensor
model and writes the next DSC_NNNN.dng into the output folder atomically, like a camera
tethered to a computer. Geometry comes from the rig file through `btfrig.planning.kinematics`.

Radiometry: a pixel collects `white_e_per_s · π · L/E⊥` photo-electrons per second per
colour channel (in camera RGB), times the lens's natural cos⁴ fall-off, where L/E⊥ is
the scene's exitant radiance per unit lamp irradiance (a white Lambertian card facing the
lamp has π·L/E⊥ = 1). The lamp is a distant source from the light arm's direction; with
the light off (or a lens cap) there is no photo signal at all, only dark current.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Literal, Sequence

import cv2
import numpy as np

from btfrig.atomic_file import commit_pending, write_atomic, write_pending
from btfrig.errors import BtfrigError
from btfrig.planning.kinematics import camera_direction_world, forward, light_direction_world, sample_rotation

from . import dng
from .colour import CameraColour
from .fabric import Corduroy, CorduroyParams
from .optics import DEFAULT_DISTORTION, CameraPose, Intrinsics, pixel_rays, project
from .sensor import Sensor, SensorParams, mosaic
from .targets import (
    CharucoSpec,
    ColorCheckerSpec,
    MarkerLayout,
    Target,
    charuco_target,
    colorchecker_target,
    holder_target,
    marker_layout,
    white_card_target,
)

# Texture antialiasing: Gaussian sigma as a fraction of the pixel footprint (a box
# filter of width w has sigma = 0.29 w; a little more hides the rest of the aliasing).
TEXTURE_PREFILTER = 0.4
BACKGROUND_ALBEDO = 0.01  # black velvet behind the holder
FILE_RE = re.compile(r"^DSC_(\d{4})\.dng$")
MAX_FRAME = 9999
TargetKind = Literal["charuco", "colorchecker", "white", "dark"]


def _edge_coverage(distance_mm: np.ndarray, sd_mm: float) -> np.ndarray:
    """The share of a Gaussian footprint of `sd_mm` on the inner side of a straight edge
    `distance_mm` away (positive inside): the logistic fit to the normal CDF, within 1 %."""
    z = np.asarray(distance_mm, np.float32) / np.float32(max(sd_mm, 1e-6))
    return (1.0 / (1.0 + np.exp(np.clip(-1.702 * z, -60, 60)))).astype(np.float32)


class CameraError(BtfrigError):
    """A capture request the camera cannot honour (bad pose, exposure, time, target)."""


def rotation_xyz(rx_deg: float, ry_deg: float, rz_deg: float) -> np.ndarray:
    """Rx · Ry · Rz (degrees): the tilt convention for free-standing targets."""
    a, b, c = (math.radians(v) for v in (rx_deg, ry_deg, rz_deg))
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    return rx @ ry @ rz


@dataclass(frozen=True)
class TargetPose:
    """A flat target's placement: rotation (target -> world) and centre (world, metres)."""

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def tilted(cls, rx_deg: float = 0.0, ry_deg: float = 0.0, rz_deg: float = 0.0, offset_m=(0.0, 0.0, 0.0)) -> "TargetPose":
        return cls(rotation_xyz(rx_deg, ry_deg, rz_deg), np.asarray(offset_m, float))

    def to_world(self, points_target_mm: np.ndarray) -> np.ndarray:
        return np.asarray(points_target_mm, float) / 1000 @ self.rotation.T + self.translation_m


def warming_sensor(ambient_c: float = 22.0, rise_c: float = 12.0, tau_s: float = 1200.0) -> Callable[[float], float]:
    """A body warming up from `ambient_c` towards `ambient_c + rise_c` with time
    constant `tau_s` (first-order, Newton's law of cooling), as a function of sim time."""
    if not tau_s > 0:
        raise CameraError(f"warming_sensor: tau_s must be positive, got {tau_s}")
    return lambda t: ambient_c + rise_c * (1.0 - math.exp(-max(t, 0.0) / tau_s))


def charuco_calibration_poses(n: int = 16, seed: int = 0) -> list[TargetPose]:
    """`n` varied board poses that fill the 1 m field of view: tilts up to ±35°, shifts, depth."""
    rng = np.random.default_rng(seed)
    poses = []
    for k in range(n):
        rx, ry = rng.uniform(-35, 35, size=2)
        rz = rng.uniform(-20, 20)
        off = (rng.uniform(-0.03, 0.03), rng.uniform(-0.02, 0.02), rng.uniform(-0.08, 0.08))
        poses.append(TargetPose.tilted(rx, ry, rz, off))
    return poses


def _same_scene(a: "_Scene", b: "_Scene") -> bool:
    if a.target is not b.target or a.fabric != b.fabric or (a.light_world is None) != (b.light_world is None):
        return False
    same_light = a.light_world is None or np.array_equal(a.light_world, b.light_world)
    return same_light and np.array_equal(a.pose.rotation, b.pose.rotation) and \
        np.array_equal(a.pose.translation_m, b.pose.translation_m)


@dataclass
class _Scene:
    target: Target
    pose: TargetPose
    light_world: np.ndarray | None  # None: the lamp is off
    fabric: bool  # draw the fabric over the sample area of the holder
    name: str


class SyntheticCamera:
    """The fixed camera of the rig, writing DSC_NNNN.dng files into `out_dir`.

    Parameters
    ----------
    rig : btfrig.rig.Rig
        The rig (camera distance and focal length, sample and marker layout, joints).
    out_dir : path
        The watched folder. Created if missing. Numbering continues after the highest
        DSC_NNNN.dng already there (files are never overwritten).
    seed : int
        Seeds the sensor's fixed patterns and every frame's noise.
    downscale : int, default 4
        Photosites binned per pixel side: 4 gives 1504 × 1004, 1 the full 6016 × 4016.
    distortion : (k1, k2, p1, p2, k3), default `optics.DEFAULT_DISTORTION`
        OpenCV-model lens distortion.
    sensor : SensorParams
        Black/white levels, gain, noise and dark current (see `sensor`).
    colour : CameraColour
        The colour filters' response to linear sRGB.
    fabric : CorduroyParams
        The synthetic fabric on the holder (its size follows the rig's sample.size_mm).
    exposure_s : float, default rig.camera.exposure_s
    temperature_c : float or callable, default 30.0
        Sensor temperature in °C (a warm body after a while of live use); a settable
        attribute. A callable is called with the capture's `sim_time_s` (see
        `warming_sensor`), so the body can warm up during a session.
    white_e_per_s : float, default 60000
        Photo-electrons per second (green) from a white Lambertian card facing the lamp.
    vignetting : bool, default True
        The lens's natural cos⁴ fall-off towards the frame edge.
    optical_blur_px : float, default 0.5
        Gaussian sigma (pixels) of lens blur and the sensor's low-pass filter.
    """

    def __init__(
        self,
        rig,
        out_dir: str | Path,
        seed: int = 0,
        *,
        downscale: int = 4,
        distortion: tuple[float, float, float, float, float] = DEFAULT_DISTORTION,
        sensor: SensorParams | None = None,
        colour: CameraColour | None = None,
        fabric: CorduroyParams | None = None,
        exposure_s: float | None = None,
        temperature_c: float | Callable[[float], float] = 30.0,
        white_e_per_s: float = 60000.0,
        vignetting: bool = True,
        optical_blur_px: float = 0.5,
    ) -> None:
        self.rig = rig
        self.seed = int(seed)
        self.out_dir = Path(out_dir)
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CameraError(f"camera output folder {self.out_dir}: {exc.strerror or exc}") from None
        try:
            self.intrinsics = Intrinsics.for_sensor(rig.camera.focal_length_mm, downscale=downscale, distortion=distortion)
        except ValueError as exc:
            raise CameraError(str(exc)) from None
        self.pose = CameraPose.facing_origin(camera_direction_world(rig), rig.camera.distance_m)
        self.sensor = Sensor(self.intrinsics.width, self.intrinsics.height, sensor or SensorParams(), self.seed)
        self.colour = colour or CameraColour()
        fp = fabric or CorduroyParams()
        if tuple(fp.size_mm) != tuple(rig.sample.size_mm):
            fp = dataclasses.replace(fp, size_mm=tuple(rig.sample.size_mm))
        self.fabric = Corduroy.shared(fp)
        self.exposure_s = float(rig.camera.exposure_s if exposure_s is None else exposure_s)
        self._check_exposure(self.exposure_s)
        self.temperature_c = temperature_c if callable(temperature_c) else float(temperature_c)
        if not white_e_per_s >= 0:
            raise CameraError(f"white_e_per_s must be >= 0, got {white_e_per_s}")
        self.white_e_per_s = float(white_e_per_s)
        self.vignetting = bool(vignetting)
        self.optical_blur_px = float(optical_blur_px)
        self.charuco = CharucoSpec()
        self.colorchecker = ColorCheckerSpec()
        # One pixel's footprint on a plate facing the camera at the sample's distance.
        self.footprint_mm = 1000 * rig.camera.distance_m / self.intrinsics.fx
        try:
            self.markers: MarkerLayout = marker_layout(rig)
            self._holder = holder_target(rig)
        except ValueError as exc:
            raise CameraError(str(exc)) from None
        self._targets: dict[str, Target] = {}  # sharp; prefiltered per view (`_prefiltered`)
        self._filtered: dict[tuple, Target] = {}
        # Rays are fixed (the camera never moves): computed once.
        self._rays = pixel_rays(self.intrinsics, self.pose).astype(np.float32)
        cos_axis = self._rays @ self.pose.rotation[:, 2].astype(np.float32)
        self._falloff = (cos_axis**4).astype(np.float32) if self.vignetting else np.ones(cos_axis.shape, np.float32)
        corners_px = np.array([[0, 0], [self.intrinsics.width - 1, 0], [0, self.intrinsics.height - 1], [self.intrinsics.width - 1, self.intrinsics.height - 1]], float)
        self._max_field_radius = float(np.max(np.hypot(*self.intrinsics.undistort(self.intrinsics.pixel_to_normalised(corners_px)).T)))
        self._lock = threading.Lock()
        self.exif_settings: dict | None = None  # the body's menu for the next frames' EXIF (btfrig_sim.camera_menu)
        self._parts: dict[Path, Path] = {}  # frames written with publish=False -> their temporary file
        self._next_frame = self._first_free_frame()

    # --- public API --------------------------------------------------------------------

    def capture(self, joint_deg: dict[str, float], light_on: bool, sim_time_s: float, *, exposure_s: float | None = None) -> Path:
        """Photograph the sample holder at `joint_deg`; write and return the next DNG."""
        return self.capture_window("sample", [(joint_deg, light_on)], sim_time_s, exposure_s=exposure_s)

    def capture_target(
        self,
        kind: TargetKind,
        *,
        pose: TargetPose | None = None,
        joint_deg: dict[str, float] | None = None,
        light_alpha_deg: float | None = None,
        light_on: bool = True,
        sim_time_s: float = 0.0,
        exposure_s: float | None = None,
    ) -> Path:
        """Photograph a calibration target and write the next DNG.

        `kind` is "charuco", "colorchecker", "white" (a card filling the view) or "dark"
        (lens cap on: no light reaches the sensor). The target stands at `pose`, or is
        clamped to the holder at `joint_deg`, or faces the camera at the origin. The lamp
        shines from arm angle `light_alpha_deg` (default: joint_deg's light joint, else
        the smallest angle the arm allows).
        """
        joints = self._check_joints(joint_deg) if joint_deg is not None else None
        if kind == "dark":
            scene = _Scene(white_card_target(), TargetPose(), None, False, "dark")
            return self._shoot([scene], sim_time_s, exposure_s, {"scene": "dark", "light_on": False})
        scene = self.target_scene(kind, pose=pose, joint_deg=joints, light_alpha_deg=light_alpha_deg, light_on=light_on)
        meta = self._target_meta(kind, scene, light_on)
        if joints is not None:
            meta["joint_deg"] = joints
        return self._shoot([scene], sim_time_s, exposure_s, meta)

    def capture_window(
        self,
        kind: str,
        samples: Sequence[tuple[dict[str, float], bool]],
        sim_time_s: float,
        *,
        pose: TargetPose | None = None,
        holder: bool = False,
        steps_during: dict[str, int] | None = None,
        exposure_s: float | None = None,
        publish: bool = True,
    ) -> Path:
        """One exposure during which the rig may move: the frame integrates the scene
        over `samples`, (joint_deg, light_on) pairs evenly spaced across the window.

        `kind` is "sample" (the holder at each sample's pose) or a target kind of
        `capture_target`, standing at `pose` (lit from each sample's light-arm angle), or
        clamped to the holder (`holder=True`). The frame is the mean of the sub-frames'
        photo-electron rates, so joints that move while the shutter is open blur it. The
        metadata gives the first sample's pose (`joint_deg`), the last (`joint_deg_end`),
        each joint's range (`joint_range_deg`), the largest (`blur_deg`) and `moved`:
        whether any motor stepped (from `steps_during`, step pulses per axis during the
        window, when given; else from the samples). `sim_time_s` is the window's start.

        With `publish=False` the DNG stays under its hidden `.part` name until
        `publish(path)`: a tethered camera's file appears when the card has written it.
        """
        if not samples:
            raise CameraError("capture_window: give at least one (joint_deg, light_on) sample")
        poses = [self._check_joints(j) for j, _ in samples]
        lights = []
        for _, on in samples:
            if not isinstance(on, (bool, np.bool_)):
                raise CameraError(f"light_on must be True or False, got {on!r}")
            lights.append(bool(on))
        if kind == "sample":
            if pose is not None or holder:
                raise CameraError("capture_window: the sample is always on the holder (no pose, no holder flag)")
            scenes = [self._sample_scene(j, on) for j, on in zip(poses, lights)]
            wi, wo = self.sample_directions(poses[0])
            meta: dict = {"scene": "sample", "joint_deg": poses[0], "light_on": lights[0],
                          "wi_sample": [round(float(v), 9) for v in wi], "wo_sample": [round(float(v), 9) for v in wo]}
        elif kind == "dark":
            scenes = [_Scene(white_card_target(), TargetPose(), None, False, "dark")]
            meta = {"scene": "dark", "light_on": False, "joint_deg": poses[0]}
        else:
            if holder == (pose is not None):
                raise CameraError(f"capture_window: a {kind} target needs either pose or holder=True")
            lamp = self.rig.light_joint
            scenes = [self.target_scene(kind, joint_deg=j, light_on=on) if holder else
                      self.target_scene(kind, pose=pose, light_alpha_deg=j[lamp], light_on=on)
                      for j, on in zip(poses, lights)]
            meta = self._target_meta(kind, scenes[0], lights[0])
            meta["joint_deg"] = poses[0]
        ranges = {k: max(p[k] for p in poses) - min(p[k] for p in poses) for k in poses[0]}
        moved = any(v != 0 for v in steps_during.values()) if steps_during is not None else any(ranges.values())
        if len(samples) > 1:
            meta.update({"joint_deg_end": poses[-1], "joint_range_deg": ranges, "blur_deg": max(ranges.values()),
                         "moved": bool(moved), "samples": len(samples)})
            if steps_during is not None:
                meta["steps_during"] = dict(steps_during)
            if len(set(lights)) > 1:
                meta["light_changed"] = True
        return self._shoot(scenes, sim_time_s, exposure_s, meta, publish=publish)

    def publish(self, path: Path) -> None:
        """Makes a frame written with `publish=False` appear under its own name."""
        with self._lock:
            tmp = self._parts.pop(Path(path), None)
        if tmp is None:
            raise CameraError(f"publish {path}: no frame of this camera waits under that name")
        try:
            commit_pending(tmp, path)
        except OSError as exc:
            raise CameraError(f"cannot publish {path}: {exc.strerror or exc}") from None

    def discard(self, path: Path) -> None:
        """Drops a frame written with `publish=False` that will never appear."""
        with self._lock:
            tmp = self._parts.pop(Path(path), None)
        if tmp is not None:
            tmp.unlink(missing_ok=True)

    def _target_meta(self, kind: str, scene: _Scene, light_on: bool) -> dict:
        return {
            "scene": kind,
            "light_on": bool(light_on),
            "pose_rotation": [[round(float(v), 12) for v in row] for row in scene.pose.rotation],
            "pose_translation_m": [round(float(v), 12) for v in scene.pose.translation_m],
            "light_world": None if scene.light_world is None else [round(float(v), 12) for v in scene.light_world],
        }

    def capture_dark(self, sim_time_s: float, *, exposure_s: float | None = None) -> Path:
        """A dark frame (lens cap on) at the current temperature."""
        return self.capture_target("dark", sim_time_s=sim_time_s, exposure_s=exposure_s)

    # --- ground truth -----------------------------------------------------------------

    def sample_directions(self, joint_deg: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """(ωi, ωo) in the sample frame at the sample's centre, as btfrig.planning.kinematics says."""
        return forward(self.rig, self._check_joints(joint_deg))

    def project_sample_points(self, joint_deg: dict[str, float], points_mm: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) of sample-frame points (N, 3) in millimetres."""
        r = sample_rotation(self.rig, self._check_joints(joint_deg))
        return project(self.intrinsics, self.pose, np.asarray(points_mm, float) / 1000 @ r.T)

    def marker_corners_px(self, joint_deg: dict[str, float]) -> dict[int, np.ndarray]:
        """Where each holder marker's four corners (ArUco order) land in the image."""
        return {mid: self.project_sample_points(joint_deg, c) for mid, c in self.markers.corners_mm().items()}

    def project_world(self, points_w: np.ndarray) -> np.ndarray:
        return project(self.intrinsics, self.pose, points_w)

    def sensor_temperature(self, sim_time_s: float) -> float:
        """The sensor's temperature (°C) for a capture at `sim_time_s`."""
        value = self.temperature_c(sim_time_s) if callable(self.temperature_c) else self.temperature_c
        value = float(value)
        if not math.isfinite(value):
            raise CameraError(f"sensor temperature at sim_time_s={sim_time_s} is not finite: {value}")
        return value

    @property
    def camera_matrix(self) -> np.ndarray:
        return self.intrinsics.camera_matrix

    @property
    def dist_coeffs(self) -> np.ndarray:
        return self.intrinsics.dist_coeffs

    @property
    def next_frame(self) -> int:
        return self._next_frame

    # --- scenes ----------------------------------------------------------------------

    def _sample_scene(self, joints: dict[str, float], light_on: bool) -> _Scene:
        r = sample_rotation(self.rig, joints)
        light = light_direction_world(self.rig, joints[self.rig.light_joint]) if light_on else None
        return _Scene(self._holder, TargetPose(r, np.zeros(3)), light, True, "sample")

    def target_scene(
        self,
        kind: str,
        *,
        pose: TargetPose | None = None,
        joint_deg: dict[str, float] | None = None,
        light_alpha_deg: float | None = None,
        light_on: bool = True,
    ) -> _Scene:
        makers = {
            "charuco": lambda: charuco_target(self.charuco),
            "colorchecker": lambda: colorchecker_target(self.colorchecker),
            "white": white_card_target,
        }
        if kind not in makers:
            raise CameraError(f"capture_target: unknown target {kind!r} (expected one of charuco, colorchecker, white, dark)")
        if pose is not None and joint_deg is not None:
            raise CameraError("capture_target: give either pose or joint_deg, not both")
        if kind not in self._targets:
            self._targets[kind] = makers[kind]()
        if pose is None:
            pose = TargetPose(sample_rotation(self.rig, joint_deg), np.zeros(3)) if joint_deg is not None else TargetPose()
        rot = np.asarray(pose.rotation, float)
        if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0:
            raise CameraError("capture_target: pose.rotation must be a proper 3×3 rotation matrix")
        if light_alpha_deg is None:
            light_alpha_deg = joint_deg[self.rig.light_joint] if joint_deg is not None else self.rig.min_light_angle_deg
        if not math.isfinite(light_alpha_deg):
            raise CameraError(f"capture_target: light_alpha_deg must be finite, got {light_alpha_deg}")
        light = light_direction_world(self.rig, float(light_alpha_deg)) if light_on else None
        return _Scene(self._targets[kind], pose, light, False, kind)

    # --- rendering -------------------------------------------------------------------

    def render_radiance(self, scene: _Scene) -> np.ndarray:
        """Scene radiance L/E⊥ (H, W, 3) in linear sRGB as seen through each pixel."""
        h, w = self.intrinsics.height, self.intrinsics.width
        out = np.full((h, w, 3), BACKGROUND_ALBEDO / math.pi, np.float32)
        if scene.light_world is None:
            return np.zeros((h, w, 3), np.float32)
        rot, centre = scene.pose.rotation, scene.pose.translation_m
        # Work in the target's frame: the camera centre q and the rays e there. A ray
        # meets the target's plane z = 0 at q + t·e with t = −q_z / e_z.
        q = rot.T @ (self.pose.centre - centre) * 1000.0  # mm
        if q[2] <= 0:
            return out  # the camera sees the target's back: background only
        rows, cols = self._footprint_window(scene)
        if rows.start >= rows.stop or cols.start >= cols.stop:
            return out
        e = cv2.transform(np.ascontiguousarray(self._rays[rows, cols]), rot.T.astype(np.float32))  # rays @ rot
        ez = e[..., 2]
        front = ez < -1e-9
        t = np.where(front, -q[2] / np.where(front, ez, -1.0), 0.0).astype(np.float32)
        x = q[0] + t * e[..., 0]
        y = q[1] + t * e[..., 1]
        cov = self._footprint_cov(x, y, front)
        target = self._prefiltered(scene.target, cov)
        albedo, on_target = target.lookup(x, y)
        on_target &= front
        # The target's outline seen through the same footprint: its coverage of the pixel.
        w_mm, h_mm = scene.target.size_mm
        cover = _edge_coverage(w_mm / 2 - np.abs(x), math.sqrt(cov[0, 0])) * _edge_coverage(h_mm / 2 - np.abs(y), math.sqrt(cov[1, 1]))
        cover[~front] = 0.0
        cos_i = max(float(rot[:, 2] @ scene.light_world), 0.0)
        background = np.float32(BACKGROUND_ALBEDO / math.pi)
        albedo = albedo * (cover * np.float32(cos_i / math.pi))[..., None] + ((1.0 - cover) * background)[..., None]
        on_target &= cover > 0.5
        if scene.fabric:
            sw, sh = self.fabric.params.size_mm
            on_fabric = on_target & (np.abs(x) < sw / 2) & (np.abs(y) < sh / 2)
            wo = -e[on_fabric].astype(np.float64)  # towards the camera, sample frame
            wo /= np.linalg.norm(wo, axis=1, keepdims=True)
            wi = rot.T @ scene.light_world
            albedo[on_fabric] = self.fabric.btf_points(x[on_fabric], y[on_fabric], wi, wo).astype(np.float32)
        out[rows, cols] = albedo
        return out

    def _footprint_cov(self, x: np.ndarray, y: np.ndarray, front: np.ndarray) -> np.ndarray:
        """Covariance (mm²) of the texture prefilter: a Gaussian of TEXTURE_PREFILTER pixels
        carried onto the target through the image-to-plane Jacobian where its centre is seen."""
        frontal = (TEXTURE_PREFILTER * self.footprint_mm) ** 2 * np.eye(2)
        if x.shape[0] < 3 or x.shape[1] < 3:
            return frontal
        d2 = np.where(front, x * x + y * y, np.inf)
        r, c = np.unravel_index(int(np.argmin(d2)), d2.shape)
        r, c = min(max(r, 1), x.shape[0] - 2), min(max(c, 1), x.shape[1] - 2)
        if not front[r - 1:r + 2, c - 1:c + 2].all():
            return frontal
        jac = np.array([[x[r, c + 1] - x[r, c - 1], x[r + 1, c] - x[r - 1, c]],
                        [y[r, c + 1] - y[r, c - 1], y[r + 1, c] - y[r - 1, c]]], float) / 2
        return TEXTURE_PREFILTER ** 2 * (jac @ jac.T)

    def _prefiltered(self, target: Target, cov: np.ndarray) -> Target:
        key = (target.name, *np.round(cov.ravel() / max(float(np.trace(cov)), 1e-12), 3), round(float(np.log(np.trace(cov) + 1e-12)), 2))
        if key not in self._filtered:
            if len(self._filtered) > 16:
                self._filtered.clear()
            self._filtered[key] = target.prefiltered_cov(cov)
        return self._filtered[key]

    def _footprint_window(self, scene: _Scene) -> tuple[slice, slice]:
        """Rows and columns of the image the target can cover (its outline projected, +3 px)."""
        w_mm, h_mm = scene.target.size_mm
        s = np.linspace(-0.5, 0.5, 33)
        edge = np.concatenate(
            [np.column_stack([s * w_mm, np.full_like(s, sign * h_mm / 2)]) for sign in (-1, 1)]
            + [np.column_stack([np.full_like(s, sign * w_mm / 2), s * h_mm]) for sign in (-1, 1)]
        )
        pts = scene.pose.to_world(np.column_stack([edge, np.zeros(len(edge))]))
        pc = self.pose.world_to_camera(pts)
        h, w = self.intrinsics.height, self.intrinsics.width
        if np.any(pc[:, 2] <= 0):
            return slice(0, h), slice(0, w)  # the outline crosses the camera plane
        # Far outside the field of view the distortion polynomial can fold back into the
        # frame; there, take the whole image rather than trust the projected outline.
        if np.max(np.hypot(pc[:, 0], pc[:, 1]) / pc[:, 2]) > 1.5 * self._max_field_radius:
            return slice(0, h), slice(0, w)
        uv = self.project_world(pts)
        c0, r0 = np.floor(uv.min(axis=0)).astype(int) - 3
        c1, r1 = np.ceil(uv.max(axis=0)).astype(int) + 4
        return slice(max(r0, 0), min(r1, h)), slice(max(c0, 0), min(c1, w))

    def render_rates(self, scene: _Scene) -> np.ndarray:
        """Photo-electrons per second (H, W, 3) in camera RGB, before the mosaic."""
        radiance = self.render_radiance(scene)
        m = (self.colour.srgb_to_camera * (self.white_e_per_s * math.pi)).astype(np.float32)
        rates = cv2.transform(radiance, m)
        rates *= self._falloff[..., None]
        if self.optical_blur_px > 0:
            rates = cv2.GaussianBlur(rates, (0, 0), sigmaX=self.optical_blur_px, borderType=cv2.BORDER_REFLECT)
        return np.maximum(rates, 0.0, out=rates)

    # --- internals -------------------------------------------------------------------

    def _shoot(self, scenes: list[_Scene], sim_time_s: float, exposure_s: float | None, meta: dict, *,
               publish: bool = True) -> Path:
        exposure = self.exposure_s if exposure_s is None else exposure_s
        self._check_exposure(exposure)
        exposure = float(exposure)
        if isinstance(sim_time_s, bool) or not (isinstance(sim_time_s, numbers.Real) and math.isfinite(sim_time_s) and sim_time_s >= 0):
            raise CameraError(f"sim_time_s must be a finite number >= 0, got {sim_time_s!r}")
        rates = self._integrated_rates(scenes)
        with self._lock:
            frame = self._next_frame
            if frame > MAX_FRAME:
                raise CameraError(f"{self.out_dir}: frame numbers are used up (DSC_{MAX_FRAME}.dng exists); use a new folder")
            temperature = self.sensor_temperature(float(sim_time_s))
            raw = self.sensor.expose(mosaic(rates), exposure, temperature, frame)
            description = {
                **meta,
                "frame": frame,
                "seed": self.seed,
                "sim_time_s": float(sim_time_s),  # numpy scalars become plain JSON numbers
                "exposure_s": exposure,
                "temperature_c": temperature,
                "simulator": "btfrig_sim.camera",
            }
            data = dng.encode_dng(
                raw,
                black_level=self.sensor.params.black_level,
                white_level=self.sensor.params.white_level,
                exposure_s=exposure,
                sim_time_s=sim_time_s,
                model=f"synthetic {self.rig.camera.model}",
                colour=self.colour,
                focal_length_mm=self.rig.camera.focal_length_mm,
                description=description,
                settings=self.exif_settings,
            )
            path = self.out_dir / f"DSC_{frame:04d}.dng"
            try:
                if publish:
                    write_atomic(path, data)
                else:
                    self._parts[path] = write_pending(path, data)
            except OSError as exc:
                raise CameraError(f"cannot write {path}: {exc.strerror or exc}") from None
            self._next_frame = frame + 1
        return path

    def _integrated_rates(self, scenes: list[_Scene]) -> np.ndarray:
        """The mean photo-electron rate over the sub-scenes (identical ones rendered once)."""
        distinct: list[tuple[_Scene, int]] = []
        for scene in scenes:
            for i, (seen, count) in enumerate(distinct):
                if _same_scene(seen, scene):
                    distinct[i] = (seen, count + 1)
                    break
            else:
                distinct.append((scene, 1))
        if len(distinct) == 1:
            return self.render_rates(distinct[0][0])
        total = np.zeros((self.intrinsics.height, self.intrinsics.width, 3), np.float32)
        for scene, count in distinct:
            total += self.render_rates(scene) * np.float32(count / len(scenes))
        return total

    def _first_free_frame(self) -> int:
        used = [int(m.group(1)) for p in self.out_dir.iterdir() if (m := FILE_RE.match(p.name))]
        return max(used, default=0) + 1

    def _check_exposure(self, exposure_s: float) -> None:
        if isinstance(exposure_s, bool) or not (isinstance(exposure_s, numbers.Real) and math.isfinite(exposure_s) and exposure_s > 0):
            raise CameraError(f"exposure_s must be a positive number of seconds, got {exposure_s!r}")

    def _check_joints(self, joint_deg: dict[str, float]) -> dict[str, float]:
        if not isinstance(joint_deg, dict):
            raise CameraError(f"joint_deg must be a dict of joint name -> degrees, got {type(joint_deg).__name__}")
        known = list(self.rig.joints)
        unknown = [k for k in joint_deg if k not in known]
        if unknown:
            raise CameraError(f"joint_deg: unknown joint(s) {unknown}; the rig {self.rig.name} has {known}")
        missing = [k for k in known if k not in joint_deg]
        if missing:
            raise CameraError(f"joint_deg: missing joint(s) {missing}; give every joint of {known}")
        out = {}
        for k in known:
            v = joint_deg[k]
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise CameraError(f"joint_deg[{k!r}] must be a finite number of degrees, got {v!r}")
            out[k] = float(v)
        return out
