"""Bird's-eye views (BEV) of radar scans, lidar sweeps, label boxes and the ego.

::

    from radsim.render import bev_image, plot_bev
    img = bev_image(frame.radar[:, :3], frame.radar[:, 4], lidar_xyz=lidar_in_radar,
                    boxes=frame.labels, ego=ego_footprint_box(rig))   # (H, W, 3) uint8, numpy only
    dots = plot_bev(ax, cloud[:, :3], cloud[:, 5], boxes=labels, ego=footprint)  # a matplotlib axes, for reports

:func:`bev_image` is a raster for the Gymnasium environment (fast, no matplotlib);
:func:`plot_bev` draws the same view on a matplotlib axes with metric axes, a scale bar and the
class colours, for a report a reader studies (its return value feeds a colour bar).

Everything is drawn in one frame that the caller chooses (the radar frame in the environment and
the accumulation report): x forward is up in the image, y left is left in the image, so the image
looks like a map seen from above with the car driving up. ``extent`` is that frame's
``(x_min, x_max, y_min, y_max)`` in metres; pixels outside it are simply not drawn.

Colours: radar points by ``v_r`` on a diverging map (blue = approaching, ``v_r < 0``; white-grey =
0; red = receding; saturated at ``+-v_max``), lidar in grey, boxes by class (Car green,
Pedestrian orange, Cyclist magenta, anything else olive), the ego footprint white with the sensor
as a white triangle at the frame's origin pointing along +x.

The drawing is a plain rasteriser (points as squares, lines sampled at sub-pixel steps): no
matplotlib figure, no global state, about a millisecond for a scan, deterministic to the bit.
"""
from __future__ import annotations

import numpy as np

from .boxes import box_corners_xy

#: default drawn area in the frame's metres: (x_min, x_max, y_min, y_max); VoD's radar sees ~50 m ahead
DEFAULT_EXTENT = (-10.0, 54.0, -32.0, 32.0)
#: default image size (height, width) in pixels
DEFAULT_SIZE = (512, 512)

BACKGROUND = (18, 18, 24)
LIDAR_COLOR = (110, 110, 110)
EGO_COLOR = (235, 235, 235)
CLASS_COLORS = {"Car": (60, 200, 90), "Pedestrian": (255, 160, 40), "Cyclist": (220, 70, 220)}
OTHER_BOX_COLOR = (150, 150, 60)


def velocity_colors(v_r: np.ndarray, v_max: float = 10.0) -> np.ndarray:
    """``(N, 3)`` uint8 colours of radial velocities: blue (``-v_max``), grey-white (0), red (``+v_max``)."""
    s = np.clip(np.nan_to_num(np.asarray(v_r, dtype=np.float64)) / float(v_max), -1.0, 1.0)[:, None]
    mid = np.array([225.0, 225.0, 225.0])
    neg = np.array([40.0, 110.0, 255.0])
    pos = np.array([255.0, 50.0, 40.0])
    rgb = np.where(s < 0, mid + (neg - mid) * (-s), mid + (pos - mid) * s)
    return np.round(rgb).astype(np.uint8)


