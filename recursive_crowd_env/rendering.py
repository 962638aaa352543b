"""Drawing the crowd: frames for ``render()``, path figures and animations.

Frames are rasterised with numpy (text with Pillow), so ``rgb_array`` works on any headless
machine. The ``human`` mode shows frames in a matplotlib window; path figures (in the style of
the paper's Figures 6 and 7) are drawn with matplotlib's Agg backend.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

PALETTE = np.array([
    [31, 119, 180], [214, 39, 40], [44, 160, 44], [255, 127, 14], [148, 103, 189],
    [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
], dtype=np.uint8)


def colour(i: int) -> np.ndarray:
    return PALETTE[i % len(PALETTE)]


class CrowdRenderer:
    """Rasterises walkers (discs with a heading tick, their trails and names), goals (crosses),
    target links and the simulated time."""

    def __init__(self, size: int = 480):
        self.size = size
        self._figure = None
        self._image = None

    def _to_px(self, xy, half_size):
        scale = (self.size - 1) / (2.0 * half_size)
        xy = np.asarray(xy, float)
        return np.stack([(xy[..., 0] + half_size) * scale,
                         (half_size - xy[..., 1]) * scale], axis=-1)

    def draw(self, positions, headings, alive, goals, targets, half_size, radius, goal_radius,
             trails=None, names=None, time=None, obstacles=()):
        """One frame, (size, size, 3) uint8. ``trails`` (T, N, 2) m: past positions, drawn as
        a line in each walker's colour, faded; ``names`` label the walkers, ``time`` (s) is
        written in a corner; ``obstacles`` (vertex lists, m) are filled dark grey."""
        s = self.size
        img = np.full((s, s, 3), 250, dtype=np.uint8)
        yy, xx = np.mgrid[0:s, 0:s]
        scale = (s - 1) / (2.0 * half_size)
        for poly in obstacles:
            self._obstacle(img, xx, yy, self._to_px(poly, half_size), scale)
        px = self._to_px(positions, half_size)
        gp = self._to_px(goals, half_size)
        if trails is not None and len(trails) > 1:
            tp = self._to_px(trails, half_size)
            for i in range(len(positions)):
                if not alive[i]:
                    continue
                # Halfway to the background: the trail reads as the past, the disc as now.
                faded = ((colour(i).astype(int) + 250) // 2).astype(np.uint8)
                for a, b in zip(tp[:-1, i], tp[1:, i], strict=True):
                    self._line(img, a, b, faded)
        for i in range(len(positions)):
            if not alive[i]:
                continue
            c = colour(i)
            gx, gy = gp[i]
            arm = max(goal_radius * scale, 3)
            self._line(img, (gx - arm, gy - arm), (gx + arm, gy + arm), c)
            self._line(img, (gx - arm, gy + arm), (gx + arm, gy - arm), c)
            j = int(targets[i])
            if j >= 0:
                self._line(img, px[i], px[j], (160, 160, 160))
        for i in range(len(positions)):
            if not alive[i]:
                continue
            cx, cy = px[i]
            r = radius * scale
            x0, x1 = int(max(cx - r - 1, 0)), int(min(cx + r + 2, s))
            y0, y1 = int(max(cy - r - 1, 0)), int(min(cy + r + 2, s))
            if x0 >= x1 or y0 >= y1:
                continue
            mask = (xx[y0:y1, x0:x1] - cx) ** 2 + (yy[y0:y1, x0:x1] - cy) ** 2 <= r * r
            img[y0:y1, x0:x1][mask] = colour(i)
            tip = (cx + r * np.cos(headings[i]), cy - r * np.sin(headings[i]))
            self._line(img, (cx, cy), tip, (0, 0, 0))
        if names is not None or time is not None:
            img = self._text(img, px, alive, radius * scale, names, time)
        return img

    @staticmethod
    def _text(img, px, alive, r, names, time):
        # Pillow (a matplotlib dependency) draws the text; its default bitmap font needs no
        # font file, so headless machines render the same frames.
        from PIL import Image, ImageDraw

        image = Image.fromarray(img)
        draw = ImageDraw.Draw(image)
        if names is not None:
            for i, name in enumerate(names):
                if alive[i]:
                    draw.text((float(px[i, 0] + r + 2), float(px[i, 1] - r - 10)), str(name),
                              fill=(40, 40, 40))
        if time is not None:
            draw.text((4, 4), f"t = {time:.2f} s", fill=(0, 0, 0))
        return np.asarray(image, dtype=np.uint8).copy()

    @staticmethod
    def _obstacle(img, xx, yy, px, scale, c=(90, 90, 90)):
        """Fill a convex polygon, or a wall segment as thick as the physics makes it (pixels)."""
        from .obstacles import SEGMENT_THICKNESS

        if len(px) == 2:
            a, b = px
            d = b - a
            t = np.clip(((xx - a[0]) * d[0] + (yy - a[1]) * d[1]) / max(d @ d, 1e-9), 0, 1)
            gap = np.hypot(xx - a[0] - t * d[0], yy - a[1] - t * d[1])
            img[gap <= max(SEGMENT_THICKNESS / 2 * scale, 1.0)] = c
            return
        # Inside a convex polygon every edge sees the pixel on the same side, whatever the
        # winding (pixel rows run downwards); the half-pixel slack keeps thin walls visible.
        left = np.ones(xx.shape, dtype=bool)
        right = np.ones(xx.shape, dtype=bool)
        for a, b in zip(px, np.roll(px, -1, axis=0), strict=True):
            cross = (b[0] - a[0]) * (yy - a[1]) - (b[1] - a[1]) * (xx - a[0])
            slack = 0.5 * float(np.hypot(*(b - a)))
            left &= cross >= -slack
            right &= cross <= slack
        inside = left | right
        img[inside] = c

    @staticmethod
    def _line(img, a, b, c):
        n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1]), 1)) + 1
        xs = np.clip(np.rint(np.linspace(a[0], b[0], n)).astype(int), 0, img.shape[1] - 1)
        ys = np.clip(np.rint(np.linspace(a[1], b[1], n)).astype(int), 0, img.shape[0] - 1)
        img[ys, xs] = c

    def show(self, frame):
        import matplotlib.pyplot as plt

        if self._figure is None:
            plt.ion()
            self._figure, ax = plt.subplots(figsize=(5, 5))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        # The shortest pause that lets the window draw; the environment paces the frames.
        plt.pause(0.001)

    def close(self):
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None


def pace(due: float | None, period: float) -> float:
    """Wait until the wall clock reaches ``due`` (None: no wait) and return when the next frame
    is due, ``period`` seconds later: a window shown this way plays in real time, and a late
    frame does not make the next ones hurry."""
    now = time.perf_counter()
    if due is not None and now < due:
        time.sleep(due - now)
        now = due
    return now + period


def save_paths_png(path, positions, active=None, goals=None, labels=None, predicted=None,
                   collisions=(), title=None, every=10, obstacles=(), doors=()):
    """Save walkers' paths as a PNG in the style of the paper's Figures 6 and 7.

    Args:
        positions: (T, N, 2) m. ``active`` (T, N) bool hides a walker once it has finished.
        goals: (N, 2) m, drawn as crosses. ``labels``: N names for the legend.
        predicted: optional list of ``(walker index, (H, 2) path)``: a walker's prediction of
            another walker's path, drawn as filled circles in the predicted walker's colour.
        collisions: (x, y) points where contacts began, drawn as red stars.
        obstacles: vertex lists (m), filled grey; ``doors``: lines ``((x0, y0), (x1, y1))``
            (m), dashed.
        every: draw one circle every ``every`` steps (open circles, as the paper does).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    positions = np.asarray(positions, float)
    t, n = positions.shape[:2]
    active = np.ones((t, n), bool) if active is None else np.asarray(active, bool)
    fig, ax = plt.subplots(figsize=(6, 6))
    for poly in obstacles:
        poly = np.asarray(poly, float)
        if len(poly) == 2:
            ax.plot(poly[:, 0], poly[:, 1], "-", color="0.35", lw=3)
        else:
            ax.fill(poly[:, 0], poly[:, 1], color="0.35")
    for a, b in doors:
        ax.plot([a[0], b[0]], [a[1], b[1]], "--", color="0.55", lw=1)
    for i in range(n):
        c = colour(i) / 255.0
        pts = positions[active[:, i], i][::every]
        name = labels[i] if labels is not None else f"walker_{i}"
        ax.plot(pts[:, 0], pts[:, 1], "o", mfc="none", mec=c, ms=5, label=name)
        if goals is not None:
            ax.plot(*goals[i], "x", color=c, ms=10, mew=2)
    for who, path_xy in predicted or ():
        c = colour(int(who)) / 255.0
        path_xy = np.asarray(path_xy, float)
        ax.plot(path_xy[::every, 0], path_xy[::every, 1], "o", color=c, ms=4, alpha=0.6)
    for x, y in collisions:
        ax.plot(x, y, "*", color="red", ms=14)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def save_frames(frames, path, fps: int = 25):
    """Save rendered frames (list of H x W x 3 uint8) as a GIF (Pillow) or MP4 (imageio)."""
    path = Path(path)
    if not frames:
        raise ValueError("no frames to save")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:],
                       duration=int(1000 / fps), loop=0)
    elif path.suffix.lower() == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as exc:  # pragma: no cover - optional dependency
            raise RuntimeError("saving MP4 needs imageio and imageio-ffmpeg: "
                               "pip install 'recursive-crowd[video]'") from exc
        imageio.mimsave(path, [np.asarray(f, dtype=np.uint8) for f in frames], fps=fps)
    else:
        raise ValueError(f"unsupported animation format {path.suffix!r}; use .gif or .mp4")
    return path
