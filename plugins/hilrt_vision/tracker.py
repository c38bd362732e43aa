"""The seed's ball tracker (§4.4, Algorithm 1), registered depth and a plausibility gate.

Per frame: threshold the colour image in HSV for the bright-yellow ball (on a half-size copy of a large image,
then again at full size around each blob), and take the blobs largest first. For each: the cone of viewing
rays through its silhouette (:func:`fit_cone`, refitted on the contour points that agree with it, so a ball cut
by the image border or notched by a gripper keeps its true centre), the depth readings that land in it
(registered from the depth camera, :mod:`hilrt_vision.registration`), the range of a centre one ball radius
behind each reading (:func:`sphere_centre_ranges`), and the **plausibility gate**: a ball of the configured
radius at that range must look ``f·R/z`` px wide (``radius_tolerance``), its silhouette must be round
(``min_roundness``: the share of contour points on the fitted circle) and enough of it must carry depth
(``min_depth_support``). The first blob that passes is the ball; ``confidence`` is the product of the three
scores. A frame without a depth image (a colour-only camera) gets its range from the apparent size
(``R / sin(alpha)``) with half the confidence, since the size cannot then be checked.

>>> import numpy as np
>>> from hilrt.runtime.sensors import Frame, Intrinsics
>>> k = Intrinsics(fx=500.0, fy=500.0, cx=159.5, cy=119.5, width=320, height=240)
>>> color = np.full((240, 320, 3), 110, np.uint8)
>>> v, u = np.mgrid[0:240, 0:320]
>>> disk = (u - 159.5) ** 2 + (v - 119.5) ** 2 <= 32.5**2  # a 0.13 m ball at 2 m
>>> color[disk] = (13, 217, 255)  # BGR bright yellow
>>> depth = np.where(disk, 2.0 - 0.13 + 0.13 * (1 - np.sqrt(np.maximum(0, 1 - ((u - 159.5) ** 2 + (v - 119.5) ** 2) / 32.5**2))), 4.0).astype(np.float32)
>>> obs = HsvTracker(HsvOptions()).observe(Frame(0.0, color, depth, k, np.eye(4)))
>>> round(obs.pixel[0], 1), round(obs.pixel[1], 1), round(float(obs.xyz[2]), 2)
(159.5, 119.5, 2.0)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hilrt.runtime.rgbd import Lens, RGBDCamera
from hilrt.runtime.sensors import Frame, Intrinsics
from hilrt.types import BallObservation
from hilrt_vision.registration import depth_box, depth_points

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
    detect_step: int = Field(
        0,
        ge=0,
        le=8,
        description="find blobs on every n-th pixel first (0: 2 for images ≥ 1280 px wide, else 1)",
    )
    max_candidates: int = Field(4, ge=1, description="blobs tried, largest first, before giving up")
    erode: int = Field(2, ge=0, le=50, description="depth-image px shaved off the blob before sampling depth")
    depth_core: float = Field(
        0.7, gt=0.0, le=1.0, description="depth samples within this fraction of the apparent radius count"
    )
    depth_stat: Literal["median", "mean"] = Field(
        "median", description="statistic of the ranges from the depth inside the blob (the seed averages)"
    )
    min_depth_pixels: int = Field(5, ge=1, description="fewer depth readings on the ball: not a ball")
    depth_min: float = Field(0.5, gt=0.0, description="Kinect v2 depth range start, m")
    depth_max: float = Field(4.5, gt=0.0, description="Kinect v2 depth range end, m")
    ball_radius: float | None = Field(
        None, gt=0.0, description="m; default: the experiment's task.ball.radius"
    )
    radius_tolerance: float = Field(
        0.25, gt=0.0, description="apparent radius may differ from f·R/z by this fraction (else not a ball)"
    )
    min_roundness: float = Field(
        0.6,
        ge=0.0,
        le=1.0,
        description="share of the silhouette's points on the fitted circle (else not a ball)",
    )
    min_depth_support: float = Field(
        0.25,
        ge=0.0,
        le=1.0,
        description="share of the ball's expected depth readings present (else not a ball)",
    )
    size_fallback: bool = Field(
        True, description="frames without a depth image: range from the apparent radius (else None)"
    )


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


def contour_area(c: np.ndarray) -> float:
    """A contour's area counting its boundary pixels too (a 1-px blob is not 0), px²."""
    return float(cv2.contourArea(c)) + 0.5 * len(c)


