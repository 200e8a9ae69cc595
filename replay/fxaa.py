"""Antialiasing of a frame rendered with one sample per pixel (FXAA on geometry edges, numba).

`fxaa_flip` smooths the staircases along the edges of the rendered geometry the way 4x
multisampling (MSAA) does, at a fraction of its cost on a CPU renderer:

1. **Where:** only pixels on a geometry edge, found in the depth buffer: on a plane the
   reciprocal depth ``1/z`` is an affine function of the pixel position (and the depth buffer
   value ``d`` is affine in ``1/z``; in ``z`` for an orthographic camera), so its second
   difference across a pixel vanishes on every flat or gently curved surface and jumps at a
   silhouette or a crease. A pixel whose second difference (along x or along y) exceeds
   `CREASE` times its ``1/z`` (its ``z``) is on an edge. Texture
   detail (the checker floor's lines) and shading are left exactly as rendered, as MSAA leaves
   them (it multisamples coverage, not textures); so is every other pixel.
2. **How:** Timothy Lottes' FXAA 3.11 ("quality" variant) on those pixels: when the luma of the
   pixel and its four neighbours spans less than a threshold nothing changes; otherwise the
   edge's direction comes from the 3x3 neighbourhood, its two ends are searched along it, and
   the pixel is blended with its neighbour across the edge by how far it lies from the nearer
   end (long, nearly straight edges get the ramp that coverage gives), or by the sub-pixel
   contrast on thin features, whichever is larger.

It reads the frame and the depth in OpenGL's row order (bottom row first, as ``glReadPixels``
returns them) and writes the frame top row first, so the readback's flip costs nothing extra.
The constants were chosen on the 150 frames of the demo video against MuJoCo's 4x MSAA of the
same states (`replay.video.render_frames` gives the figures). numba compiles the kernel on first
use and caches the machine code next to this module; no C compiler is needed.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["CREASE", "flip", "fxaa_flip"]

CREASE = 0.01  # second difference of 1/z, relative to 1/z, that makes a geometry edge
EDGE_MIN = 1.0 / 32.0  # luma range below which a pixel is never blended (dark regions)
EDGE_REL = 1.0 / 8.0  # luma range, relative to the brightest neighbour, that makes an edge
SUBPIXEL = 0.5  # weight of the sub-pixel blend (FXAA's default is 0.75; 0.5 is nearer MSAA)
_STEPS = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0])  # edge search


@numba.njit(cache=True)
def _luma(src: np.ndarray, y: int, x: int) -> float:
    """The luma of pixel (y, x) of an RGB uint8 frame, clamped to the frame, in [0, 1]."""
    h, w = src.shape[0], src.shape[1]
    y, x = min(max(y, 0), h - 1), min(max(x, 0), w - 1)
    return (0.299 * src[y, x, 0] + 0.587 * src[y, x, 1] + 0.114 * src[y, x, 2]) / 255.0


@numba.njit(cache=True)
def _sample(src: np.ndarray, y: float, x: float) -> float:
    """The bilinearly interpolated luma at (y, x) in pixel units (pixel centres at integers)."""
    y0, x0 = int(np.floor(y)), int(np.floor(x))
    fy, fx = y - y0, x - x0
    top = (1.0 - fx) * _luma(src, y0, x0) + fx * _luma(src, y0, x0 + 1)
    bottom = (1.0 - fx) * _luma(src, y0 + 1, x0) + fx * _luma(src, y0 + 1, x0 + 1)
    return (1.0 - fy) * top + fy * bottom


@numba.njit(cache=True)
def _depth(depth: np.ndarray, y: int, x: int) -> float:
    h, w = depth.shape
    return depth[min(max(y, 0), h - 1), min(max(x, 0), w - 1)]


@numba.njit(cache=True)
def _on_edge(depth: np.ndarray, y: int, x: int, a: float, b: float) -> bool:
    """Whether pixel (y, x) is on a geometry edge (see the module; its scale is ``a + b d``)."""
    d = depth[y, x]
    along_x = abs(_depth(depth, y, x - 1) + _depth(depth, y, x + 1) - 2.0 * d)
    along_y = abs(_depth(depth, y - 1, x) + _depth(depth, y + 1, x) - 2.0 * d)
    return max(along_x, along_y) > CREASE * (a + b * d)


@numba.njit(cache=True)
def _end_offset(src, y, x, horizontal, step, average, gradient, steps):  # noqa: D417
    """Searches both ends of the edge through (y, x); returns the blend offset across it.

    The search runs along the edge, half a pixel ``step`` across it, until the luma leaves the
    edge's local ``average`` by a quarter of its ``gradient`` (or the steps run out). The offset
    is 0 when the nearer end says the pixel lies on the far side of the edge.
    """
    cy, cx = (y + 0.5 * step, float(x)) if horizontal else (float(y), x + 0.5 * step)
    dy, dx = (0.0, 1.0) if horizontal else (1.0, 0.0)
    y1, x1, y2, x2 = cy - dy, cx - dx, cy + dy, cx + dx
    end1 = _sample(src, y1, x1) - average
    end2 = _sample(src, y2, x2) - average
    done1, done2 = abs(end1) >= gradient, abs(end2) >= gradient
    for k in range(1, steps.size):
        if done1 and done2:
            break
        if not done1:
            y1, x1 = y1 - dy * steps[k], x1 - dx * steps[k]
            end1 = _sample(src, y1, x1) - average
            done1 = abs(end1) >= gradient
        if not done2:
            y2, x2 = y2 + dy * steps[k], x2 + dx * steps[k]
            end2 = _sample(src, y2, x2) - average
            done2 = abs(end2) >= gradient
    d1 = (x - x1) if horizontal else (y - y1)
    d2 = (x2 - x) if horizontal else (y2 - y)
    nearer = end1 if d1 < d2 else end2
    if (nearer < 0.0) == (_luma(src, y, x) < average):
        return 0.0
    return 0.5 - min(d1, d2) / (d1 + d2)


@numba.njit(cache=True)
def _blend(src: np.ndarray, y: int, x: int, steps: np.ndarray) -> tuple[float, int, int]:
    """FXAA's blend of pixel (y, x): (weight, dy, dx) of the neighbour to blend towards."""
    c = _luma(src, y, x)
    n, s = _luma(src, y - 1, x), _luma(src, y + 1, x)
    w, e = _luma(src, y, x - 1), _luma(src, y, x + 1)
    hi = max(c, n, s, w, e)
    spread = hi - min(c, n, s, w, e)
    if spread < max(EDGE_MIN, hi * EDGE_REL):
        return 0.0, 0, 0
    nw, ne = _luma(src, y - 1, x - 1), _luma(src, y - 1, x + 1)
    sw, se = _luma(src, y + 1, x - 1), _luma(src, y + 1, x + 1)
    along_row = abs(nw + sw - 2.0 * w) + 2.0 * abs(n + s - 2.0 * c) + abs(ne + se - 2.0 * e)
    along_col = abs(nw + ne - 2.0 * n) + 2.0 * abs(w + e - 2.0 * c) + abs(sw + se - 2.0 * s)
    horizontal = along_row >= along_col  # the edge runs along the row
    l1, l2 = (n, s) if horizontal else (w, e)
    g1, g2 = l1 - c, l2 - c
    if abs(g1) >= abs(g2):
        step, average = -1, 0.5 * (l1 + c)
    else:
        step, average = 1, 0.5 * (l2 + c)
    gradient = 0.25 * max(abs(g1), abs(g2))
    edge = _end_offset(src, y, x, horizontal, step, average, gradient, steps)
    mean = (2.0 * (n + s + w + e) + nw + ne + sw + se) / 12.0
    sub = min(max(abs(mean - c) / spread, 0.0), 1.0)
    sub = (-2.0 * sub + 3.0) * sub * sub
    weight = max(edge, sub * sub * SUBPIXEL)
    return (weight, step, 0) if horizontal else (weight, 0, step)


