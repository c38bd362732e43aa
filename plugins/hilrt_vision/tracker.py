"""The seed's ball tracker (§4.4, Algorithm 1): HSV threshold, largest contour, depth inside it, back-projection.

Per frame: threshold the colour image in HSV for the bright-yellow ball, open the mask, take the largest
external contour, sample the registered depth inside it (eroded a little, so the ball's silhouette edge —
where depth mixes ball and background — does not count), and back-project through the pinhole model into the
camera frame, then into the robot frame with ``frame.camera_to_robot``.

The ball's direction comes from the cone of viewing rays through its silhouette (:func:`fit_cone`; a
sphere's silhouette is a circle on the sphere of directions, an ellipse in the image far off-axis), so a ball
cut by the image border keeps its true centre. The depth camera sees the ball's near surface, so the centre
is further along the viewing ray: each depth sample in the blob gives the range of a centre one ball radius
behind it (:func:`centre_ranges`; the radius itself at the blob's centre, less towards the silhouette), and
the median of those is the range. Without usable depth the range comes from the apparent size
(``R / sin(alpha)``), with half the confidence.

>>> import numpy as np
>>> from hilrt.runtime.sensors import Frame, Intrinsics
>>> k = Intrinsics(fx=500.0, fy=500.0, cx=159.5, cy=119.5, width=320, height=240)
>>> color = np.zeros((240, 320, 3), np.uint8)
>>> color[100:140, 140:180] = (13, 217, 255)  # BGR bright yellow
>>> depth = np.full((240, 320), 2.0, np.float32)
>>> obs = HsvTracker(HsvOptions()).observe(Frame(0.0, color, depth, k, np.eye(4)))
>>> round(obs.pixel[0], 1), round(obs.pixel[1], 1)
(159.5, 119.5)
"""

from __future__ import annotations

from typing import Any, Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hilrt.runtime.sensors import Frame, Intrinsics
from hilrt.types import BallObservation

HSV3 = tuple[int, int, int]


class HsvOptions(BaseModel):
    """Options of the ``hsv`` tracker (``sensors.tracker`` section, beside ``name``).

    OpenCV's HSV: H in 0..179 (degrees / 2), S and V in 0..255. The simulated ball (RGB 1.0, 0.85, 0.05) has
    H ≈ 25; the orange rim (H ≈ 7) and the grey floor (S ≈ 25) stay out of the default band.
    """

    model_config = ConfigDict(extra="forbid")

    hsv_lower: HSV3 = Field((18, 110, 70), description="lowest H, S, V of the ball (OpenCV scale)")
    hsv_upper: HSV3 = Field((38, 255, 255), description="highest H, S, V of the ball (OpenCV scale)")
    kernel: int = Field(3, ge=0, le=31, description="morphological opening kernel, px (0 or 1: none)")
    min_area: float = Field(12.0, ge=0.0, description="smallest blob taken for the ball, px²")
    erode: int = Field(2, ge=0, le=50, description="px shaved off the blob before sampling depth")
    depth_core: float = Field(
        0.7, gt=0.0, le=1.0, description="depth samples within this fraction of the apparent radius count"
    )
    depth_stat: Literal["median", "mean"] = Field(
        "median", description="statistic of the valid depth inside the blob (the seed averages)"
    )
    min_depth_pixels: int = Field(5, ge=1, description="fewer valid depth pixels: range from apparent size")
    depth_min: float = Field(0.5, gt=0.0, description="Kinect v2 depth range start, m")
    depth_max: float = Field(4.5, gt=0.0, description="Kinect v2 depth range end, m")
    ball_radius: float | None = Field(
        None, gt=0.0, description="m; default: the experiment's task.ball.radius"
    )
    size_fallback: bool = Field(True, description="without depth, range from the apparent radius (else None)")


# ---------------------------------------------------------------------------------------------- pure functions


def hsv_mask(color: np.ndarray, lower: HSV3, upper: HSV3, kernel: int = 0) -> np.ndarray:
    """Pixels whose HSV lies in [lower, upper], opened with a ``kernel`` × ``kernel`` ellipse.

    Args:
        color: array, shape (H, W, 3), uint8, BGR.

    Returns:
        array, shape (H, W), uint8, 255 on the ball's colour.
    """
    hsv = cv2.cvtColor(color, cv2.COLOR_BGR2HSV)
    lo, hi = np.array(lower, np.uint8), np.array(upper, np.uint8)
    if lo[0] <= hi[0]:
        mask = cv2.inRange(hsv, lo, hi)
    else:  # a hue band wrapping through red (179 → 0)
        mask = cv2.inRange(hsv, lo, np.array([179, hi[1], hi[2]], np.uint8))
        mask |= cv2.inRange(hsv, np.array([0, lo[1], lo[2]], np.uint8), hi)
    if kernel > 1:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kernel, kernel))
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, k)
    return mask


