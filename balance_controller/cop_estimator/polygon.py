"""Convex polygons of the support: hull, signed distance to the edge, the fast inside margin.

Pure geometry in the plane (points (x, y), m) for the CoP estimator: the support polygon
is the convex hull of the cells in contact; a CoP's margin is its signed distance to the
polygon's edge, with a fast path (`inside_margin_m` on precompiled edges) for the common
case of a point inside.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

#: Point in a plane (x, y), m.
Point = tuple[float, float]

_ISFINITE = math.isfinite


def convex_hull(points: Sequence[Point]) -> tuple[Point, ...]:
    """Return the convex hull of `points`, counter-clockwise, without collinear points.

    Andrew's monotone chain; a degenerate set (fewer than 3 non-collinear points) gives
    fewer than 3 vertices.
    """
    pts = sorted(set(points))
    if len(pts) < 3:
        return tuple(pts)

    def cross(o: Point, a: Point, b: Point) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[Point] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[Point] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return tuple(lower[:-1] + upper[:-1])


def signed_edge_distance_m(hull: Sequence[Point], x: float, y: float) -> tuple[float, Point]:
    """Return the signed distance of (x, y) to a convex polygon's edge, and its nearest point.

    Args:
        hull: the polygon's vertices, counter-clockwise (see `convex_hull`), at least 3.
        x: the point's x, m.
        y: the point's y, m.

    Returns:
        (distance, nearest): distance > 0 inside (the margin to the nearest edge), 0 on
        the edge, < 0 outside (minus the distance to the polygon); nearest = the point
        itself when inside or on the edge, else its projection onto the boundary.
    """
    inside = True
    best_d2 = math.inf
    best: Point = (x, y)
    n = len(hull)
    for i in range(n):
        ax, ay = hull[i]
        bx, by = hull[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        px, py = x - ax, y - ay
        if ex * py - ey * px < 0.0:  # right of a counter-clockwise edge: outside
            inside = False
        length2 = ex * ex + ey * ey
        t = (px * ex + py * ey) / length2
        t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
        qx, qy = ax + t * ex, ay + t * ey
        d2 = (x - qx) ** 2 + (y - qy) ** 2
        if d2 < best_d2:
            best_d2, best = d2, (qx, qy)
    d = math.sqrt(best_d2)
    if inside:
        return d, (x, y)
    return -d, best


#: A convex polygon's edges for `inside_margin_m`: (ax, ay, ex, ey, length) per edge,
#: from vertex a along e = b - a.
EdgeTable = tuple[tuple[float, float, float, float, float], ...]


def edge_table(hull: Sequence[Point]) -> EdgeTable | None:
    """Return the edges of a counter-clockwise convex polygon for `inside_margin_m`.

    None for a degenerate polygon (fewer than 3 vertices, or an edge of zero length):
    use `signed_edge_distance_m` for it.
    """
    n = len(hull)
    if n < 3:
        return None
    edges = []
    for i in range(n):
        ax, ay = hull[i]
        bx, by = hull[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        length = math.sqrt(ex * ex + ey * ey)
        if not length > 0.0:
            return None
        edges.append((ax, ay, ex, ey, length))
    return tuple(edges)


def inside_margin_m(edges: EdgeTable, x: float, y: float) -> float:
    """Return the margin of (x, y) inside a convex polygon, or -1.0 if it is not inside.

    The fast path of `signed_edge_distance_m` for the common case: inside a convex polygon
    the distance to the boundary is the smallest distance to an edge's line (the cross
    product over the edge length). The inside test is `signed_edge_distance_m`'s own
    (the same cross products), so on the edge the margin is 0; the distance may differ
    from its projection-based one in the last bits. A non-finite point gives -1.0.

    Args:
        edges: `edge_table` of the polygon.
        x: the point's x, m.
        y: the point's y, m.
    """
    if not _ISFINITE(x + y):
        return -1.0
    best = math.inf
    for ax, ay, ex, ey, length in edges:
        cross = ex * (y - ay) - ey * (x - ax)
        if cross < 0.0:  # right of a counter-clockwise edge: outside
            return -1.0
        d = cross / length
        if d < best:
            best = d
    return best


def edge_distance_m(hull: Sequence[Point], edges: EdgeTable | None, x: float, y: float
                    ) -> tuple[float, Point]:
    """`signed_edge_distance_m(hull, x, y)`, through `inside_margin_m` when inside.

    Args:
        hull: the polygon, counter-clockwise (see `convex_hull`).
        edges: `edge_table(hull)` (None: always `signed_edge_distance_m`).
        x: the point's x, m.
        y: the point's y, m.
    """
    if edges is not None:
        margin = inside_margin_m(edges, x, y)
        if margin >= 0.0:
            return margin, (x, y)
    return signed_edge_distance_m(hull, x, y)
