"""Drawing primitives of the emulated endoscope, straight into the distorted image.

Nothing is rendered into an undistorted canvas and remapped afterwards (a full-frame
`cv2.remap` costs more than the whole frame budget). Instead:

- polygons (instrument silhouettes, occluders, outlines) are sampled along their edges,
  projected with the camera's distortion and filled with sub-pixel, anti-aliased edges;
- planar textures (the ChArUco board, the keydot) are drawn by `cv2.remap` over their
  image region only, from a per-pixel lookup of the undistorted ray of every output
  pixel (computed once) through the inverse plane homography. Each texture keeps a
  mip pyramid (INTER_AREA halvings), and the level nearest one texel per pixel is used,
  so marker edges are area-sampled rather than aliased.
"""
from __future__ import annotations

import cv2
import numpy as np

from firmware_io.endoscope import CameraModel

#: nothing nearer the camera than this is drawn (m)
NEAR_PLANE = 0.01
_SHIFT = 4  # fixed-point bits for sub-pixel polygon vertices
_SCALE = float(1 << _SHIFT)
_STEPS = {n: np.linspace(0.0, 1.0, n)[:, None] for n in range(2, 17)}


class UndistortLookup:
    """Undistorted normalised ray (x, y) of every pixel of `camera` (float32 maps)."""

    def __init__(self, camera: CameraModel) -> None:
        u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
        pixels = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        rays = cv2.undistortPoints(pixels, camera.K, camera.dist).reshape(camera.height, camera.width, 2)
        self.x = np.ascontiguousarray(rays[..., 0], dtype=np.float32)
        self.y = np.ascontiguousarray(rays[..., 1], dtype=np.float32)


class PlanarTexture:
    """An image printed on a plane: level-0 texel (i, j) covers plane point
    (x0 + i s, y0 + j s) to (x0 + (i+1) s, y0 + (j+1) s), z = 0 of the plane's frame."""

    def __init__(self, image: np.ndarray, origin: tuple[float, float], texel: float, levels: int = 5) -> None:
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        self.origin = origin
        self.size = (image.shape[1] * texel, image.shape[0] * texel)
        self.levels: list[tuple[np.ndarray, float]] = [(image, texel)]
        for _ in range(levels - 1):
            img, s = self.levels[-1]
            if min(img.shape[:2]) < 8:
                break
            half = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
            self.levels.append((half, s * img.shape[1] / half.shape[1]))

    def outline(self) -> np.ndarray:
        """The texture's four corners in the plane (4 x 3), image order TL, TR, BR, BL."""
        (x0, y0), (w, h) = self.origin, self.size
        return np.array([[x0, y0, 0.0], [x0 + w, y0, 0.0], [x0 + w, y0 + h, 0.0], [x0, y0 + h, 0.0]])

    def draw(self, out: np.ndarray, lookup: UndistortLookup, T_camera_plane: np.ndarray, polygon_px: np.ndarray,
             corners_px: np.ndarray) -> None:
        """Paint the texture into `out` where the plane shows, given its projected outline
        and its four projected corners (TL, TR, BR, BL)."""
        x0 = max(int(np.floor(polygon_px[:, 0].min())) - 1, 0)
        y0 = max(int(np.floor(polygon_px[:, 1].min())) - 1, 0)
        x1 = min(int(np.ceil(polygon_px[:, 0].max())) + 2, out.shape[1])
        y1 = min(int(np.ceil(polygon_px[:, 1].max())) + 2, out.shape[0])
        if x1 <= x0 or y1 <= y0:
            return
        tl, tr, br, bl = corners_px
        # pixels per metre along the more foreshortened texture axis: a level with about one
        # texel per pixel there is blurred along the other axis rather than aliased along this one
        per_metre = min((np.linalg.norm(tr - tl) + np.linalg.norm(br - bl)) / (2 * self.size[0]),
                        (np.linalg.norm(bl - tl) + np.linalg.norm(br - tr)) / (2 * self.size[1]))
        image, s = min(self.levels, key=lambda level: abs(np.log(max(per_metre, 1e-9) * level[1])))
        G = T_camera_plane[:3, [0, 1, 3]]
        A = np.array([[1.0 / s, 0.0, -self.origin[0] / s - 0.5], [0.0, 1.0 / s, -self.origin[1] / s - 0.5], [0.0, 0.0, 1.0]])
        M = (A @ np.linalg.inv(G)).astype(np.float32)
        rx, ry = lookup.x[y0:y1, x0:x1], lookup.y[y0:y1, x0:x1]
        w = M[2, 0] * rx + M[2, 1] * ry + M[2, 2]
        map_x = (M[0, 0] * rx + M[0, 1] * ry + M[0, 2]) / w
        map_y = (M[1, 0] * rx + M[1, 1] * ry + M[1, 2]) / w
        roi = out[y0:y1, x0:x1]
        cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, dst=roi, borderMode=cv2.BORDER_TRANSPARENT)


def sample_edges(corners: np.ndarray, samples: int) -> np.ndarray:
    """A closed polygon (N x 3) with `samples` points per edge, so that its distorted
    projection follows the curved image of each straight edge."""
    t = np.linspace(0.0, 1.0, samples, endpoint=False)[:, None]
    nxt = np.roll(corners, -1, axis=0)
    return np.concatenate([a + t * (b - a) for a, b in zip(corners, nxt)])


