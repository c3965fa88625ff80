"""Numba kernels of the simulator's geometry: the whisker tick and distances to the pieces.

The whisker tick (:func:`tick_rays`, :func:`tick_contacts`) does, whisker by whisker, the same
floating-point operations in the same order as the NumPy formulation in
:meth:`simulation.whiskers.WhiskerArray.step_numpy` (its twin): products are rounded one by one
(Numba contracts nothing into fused multiply-adds without ``fastmath``), three-term dot
products add left to right as NumPy's ``sum(1)`` does for three columns, and ``math.cos`` /
``math.sin`` are the C library's, as NumPy's float64 ``cos`` / ``sin`` are. So both give the
same bits, which the tests check; the kernels save NumPy's per-call overhead on 24-row arrays,
several dozen calls a tick.

The 2-D distances to the arena's pieces (boxes as rows ``x, y, cos yaw, sin yaw, half size x,
half size y``; cylinders as rows ``x, y, radius``; pieces as prisms of any height) only decide
which pybullet queries can be left out: a ray or a distance query is skipped only where the
distance exceeds a margin of a centimetre, far beyond any rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _segment_point(ax, ay, bx, by, px, py):
    """2-D distance from point p to the segment a-b."""
    ux, uy = bx - ax, by - ay
    uu = ux * ux + uy * uy
    f = 0.0
    if uu > 0.0:
        f = min(1.0, max(0.0, ((px - ax) * ux + (py - ay) * uy) / uu))
    return math.hypot(px - (ax + f * ux), py - (ay + f * uy))


@njit(cache=True, inline="always")
def _point_box(x, y, hx, hy):
    """2-D distance from (x, y) to the box [-hx, hx] x [-hy, hy] (0 inside)."""
    return math.hypot(max(abs(x) - hx, 0.0), max(abs(y) - hy, 0.0))


@njit(cache=True)
def segment_box_distance(ax, ay, bx, by, hx, hy):
    """2-D distance from the segment a-b to the box [-hx, hx] x [-hy, hy] (0 if they meet).

    The segment is clipped to the box's slabs (Liang-Barsky); if nothing is left, the
    distance of two disjoint convex shapes is reached at a vertex of one of them: an end of
    the segment to the box, or a corner of the box to the segment.
    """
    t0, t1 = 0.0, 1.0
    ux, uy = bx - ax, by - ay
    meets = True
    for k in range(2):
        a, u, h = (ax, ux, hx) if k == 0 else (ay, uy, hy)
        if u == 0.0:
            if abs(a) > h:
                meets = False
        else:
            lo, hi = (-h - a) / u, (h - a) / u
            if lo > hi:
                lo, hi = hi, lo
            t0, t1 = max(t0, lo), min(t1, hi)
    if meets and t0 <= t1:
        return 0.0
    best = min(_point_box(ax, ay, hx, hy), _point_box(bx, by, hx, hy))
    for cx in (-hx, hx):
        for cy in (-hy, hy):
            best = min(best, _segment_point(ax, ay, bx, by, cx, cy))
    return best


@njit(cache=True)
def segment_clear(ax, ay, bx, by, margin, near_boxes, near_cylinders, boxes, cylinders):
    """True if the 2-D segment a-b lies farther than ``margin`` from every listed piece.

    ``boxes`` rows: centre x, y, cos(yaw), sin(yaw), half sizes x, y; ``cylinders`` rows:
    centre x, y, radius; ``near_boxes`` / ``near_cylinders``: the rows to check.
    """
    for q in near_boxes:
        cx, cy, c, s, hx, hy = boxes[q, 0], boxes[q, 1], boxes[q, 2], boxes[q, 3], \
            boxes[q, 4], boxes[q, 5]
        dax, day, dbx, dby = ax - cx, ay - cy, bx - cx, by - cy
        if segment_box_distance(dax * c + day * s, -dax * s + day * c,
                                dbx * c + dby * s, -dbx * s + dby * c, hx, hy) <= margin:
            return False
    for q in near_cylinders:
        if _segment_point(ax, ay, bx, by, cylinders[q, 0], cylinders[q, 1]) \
                - cylinders[q, 2] <= margin:
            return False
    return True


@njit(cache=True)
def near_pieces(x, y, reach, boxes, cylinders):
    """Rows of the boxes and cylinders whose bounding circle comes within ``reach`` of (x, y)."""
    nb, nc = 0, 0
    near_b = np.empty(boxes.shape[0], dtype=np.intp)
    near_c = np.empty(cylinders.shape[0], dtype=np.intp)
    for q in range(boxes.shape[0]):
        if math.hypot(boxes[q, 0] - x, boxes[q, 1] - y) <= reach + math.hypot(boxes[q, 4],
                                                                             boxes[q, 5]):
            near_b[nb] = q
            nb += 1
    for q in range(cylinders.shape[0]):
        if math.hypot(cylinders[q, 0] - x, cylinders[q, 1] - y) <= reach + cylinders[q, 2]:
            near_c[nc] = q
            nc += 1
    return near_b[:nb], near_c[:nc]


@njit(cache=True)
def pieces_within(x, y, limit, boxes, box_links, cylinders, cylinder_links):
    """Link numbers (ascending) of the pieces within ``limit`` of the point (x, y) in 2-D."""
    near = np.empty(boxes.shape[0] + cylinders.shape[0], dtype=np.intp)
    count = 0
    for q in range(boxes.shape[0]):
        dx, dy = x - boxes[q, 0], y - boxes[q, 1]
        c, s = boxes[q, 2], boxes[q, 3]
        if _point_box(dx * c + dy * s, -dx * s + dy * c, boxes[q, 4], boxes[q, 5]) <= limit:
            near[count] = box_links[q]
            count += 1
    for q in range(cylinders.shape[0]):
        if math.hypot(x - cylinders[q, 0], y - cylinders[q, 1]) - cylinders[q, 2] <= limit:
            near[count] = cylinder_links[q]
            count += 1
    return np.sort(near[:count])


@njit(cache=True, inline="always")
def _shaft_frame(w, angle, splay, fwd, lat, d, ex):
    """Whisker ``w``'s shaft direction ``d[w]`` and its in-plane normal ``ex[w]`` at ``angle``."""
    phi = splay - angle
    cs, sn = math.cos(phi), math.sin(phi)
    for j in range(3):
        d[w, j] = cs * fwd[w, j] + sn * lat[w, j]
        ex[w, j] = cs * lat[w, j] - sn * fwd[w, j]