class _Canvas:
    """Pixel mapping of one image: row from x (up = +x), column from y (left = +y)."""

    def __init__(self, extent, size, background):
        self.x_min, self.x_max, self.y_min, self.y_max = (float(e) for e in extent)
        if not (self.x_max > self.x_min and self.y_max > self.y_min):
            raise ValueError(f"extent must be (x_min, x_max, y_min, y_max) with max > min, got {extent!r}")
        h, w = (int(s) for s in size)
        if h < 1 or w < 1:
            raise ValueError(f"size must be (height, width) >= 1 pixel, got {size!r}")
        self.h, self.w = h, w
        self.sx = h / (self.x_max - self.x_min)  # pixels per metre along x (rows)
        self.sy = w / (self.y_max - self.y_min)  # pixels per metre along y (columns)
        self.img = np.empty((h, w, 3), np.uint8)
        self.img[:] = np.asarray(background, np.uint8)

    def pixels(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        row = np.floor((self.x_max - xy[:, 0]) * self.sx).astype(np.int64)
        col = np.floor((self.y_max - xy[:, 1]) * self.sy).astype(np.int64)
        return row, col

    def points(self, xy, colors, radius: int = 0):
        """Squares of ``2 * radius + 1`` pixels; later points are drawn over earlier ones."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        finite = np.all(np.isfinite(xy), axis=1)
        colors = np.broadcast_to(np.asarray(colors, np.uint8), (len(xy), 3))[finite]
        row, col = self.pixels(xy[finite])
        for dr in range(-radius, radius + 1):
            for dc in range(-radius, radius + 1):
                r, c = row + dr, col + dc
                ok = (r >= 0) & (r < self.h) & (c >= 0) & (c < self.w)
                self.img[r[ok], c[ok]] = colors[ok]

    def polyline(self, xy, color, closed: bool = True):
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ends = np.roll(xy, -1, axis=0) if closed else xy[1:]
        starts = xy if closed else xy[:-1]
        px_per_m = max(self.sx, self.sy)
        for a, b in zip(starts, ends):
            n = int(np.ceil(np.linalg.norm(b - a) * px_per_m * 2.0)) + 2
            s = np.linspace(0.0, 1.0, n)[:, None]
            self.points(a + (b - a) * s, color)

    def fill_polygon(self, xy, color):
        """Fill a convex polygon (pixel centres inside it)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        row, col = self.pixels(xy)
        r0, r1 = max(int(row.min()), 0), min(int(row.max()), self.h - 1)
        c0, c1 = max(int(col.min()), 0), min(int(col.max()), self.w - 1)
        if r0 > r1 or c0 > c1:
            return
        rr, cc = np.mgrid[r0:r1 + 1, c0:c1 + 1]
        px = np.stack([self.x_max - (rr + 0.5) / self.sx, self.y_max - (cc + 0.5) / self.sy], axis=-1)
        edge = np.roll(xy, -1, axis=0) - xy
        rel = px[..., None, :] - xy  # (..., V, 2)
        cross = edge[:, 0] * rel[..., 1] - edge[:, 1] * rel[..., 0]
        inside = np.all(cross >= 0, axis=-1) | np.all(cross <= 0, axis=-1)
        self.img[rr[inside], cc[inside]] = np.asarray(color, np.uint8)


def _as_boxes(boxes, classes):
    """Boxes as ``(K, 7)`` ``[x, y, z, l, w, h, yaw]`` and their class names (or None)."""
    if boxes is None:
        return np.zeros((0, 7)), []
    if hasattr(boxes, "center") and hasattr(boxes, "size") and hasattr(boxes, "yaw"):  # radsim Labels
        arr = np.column_stack([np.asarray(boxes.center, np.float64).reshape(-1, 3),
                               np.asarray(boxes.size, np.float64).reshape(-1, 3),
                               np.asarray(boxes.yaw, np.float64).reshape(-1)])
        if classes is None:
            classes = list(np.asarray(boxes.cls).reshape(-1))
    else:
        arr = np.asarray(boxes, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 7:
            raise ValueError(f"boxes must be Labels or a (K, 7) array [x, y, z, l, w, h, yaw], got shape {arr.shape}")
    classes = [None] * len(arr) if classes is None else list(classes)
    if len(classes) != len(arr):
        raise ValueError(f"{len(classes)} box classes for {len(arr)} boxes")
    return arr, classes


def bev_image(radar_xyz=None, v_r=None, lidar_xyz=None, boxes=None, ego=True, *,
              extent=DEFAULT_EXTENT, size=DEFAULT_SIZE, box_classes=None, v_max: float = 10.0,
              point_radius: int = 1, background=BACKGROUND) -> np.ndarray:
    """Draw one bird's-eye view; returns an ``(H, W, 3)`` uint8 image, ``(H, W) = size``.

    Args:
        radar_xyz: ``(N, 3)`` (or ``(N, >=2)``) radar points; only x and y are used.
        v_r: ``(N,)`` radial velocity (m/s) of each radar point, for its colour; None = all grey.
        lidar_xyz: ``(M, >=2)`` lidar points in the same frame, drawn first, in grey, one pixel.
        boxes: a :class:`radsim.frame.Labels` (its cls gives the colours) or a ``(K, 7)`` array
            ``[x, y, z, length, width, height, yaw]``; drawn as outlines with a heading tick.
        ego: True draws the sensor marker at the origin; an array ``[x, y, length, width, yaw]``
            additionally draws that ego footprint (see :func:`ego_footprint_box`); False nothing.
        extent: ``(x_min, x_max, y_min, y_max)`` in metres of the frame; x runs up, y runs left.
        size: ``(height, width)`` in pixels.
        box_classes: class names for a plain box array (colours; default olive).
        v_max: speed (m/s) at which the ``v_r`` colours saturate.
        point_radius: radar points are squares of ``2 * point_radius + 1`` pixels.
        background: RGB of the empty image.
    """
    cv = _Canvas(extent, size, background)
    if lidar_xyz is not None:
        lidar = np.asarray(lidar_xyz, dtype=np.float64)
        if len(lidar):
            cv.points(lidar[:, :2], LIDAR_COLOR, radius=0)
    if ego is not None and ego is not False:
        if ego is not True:
            e = np.asarray(ego, dtype=np.float64).reshape(-1)
            if e.shape != (5,):
                raise ValueError(f"ego must be True, False or [x, y, length, width, yaw], got {ego!r}")
            footprint = box_corners_xy(e[:2], e[2], e[3], e[4])[0]
            cv.fill_polygon(footprint, (70, 70, 80))
            cv.polyline(footprint, EGO_COLOR)
        tri = np.array([[1.6, 0.0], [-0.6, 0.9], [-0.6, -0.9]])
        cv.fill_polygon(tri, EGO_COLOR)
    arr, classes = _as_boxes(boxes, box_classes)
    if len(arr):
        corners = box_corners_xy(arr[:, :2], arr[:, 3], arr[:, 4], arr[:, 6])
        for k in range(len(arr)):
            color = CLASS_COLORS.get(str(classes[k]), OTHER_BOX_COLOR) if classes[k] is not None else OTHER_BOX_COLOR
            cv.polyline(corners[k], color)
            front = 0.5 * (corners[k, 0] + corners[k, 3])
            cv.polyline(np.stack([arr[k, :2], front]), color, closed=False)
    if radar_xyz is not None:
        radar = np.asarray(radar_xyz, dtype=np.float64)
        if len(radar):
            if v_r is None:
                colors = np.full((len(radar), 3), 200, np.uint8)
            else:
                v_r = np.asarray(v_r).reshape(-1)
                if len(v_r) != len(radar):
                    raise ValueError(f"{len(v_r)} v_r values for {len(radar)} radar points")
                colors = velocity_colors(v_r, v_max)
            cv.points(radar[:, :2], colors, radius=int(point_radius))
    return cv.img


def plot_bev(ax, xyz, values=None, boxes=None, ego=None, *, extent=DEFAULT_EXTENT, v_max: float = 8.0,
             cmap: str = "coolwarm", point_size: float = 4.0, scale_m: float = 10.0):
    """Draw one bird's-eye view on the matplotlib axes ``ax``; returns the points' artist (for a colour bar).

    The same view as :func:`bev_image`: x forward runs up, y left runs left, metres on both axes,
    equal scale. ``values`` colour the points on ``cmap`` from ``-v_max`` to ``+v_max`` (e.g.
    ``v_r_compensated``: static points ~0, movers at either end); boxes are outlined in their
    class colour with a heading tick; ``ego`` is ``[x, y, length, width, yaw]``
    (:func:`ego_footprint_box`); a ``scale_m`` bar sits in the lower right corner.
    """
    from matplotlib.patches import Polygon

    x_min, x_max, y_min, y_max = (float(e) for e in extent)
    ax.set_facecolor("#1c1c24")
    xyz = np.asarray(xyz, dtype=np.float64)
    xyz = xyz.reshape(-1, xyz.shape[-1]) if xyz.size else np.zeros((0, 3))
    if ego is not None:
        e = np.asarray(ego, dtype=np.float64).reshape(-1)
        foot = box_corners_xy(e[:2], e[2], e[3], e[4])[0]
        ax.add_patch(Polygon(foot[:, ::-1], closed=True, facecolor="#5a5a66", edgecolor="white", lw=0.8, zorder=2))
    arr, classes = _as_boxes(boxes, None)
    if len(arr):
        corners = box_corners_xy(arr[:, :2], arr[:, 3], arr[:, 4], arr[:, 6])
        for k in range(len(arr)):
            color = np.asarray(CLASS_COLORS.get(str(classes[k]), OTHER_BOX_COLOR)) / 255.0
            ax.add_patch(Polygon(corners[k][:, ::-1], closed=True, fill=False, edgecolor=color, lw=1.2, zorder=3))
            front = 0.5 * (corners[k, 0] + corners[k, 3])
            ax.plot([arr[k, 1], front[1]], [arr[k, 0], front[0]], color=color, lw=1.0, zorder=3)
    c = None if values is None else np.asarray(values, dtype=np.float64).reshape(-1)
    dots = ax.scatter(xyz[:, 1], xyz[:, 0], c=c if c is not None else "#c8c8c8", s=point_size, cmap=cmap,
                      vmin=-v_max, vmax=v_max, linewidths=0, zorder=4)
    ax.set_xlim(y_max, y_min)  # y left is left: the axis runs right to left
    ax.set_ylim(x_min, x_max)
    ax.set_aspect("equal")
    ax.set_xlabel("y (m, left +)")
    ax.set_ylabel("x (m, forward)")
    x0, y0 = x_min + 0.05 * (x_max - x_min), y_min + 0.05 * (y_max - y_min)
    ax.plot([y0 + scale_m, y0], [x0, x0], color="white", lw=2.5, zorder=5)
    ax.text(y0 + scale_m / 2, x0 + 0.015 * (x_max - x_min), f"{scale_m:g} m", color="white", ha="center",
            va="bottom", fontsize=8, zorder=5)
    return dots


def class_legend_handles():
    """Legend handles of the box colours (Car, Pedestrian, Cyclist, other) and the ego, for :func:`plot_bev`."""
    from matplotlib.patches import Patch

    handles = [Patch(facecolor="none", edgecolor=np.asarray(c) / 255.0, lw=1.5, label=name)
               for name, c in CLASS_COLORS.items()]
    handles.append(Patch(facecolor="none", edgecolor=np.asarray(OTHER_BOX_COLOR) / 255.0, lw=1.5, label="other class"))
    handles.append(Patch(facecolor="#5a5a66", edgecolor="white", lw=0.8, label="ego car"))
    return handles


def ego_footprint_box(T_sensor_ego: np.ndarray, length: float = 4.5, width: float = 1.8,
                      front_overhang: float = 0.9, wheelbase: float = 2.7) -> np.ndarray:
    """``[x, y, length, width, yaw]`` of the ego car's footprint in a sensor frame, for ``bev_image(ego=)``.

    The ego frame is ISO 8855 (origin at the rear axle on the ground); the car's centre lies
    ``wheelbase + front_overhang - length / 2`` ahead of it. ``T_sensor_ego`` maps ego -> sensor.
    """
    T = np.asarray(T_sensor_ego, dtype=np.float64)
    c_ego = np.array([wheelbase + front_overhang - length / 2.0, 0.0, 0.0])
    c = T[:3, :3] @ c_ego + T[:3, 3]
    yaw = float(np.arctan2(T[1, 0], T[0, 0]))
    return np.array([c[0], c[1], length, width, yaw])


__all__ = ["bev_image", "box_corners_xy", "class_legend_handles", "ego_footprint_box", "plot_bev", "velocity_colors",
           "DEFAULT_EXTENT", "DEFAULT_SIZE"]
