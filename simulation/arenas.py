"""Arenas: walls, partitions and objects as vertical prisms, their 2-D geometry and their bodies.

Every piece of an arena is a box or an upright cylinder standing on the floor. The same
description builds the pybullet world (one multi-link static body plus a floor) and answers
2-D questions in pure NumPy (distance to the nearest piece, free space, inside the boundary),
which the behaviour uses to choose reachable orient targets and the tests use as an oracle.

Coordinates: metres, x east, y north, z up; the floor is z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

BLACK = (0.06, 0.06, 0.06, 1.0)
WHITE = (0.95, 0.95, 0.95, 1.0)
GREY_FLOOR = (0.55, 0.55, 0.55, 1.0)
BLUE_PARTITION = (0.20, 0.33, 0.80, 1.0)
COLOURS = {
    "red": (0.85, 0.10, 0.10, 1.0), "green": (0.10, 0.70, 0.15, 1.0),
    "blue": (0.10, 0.25, 0.90, 1.0), "yellow": (0.95, 0.85, 0.10, 1.0),
    "magenta": (0.85, 0.10, 0.80, 1.0), "cyan": (0.10, 0.80, 0.85, 1.0),
    "orange": (0.95, 0.50, 0.05, 1.0), "purple": (0.45, 0.15, 0.70, 1.0),
}
WALL_THICKNESS = 0.05
WALL_HEIGHT = 0.6
OBJECT_HEIGHT = 0.6
GRID_STEP = 0.02  # node spacing (m) of the grid behind Arena.clearance_bound
GRID_CAP = 0.5    # the grid's values stop growing at this distance (m)


@dataclass(frozen=True)
class Piece:
    """A box (``size`` = full x, y lengths, rotated by ``yaw``) or a cylinder (``radius``)."""

    kind: str
    x: float
    y: float
    height: float
    rgba: tuple
    role: str = "object"
    size: tuple = (0.0, 0.0)
    yaw: float = 0.0
    radius: float = 0.0

    def to_dict(self) -> dict:
        d = {"kind": self.kind, "x": round(self.x, 6), "y": round(self.y, 6),
             "height": self.height, "rgba": list(self.rgba), "role": self.role}
        if self.kind == "box":
            d.update(size=[round(s, 6) for s in self.size], yaw=round(self.yaw, 6))
        else:
            d.update(radius=self.radius)
        return d


def box(x, y, sx, sy, rgba, *, yaw=0.0, height=OBJECT_HEIGHT, role="object") -> Piece:
    """A box of footprint ``sx`` x ``sy`` metres centred at (x, y)."""
    return Piece("box", float(x), float(y), float(height), tuple(rgba), role,
                 size=(float(sx), float(sy)), yaw=float(yaw))


def cylinder(x, y, radius, rgba, *, height=OBJECT_HEIGHT, role="object") -> Piece:
    """An upright cylinder of ``radius`` metres centred at (x, y)."""
    return Piece("cylinder", float(x), float(y), float(height), tuple(rgba), role,
                 radius=float(radius))


def wall(x0, y0, x1, y1, rgba, *, height=WALL_HEIGHT, role="wall",
         thickness=WALL_THICKNESS, overlap=0.0) -> Piece:
    """A straight wall from (x0, y0) to (x1, y1)."""
    length = float(np.hypot(x1 - x0, y1 - y0)) + overlap
    yaw = float(np.arctan2(y1 - y0, x1 - x0))
    return box((x0 + x1) / 2, (y0 + y1) / 2, length, thickness, rgba, yaw=yaw, height=height,
               role=role)


@dataclass
class Arena:
    """A floor, a boundary and the pieces standing on it.

    Parameters
    ----------
    name : str
        Arena name (``"physical"`` or ``"sim"``) and ``layout`` its object arrangement.
    boundary : tuple
        ``("ellipse", a, b)`` (semi-axes, centred at the origin) or
        ``("rect", xmin, xmax, ymin, ymax)``: the region the robot must stay in.
    pieces : list of Piece
    """

    name: str
    layout: str
    boundary: tuple
    pieces: list = field(default_factory=list)
    floor_rgba: tuple = GREY_FLOOR

    # -- description --------------------------------------------------------------------------
    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the boundary."""
        if self.boundary[0] == "ellipse":
            a, b = self.boundary[1:]
            return (-a, a, -b, b)
        return tuple(self.boundary[1:])

    def to_dict(self) -> dict:
        """JSON-able description (stored in every recorded Dataset's meta)."""
        return {"name": self.name, "layout": self.layout, "boundary": list(self.boundary),
                "pieces": [p.to_dict() for p in self.pieces]}

    # -- 2-D geometry -----------------------------------------------------------------------
    def _arrays(self):
        if getattr(self, "_cache", None) is None:
            boxes = [p for p in self.pieces if p.kind == "box"]
            cyl = [p for p in self.pieces if p.kind == "cylinder"]
            self._cache = (
                np.array([[p.x, p.y] for p in boxes]).reshape(-1, 2),
                np.array([p.yaw for p in boxes]),
                np.array([p.size for p in boxes]).reshape(-1, 2) / 2.0,
                np.array([[p.x, p.y] for p in cyl]).reshape(-1, 2),
                np.array([p.radius for p in cyl]),
            )
        return self._cache

    def piece_table(self):
        """The pieces as rows for the compiled geometry of :mod:`simulation._kernels` (kept).

        Returns ``(boxes, box_links, cylinders, cylinder_links)``: boxes as rows ``x, y,
        cos(yaw), sin(yaw), half size x, half size y`` (B, 6), cylinders as rows ``x, y,
        radius`` (C, 3), and for each row its piece's number in :attr:`pieces` (the link index
        in the body :meth:`build` makes).
        """
        if getattr(self, "_table", None) is None:
            kinds = np.array([piece.kind for piece in self.pieces], dtype=object)
            bc, byaw, bh, cc, cr = self._arrays()
            boxes = np.column_stack([bc, np.cos(byaw), np.sin(byaw), bh]).reshape(-1, 6)
            self._table = (np.ascontiguousarray(boxes, dtype=np.float64),
                           np.flatnonzero(kinds == "box").astype(np.intp),
                           np.ascontiguousarray(np.column_stack([cc, cr]).reshape(-1, 3),
                                                dtype=np.float64),
                           np.flatnonzero(kinds == "cylinder").astype(np.intp))
        return self._table

    def distance(self, points) -> np.ndarray:
        """2-D distance from each point to the nearest piece (negative inside a piece)."""
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))[:, :2]
        bc, byaw, bh, cc, cr = self._arrays()
        best = np.full(len(pts), np.inf)
        if len(bc):
            d = pts[:, None, :] - bc[None]
            c, s = np.cos(byaw), np.sin(byaw)
            lx = np.abs(d[..., 0] * c + d[..., 1] * s) - bh[:, 0]
            ly = np.abs(-d[..., 0] * s + d[..., 1] * c) - bh[:, 1]
            outside = np.hypot(np.maximum(lx, 0), np.maximum(ly, 0))
            inside = np.minimum(np.maximum(lx, ly), 0)
            best = np.minimum(best, (outside + inside).min(axis=1))
        if len(cc):
            d = np.hypot(pts[:, None, 0] - cc[None, :, 0], pts[:, None, 1] - cc[None, :, 1]) - cr
            best = np.minimum(best, d.min(axis=1))
        return best

    def clearance_bound(self, points) -> np.ndarray:
        """A lower bound on :meth:`distance` at each point, fast for a few points.

        The distance is read at the nearest node of a grid (``GRID_STEP`` metres, computed
        once per arena, capped at ``GRID_CAP``) and lowered by half the cell diagonal: the
        distance to a set of shapes changes by at most the distance moved, so the result never
        exceeds the true distance. Points off the grid get the exact :meth:`distance`.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))[:, :2]
        x0, y0, values = self._grid_values()
        idx = np.rint((pts - (x0, y0)) / GRID_STEP).astype(np.intp)
        nx, ny = values.shape
        if idx.min() >= 0 and idx[:, 0].max() < nx and idx[:, 1].max() < ny:
            return values.ravel()[idx[:, 0] * ny + idx[:, 1]] - GRID_STEP * 0.7072
        on = (idx[:, 0] >= 0) & (idx[:, 0] < nx) & (idx[:, 1] >= 0) & (idx[:, 1] < ny)
        out = np.empty(len(pts))
        out[on] = values[idx[on, 0], idx[on, 1]] - GRID_STEP * 0.7072
        out[~on] = self.distance(pts[~on])
        return out

    def clearance_bound_at(self, x: float, y: float) -> float:
        """:meth:`clearance_bound` of the one point (x, y), without array overhead."""
        grid = getattr(self, "_grid", None)
        if grid is None:
            grid = self._grid_values()
        x0, y0, values = grid
        fi, fj = (x - x0) / GRID_STEP + 0.5, (y - y0) / GRID_STEP + 0.5
        nx, ny = values.shape
        if 0.0 <= fi < nx and 0.0 <= fj < ny:  # int(): nearest node
            return values.item(int(fi), int(fj)) - GRID_STEP * 0.7072
        return float(self.distance([[x, y]])[0])

    def clearance_grid(self):
        """``(x0, y0, values)``: the grid behind :meth:`clearance_bound` (node (i, j) at
        ``(x0 + i GRID_STEP, y0 + j GRID_STEP)``, capped distances; computed once)."""
        return self._grid_values()

    def _grid_values(self):
        grid = getattr(self, "_grid", None)
        if grid is None:
            grid = self._grid = self._clearance_grid()
        return grid

    def _clearance_grid(self):
        """Distance to the nearest piece at every grid node, capped at ``GRID_CAP`` metres.

        Each piece updates only the nodes within ``GRID_CAP`` of its bounding circle; the
        others keep the cap, which is no more than their true distance.
        """
        xmin, xmax, ymin, ymax = self.bounds
        xs = np.arange(xmin - 0.5, xmax + 0.5 + GRID_STEP, GRID_STEP)
        ys = np.arange(ymin - 0.5, ymax + 0.5 + GRID_STEP, GRID_STEP)
        values = np.full((len(xs), len(ys)), GRID_CAP)
        for piece in self.pieces:
            r = (np.hypot(*piece.size) / 2 if piece.kind == "box" else piece.radius) + GRID_CAP
            i0, i1 = np.searchsorted(xs, [piece.x - r, piece.x + r])
            j0, j1 = np.searchsorted(ys, [piece.y - r, piece.y + r])
            if i0 >= i1 or j0 >= j1:
                continue
            gx, gy = np.meshgrid(xs[i0:i1], ys[j0:j1], indexing="ij")
            d = Arena("piece", "-", self.boundary, [piece]).distance(
                np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
            np.minimum(values[i0:i1, j0:j1], d, out=values[i0:i1, j0:j1])
        return float(xs[0]), float(ys[0]), values

    def inside(self, points) -> np.ndarray:
        """True for points inside the boundary."""
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if self.boundary[0] == "ellipse":
            a, b = self.boundary[1:]
            return (pts[:, 0] / a) ** 2 + (pts[:, 1] / b) ** 2 < 1.0
        xmin, xmax, ymin, ymax = self.boundary[1:]
        return ((pts[:, 0] > xmin) & (pts[:, 0] < xmax) & (pts[:, 1] > ymin)
                & (pts[:, 1] < ymax))

    def is_free(self, points, margin: float = 0.0) -> np.ndarray:
        """True for points inside the boundary and at least ``margin`` from every piece."""
        return self.inside(points) & (self.distance(points) >= margin)

    # -- pybullet -------------------------------------------------------------------------------
    def build(self, client: int) -> tuple[int, int]:
        """Create the floor and a static multi-link body holding every piece in ``client``.

        Returns ``(world_body, floor_body)``.
        """
        from simulation._pb import pybullet

        p = pybullet()
        xmin, xmax, ymin, ymax = self.bounds
        half = [(xmax - xmin) / 2 + 3.0, (ymax - ymin) / 2 + 3.0, 0.01]
        floor_c = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
        floor_v = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=self.floor_rgba,
                                      physicsClientId=client)
        floor = p.createMultiBody(0, floor_c, floor_v,
                                  [(xmin + xmax) / 2, (ymin + ymax) / 2, -0.01],
                                  physicsClientId=client)
        cols, vis, pos, orn = [], [], [], []
        for piece in self.pieces:
            if piece.kind == "box":
                he = [piece.size[0] / 2, piece.size[1] / 2, piece.height / 2]
                cols.append(p.createCollisionShape(p.GEOM_BOX, halfExtents=he,
                                                   physicsClientId=client))
                vis.append(p.createVisualShape(p.GEOM_BOX, halfExtents=he, rgbaColor=piece.rgba,
                                               physicsClientId=client))
            else:
                cols.append(p.createCollisionShape(p.GEOM_CYLINDER, radius=piece.radius,
                                                   height=piece.height, physicsClientId=client))
                vis.append(p.createVisualShape(p.GEOM_CYLINDER, radius=piece.radius,
                                               length=piece.height, rgbaColor=piece.rgba,
                                               physicsClientId=client))
            pos.append([piece.x, piece.y, piece.height / 2])
            orn.append(p.getQuaternionFromEuler([0, 0, piece.yaw]))
        n = len(cols)
        world = p.createMultiBody(
            0, -1, -1, [0, 0, 0], linkMasses=[0] * n, linkCollisionShapeIndices=cols,
            linkVisualShapeIndices=vis, linkPositions=pos, linkOrientations=orn,
            linkInertialFramePositions=[[0, 0, 0]] * n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n, linkParentIndices=[0] * n,
            linkJointTypes=[p.JOINT_FIXED] * n, linkJointAxis=[[0, 0, 1]] * n,
            physicsClientId=client)
        return world, floor

    def draw(self, ax, *, alpha: float = 1.0):
        """Draw the arena from above onto a matplotlib ``ax`` (walls, partitions, objects)."""
        from matplotlib.patches import Circle, Polygon

        for piece in self.pieces:
            face = piece.rgba[:3]
            edge = "k" if piece.role == "object" else face
            if piece.kind == "box":
                hx, hy = piece.size[0] / 2, piece.size[1] / 2
                c, s = np.cos(piece.yaw), np.sin(piece.yaw)
                corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
                rot = corners @ np.array([[c, s], [-s, c]]) + [piece.x, piece.y]
                ax.add_patch(Polygon(rot, closed=True, fc=face, ec=edge, lw=0.5, alpha=alpha))
            else:
                ax.add_patch(Circle((piece.x, piece.y), piece.radius, fc=face, ec=edge, lw=0.5,
                                    alpha=alpha))
        xmin, xmax, ymin, ymax = self.bounds
        ax.set_xlim(xmin - 0.6, xmax + 0.6)
        ax.set_ylim(ymin - 0.6, ymax + 0.6)
        ax.set_aspect("equal")
        ax.set_facecolor(self.floor_rgba[:3])
        return ax


# ---------------------------------------------------------------------------------------------
# the physical arena: a 5 m x 3 m ellipse, 0.6 m walls, blue partitions beyond, black objects

PHYSICAL_A, PHYSICAL_B = 2.5, 1.5  # semi-axes (m): 5 m x 3 m
_K = BLACK
PHYSICAL_LAYOUTS = {
    "train": [box(-1.3, 0.3, 0.5, 0.5, _K), cylinder(0.2, -0.6, 0.2, _K),
              box(1.2, 0.5, 0.4, 0.6, _K, yaw=0.5), cylinder(-0.2, 0.8, 0.15, _K),
              box(0.9, -0.8, 0.4, 0.4, _K, yaw=0.3)],
    "test1": [box(-1.0, -0.5, 0.5, 0.5, _K, yaw=0.4), cylinder(0.6, 0.5, 0.2, _K),
              box(1.5, -0.3, 0.4, 0.4, _K)],
    "test2": [cylinder(-1.2, 0.4, 0.25, _K), cylinder(1.0, -0.4, 0.2, _K),
              box(0.0, 0.6, 0.6, 0.4, _K)],
    "test3": [box(-0.5, -0.6, 0.4, 0.6, _K, yaw=-0.6), box(0.8, 0.7, 0.5, 0.5, _K),
              cylinder(1.6, -0.3, 0.15, _K), cylinder(-1.6, 0.3, 0.2, _K)],
    "test4": [box(0.0, 0.0, 0.6, 0.6, _K, yaw=0.8), cylinder(-1.4, -0.5, 0.2, _K),
              cylinder(1.4, 0.6, 0.2, _K)],
}


def physical_arena(layout: str = "train", *, n_segments: int = 48) -> Arena:
    """The physical arena with one of its object layouts (``"train"``, ``"test1"``..``"test4"``)."""
    if layout not in PHYSICAL_LAYOUTS:
        raise ValueError(f"layout must be one of {sorted(PHYSICAL_LAYOUTS)}, got {layout!r}")
    a, b, t = PHYSICAL_A, PHYSICAL_B, WALL_THICKNESS
    pieces = []
    phi = np.linspace(0, 2 * np.pi, n_segments + 1)
    ex, ey = (a + t / 2) * np.cos(phi), (b + t / 2) * np.sin(phi)
    for i in range(n_segments):
        pieces.append(wall(ex[i], ey[i], ex[i + 1], ey[i + 1], WHITE, overlap=0.04))
    m = 0.6  # the partitions stand 0.6 m beyond the ends of the ellipse
    corners = [(-a - m, -b - m), (a + m, -b - m), (a + m, b + m), (-a - m, b + m)]
    for (x0, y0), (x1, y1) in zip(corners, corners[1:] + corners[:1]):
        pieces.append(wall(x0, y0, x1, y1, BLUE_PARTITION, height=1.5, role="partition",
                           overlap=0.05))
    pieces.extend(PHYSICAL_LAYOUTS[layout])
    return Arena("physical", layout, ("ellipse", a, b), pieces)


# ---------------------------------------------------------------------------------------------
# the simulated arena: four interconnected 5 m x 3 m quadrants, alternate black/white walls

SIM_X, SIM_Y = 5.0, 3.0  # half extents: x in [-5, 5], y in [-3, 3]
#: openings (doorways) between quadrants: (axis, fixed coordinate, from, to)
SIM_OPENINGS = [("x", 0.0, -2.1, -1.0),   # SW <-> SE, in the wall x = 0
                ("x", 0.0, 1.0, 2.1),     # NW <-> NE
                ("y", 0.0, -3.1, -2.0),   # SW <-> NW, in the wall y = 0
                ("y", 0.0, 2.0, 3.1)]     # SE <-> NE
#: the quadrants as (xmin, xmax, ymin, ymax)
QUADRANTS = {"SW": (-5.0, 0.0, -3.0, 0.0), "SE": (0.0, 5.0, -3.0, 0.0),
             "NW": (-5.0, 0.0, 0.0, 3.0), "NE": (0.0, 5.0, 0.0, 3.0)}
_C = COLOURS
#: each quadrant has its own colours AND its own kind of objects, so that touch alone (which
#: cannot see colour) can tell the quadrants apart: SW large blocks, SE posts, NW long thin
#: boards, NE an L-shaped corner and a wide cylinder. Every object stands at least 0.6 m clear
#: of the start poses and of the openings between quadrants.
SIM_OBJECTS = [
    # SW, red and yellow: large blocks (a 0.8 m square box, a wide box, a 0.35 m cylinder)
    box(-4.0, -1.8, 0.8, 0.8, _C["red"], yaw=0.3), cylinder(-1.3, -2.0, 0.35, _C["yellow"]),
    box(-3.3, -0.8, 0.7, 0.5, _C["yellow"], yaw=-0.3), cylinder(-2.3, -1.3, 0.3, _C["red"]),
    # SE, green and cyan: posts (cylinders of radius 0.12 to 0.2), about 1 m apart
    cylinder(1.3, -1.9, 0.15, _C["green"]), cylinder(1.7, -0.7, 0.12, _C["cyan"]),
    cylinder(2.6, -1.3, 0.18, _C["green"]), cylinder(3.4, -2.2, 0.15, _C["cyan"]),
    cylinder(3.8, -0.8, 0.20, _C["green"]), cylinder(0.9, -0.6, 0.14, _C["cyan"]),
    # NW, blue and orange: long thin boards (0.08 m thick, 1 to 1.6 m long)
    box(-1.8, 1.5, 1.6, 0.08, _C["blue"], yaw=0.5), box(-3.9, 1.0, 0.08, 1.2, _C["orange"]),
    box(-4.1, 2.2, 1.0, 0.08, _C["orange"], yaw=0.9), box(-1.0, 0.8, 0.9, 0.08, _C["blue"], yaw=-0.4),
    # NE, magenta and purple: an L-shaped corner (two 1 m arms) and a wide cylinder
    box(2.0, 2.1, 1.0, 0.15, _C["magenta"]), box(1.5, 1.6, 0.15, 1.0, _C["magenta"]),
    cylinder(3.5, 1.3, 0.35, _C["purple"]), cylinder(3.2, 2.4, 0.2, _C["magenta"]),
]


def _segmented_wall(x0, y0, x1, y1, seg, start_colour):
    """Wall pieces of about ``seg`` metres from (x0, y0) to (x1, y1), alternately black/white."""
    length = np.hypot(x1 - x0, y1 - y0)
    n = max(1, round(length / seg))
    xs, ys = np.linspace(x0, x1, n + 1), np.linspace(y0, y1, n + 1)
    pieces = []
    for i in range(n):
        colour = (BLACK, WHITE)[(i + start_colour) % 2]
        pieces.append(wall(xs[i], ys[i], xs[i + 1], ys[i + 1], colour))
    return pieces


def sim_arena(*, segment: float = 1.0) -> Arena:
    """The simulated four-quadrant arena (10 m x 6 m) with its coloured objects."""
    X, Y, t = SIM_X, SIM_Y, WALL_THICKNESS / 2
    pieces = []
    # outer walls (their inner faces on the boundary)
    pieces += _segmented_wall(-X - 2 * t, -Y - t, X + 2 * t, -Y - t, segment, 0)
    pieces += _segmented_wall(X + t, -Y, X + t, Y, segment, 1)
    pieces += _segmented_wall(X + 2 * t, Y + t, -X - 2 * t, Y + t, segment, 0)
    pieces += _segmented_wall(-X - t, Y, -X - t, -Y, segment, 1)
    # inner walls along x = 0 and y = 0, interrupted by the openings
    cuts_x = sorted((lo, hi) for axis, _, lo, hi in SIM_OPENINGS if axis == "x")
    cuts_y = sorted((lo, hi) for axis, _, lo, hi in SIM_OPENINGS if axis == "y")
    for fixed, limit, cuts in (("x", Y, cuts_x), ("y", X, cuts_y)):
        edges = [-limit] + [v for c in cuts for v in c] + [limit]
        for k in range(0, len(edges), 2):
            a, b = edges[k], edges[k + 1]
            if b - a < 0.05:
                continue
            if fixed == "x":
                pieces += _segmented_wall(0.0, a, 0.0, b, segment, k // 2)
            else:
                pieces += _segmented_wall(a, 0.0, b, 0.0, segment, k // 2 + 1)
    pieces += SIM_OBJECTS
    return Arena("sim", "quadrants", ("rect", -X, X, -Y, Y), pieces)


def get_arena(name: str, layout: str | None = None) -> Arena:
    """``get_arena("physical", "test2")`` or ``get_arena("sim")``."""
    if name == "physical":
        return physical_arena(layout or "train")
    if name == "sim":
        return sim_arena()
    raise ValueError(f"arena must be 'physical' or 'sim', got {name!r}")
