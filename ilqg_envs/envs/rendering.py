"""A tiny numpy rasteriser for the suite's ``rgb_array`` frames (no display, no matplotlib).

Frames are (H, W, 3) uint8 arrays.  :class:`Canvas` draws in pixel coordinates (x to the right,
y downwards); :class:`Viewport` maps world coordinates (y upwards) into a rectangle of pixels.
Everything is vectorised per primitive, so a frame of a few hundred segments takes about a
millisecond.
"""

from __future__ import annotations

import numpy as np

#: A colour cycle for players / state components (RGB, uint8).
PALETTE = np.array(
    [
        (31, 119, 180),
        (44, 160, 44),
        (214, 39, 40),
        (255, 127, 14),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ],
    dtype=np.uint8,
)


def color(k: int) -> tuple[int, int, int]:
    """The k-th colour of :data:`PALETTE` (cycled)."""
    return tuple(int(c) for c in PALETTE[k % len(PALETTE)])


def lighten(rgb, amount: float = 0.6) -> tuple[int, int, int]:
    """Blend ``rgb`` towards white by ``amount`` in [0, 1]."""
    c = np.asarray(rgb, dtype=float)
    return tuple(int(v) for v in np.round(c + (255.0 - c) * amount))


class Canvas:
    """An RGB image to draw on: ``Canvas(h, w, background)``; ``.image`` is the (h, w, 3) uint8 array."""

    def __init__(self, height: int, width: int, background=(255, 255, 255)):
        self.height, self.width = int(height), int(width)
        self.image = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self.image[:] = np.asarray(background, dtype=np.uint8)

    def _stamp(self, xs: np.ndarray, ys: np.ndarray, rgb, width: int) -> None:
        """Colour square stamps of side ``width`` centred on the pixel positions (xs, ys)."""
        r = max(int(width), 1) // 2
        xs = np.rint(xs).astype(np.int64)
        ys = np.rint(ys).astype(np.int64)
        if r > 0:
            dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
            xs = (xs[:, None] + dx.ravel()[None, :]).ravel()
            ys = (ys[:, None] + dy.ravel()[None, :]).ravel()
        keep = (xs >= 0) & (xs < self.width) & (ys >= 0) & (ys < self.height)
        self.image[ys[keep], xs[keep]] = rgb

    def polyline(self, xs, ys, rgb, width: int = 2) -> None:
        """Connected segments through the pixel points (xs[k], ys[k]); non-finite points are skipped."""
        xs = np.asarray(xs, dtype=float)
        ys = np.asarray(ys, dtype=float)
        if xs.size == 0:
            return
        if xs.size == 1:
            self._stamp(xs, ys, rgb, width)
            return
        x0, x1, y0, y1 = xs[:-1], xs[1:], ys[:-1], ys[1:]
        ok = np.isfinite(x0) & np.isfinite(x1) & np.isfinite(y0) & np.isfinite(y1)
        x0, x1, y0, y1 = x0[ok], x1[ok], y0[ok], y1[ok]
        if x0.size == 0:
            return
        # clamp far-off points so that a diverged state cannot make us allocate huge arrays
        lim = 4.0 * max(self.width, self.height)
        x0, x1, y0, y1 = (np.clip(v, -lim, lim) for v in (x0, x1, y0, y1))
        steps = np.maximum(
            np.ceil(np.maximum(np.abs(x1 - x0), np.abs(y1 - y0))).astype(np.int64), 1
        )
        seg = np.repeat(np.arange(x0.size), steps + 1)
        start = np.repeat(np.cumsum(steps + 1) - (steps + 1), steps + 1)
        frac = (np.arange(seg.size) - start) / np.repeat(steps, steps + 1)
        self._stamp(x0[seg] + frac * (x1 - x0)[seg], y0[seg] + frac * (y1 - y0)[seg], rgb, width)

    def line(self, x0, y0, x1, y1, rgb, width: int = 2) -> None:
        self.polyline([x0, x1], [y0, y1], rgb, width)

    def disc(self, cx: float, cy: float, radius: float, rgb) -> None:
        """A filled disc centred on pixel (cx, cy)."""
        if not (np.isfinite(cx) and np.isfinite(cy)):
            return
        r = max(float(radius), 0.5)
        x_lo, x_hi = max(int(cx - r), 0), min(int(cx + r) + 1, self.width)
        y_lo, y_hi = max(int(cy - r), 0), min(int(cy + r) + 1, self.height)
        if x_lo >= x_hi or y_lo >= y_hi:
            return
        yy, xx = np.ogrid[y_lo:y_hi, x_lo:x_hi]
        mask = (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r
        self.image[y_lo:y_hi, x_lo:x_hi][mask] = rgb

    def rect(self, x0: float, y0: float, x1: float, y1: float, rgb) -> None:
        """A filled axis-aligned rectangle between pixel corners (x0, y0) and (x1, y1)."""
        xa, xb = sorted((int(round(x0)), int(round(x1))))
        ya, yb = sorted((int(round(y0)), int(round(y1))))
        xa, ya = max(xa, 0), max(ya, 0)
        xb, yb = min(xb, self.width), min(yb, self.height)
        if xa < xb and ya < yb:
            self.image[ya:yb, xa:xb] = rgb

    def cross(self, cx: float, cy: float, size: float, rgb, width: int = 2) -> None:
        self.line(cx - size, cy - size, cx + size, cy + size, rgb, width)
        self.line(cx - size, cy + size, cx + size, cy - size, rgb, width)


class Viewport:
    """Maps world (x, y) in [x_min, x_max] x [y_min, y_max] (y upwards) to a pixel rectangle.

    ``Viewport(bounds=(x_min, x_max, y_min, y_max), pixels=(left, top, right, bottom))``.
    """

    def __init__(self, bounds, pixels):
        self.x_min, self.x_max, self.y_min, self.y_max = (float(v) for v in bounds)
        if self.x_max <= self.x_min:
            self.x_max = self.x_min + 1.0
        if self.y_max <= self.y_min:
            self.y_max = self.y_min + 1.0
        self.left, self.top, self.right, self.bottom = (float(v) for v in pixels)

    @property
    def scale_x(self) -> float:
        return (self.right - self.left) / (self.x_max - self.x_min)

    def __call__(self, x, y):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        px = self.left + (x - self.x_min) * (self.right - self.left) / (self.x_max - self.x_min)
        py = self.bottom - (y - self.y_min) * (self.bottom - self.top) / (self.y_max - self.y_min)
        return px, py


def time_series_frame(
    values: np.ndarray,
    horizon: int,
    height: int = 240,
    width: int = 320,
    y_range: tuple[float, float] | None = None,
) -> np.ndarray:
    """A line chart of ``values`` (k+1, d) against time 0..k on a fixed time axis 0..``horizon``.

    One colour per column (state component); a grey cursor marks the current time k.
    """
    values = np.asarray(values, dtype=float)
    canvas = Canvas(height, width)
    left, top, right, bottom = 24, 12, width - 10, height - 20
    finite = values[np.isfinite(values)]
    if y_range is None:
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (-1.0, 1.0)
        pad = 0.1 * max(hi - lo, 1e-6)
        y_range = (lo - pad, hi + pad)
    view = Viewport(
        (0.0, float(max(horizon, 1)), y_range[0], y_range[1]), (left, top, right, bottom)
    )
    canvas.rect(left, top, right, bottom, (248, 248, 248))
    zx, zy = view([0.0, float(horizon)], [0.0, 0.0])
    if top <= zy[0] <= bottom:
        canvas.line(zx[0], zy[0], zx[1], zy[1], (200, 200, 200), 1)
    canvas.line(left, bottom, right, bottom, (60, 60, 60), 1)
    canvas.line(left, top, left, bottom, (60, 60, 60), 1)
    k = values.shape[0] - 1
    cx, _ = view([float(k)], [0.0])
    canvas.line(cx[0], top, cx[0], bottom, (170, 170, 170), 1)
    t = np.arange(values.shape[0], dtype=float)
    for j in range(values.shape[1]):
        px, py = view(t, values[:, j])
        canvas.polyline(px, py, color(j), 2)
        canvas.disc(px[-1], py[-1], 3, color(j))
    return canvas.image
