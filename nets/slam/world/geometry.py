"""The world's geometry: obstacles as line segments, exact ray casting, and ground-truth occupancy grids.

An :class:`Environment` is a flat 2-D world (metres) of obstacles, the places the robot rotates at,
and the map window (``bounds``) that decoded maps are drawn on. The module-level functions are pure
array functions, so the simulator, the known-map baseline and the map scorer share one ray caster and
one rasteriser, and cannot disagree about where a wall is or which cell a point falls in.

Grid convention (used by every grid here): an ``n x n`` boolean array indexed ``grid[iy, ix]`` over
``bounds = (xmin, ymin, xmax, ymax)``; ``iy = 0`` is the southern (ymin) row and ``ix = 0`` the western
column, so ``imshow(grid, origin="lower", extent=(xmin, xmax, ymin, ymax))`` draws it the right way up.
A point on a cell boundary belongs to the cell above / to the right of it (floor), except on the
outer ``xmax`` / ``ymax`` edge, which belongs to the last cell.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nets.slam.world import envfile
from nets.slam.world.envfile import InvalidEnvironment, obstacle_label

MAP_SIZE = 4.0  # m: the paper's decoded map window is 20 x 20 cells of 0.2 m
CLEARANCE = 0.05  # m: a place closer than this to a wall would put the robot's body inside it
_U_TOL = 1e-9  # segment-parameter slack, so a ray through a shared vertex cannot slip between two edges
_BLOCK = 1 << 18  # rays x segments per vectorised block: bounds the temporaries to a few MB


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A polyline (``closed=False``: a thin wall, which may return to its first point to form a room) or a
    solid polygon (``closed=True``: the last point joins the first; its interior is occupied)."""

    name: str
    points: np.ndarray  # (k, 2) m
    closed: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", _frozen(self.points))

    def edges(self) -> np.ndarray:
        """(m, 4) rows of (x1, y1, x2, y2), including the closing edge of a closed obstacle."""
        p = self.points
        q = np.roll(p, -1, axis=0) if self.closed else p[1:]
        return np.hstack([p[: len(q)], q])


