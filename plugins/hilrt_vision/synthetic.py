"""Ray-cast RGB-D frames of a simple scene, for tests and ``hilrt bench vision``: exact geometry in numpy.

Each camera of an :class:`~hilrt.runtime.rgbd.RGBDCamera` casts one ray per pixel through its own lens
(distortion included, via :attr:`~hilrt.runtime.rgbd.Lens.ray_grid`) from its own pose, so the colour image
and the raw depth image differ as a real Kinect's do (parallax, field of view, resolution). The scene is
spheres and axis-aligned boxes above an optional grey floor (z = 0), in the world (robot) frame.

>>> cam = kinect_v2(scale=0.25)
>>> f = render(cam, [Sphere((0.75, 0.0, 1.5), 0.13)])  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hilrt.runtime.rgbd import DepthLens, Lens, RGBDCamera, Rigid
from hilrt.runtime.sensors import Frame

BALL_BGR = (13, 217, 255)
"""The simulated ball (RGB 1.0, 0.85, 0.05; OpenCV H ≈ 25)."""
ORANGE_BGR = (0, 110, 240)
"""An orange object (H ≈ 14): near the ball's hue, outside the default band."""
FLOOR_BGR = (110, 110, 110)


@dataclass(frozen=True)
class Sphere:
    centre: tuple[float, float, float]
    radius: float
    bgr: tuple[int, int, int] = BALL_BGR


@dataclass(frozen=True)
class Box:
    """An axis-aligned box: ``centre`` and full ``size`` (m, world frame)."""

    centre: tuple[float, float, float]
    size: tuple[float, float, float]
    bgr: tuple[int, int, int] = BALL_BGR


def look_at(eye: tuple[float, float, float], target: tuple[float, float, float]) -> Rigid:
    """World-from-camera (OpenCV axes) for a camera at ``eye`` looking at ``target``, world z up."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return Rigid(np.stack([x, y, z], axis=1), np.asarray(eye, float))


def kinect_v2(
    scale: float = 1.0,
    depth_scale: float = 1.0,
    eye: tuple[float, float, float] = (0.75, -3.0, 1.5),
    target: tuple[float, float, float] = (0.75, 0.0, 1.5),
    baseline: float = 0.052,
    depth_dist: tuple[float, ...] = (0.09, -0.27, 0.0, 0.0, 0.09),
    scale_m: float = 0.001,
) -> RGBDCamera:
    """A Kinect v2 as the spec gives it: colour 1920×1080 (× ``scale``), depth 512×424 (× ``depth_scale``) with
    its own intrinsics and distortion, ``baseline`` m to the colour camera's side, uint16 mm (``scale_m``)."""

    def lens(w: int, h: int, f: float, cx: float, cy: float, s: float, dist: tuple[float, ...]) -> Lens:
        wi, hi = round(w * s), round(h * s)
        K = np.array(
            [
                [f * wi / w, 0, (cx + 0.5) * wi / w - 0.5],
                [0, f * hi / h, (cy + 0.5) * hi / h - 0.5],
                [0, 0, 1],
            ]
        )
        return Lens(wi, hi, K, np.asarray(dist, float))

    color = lens(1920, 1080, 1081.37, 959.5, 539.5, scale, (0.0,) * 5)
    d = lens(512, 424, 365.5, 255.5, 207.5, depth_scale, depth_dist)
    depth = DepthLens(d.width, d.height, d.K, d.dist, scale_m=scale_m)
    # The depth camera is to the colour camera's side: p_depth = p_color - (baseline, 0, 0) (a slight toe-in
    # too, so the test of registration does not pass on a pure translation).
    a = np.deg2rad(0.4)
    r = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    return RGBDCamera(color, depth, Rigid(r, np.array([-baseline, 0.0, 0.0])), look_at(eye, target), 30.0)