@njit(cache=True)
def tick_rays(drive, prev, contact, probe_step, splay, base, fwd, lat, length, seg,
              half_segment, grid_x0, grid_y0, grid, grid_step, slack, head_x, head_y, reach,
              boxes, cylinders, margin, cand, protract, d, ex, starts, stops, rays):
    """Proposed angles, shaft directions and the ray segments that may touch something.

    Parameters
    ----------
    drive : float
        Commanded protraction of this tick.
    prev, contact : arrays (n,)
        Angles and contact flags of the last tick.
    probe_step, splay : float
        Largest protraction step of a held whisker; rest angle off the forward axis.
    base, fwd, lat : arrays (n, 3)
        Whisker bases and in-plane unit vectors in the world.
    length : array (n,)
    seg : array (k + 1,)
        Fractions of the shaft at the segment ends.
    half_segment : array (n * k,)
        Per ray: half the segment's length plus the ray margin.
    grid_x0, grid_y0, grid, grid_step, slack
        The arena's clearance grid (:meth:`simulation.arenas.Arena.clearance_bound`: the value
        at the nearest node minus ``slack``).
    head_x, head_y, reach
        The head's position and the farthest any shaft point lies from it.
    boxes, cylinders, margin
        The arena's pieces (rows as in :func:`segment_clear`) and the ray margin: a segment
        that the grid does not prove clear is cast only if it comes within ``margin`` of a
        piece in 2-D (pieces as prisms of any height).
    cand, protract, d, ex, starts, stops, rays
        Outputs: proposed angles (n,), protracting flags (n,), shaft directions and in-plane
        retraction directions (n, 3), the segments to cast (first rows of (n * k, 3)) and
        their ray numbers (whisker-major, ascending).

    Returns
    -------
    int
        Number of rays to cast (a segment whose midpoint lies within its half length plus the
        margin of the floor, or that comes within the margin of a piece), or -1 when a
        midpoint lies off the grid (the caller then decides the tick without this kernel).
    """
    n = prev.shape[0]
    k = seg.shape[0] - 1
    nx, ny = grid.shape
    near_b, near_c = near_pieces(head_x, head_y, reach + margin, boxes, cylinders)
    count = 0
    for w in range(n):
        c = drive
        p = drive > prev[w]
        if p and contact[w]:
            c = min(drive, prev[w] + probe_step)
        protract[w] = p
        cand[w] = c
        _shaft_frame(w, c, splay, fwd, lat, d, ex)
        for q in range(k):
            r = w * k + q
            lo, hi = length[w] * seg[q], length[w] * seg[q + 1]
            s0 = base[w, 0] + lo * d[w, 0]
            s1 = base[w, 1] + lo * d[w, 1]
            s2 = base[w, 2] + lo * d[w, 2]
            e0 = base[w, 0] + hi * d[w, 0]
            e1 = base[w, 1] + hi * d[w, 1]
            e2 = base[w, 2] + hi * d[w, 2]
            half = half_segment[r]
            cast = 0.5 * (s2 + e2) <= half
            if not cast:
                i = int(np.rint((0.5 * (s0 + e0) - grid_x0) / grid_step))
                jj = int(np.rint((0.5 * (s1 + e1) - grid_y0) / grid_step))
                if i < 0 or i >= nx or jj < 0 or jj >= ny:
                    return -1
                cast = grid[i, jj] - slack <= half and not segment_clear(
                    s0, s1, e0, e1, margin, near_b, near_c, boxes, cylinders)
            if cast:
                starts[count, 0], starts[count, 1], starts[count, 2] = s0, s1, s2
                stops[count, 0], stops[count, 1], stops[count, 2] = e0, e1, e2
                rays[count] = r
                count += 1
    return count