def blobs(mask: np.ndarray, min_area: float = 0.0, limit: int = 4) -> list[np.ndarray]:
    """External contours of ``mask`` (H, W) uint8 of at least ``min_area`` px², largest first, at most
    ``limit``; each shape (k, 1, 2) int32 (x, y)."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    scored = sorted(((contour_area(c), i) for i, c in enumerate(contours)), reverse=True)
    return [contours[i] for a, i in scored[:limit] if a >= min_area]


def largest_contour(mask: np.ndarray, min_area: float = 0.0) -> np.ndarray | None:
    """The largest external contour of ``mask`` (the seed's ``max(contours)``), or None below ``min_area``."""
    found = blobs(mask, min_area, 1)
    return found[0] if found else None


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


def fit_cone_rays(d: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The circular cone through unit viewing rays ``d`` (m, 3), least squares.

    A sphere's silhouette is a circle on the sphere of directions (in the image it is an ellipse stretched away
    from the principal point, by 1/cos of the off-axis angle), so the rays satisfy ``d_i · c = cos(alpha)``
    for the direction c of the centre and the half-angle alpha: linear in ``n = c / cos(alpha)``.

    Returns:
        (c: unit direction of the centre, shape (3,); alpha, rad), or None if degenerate.
    """
    if d.shape[0] < 5:
        return None
    n, *_ = np.linalg.lstsq(d, np.ones(d.shape[0]), rcond=None)
    norm = float(np.linalg.norm(n))
    if not np.isfinite(norm) or norm <= 1.0 or n[2] <= 0:
        return None
    return n / norm, float(np.arccos(1.0 / norm))


def unit_rays(lens: Lens, points: np.ndarray) -> np.ndarray:
    """Unit viewing rays (m, 3) through pixels ``points`` (m, 2), lens distortion undone."""
    xy = lens.normalized(points)
    d = np.column_stack([xy, np.ones(xy.shape[0])])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def fit_cone(k: Intrinsics | Lens, points: np.ndarray) -> tuple[np.ndarray, float] | None:
    """:func:`fit_cone_rays` of the rays through silhouette ``points`` (m, 2) (u, v)."""
    lens = k if isinstance(k, Lens) else Lens.from_intrinsics(k)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return fit_cone_rays(unit_rays(lens, pts)) if pts.shape[0] >= 5 else None


def robust_cone(d: np.ndarray, tol: float) -> tuple[np.ndarray, float, float] | None:
    """:func:`fit_cone_rays`, refitted on the rays within ``tol`` rad of the first cone (a gripper's notch, a
    stray pixel do not pull the centre).

    Returns:
        (c, alpha, roundness: the share of the rays within ``tol`` of the final cone), or None.
    """
    cone = fit_cone_rays(d)
    if cone is None:
        return None
    for _ in range(2):
        c, alpha = cone
        inl = np.abs(np.arccos(np.clip(d @ c, -1.0, 1.0)) - alpha) <= tol
        if inl.sum() < 5 or inl.all():
            break
        refit = fit_cone_rays(d[inl])
        if refit is None:
            break
        cone = refit
    c, alpha = cone
    roundness = float(np.mean(np.abs(np.arccos(np.clip(d @ c, -1.0, 1.0)) - alpha) <= tol))
    return c, alpha, roundness


def pixel_ray(k: Intrinsics, u: float, v: float) -> np.ndarray:
    """Unit viewing ray through pixel (u, v), camera frame (x right, y down, z forward), shape (3,)."""
    r = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
    return r / np.linalg.norm(r)


def sphere_centre_ranges(ray: np.ndarray, p: np.ndarray, ball_radius: float) -> np.ndarray:
    """For each point ``p`` (m, 3) on a ball's near surface, the range along ``ray`` (3,) of a centre one
    ``ball_radius`` from it, shape (m,).

    ``s = P·ray + sqrt(R² - |P⊥|²)`` (P⊥: the point's offset from the ray): at the blob's centre the surface
    range + R (the ball-radius correction along the viewing ray); off-centre samples see the surface nearer
    the silhouette and get the matching, smaller correction, so a ball cut by the image border or far off-axis
    is ranged right too.
    """
    along = p @ ray
    perp2 = np.maximum(np.einsum("ij,ij->i", p, p) - along * along, 0.0)
    return along + np.sqrt(np.maximum(ball_radius * ball_radius - perp2, 0.0))


def centre_ranges(
    k: Intrinsics, ray: np.ndarray, u: np.ndarray, v: np.ndarray, z: np.ndarray, ball_radius: float
) -> np.ndarray:
    """:func:`sphere_centre_ranges` of pinhole samples: pixel (u, v) (m,) of z-depth z (m,)."""
    p = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=1)
    return sphere_centre_ranges(ray, p, ball_radius)


def to_robot(camera_to_robot: np.ndarray, p_cam: np.ndarray) -> np.ndarray:
    """A camera-frame point (3,) in the robot frame, with the (4, 4) camera pose."""
    t = np.asarray(camera_to_robot, dtype=float)
    return t[:3, :3] @ np.asarray(p_cam, float) + t[:3, 3]


def blob_samples(
    camera: RGBDCamera,
    depth: np.ndarray,
    roi_mask: np.ndarray,
    origin: tuple[int, int],
    z_min: float,
    z_max: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The depth readings that land on the blob ``roi_mask`` (h, w) uint8, whose pixel (0, 0) is colour pixel
    ``origin`` (x0, y0).

    Depth registered to colour: the readings under the mask; otherwise registered (depth lens → 3-D →
    ``depth_from_color`` → colour lens) from the part of the depth image that can see the blob.

    Returns:
        (p, uv): (m, 3) points in the colour camera's frame, m; (m, 2) their colour pixels.
    """
    x0, y0 = origin
    h, w = roi_mask.shape
    scale = camera.depth.scale_m
    if camera.is_registered:
        d = depth[y0 : y0 + h, x0 : x0 + w].astype(np.float32) * np.float32(scale)
        ok = (roi_mask > 0) & (d >= z_min) & (d <= z_max)
        vs, us = np.nonzero(ok)
        uv = np.column_stack([us + x0, vs + y0]).astype(np.float64)
        z = d[vs, us].astype(np.float64)
        xy = camera.color.normalized(uv)
        return np.column_stack([xy * z[:, None], z]), uv
    box = depth_box(camera, (x0, y0, x0 + w, y0 + h), z_min, z_max)
    if box is None:
        return np.zeros((0, 3)), np.zeros((0, 2))
    p, uv = depth_points(camera, depth, box, z_min, z_max)
    iu, iv = np.rint(uv[:, 0]).astype(np.int64) - x0, np.rint(uv[:, 1]).astype(np.int64) - y0
    inside = (p[:, 2] > 0) & (iu >= 0) & (iu < w) & (iv >= 0) & (iv < h)
    on = np.zeros(len(p), bool)
    on[inside] = roi_mask[iv[inside], iu[inside]] > 0
    return p[on], uv[on]


# ------------------------------------------------------------------------------------------------- the tracker


@dataclass(frozen=True)
class Candidate:
    """What the tracker made of one blob (``observation`` None: rejected, ``reason`` says why)."""

    observation: BallObservation | None
    reason: str
    pixel: tuple[float, float]
    radius_px: float
    roundness: float
    radius_ratio: float | None = None
    depth_support: float | None = None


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
        self.last_candidates: list[Candidate] = []

    def trail(self, observations: Any, **kwargs: Any) -> Any:
        """:func:`hilrt_vision.trail.build_trail` of ``observations`` with this tracker's ball radius (so code
        that holds only the plugin, like the CLI, can score a recording)."""
        from hilrt_vision.trail import build_trail

        return build_trail(observations, self.ball_radius, **kwargs)

    def mask(self, frame: Frame) -> np.ndarray:
        """The thresholded, opened mask of ``frame``, shape (H, W) uint8."""
        o = self.options
        return hsv_mask(frame.color, o.hsv_lower, o.hsv_upper, o.kernel)

    def _contours(self, color: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, tuple[int, int]]]:
        """Candidate blobs, largest first: (contour in colour pixels, its filled mask in its box, box origin)."""
        o = self.options
        h, w = color.shape[:2]
        step = o.detect_step or (2 if w >= 1280 else 1)
        if step == 1:
            mask = hsv_mask(color, o.hsv_lower, o.hsv_upper, o.kernel)
            found = blobs(mask, o.min_area, o.max_candidates)
            return [self._filled(c, (h, w)) for c in found]
        # Find blobs on a subsampled copy (a quarter of the pixels at step 2), then threshold each one's box at
        # full resolution: the contour, and so the centre and radius, are the full image's.
        small = cv2.resize(color, (w // step, h // step), interpolation=cv2.INTER_NEAREST)  # every n-th px
        coarse = blobs(
            hsv_mask(small, o.hsv_lower, o.hsv_upper, min(o.kernel, 3)),
            o.min_area / step**2,
            o.max_candidates,
        )
        out = []
        pad = 2 * step + o.kernel
        for c in coarse:
            bx, by, bw, bh = cv2.boundingRect(c)
            x0, y0 = max(bx * step - pad, 0), max(by * step - pad, 0)
            x1, y1 = min((bx + bw) * step + pad, w), min((by + bh) * step + pad, h)
            m = hsv_mask(color[y0:y1, x0:x1], o.hsv_lower, o.hsv_upper, o.kernel)
            fine = largest_contour(m, o.min_area)
            if fine is not None:
                out.append(self._filled(fine + np.array([x0, y0], np.int32), (h, w)))
        return out

    @staticmethod
    def _filled(
        contour: np.ndarray, shape: tuple[int, int]
    ) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        x, y, bw, bh = cv2.boundingRect(contour)
        roi = np.zeros((bh, bw), np.uint8)
        cv2.drawContours(roi, [contour - np.array([x, y], np.int32)], -1, 255, thickness=cv2.FILLED)
        return contour, roi, (x, y)

    def observe(self, frame: Frame) -> BallObservation | None:
        """Where the ball is in ``frame`` (robot frame), or None when no blob passes the plausibility gate.

        :attr:`last_candidates` keeps what was made of each blob tried (why it was rejected).
        """
        color = frame.color
        if color.ndim != 3 or color.shape[2] != 3:
            raise ValueError(f"frame colour must be (H, W, 3) BGR, got shape {color.shape}")
        self.last_candidates = []
        for contour, roi, origin in self._contours(color):
            cand = self._judge(frame, contour, roi, origin)
            self.last_candidates.append(cand)
            if cand.observation is not None:
                return cand.observation
        return None

    def _judge(
        self, frame: Frame, contour: np.ndarray, roi: np.ndarray, origin: tuple[int, int]
    ) -> Candidate:
        o, R = self.options, self.ball_radius
        model = frame.model
        lens = model.color
        h, w = frame.color.shape[:2]
        pts = contour.reshape(-1, 2)
        on_border = (pts[:, 0] <= 0) | (pts[:, 1] <= 0) | (pts[:, 0] >= w - 1) | (pts[:, 1] >= h - 1)
        clipped = bool(on_border.any())
        f = 0.5 * (lens.fx + lens.fy)
        area = contour_area(contour)
        r_guess = max(np.sqrt(area / np.pi), 1.0)
        # A contour point is on the circle within 0.75 px or 5 % of the radius (pixel staircase, anti-aliasing).
        tol = max(0.75, 0.05 * r_guess) / f
        cone = robust_cone(unit_rays(lens, pts[~on_border].astype(np.float64)), tol)
        if cone is None:
            u, v = pts.mean(axis=0)
            return Candidate(
                None, "silhouette is no circle (cone fit failed)", (float(u), float(v)), 0.0, 0.0
            )
        ray, alpha, roundness = cone
        # Contour points are the centres of the blob's edge pixels, half a pixel inside its edge.
        alpha += 0.5 / f
        u, v = (float(x) for x in lens.project(ray[None])[0])
        r_px = f * float(np.tan(alpha))
        base = dict(pixel=(u, v), radius_px=r_px, roundness=roundness)
        if roundness < o.min_roundness:
            return Candidate(None, f"not round: {roundness:.2f} of the silhouette on a circle", **base)
        clip_factor = 0.8 if clipped else 1.0
        if frame.depth is None:
            if not o.size_fallback:
                return Candidate(None, "no depth image (size_fallback off)", **base)
            s = R / np.sin(alpha)
            conf = 0.5 * roundness * clip_factor
            return Candidate(
                self._obs(frame, ray * s, u, v, r_px, conf), "ok: range from apparent size", **base
            )
        # Depth readings on the blob, its edge shaved off (it mixes ball and background) by ``erode`` depth px.
        d = model.depth
        px_per_depth_px = max(1.0, f / (0.5 * (d.fx + d.fy)))
        erode = round(o.erode * px_per_depth_px)
        eroded = roi
        if erode > 0:
            e = cv2.erode(roi, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * erode + 1, 2 * erode + 1)))
            if e.any():  # a tiny blob keeps its pixels rather than losing them all
                eroded = e
        # Only the core of the disk, where a sensor's edge noise and a mesh's facets matter least.
        x0, y0 = origin
        yy, xx = np.mgrid[y0 : y0 + roi.shape[0], x0 : x0 + roi.shape[1]]
        core_mask = (eroded > 0) & ((xx - u) ** 2 + (yy - v) ** 2 <= (o.depth_core * r_px) ** 2)
        if core_mask.sum() < 4:
            core_mask = eroded > 0
        p, _ = blob_samples(model, frame.depth, core_mask.astype(np.uint8), origin, o.depth_min, o.depth_max)
        expected = float(core_mask.sum()) * (d.fx * d.fy) / (lens.fx * lens.fy)
        if len(p) < o.min_depth_pixels:
            return Candidate(None, f"no depth on the blob ({len(p)} readings)", **base, depth_support=0.0)
        ranges = sphere_centre_ranges(ray, p, R)
        med = float(np.median(ranges))
        inl = np.abs(ranges - med) <= max(0.5 * R, 0.05)  # what is behind the ball's edge does not count
        ranges = ranges[inl]
        support = min(1.0, len(ranges) / max(expected, 1.0))
        s = float(np.median(ranges) if o.depth_stat == "median" else np.mean(ranges))
        ratio = float(np.tan(alpha) / np.tan(np.arcsin(min(R / s, 1.0))))
        base.update(radius_ratio=ratio, depth_support=support)
        if len(ranges) < o.min_depth_pixels or support < o.min_depth_support:
            return Candidate(None, f"too little depth on the blob ({support:.2f} of it)", **base)
        if abs(ratio - 1.0) > o.radius_tolerance:
            expect = f * R / s
            return Candidate(
                None, f"wrong size: {r_px:.1f} px where a ball at {s:.2f} m is {expect:.1f} px", **base
            )
        size_score = 1.0 - (abs(ratio - 1.0) / o.radius_tolerance) ** 2
        support_score = min(1.0, support / 0.5)
        conf = roundness * size_score * support_score * clip_factor
        return Candidate(self._obs(frame, ray * s, u, v, r_px, conf), "ok", **base)

    @staticmethod
    def _obs(
        frame: Frame, p_cam: np.ndarray, u: float, v: float, r_px: float, conf: float
    ) -> BallObservation:
        return BallObservation(
            t=float(frame.t),
            xyz=to_robot(frame.camera_to_robot, p_cam),
            pixel=(u, v),
            radius=r_px,
            confidence=float(np.clip(conf, 0.0, 1.0)),
        )

    def camera_point(self, obs: BallObservation, frame: Frame) -> np.ndarray:
        """The observation's centre in the colour camera's frame, shape (3,)."""
        t = np.asarray(frame.camera_to_robot, float)
        return t[:3, :3].T @ (np.asarray(obs.xyz, float) - t[:3, 3])


def make_tracker(options: HsvOptions, *, experiment: Any | None = None, **_: Any) -> HsvTracker:
    """The plugin factory (``sensors: {tracker: {name: hsv, …}}``)."""
    return HsvTracker(options, experiment)
