"""Small maps built in local metres, turned into real WGS84 ObstacleMaps."""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon

from planner.geo import LocalFrame
from planner.maps import ObstacleMap

ORIGIN = (35.0536, 126.7203)


def local_map(boundary_xy, obstacles_xy, origin=ORIGIN) -> tuple[ObstacleMap, LocalFrame]:
    frame = LocalFrame(*origin)

    def poly(xy):
        ll = frame.xy_to_latlon(np.asarray(xy, dtype=float))
        return Polygon(ll[:, ::-1])

    m = ObstacleMap(poly(boundary_xy), [poly(o) for o in obstacles_xy], "test map", "test",
                    obstacle_names=[f"box {i}" for i in range(len(obstacles_xy))])
    return m, frame


def latlon(frame: LocalFrame, x: float, y: float) -> tuple[float, float]:
    lat, lon = frame.to_gps(x, y)
    return float(lat), float(lon)


def box(x0, y0, w, h):
    return [(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)]


def brute_force_visibility_length(fs, start, goal) -> float:
    """Every pair of vertices tested, Dijkstra on the full visibility graph."""
    import networkx as nx

    rings = [fs.boundary.exterior, *[p.exterior for p in fs.pieces]]
    pts = np.concatenate([[start, goal], *[np.asarray(r.coords)[:-1] for r in rings]])
    g = nx.Graph()
    for i in range(len(pts)):
        ok = fs.segments_ok(np.repeat(pts[i][None], len(pts), axis=0), pts)
        for j in np.flatnonzero(ok):
            if j > i:
                g.add_edge(i, int(j), weight=float(np.hypot(*(pts[j] - pts[i]))))
    return nx.dijkstra_path_length(g, 0, 1)