def _cast(
    lens: Lens, world_from_cam: Rigid, spheres: list[Sphere], boxes: list[Box], floor: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel of ``lens``: z along the camera's axis (inf: nothing) and the object's BGR."""
    g = lens.ray_grid.reshape(-1, 2)
    d_cam = np.column_stack([g, np.ones(len(g), np.float32)])  # z = 1: the ray parameter is the z-depth
    d = d_cam @ world_from_cam.R.T.astype(np.float32)
    o = world_from_cam.t.astype(np.float32)
    best = np.full(len(g), np.inf, np.float32)
    color = np.zeros((len(g), 3), np.uint8)
    color[:] = (60, 60, 60)  # far wall, out of depth range
    aa = np.einsum("ij,ij->i", d, d)

    def hit(t: np.ndarray, bgr: tuple[int, int, int], shade: np.ndarray | None = None) -> None:
        nearer = t < best
        best[nearer] = t[nearer]
        c = np.asarray(bgr, np.float32)
        if shade is None:
            color[nearer] = c.astype(np.uint8)
        else:
            color[nearer] = np.clip(c[None, :] * shade[nearer, None], 0, 255).astype(np.uint8)

    if floor:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf).astype(np.float32)
        hit(t, FLOOR_BGR)
    light = np.array([0.3, -0.8, 0.5], np.float32)
    light /= np.linalg.norm(light)
    for s in spheres:
        oc = o - np.asarray(s.centre, np.float32)
        b = d @ oc
        disc = b * b - aa * (oc @ oc - s.radius**2)
        t = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / aa, np.inf).astype(np.float32)
        t[t <= 0] = np.inf
        with np.errstate(invalid="ignore"):  # inf where the ray misses
            n = (o + t[:, None] * d - np.asarray(s.centre, np.float32)) / s.radius
            shade = 0.8 + 0.2 * np.clip(np.nan_to_num(n @ light), -1, 1)  # bright, mostly ambient lab light
        hit(t, s.bgr, shade)
    for bx in boxes:
        lo = np.asarray(bx.centre, np.float32) - np.asarray(bx.size, np.float32) / 2
        hi = lo + np.asarray(bx.size, np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - o) / d, (hi - o) / d
        tn = np.nanmax(np.minimum(t1, t2), axis=1)
        tf = np.nanmin(np.maximum(t1, t2), axis=1)
        t = np.where((tn <= tf) & (tn > 0), tn, np.inf).astype(np.float32)
        hit(t, bx.bgr)
    return best.reshape(lens.height, lens.width), color.reshape(lens.height, lens.width, 3)


def render(
    camera: RGBDCamera,
    spheres: list[Sphere] = (),  # type: ignore[assignment]
    boxes: list[Box] = (),  # type: ignore[assignment]
    *,
    t: float = 0.0,
    floor: bool = True,
    z_range: tuple[float, float] = (0.5, 4.5),
    noise: float = 0.0,
    dropout: float = 0.0,
    seed: int = 0,
) -> Frame:
    """A :class:`~hilrt.runtime.sensors.Frame` of the scene: colour from the colour camera, raw depth from the
    depth camera (its pose ``world_from_depth``), 0 outside ``z_range``.

    ``noise``: Kinect-like depth noise, σ = ``noise`` × (z / 1 m)² m; ``dropout``: this fraction of readings
    lost. Both seeded with ``seed``.
    """
    spheres, boxes = list(spheres), list(boxes)
    _, color = _cast(camera.color, camera.world_from_color, spheres, boxes, floor)
    depth = None
    if camera.depth is not None:
        z, _ = _cast(camera.depth, camera.world_from_depth, spheres, boxes, floor)
        rng = np.random.default_rng(seed)
        if noise > 0:
            z = z + rng.normal(0.0, 1.0, z.shape).astype(np.float32) * noise * np.minimum(z, 10.0) ** 2
        z[(z < z_range[0]) | (z > z_range[1]) | ~np.isfinite(z)] = 0.0
        if dropout > 0:
            z[rng.random(z.shape) < dropout] = 0.0
        raw = z / camera.depth.scale_m
        # Metres as float32; any other unit as the integers a sensor gives (Kinect: uint16 mm).
        depth = raw.astype(np.float32) if camera.depth.scale_m == 1.0 else np.rint(raw).astype(np.uint16)
    return Frame.of(camera, t, color, depth)


def world_to_color_pixel(camera: RGBDCamera, xyz: np.ndarray) -> np.ndarray:
    """Where a world point appears in the colour image, shape (2,)."""
    p = camera.world_from_color.inverse().apply(np.asarray(xyz, float))
    return camera.color.project(p[None])[0]