def largest_contour(mask: np.ndarray, min_area: float = 0.0) -> np.ndarray | None:
    """The largest external contour of ``mask`` (H, W) uint8, shape (k, 1, 2) int32 (x, y), or None if no
    blob reaches ``min_area`` px²."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    best, best_area = None, -1.0
    for c in contours:
        a = cv2.contourArea(c) + 0.5 * len(c)  # counts the boundary pixels too: a 1-px blob is not 0
        if a > best_area:
            best, best_area = c, a
    if best is None or best_area < min_area:
        return None
    return best


def fit_circle(points: np.ndarray) -> tuple[float, float, float] | None:
    """Least-squares (Kåsa) circle through ``points`` (k, 2): centre (u, v) and radius, or None if degenerate."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if pts.shape[0] < 5:
        return None
    x, y = pts[:, 0], pts[:, 1]
    a = np.stack([x, y, np.ones_like(x)], axis=1)
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    u, v = sol[0] / 2, sol[1] / 2
    r2 = sol[2] + u * u + v * v
    if not np.isfinite(r2) or r2 <= 0:
        return None
    return float(u), float(v), float(np.sqrt(r2))


def fit_cone(k: Intrinsics, points: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The circular cone of viewing rays through silhouette ``points`` (m, 2) (u, v), least squares.

    A sphere's silhouette is a circle on the sphere of directions (in the image it is an ellipse stretched
    away from the principal point, by 1/cos of the off-axis angle), so the rays d_i satisfy
    ``d_i · c = cos(alpha)`` for the direction c of the centre and the half-angle alpha: linear in
    ``n = c / cos(alpha)``.

    Returns:
        (c: unit direction of the centre, shape (3,), camera frame; alpha, rad), or None if degenerate.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if pts.shape[0] < 5:
        return None
    d = np.stack([(pts[:, 0] - k.cx) / k.fx, (pts[:, 1] - k.cy) / k.fy, np.ones(pts.shape[0])], 1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n, *_ = np.linalg.lstsq(d, np.ones(pts.shape[0]), rcond=None)
    norm = float(np.linalg.norm(n))
    if not np.isfinite(norm) or norm <= 1.0 or n[2] <= 0:
        return None
    return n / norm, float(np.arccos(1.0 / norm))


def project_ray(k: Intrinsics, ray: np.ndarray) -> tuple[float, float]:
    """Pixel (u, v) of a camera-frame direction ``ray`` (3,) with positive z."""
    return k.fx * ray[0] / ray[2] + k.cx, k.fy * ray[1] / ray[2] + k.cy


def blob_circle(
    contour: np.ndarray, shape: tuple[int, int], k: Intrinsics | None = None
) -> tuple[float, float, float, bool]:
    """The ball's image circle from its contour (k, 1, 2) in an image of ``shape`` (H, W).

    With intrinsics ``k``: the cone of rays through the contour points off the image border
    (:func:`fit_cone`), so the centre is right for a ball far off-axis or cut by the border (the ball partly
    out of frame); the radius is ``f·tan(alpha)``. A whole blob whose cone disagrees with its area by more
    than a quarter (an occluded, notched ball), or no ``k``: the centroid and the radius of a disk of its area
    (+ half a pixel for the boundary); a clipped blob without ``k``: a circle fitted in the image.

    Returns:
        (u, v, radius_px, clipped).
    """
    h, w = shape
    pts = contour.reshape(-1, 2)
    on_border = (pts[:, 0] <= 0) | (pts[:, 1] <= 0) | (pts[:, 0] >= w - 1) | (pts[:, 1] >= h - 1)
    clipped = bool(on_border.any())
    m = cv2.moments(contour)
    area = m["m00"]
    r_area = float(np.sqrt(max(area, 0.0) / np.pi)) + 0.5
    free = pts[~on_border]
    if k is not None:
        cone = fit_cone(k, free)
        if cone is not None:
            ray, alpha = cone
            u, v = project_ray(k, ray)
            r = 0.5 * (k.fx + k.fy) * float(np.tan(alpha)) + 0.5
            if clipped or abs(r - r_area) <= 0.25 * r_area:
                return float(u), float(v), r, clipped
    elif clipped:
        fit = fit_circle(free)
        if fit is not None:
            return fit[0], fit[1], fit[2] + 0.5, True
    if area <= 0:
        u, v = pts.mean(axis=0)
        return float(u), float(v), 0.5, clipped
    return m["m10"] / area, m["m01"] / area, r_area, clipped


def blob_depth(
    depth: np.ndarray,
    contour: np.ndarray,
    color_shape: tuple[int, int],
    erode: int,
    depth_min: float,
    depth_max: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The valid depth pixels inside the contour, eroded by ``erode`` px (the silhouette's edge mixes ball and
    background).

    Args:
        depth: array, shape (Hd, Wd), metres (z-depth), 0 where unknown; when its size differs from the colour
            image (H, W) = ``color_shape`` the contour is scaled to it (same field of view assumed).
        contour: array, shape (k, 1, 2), colour-image pixels.

    Returns:
        (u, v, z): arrays, shape (m,): colour-image pixel coordinates of the samples and their depth, m.
    """
    hd, wd = depth.shape[:2]
    sx, sy = wd / color_shape[1], hd / color_shape[0]
    pts = contour.reshape(-1, 2).astype(np.float64)
    if (sx, sy) != (1.0, 1.0):
        pts = (pts + 0.5) * np.array([sx, sy]) - 0.5
        erode = round(erode * sx)
    x0, y0 = np.floor(pts.min(axis=0)).astype(int) - 1
    x1, y1 = np.ceil(pts.max(axis=0)).astype(int) + 2
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, wd), min(y1, hd)
    empty = np.zeros(0)
    if x1 <= x0 or y1 <= y0:
        return empty, empty, empty
    roi = np.zeros((y1 - y0, x1 - x0), np.uint8)
    local = np.round(pts - [x0, y0]).astype(np.int32).reshape(-1, 1, 2)
    cv2.drawContours(roi, [local], -1, 255, thickness=cv2.FILLED)
    if erode > 0:
        eroded = cv2.erode(roi, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * erode + 1, 2 * erode + 1)))
        if eroded.any():  # a tiny blob keeps its pixels rather than losing them all
            roi = eroded
    d = depth[y0:y1, x0:x1]
    ok = (roi > 0) & (d >= depth_min) & (d <= depth_max)
    vs, us = np.nonzero(ok)
    u = (us + x0 + 0.5) / sx - 0.5
    v = (vs + y0 + 0.5) / sy - 0.5
    return u, v, d[ok].astype(np.float64)


def pixel_ray(k: Intrinsics, u: float, v: float) -> np.ndarray:
    """Unit viewing ray through pixel (u, v), camera frame (x right, y down, z forward), shape (3,)."""
    r = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
    return r / np.linalg.norm(r)


def centre_ranges(
    k: Intrinsics, ray: np.ndarray, u: np.ndarray, v: np.ndarray, z: np.ndarray, ball_radius: float
) -> np.ndarray:
    """For each depth sample on the ball's near surface, the range along ``ray`` (3,) of a centre one
    ``ball_radius`` away from it, shape (m,).

    The sample is the 3-D point P = z·((u - cx)/fx, (v - cy)/fy, 1); the centre s·ray with |P - s·ray| = R on
    the near side gives ``s = P·ray + sqrt(R² - |P⊥|²)`` (P⊥: P's offset from the ray). At the blob's centre
    that is the surface range + R (the ball-radius correction along the viewing ray); off-centre samples see
    the surface nearer the silhouette and get the matching, smaller correction, so a ball cut by the image
    border or far off-axis is ranged right too.
    """
    p = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=1)
    along = p @ ray
    perp2 = np.maximum(np.einsum("ij,ij->i", p, p) - along * along, 0.0)
    return along + np.sqrt(np.maximum(ball_radius * ball_radius - perp2, 0.0))


def ball_centre_camera(
    k: Intrinsics,
    u: float,
    v: float,
    radius_px: float,
    ball_radius: float,
    samples: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    stat: str = "median",
) -> np.ndarray:
    """The ball's centre in the camera frame, shape (3,), m.

    With depth ``samples`` (u, v, z arrays, see :func:`blob_depth`): at the ``stat`` of the
    :func:`centre_ranges` along the ray through (u, v). Without: at the range where a sphere of
    ``ball_radius`` looks ``radius_px`` wide (``R / sin(alpha)``, alpha from the focal length).
    """
    ray = pixel_ray(k, u, v)
    if samples is not None and samples[2].size:
        s = centre_ranges(k, ray, *samples, ball_radius)
        return ray * float(np.median(s) if stat == "median" else np.mean(s))
    f = 0.5 * (k.fx + k.fy)
    half_angle = np.arctan2(max(radius_px, 0.5), f)
    return ray * (ball_radius / np.sin(half_angle))


def to_robot(camera_to_robot: np.ndarray, p_cam: np.ndarray) -> np.ndarray:
    """A camera-frame point (3,) in the robot frame, with the (4, 4) camera pose."""
    t = np.asarray(camera_to_robot, dtype=float)
    return t[:3, :3] @ np.asarray(p_cam, float) + t[:3, 3]


# ------------------------------------------------------------------------------------------------- the tracker


class HsvTracker:
    """The :class:`~hilrt.runtime.sensors.Tracker` ``hsv`` (see the module docstring)."""

    def __init__(self, options: HsvOptions, experiment: Any | None = None) -> None:
        if options.depth_max <= options.depth_min:
            raise ValueError("tracker depth_max must exceed depth_min")
        if any(lo > hi for lo, hi in zip(options.hsv_lower[1:], options.hsv_upper[1:], strict=True)):
            raise ValueError("tracker hsv_lower S/V must not exceed hsv_upper S/V")
        self.options = options
        radius = options.ball_radius
        if radius is None:
            radius = float(experiment.task.ball.radius) if experiment is not None else 0.13
        self.ball_radius = float(radius)

    def trail(self, observations: Any, **kwargs: Any) -> Any:
        """:func:`hilrt_vision.trail.build_trail` of ``observations`` with this tracker's ball radius (so code
        that holds only the plugin, like the CLI, can score a recording)."""
        from hilrt_vision.trail import build_trail

        return build_trail(observations, self.ball_radius, **kwargs)

    def mask(self, frame: Frame) -> np.ndarray:
        """The thresholded, opened mask of ``frame``, shape (H, W) uint8."""
        o = self.options
        return hsv_mask(frame.color, o.hsv_lower, o.hsv_upper, o.kernel)

    def observe(self, frame: Frame) -> BallObservation | None:
        """Where the ball is in ``frame`` (robot frame), or None when no blob of its colour is big enough."""
        o = self.options
        color = frame.color
        if color.ndim != 3 or color.shape[2] != 3:
            raise ValueError(f"frame colour must be (H, W, 3) BGR, got shape {color.shape}")
        contour = largest_contour(self.mask(frame), o.min_area)
        if contour is None:
            return None
        shape = color.shape[:2]
        u, v, r_px, clipped = blob_circle(contour, shape, frame.intrinsics)
        samples = None
        if frame.depth is not None:
            samples = blob_depth(frame.depth, contour, shape, o.erode, o.depth_min, o.depth_max)
            # The core of the disk: where a depth sensor's edge noise and a mesh's facets matter least.
            core = np.hypot(samples[0] - u, samples[1] - v) <= o.depth_core * r_px
            if core.sum() >= o.min_depth_pixels:
                samples = (samples[0][core], samples[1][core], samples[2][core])
        has_depth = samples is not None and samples[2].size >= o.min_depth_pixels
        if not has_depth and not o.size_fallback:
            return None
        p_cam = ball_centre_camera(
            frame.intrinsics, u, v, r_px, self.ball_radius, samples if has_depth else None, o.depth_stat
        )
        # How disk-like the blob is (1 for a clean, whole ball), halved without depth, 0.8× when clipped.
        area = cv2.contourArea(contour) + 0.5 * len(contour)
        fill = float(np.clip(area / (np.pi * r_px * r_px), 0.0, 1.0)) if not clipped else 0.8
        confidence = fill * (1.0 if has_depth else 0.5)
        return BallObservation(
            t=float(frame.t),
            xyz=to_robot(frame.camera_to_robot, p_cam),
            pixel=(float(u), float(v)),
            radius=float(r_px),
            confidence=float(confidence),
        )


def make_tracker(options: HsvOptions, *, experiment: Any | None = None, **_: Any) -> HsvTracker:
    """The plugin factory (``sensors: {tracker: {name: hsv, …}}``)."""
    return HsvTracker(options, experiment)