def _view_planes(near: float, half_width: float, half_height: float) -> tuple[tuple[float, float, float, float], ...]:
    """(a, b, c, d) with a X + b Y + c Z + d >= 0 inside: the near plane and the widened pyramid."""
    return ((0.0, 0.0, 1.0, -near), (-1.0, 0.0, half_width, 0.0), (1.0, 0.0, half_width, 0.0),
            (0.0, -1.0, half_height, 0.0), (0.0, 1.0, half_height, 0.0))


def inside_view(points: np.ndarray, near: float, half_width: float, half_height: float) -> bool:
    """Whether every camera-frame point (N x 3) lies inside the view of `clip_segment`."""
    return all(bool(np.all(points @ (a, b, c) + d >= 0.0)) for a, b, c, d in _view_planes(near, half_width, half_height))


def clip_segment(A: np.ndarray, B: np.ndarray, near: float, half_width: float, half_height: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The part of segment AB (camera frame) in front of `near` and inside a widened view
    pyramid |X| <= half_width Z, |Y| <= half_height Z (the distortion model means nothing
    far outside the image); None when nothing is left."""
    ax, ay, az = (float(v) for v in A)
    dx, dy, dz = (float(v) for v in B - A)
    lo, hi = 0.0, 1.0
    # each plane: f0 + t df >= 0 along the segment
    for a, b, c, d in _view_planes(near, half_width, half_height):
        f0, df = a * ax + b * ay + c * az + d, a * dx + b * dy + c * dz
        if abs(df) < 1e-15:
            if f0 < 0.0:
                return None
        elif df > 0.0:
            lo = max(lo, -f0 / df)
        else:
            hi = min(hi, -f0 / df)
    if hi <= lo:
        return None
    return A + lo * (B - A), A + hi * (B - A)


def clip_polygon(points: np.ndarray, near: float, half_width: float, half_height: float) -> np.ndarray | None:
    """The part of a planar polygon (N x 3, camera frame) inside the view of `clip_segment`
    (Sutherland-Hodgman, one plane at a time); None when nothing is left. Projecting a
    vertex far outside the view or behind the camera means nothing (or NaN)."""
    poly = [tuple(float(v) for v in p) for p in points]
    for a, b, c, d in _view_planes(near, half_width, half_height):
        if not poly:
            return None
        out = []
        for i, P in enumerate(poly):
            Q = poly[(i + 1) % len(poly)]
            fp, fq = a * P[0] + b * P[1] + c * P[2] + d, a * Q[0] + b * Q[1] + c * Q[2] + d
            if fp >= 0.0:
                out.append(P)
            if (fp >= 0.0) != (fq >= 0.0):
                t = fp / (fp - fq)
                out.append(tuple(p + t * (q - p) for p, q in zip(P, Q)))
        poly = out
    return np.array(poly) if len(poly) >= 3 else None


def cylinder_outline(A: np.ndarray, B: np.ndarray, radius: float, samples: int = 4) -> np.ndarray:
    """Silhouette (2 samples x 3, camera frame) of a cylinder from A to B: along each side
    the axis point moved by `radius` across both the axis and the line of sight."""
    D = B - A
    P = A + _STEPS[samples] * D
    side = np.empty_like(P)  # D x P, written out: np.cross costs more than the rest here
    side[:, 0] = D[1] * P[:, 2] - D[2] * P[:, 1]
    side[:, 1] = D[2] * P[:, 0] - D[0] * P[:, 2]
    side[:, 2] = D[0] * P[:, 1] - D[1] * P[:, 0]
    side *= radius / np.maximum(np.sqrt((side * side).sum(axis=1, keepdims=True)), 1e-12)
    return np.concatenate([P + side, (P - side)[::-1]])


def fill(out: np.ndarray, polygon_px: np.ndarray, color: tuple[int, int, int]) -> None:
    """Fill a polygon given in float pixels, with sub-pixel vertices and anti-aliased edges."""
    pts = np.round(polygon_px * _SCALE).astype(np.int32)
    cv2.fillPoly(out, [pts], color, lineType=cv2.LINE_AA, shift=_SHIFT)


def polyline(out: np.ndarray, points_px: np.ndarray, color: tuple[int, int, int], thickness: int) -> None:
    pts = np.round(points_px * _SCALE).astype(np.int32)
    cv2.polylines(out, [pts], False, color, thickness, lineType=cv2.LINE_AA, shift=_SHIFT)


def hidden_fraction(target_px: np.ndarray, covers_px: list[np.ndarray], width: int, height: int) -> float:
    """Fraction of the polygon `target_px` that does not show: covered by any of
    `covers_px` or outside the width x height image (rasterised on its bounding box)."""
    x0, y0 = np.floor(target_px.min(axis=0)).astype(int)
    x1, y1 = np.ceil(target_px.max(axis=0)).astype(int) + 1
    if (x1 - x0) * (y1 - y0) > 4 * width * height:
        return 1.0  # a target this large in the image is degenerate (behind or at the camera)
    offset = np.array([x0, y0], dtype=np.float64)
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillPoly(mask, [np.round((target_px - offset) * _SCALE).astype(np.int32)], 255, shift=_SHIFT)
    total = cv2.countNonZero(mask)
    if total == 0:
        return 1.0
    for poly in covers_px:
        cv2.fillPoly(mask, [np.round((poly - offset) * _SCALE).astype(np.int32)], 0, shift=_SHIFT)
    inside = mask[max(0, -y0):max(0, height - y0), max(0, -x0):max(0, width - x0)]
    return 1.0 - cv2.countNonZero(inside) / total