@dataclass(frozen=True, eq=False)
class Environment:
    """Obstacles, rotation places and map window, validated on construction (see ``docs/environments.md``)."""

    name: str
    obstacles: tuple[Obstacle, ...]
    places: np.ndarray  # (p, 2) m, rotation centres; place i is place cell i
    bounds: tuple[float, float, float, float] | None = None  # None: MAP_SIZE square centred on place 0
    description: str = ""
    source: str = ""  # where the definition came from, for error messages

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "obstacles", tuple(self.obstacles))
        set_(self, "places", _frozen(self.places))
        if self.places.size == 0:
            raise self._error("needs at least one place")
        if self.places.ndim != 2 or self.places.shape[1] != 2:
            raise self._error(f"places must be a list of [x, y] pairs, got shape {self.places.shape}")
        for i, p in enumerate(self.places):
            if not np.all(np.isfinite(p)):
                raise self._error(f"place {i} has a non-finite coordinate: {p.tolist()}")
        if self.bounds is None:
            x0, y0 = self.places[0]
            set_(self, "bounds", (x0 - MAP_SIZE / 2, y0 - MAP_SIZE / 2, x0 + MAP_SIZE / 2, y0 + MAP_SIZE / 2))
        set_(self, "bounds", tuple(float(b) for b in self.bounds))
        xmin, ymin, xmax, ymax = self.bounds
        if not (np.all(np.isfinite(self.bounds)) and xmin < xmax and ymin < ymax):
            raise self._error(f"bounds must be finite [xmin, ymin, xmax, ymax] with min < max, got {list(self.bounds)}")
        for i, ob in enumerate(self.obstacles):
            self._check_obstacle(i, ob)
        segs = np.vstack([ob.edges() for ob in self.obstacles]) if self.obstacles else np.zeros((0, 4))
        segs.setflags(write=False)
        set_(self, "_segments", segs)
        for i in range(len(self.places)):
            self._check_place(i)

    # -- validation ---------------------------------------------------------------------------------

    def _error(self, msg: str) -> InvalidEnvironment:
        return InvalidEnvironment(f"{self.source or f'environment {self.name!r}'}: {msg}")

    def _check_obstacle(self, index: int, ob: Obstacle) -> None:
        what = obstacle_label(index, ob.name)
        p = ob.points.reshape(-1, 2) if ob.points.size == 0 else ob.points
        if p.ndim != 2 or p.shape[1] != 2:
            raise self._error(f"{what}: points must be a list of [x, y] pairs, got shape {p.shape}")
        for j, xy in enumerate(p):
            for axis, v in zip("xy", xy, strict=True):
                if not np.isfinite(v):
                    raise self._error(f"{what}: point {j} has non-finite {axis} = {v}")
        need = 3 if ob.closed else 2
        if len(p) < need:
            kind = "a closed obstacle" if ob.closed else "an open polyline"
            raise self._error(f"{what}: {kind} needs at least {need} points, got {len(p)}")
        lengths = np.hypot(*(ob.edges()[:, 2:] - ob.edges()[:, :2]).T)
        for j in np.flatnonzero(lengths < 1e-9):
            k = (j + 1) % len(p)
            hint = " (closed obstacles close themselves: do not repeat the first point)" if k == 0 else ""
            raise self._error(f"{what}: points {j} and {k} coincide at {p[j].tolist()}, a zero-length edge{hint}")
        if ob.closed and (where := self_contact(p)) is not None:
            raise self._error(f"{what}: {where}; a closed obstacle must be a simple polygon (draw shapes that "
                              "touch as separate obstacles)")  # fmt: skip

    def _check_place(self, i: int) -> None:
        x, y = self.places[i]
        what = f"place {i} ({x:g}, {y:g})"
        xmin, ymin, xmax, ymax = self.bounds
        if not (xmin <= x <= xmax and ymin <= y <= ymax):
            raise self._error(f"{what} is outside the bounds {list(self.bounds)}")
        for k, ob in enumerate(self.obstacles):
            label = obstacle_label(k, ob.name)
            if ob.closed and point_in_polygon(self.places[i : i + 1], ob.points)[0]:
                raise self._error(f"{what} is inside the closed {label}")
            d = float(point_segment_distance(self.places[i : i + 1], ob.edges()).min())
            if d < CLEARANCE:
                raise self._error(f"{what} is {d:.3f} m from {label}, closer than the {CLEARANCE} m clearance")

    # -- geometry -----------------------------------------------------------------------------------

    def segments(self) -> np.ndarray:
        """All obstacle edges as a read-only (n, 4) array of (x1, y1, x2, y2)."""
        return self._segments

    def raycast(self, origins: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """Distance to the first obstacle along world ``angles`` from ``origins``; see :func:`raycast`."""
        return raycast(self._segments, origins, angles)

    def polar_profile(self, place_index: int, world_angles: np.ndarray) -> np.ndarray:
        """True distance from a place along each world direction (the map a known-map baseline is given)."""
        return self.raycast(self.places[place_index], world_angles)

    def occupancy(self, n: int = 20) -> np.ndarray:
        """(n, n) grid of the cells any obstacle edge passes through."""
        return segment_cells(self._segments, self.bounds, n)

    def visible_occupancy(
        self, place_index: int, n: int = 20, max_range: float = np.inf, n_rays: int = 7200
    ) -> np.ndarray:
        """(n, n) grid of the cells holding first-hit points seen from a place within ``max_range``.

        This is what a robot rotating at that place can possibly map (occluded walls and walls beyond
        its range are not), so it is the ground truth a learned polar map is scored against.
        """
        angles = np.linspace(-np.pi, np.pi, n_rays, endpoint=False)
        origin = self.places[place_index]
        r = self.raycast(origin, angles)
        keep = np.isfinite(r) & (r <= max_range)
        hits = origin + r[keep, None] * np.stack([np.cos(angles[keep]), np.sin(angles[keep])], axis=-1)
        return rasterise(hits, self.bounds, n)


def load_environment(name_or_path: str | Path) -> Environment:
    """Load a built-in environment (``"1"``-``"4"``, ``"maze"``) or an environment JSON file.

    Raises :class:`InvalidEnvironment` naming the file, the obstacle or place, and the bad value.
    """
    source, text = envfile.locate(name_or_path)
    f = envfile.parse(text, source)
    obstacles = tuple(Obstacle(o["name"], o["points"], o["closed"]) for o in f["obstacles"])
    return Environment(
        name=f["name"],
        obstacles=obstacles,
        places=f["places"],
        bounds=None if f["bounds"] is None else tuple(f["bounds"]),
        description=f["description"],
        source=source,
    )


def _frozen(a) -> np.ndarray:
    """A read-only float copy: an Environment is immutable, and must not freeze the caller's array."""
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


# -- pure array functions ---------------------------------------------------------------------------


def raycast(segments: np.ndarray, origins: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Exact distance along each ray to the nearest segment it hits; +inf where it hits none.

    ``angles`` (any shape) are world directions (rad, CCW from +x); ``origins`` is one (2,) point or
    one point per ray (``angles.shape + (2,)``). A ray through a segment's end point hits it; a ray
    lying along a segment hits it at the segment's nearer end (or at 0 if it starts on it).
    """
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    ang = np.asarray(angles, dtype=np.float64)
    org = np.broadcast_to(np.asarray(origins, dtype=np.float64), ang.shape + (2,)).reshape(-1, 2)
    flat = ang.ravel()
    out = np.full(flat.size, np.inf)
    if len(seg):
        block = max(1, _BLOCK // len(seg))
        for s in range(0, flat.size, block):
            out[s : s + block] = _first_hit(seg, org[s : s + block], flat[s : s + block])
    return out.reshape(ang.shape)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _first_hit(seg: np.ndarray, org: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Solve origin + t d = p + u e for every (ray, segment) pair and keep the smallest t >= 0."""
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)[:, None, :]  # (m, 1, 2), unit
    p = seg[None, :, :2]
    e = seg[None, :, 2:] - p  # (1, n, 2)
    w = p - org[:, None, :]  # (m, n, 2): origin -> segment start
    denom = _cross(d, e)
    elen = np.hypot(e[..., 0], e[..., 1])
    parallel = np.abs(denom) <= 1e-12 * elen
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(w, e) / denom
        u = _cross(w, d) / denom
    t = np.where(~parallel & (t >= 0) & (u >= -_U_TOL) & (u <= 1 + _U_TOL), t, np.inf)
    # A ray collinear with a segment (parallel and the segment's line through the origin) meets it first
    # at its nearer end; a merely parallel one misses it.
    collinear = parallel & (np.abs(_cross(w, d)) <= 1e-12 * (1.0 + np.hypot(w[..., 0], w[..., 1])))
    if collinear.any():
        t0 = np.sum(w * d, axis=-1)
        t1 = t0 + np.sum(e * d, axis=-1)
        near, far = np.minimum(t0, t1), np.maximum(t0, t1)
        t = np.where(collinear & (far >= 0), np.minimum(t, np.maximum(near, 0.0)), t)
    return t.min(axis=1)


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(m, n) Euclidean distance from each point to each segment."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
    seg = np.asarray(segments, dtype=np.float64).reshape(1, -1, 4)
    a, e = seg[..., :2], seg[..., 2:] - seg[..., :2]
    s = np.clip(np.sum((pts - a) * e, axis=-1) / np.sum(e * e, axis=-1), 0.0, 1.0)
    diff = pts - (a + s[..., None] * e)
    return np.hypot(diff[..., 0], diff[..., 1])


def self_contact(polygon: np.ndarray) -> str | None:
    """Where a closed polygon crosses or touches itself ("edges 0 and 2 cross", "point 3 lies on edge 1";
    edge k runs from point k to point k + 1), or None for a simple polygon. Inside and outside of a
    polygon that meets itself depend on the rule used to tell them, so an obstacle must not."""
    a = np.asarray(polygon, dtype=np.float64)
    n = len(a)
    seg = np.hstack([a, np.roll(a, -1, axis=0)])
    d = point_segment_distance(a, seg)  # (point, edge)
    k = np.arange(n)
    d[k, k] = d[(k + 1) % n, k] = np.inf  # an edge's own ends
    on = np.argwhere(d < 1e-9)
    if len(on):
        return f"point {on[0][0]} lies on edge {on[0][1]}"
    i, j = np.triu_indices(n, 2)
    keep = ~((i == 0) & (j == n - 1))  # the closing edge neighbours the first
    i, j = i[keep], j[keep]
    p, r = seg[i, :2], seg[i, 2:] - seg[i, :2]
    q, s = seg[j, :2], seg[j, 2:] - seg[j, :2]
    cross = (_cross(s, p - q) * _cross(s, p + r - q) < 0) & (_cross(r, q - p) * _cross(r, q + s - p) < 0)
    if cross.any():
        b = np.flatnonzero(cross)[0]
        return f"edges {i[b]} and {j[b]} cross"
    return None


def point_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: True for points strictly inside the polygon (vertices (k, 2), implicitly closed)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
    a = np.asarray(polygon, dtype=np.float64)[None]
    b = np.roll(a, -1, axis=1)
    x, y = pts[..., 0], pts[..., 1]
    straddles = (a[..., 1] > y) != (b[..., 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[..., 0] + (y - a[..., 1]) * (b[..., 0] - a[..., 0]) / (b[..., 1] - a[..., 1])
    return (np.sum(straddles & (x < x_cross), axis=1) % 2) == 1


def rasterise(points: np.ndarray, bounds: tuple[float, float, float, float], n: int) -> np.ndarray:
    """(n, n) grid, ``grid[iy, ix]``, True where at least one point falls; points outside are ignored."""
    xmin, ymin, xmax, ymax = bounds
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    inside = np.all(np.isfinite(pts), axis=1)
    inside &= (pts[:, 0] >= xmin) & (pts[:, 0] <= xmax) & (pts[:, 1] >= ymin) & (pts[:, 1] <= ymax)
    pts = pts[inside]
    grid = np.zeros((n, n), dtype=bool)
    grid[_cell_index(pts[:, 1], ymin, ymax, n), _cell_index(pts[:, 0], xmin, xmax, n)] = True
    return grid


def _cell_index(v: np.ndarray, lo: float, hi: float, n: int) -> np.ndarray:
    """Cell of each coordinate; values within rounding error of a cell boundary count as on it, so a wall
    lying on a grid line lands in the same cells whether it is rasterised exactly or via ray hits."""
    f = (v - lo) / (hi - lo) * n
    f = np.where(np.abs(f - np.rint(f)) < 1e-9, np.rint(f), f)
    return np.minimum(np.floor(f).astype(np.int64), n - 1)


def segment_cells(segments: np.ndarray, bounds: tuple[float, float, float, float], n: int) -> np.ndarray:
    """(n, n) grid of the cells each segment passes through (exactly: not by sampling).

    Each segment is cut where it crosses a grid line; the midpoint of every piece lies inside the one
    cell that piece crosses, so rasterising the midpoints marks exactly the cells crossed with
    positive length (a segment that only touches a cell's corner does not mark it).
    """
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    xmin, ymin, xmax, ymax = bounds
    p, e = seg[:, :2], seg[:, 2:] - seg[:, :2]
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = (np.linspace(xmin, xmax, n + 1)[None] - p[:, :1]) / e[:, :1]
        ty = (np.linspace(ymin, ymax, n + 1)[None] - p[:, 1:]) / e[:, 1:]
    t = np.hstack([np.zeros((len(seg), 1)), np.ones((len(seg), 1)), tx, ty])
    t[~((t >= 0) & (t <= 1))] = np.nan
    t.sort(axis=1)  # NaNs last
    mid = np.where(t[:, 1:] > t[:, :-1], (t[:, :-1] + t[:, 1:]) / 2, np.nan)  # skip zero-length pieces
    pts = p[:, None, :] + mid[..., None] * e[:, None, :]
    return rasterise(pts.reshape(-1, 2), bounds, n)