@numba.njit(cache=True)
def _blend_into(src, out, y, x, steps):  # noqa: D417
    """Writes FXAA's blend of pixel (y, x) of ``src`` into row ``h - 1 - y`` of ``out``."""
    h, w = src.shape[0], src.shape[1]
    weight, dy, dx = _blend(src, y, x, steps)
    if weight <= 0.0:
        return
    y2, x2 = min(max(y + dy, 0), h - 1), min(max(x + dx, 0), w - 1)
    for k in range(3):
        v = (1.0 - weight) * src[y, x, k] + weight * src[y2, x2, k]
        out[h - 1 - y, x, k] = np.uint8(min(v + 0.5, 255.0))


@numba.njit(cache=True)
def _fxaa_edges(src, depth, out, a, b, steps):  # noqa: D417
    """Blends the edge pixels of ``src`` into ``out`` (already ``src`` flipped)."""
    h, w = depth.shape
    for y in range(h):
        border = y == 0 or y == h - 1
        for x in range(w):
            if border or x == 0 or x == w - 1:
                edge = _on_edge(depth, y, x, a, b)
            else:  # the same test without clamping, for the inner pixels
                d = depth[y, x]
                along_x = abs(depth[y, x - 1] + depth[y, x + 1] - 2.0 * d)
                along_y = abs(depth[y - 1, x] + depth[y + 1, x] - 2.0 * d)
                edge = max(along_x, along_y) > CREASE * (a + b * d)
            if edge:
                _blend_into(src, out, y, x, steps)


def fxaa_flip(
    src: np.ndarray,
    depth: np.ndarray,
    out: np.ndarray,
    near: float,
    far: float,
    orthographic: bool = False,
) -> None:
    """Antialiases the geometry edges of a frame and flips it upside down (see the module).

    Args:
        src: the rendered frame, (h, w, 3) uint8, bottom row first (OpenGL's order).
        depth: its depth buffer, (h, w) float32 in [0, 1], bottom row first.
        out: the antialiased frame, (h, w, 3) uint8, top row first; must not be ``src``.
        near: the camera's near clipping distance (`mujoco.MjvGLCamera.frustum_near`).
        far: its far clipping distance.
        orthographic: an orthographic camera (its depth is affine in z, not in 1/z).
    """
    flip(src, out)
    if orthographic:  # z = near + d (far - near): the scale of z is d + near / (far - near)
        a, b = near / (far - near), 1.0
    else:  # 1/z is proportional to far / (far - near) - d
        a, b = far / (far - near), -1.0
    _fxaa_edges(src, depth, out, a, b, _STEPS)


def flip(src: np.ndarray, out: np.ndarray) -> None:
    """Copies a frame upside down (bottom row first to top row first) into ``out``."""
    np.copyto(out, src[::-1])
