"""Depth registration: depth pixels → 3-D with the depth lens → the colour camera's frame → colour pixels.

A Kinect's depth camera sits beside its colour camera with its own intrinsics, resolution and lens distortion, so
the depth of a colour pixel is found by moving depth samples into the colour image (libfreenect2's
``Registration`` does the same with the device's factory parameters). Everything here is vectorised numpy on an
:class:`~hilrt.runtime.rgbd.RGBDCamera`:

- :func:`depth_points`: the valid depth pixels of a box of the depth image as 3-D points in the colour camera's
  frame and their colour pixels (what the tracker uses, on the few hundred pixels around the ball);
- :func:`depth_box`: which box of the depth image can see a box of the colour image at ``z_min``..``z_max``
  (the epipolar sweep: ≈ f_d·b/z px of parallax, 36 px at 0.5 m for the Kinect's 5 cm baseline);
- :func:`register_depth`: the whole depth image as z-depth in the colour image (nearest point wins; sparse
  where the colour image is finer than the depth image), for viewers and for tools that want registered depth.
"""

from __future__ import annotations

import numpy as np

from hilrt.runtime.rgbd import RGBDCamera

Box = tuple[int, int, int, int]
"""(x0, y0, x1, y1): columns x0..x1-1 and rows y0..y1-1 of an image."""


def depth_points(
    camera: RGBDCamera,
    depth: np.ndarray,
    box: Box | None = None,
    z_min: float = 0.0,
    z_max: float = np.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """The valid depth readings in ``box`` of the raw depth image, registered into the colour camera.

    Args:
        camera: the sensor (``camera.depth`` must be set).
        depth: array, shape (Hd, Wd), raw units (metres = raw × ``camera.depth.scale_m``), 0 = no reading.
        box: part of the depth image (default: all of it).
        z_min, z_max: readings outside this range (m, along the depth camera's axis) are dropped.

    Returns:
        (p, uv): arrays, shape (m, 3) points in the colour camera's frame, m, and (m, 2) their colour pixels
        (distortion included; may lie outside the colour image, or behind it with p z ≤ 0 — callers filter).
    """
    lens = camera.depth
    if lens is None:
        raise ValueError("the camera has no depth lens")
    x0, y0, x1, y1 = box if box is not None else (0, 0, lens.width, lens.height)
    z = depth[y0:y1, x0:x1].astype(np.float32) * np.float32(lens.scale_m)
    ok = (z > z_min) & (z <= z_max) if z_min > 0 else (z > 0) & (z <= z_max)
    vs, us = np.nonzero(ok)
    zs = z[vs, us].astype(np.float64)
    xy = lens.ray_grid[vs + y0, us + x0].astype(np.float64)
    p_depth = np.empty((zs.shape[0], 3))
    p_depth[:, 0] = xy[:, 0] * zs
    p_depth[:, 1] = xy[:, 1] * zs
    p_depth[:, 2] = zs
    p = p_depth if camera.depth_from_color.is_identity else camera.color_from_depth.apply(p_depth)
    uv = camera.color.project(p) if p.shape[0] else np.zeros((0, 2))
    return p, uv


def depth_box(camera: RGBDCamera, color_box: Box, z_min: float, z_max: float, margin: int = 2) -> Box | None:
    """The box of the depth image whose readings at ``z_min``..``z_max`` m can land in ``color_box``.

    The colour box's corners and edge midpoints are cast into the colour camera at both depths (z along the
    colour camera's axis), moved into the depth camera and projected with its distortion; the bounding box of
    those points grows by ``margin`` px. None when it misses the depth image.
    """
    lens = camera.depth
    assert lens is not None
    x0, y0, x1, y1 = color_box
    xs, ys = np.array([x0 - 0.5, (x0 + x1) / 2, x1 - 0.5]), np.array([y0 - 0.5, (y0 + y1) / 2, y1 - 0.5])
    gu, gv = np.meshgrid(xs, ys)
    xy = camera.color.normalized(np.stack([gu.ravel(), gv.ravel()], 1))
    pts = [np.column_stack([xy * z, np.full(len(xy), z)]) for z in (z_min, z_max)]
    p = camera.depth_from_color.apply(np.concatenate(pts))
    p = p[p[:, 2] > 1e-6]
    if not len(p):
        return None
    uv = lens.project(p)
    bx0, by0 = np.floor(uv.min(axis=0)).astype(int) - margin
    bx1, by1 = np.ceil(uv.max(axis=0)).astype(int) + margin + 1
    bx0, by0, bx1, by1 = max(bx0, 0), max(by0, 0), min(bx1, lens.width), min(by1, lens.height)
    if bx1 <= bx0 or by1 <= by0:
        return None
    return int(bx0), int(by0), int(bx1), int(by1)


def register_depth(camera: RGBDCamera, depth: np.ndarray) -> np.ndarray:
    """The depth image as z-depth (m) in the colour image, shape (H, W) float32, 0 where no reading landed.

    Each depth reading is splatted into the colour pixel it projects to; where several land in one pixel the
    nearest wins (a point the depth camera sees behind an object's edge is hidden from the colour camera).
    """
    c = camera.color
    out = np.full(c.height * c.width, np.inf, np.float32)
    p, uv = depth_points(camera, depth)
    iu, iv = np.rint(uv[:, 0]).astype(np.int64), np.rint(uv[:, 1]).astype(np.int64)
    ok = (p[:, 2] > 0) & (iu >= 0) & (iu < c.width) & (iv >= 0) & (iv < c.height)
    np.minimum.at(out, iv[ok] * c.width + iu[ok], p[ok, 2].astype(np.float32))
    out[np.isinf(out)] = 0.0
    return out.reshape(c.height, c.width)