@njit(cache=True, inline="always")
def _bisect_one(lo, hi, neg_len, f, g, h, splay, target, n_iter):
    """The contact angle of one whisker (as :func:`simulation._bisect.bisect_contact`)."""
    phi = splay - lo
    if neg_len * (math.cos(phi) * f + math.sin(phi) * g) - h >= target:
        return lo
    for _ in range(n_iter):
        mid = 0.5 * (lo + hi)
        phi = splay - mid
        if neg_len * (math.cos(phi) * f + math.sin(phi) * g) - h >= target:
            hi = mid
        else:
            lo = mid
    return lo


@njit(cache=True)
def tick_contacts(hit_ray, hit_frac, hit_point, hit_normal, k, cand, prev, protract, base, fwd,
                  lat, nrm, d, ex, length, splay, contact_depth, max_depth, gain, n_iter, theta,
                  depth, contact, defl, contact_point):
    """Angles, contacts, depths, deflections and contact points from the rays' hits.

    ``hit_ray`` (ascending ray numbers, whisker-major), ``hit_frac`` (hit fraction along the
    segment), ``hit_point`` / ``hit_normal`` (h, 3): the rays that hit. A whisker's first hit
    along its shaft counts. A protracting whisker deeper than ``contact_depth`` is stopped by
    bisection on the plane of its hit (``n_iter`` halvings between ``prev`` and ``cand``), and
    its direction ``d`` / ``ex`` is updated in place. Writes ``theta``, ``depth``, ``contact``,
    ``defl`` (n, 2) and ``contact_point`` (n, 3).
    """
    n = cand.shape[0]
    hit = np.zeros(n, dtype=np.bool_)
    s = np.full(n, np.inf)
    point = np.zeros((n, 3))
    normal = np.zeros((n, 3))
    for q in range(hit_ray.shape[0]):
        w = hit_ray[q] // k
        if hit[w]:
            continue
        hit[w] = True
        s[w] = (float(hit_ray[q] - w * k) + hit_frac[q]) * length[w] / k
        for j in range(3):
            point[w, j] = hit_point[q, j]
            normal[w, j] = hit_normal[q, j]
    for w in range(n):
        theta[w] = cand[w]
        n0, n1, n2 = normal[w, 0], normal[w, 1], normal[w, 2]
        dep = 0.0
        if hit[w]:
            cosn = -(d[w, 0] * n0 + d[w, 1] * n1 + d[w, 2] * n2)
            dep = (length[w] - s[w]) * cosn
            if protract[w] and dep > contact_depth:
                h_b = ((base[w, 0] - point[w, 0]) * n0 + (base[w, 1] - point[w, 1]) * n1
                       + (base[w, 2] - point[w, 2]) * n2)
                fn = fwd[w, 0] * n0 + fwd[w, 1] * n1 + fwd[w, 2] * n2
                ln = lat[w, 0] * n0 + lat[w, 1] * n1 + lat[w, 2] * n2
                th = _bisect_one(prev[w], cand[w], -length[w], fn, ln, h_b, splay,
                                 contact_depth, n_iter)
                theta[w] = th
                _shaft_frame(w, th, splay, fwd, lat, d, ex)
                cosn = -(d[w, 0] * n0 + d[w, 1] * n1 + d[w, 2] * n2)
                s[w] = h_b / cosn if cosn > 1e-9 else np.inf
                dep = length[w] * cosn - h_b
        on = hit[w] and dep > 0 and s[w] <= length[w]
        contact[w] = on
        if on:
            dep = min(dep, max_depth)
            sw = s[w]
            nx = n0 * ex[w, 0] + n1 * ex[w, 1] + n2 * ex[w, 2]
            ny = n0 * nrm[w, 0] + n1 * nrm[w, 1] + n2 * nrm[w, 2]
            kk = gain * max(dep, 0.0) / (sw + 0.1)
            depth[w] = dep
            defl[w, 0], defl[w, 1] = kk * nx, kk * ny
            for j in range(3):
                contact_point[w, j] = base[w, j] + sw * d[w, j]
        else:
            depth[w] = 0.0
            defl[w, 0], defl[w, 1] = 0.0, 0.0
            for j in range(3):
                contact_point[w, j] = 0.0
