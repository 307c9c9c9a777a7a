"""The Voronoi roadmap (the paper's steps 5-6: "Voronoi", "filter out useless candidates").

Points are spread along the buffered obstacle boundaries and the map boundary; the edges
of their Voronoi diagram (the dual of their Delaunay triangulation) run midway between obstacles. Edges that leave the boundary or
enter a buffer zone are dropped, start and goal are joined to the nearest roadmap
vertices they can see, dead ends are pruned, and chains of degree-2 vertices are
contracted into polyline edges between junctions, simplified (Douglas-Peucker) only as
far as they stay collision-free. The result is a networkx MultiGraph whose edges carry
their polyline (`xy`, oriented from the smaller node id) and `length`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import networkx as nx
import numpy as np
import numpy.typing as npt
import shapely
from scipy.spatial import Delaunay

from planner.errors import PlanError
from planner.freespace import FreeSpace

START, GOAL = "start", "goal"
# Beyond this many sites the spacing grows (a 1000-obstacle map: about 6 m).
MAX_SITES = 12000
LINKS_PER_END = 6

Node = int | str  # a Voronoi vertex's index, or START / GOAL


@dataclass
class Roadmap:
    graph: nx.MultiGraph
    start_xy: np.ndarray
    goal_xy: np.ndarray
    sites: int
    raw_vertices: int

    def edge_xy(self, u: Node, v: Node, key: int) -> np.ndarray:
        """Polyline of edge (u, v, key) oriented from u to v."""
        data = self.graph.edges[u, v, key]
        xy: np.ndarray = data["xy"]
        return xy if data["tail"] == u else xy[::-1]


def site_points(fs: FreeSpace, spacing_m: float) -> np.ndarray:
    """Points every `spacing_m` (evenly, from each ring's start) along every buffer and the
    boundary; the spacing grows when that would exceed MAX_SITES points."""
    rings = [fs.boundary.exterior, *fs.boundary.interiors]
    for piece in fs.pieces:
        rings.extend([piece.exterior, *piece.interiors])
    lengths = np.array([r.length for r in rings])
    spacing = max(spacing_m, float(lengths.sum()) / MAX_SITES)
    counts = np.maximum(3, np.ceil(lengths / spacing).astype(int))
    owner = np.repeat(np.arange(len(rings)), counts)
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    fraction = (np.arange(len(owner)) - starts) / counts[owner]
    points = shapely.line_interpolate_point(np.array(rings, dtype=object)[owner], fraction * lengths[owner])
    return np.unique(np.round(shapely.get_coordinates(points), 6), axis=0)


def voronoi_edges(sites: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and finite edges of the Voronoi diagram of `sites`.

    Computed as the dual of the Delaunay triangulation (scipy/qhull): the Voronoi vertices
    are the triangles' circumcentres and two vertices are joined when their triangles
    share a side. Same diagram as scipy.spatial.Voronoi, several times faster here.
    """
    tri = Delaunay(sites)
    a, b, c = (sites[tri.simplices[:, k]] for k in range(3))
    d = 2.0 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]) + c[:, 0] * (a[:, 1] - b[:, 1]))
    ok = np.abs(d) > 1e-12
    d = np.where(ok, d, 1.0)
    a2, b2, c2 = (np.einsum("ij,ij->i", p, p) for p in (a, b, c))
    ux = (a2 * (b[:, 1] - c[:, 1]) + b2 * (c[:, 1] - a[:, 1]) + c2 * (a[:, 1] - b[:, 1])) / d
    uy = (a2 * (c[:, 0] - b[:, 0]) + b2 * (a[:, 0] - c[:, 0]) + c2 * (b[:, 0] - a[:, 0])) / d
    centres = np.column_stack([ux, uy])
    i = np.repeat(np.arange(len(tri.simplices)), 3)
    j = tri.neighbors.ravel()
    keep = (j > i) & ok[i] & ok[np.maximum(j, 0)]
    return centres, np.column_stack([i[keep], j[keep]])


def build_roadmap(fs: FreeSpace, start_xy: npt.ArrayLike, goal_xy: npt.ArrayLike, spacing_m: float) -> Roadmap:
    start = np.asarray(start_xy, dtype=float)
    goal = np.asarray(goal_xy, dtype=float)
    sites = site_points(fs, spacing_m)
    vertices, ridges = voronoi_edges(sites) if len(sites) >= 4 else (np.zeros((0, 2)), np.zeros((0, 2), int))
    free_v = fs.points_free(vertices) if len(vertices) else np.zeros(0, bool)
    ridges = ridges[free_v[ridges[:, 0]] & free_v[ridges[:, 1]]]
    ok = fs.segments_ok(vertices[ridges[:, 0]], vertices[ridges[:, 1]]) if len(ridges) else np.zeros(0, bool)
    adj: dict[Node, set[Node]] = {}
    for i, j in ridges[ok].tolist():
        adj.setdefault(i, set()).add(j)
        adj.setdefault(j, set()).add(i)
    pos: dict[Node, np.ndarray] = {n: vertices[n] for n in adj if isinstance(n, int)}  # all, so far
    pos[START], pos[GOAL] = start, goal
    adj[START], adj[GOAL] = set(), set()
    _link(adj, pos, fs, START)
    _link(adj, pos, fs, GOAL)
    if fs.segments_ok(start, goal)[0]:
        adj[START].add(GOAL)
        adj[GOAL].add(START)
    _prune_dead_ends(adj, keep={START, GOAL})
    component = _component(adj, START)
    if GOAL not in component:
        raise PlanError("no route: start and goal are not connected in the free space (obstacles or buffers block every way)")
    adj = {n: adj[n] for n in component}
    return Roadmap(_contract(adj, pos, fs, spacing_m), start, goal, len(sites), len(vertices))


def _link(adj: dict[Node, set[Node]], pos: dict[Node, np.ndarray], fs: FreeSpace, end: str) -> None:
    """Join `end` to the nearest roadmap vertices it can see."""
    nodes = [n for n in adj if n not in (START, GOAL)]
    if not nodes:
        return
    xy = np.array([pos[n] for n in nodes])
    here = pos[end]
    order = np.argsort(np.hypot(*(xy - here).T))
    linked = 0
    for chunk_start in range(0, len(order), 64):
        chunk = order[chunk_start:chunk_start + 64]
        ok = fs.segments_ok(np.repeat(here[None, :], len(chunk), axis=0), xy[chunk])
        for idx in chunk[ok]:
            adj[end].add(nodes[idx])
            adj[nodes[idx]].add(end)
            linked += 1
            if linked >= LINKS_PER_END:
                return
        if linked:
            return


def _prune_dead_ends(adj: dict[Node, set[Node]], keep: set[Node]) -> None:
    queue = deque(n for n, nb in adj.items() if len(nb) <= 1 and n not in keep)
    while queue:
        n = queue.popleft()
        if n not in adj or n in keep:
            continue
        for m in adj.pop(n):
            adj[m].discard(n)
            if len(adj[m]) <= 1 and m not in keep:
                queue.append(m)


def _component(adj: dict[Node, set[Node]], root: Node) -> set[Node]:
    seen, stack = {root}, [root]
    while stack:
        for m in adj[stack.pop()]:
            if m not in seen:
                seen.add(m)
                stack.append(m)
    return seen


def _node_order(n: Node) -> tuple[int, Node]:
    """Vertex indices, then START and GOAL: a set's order of str keys changes with
    PYTHONHASHSEED, and the graph's node ids (and its drawing) must not."""
    return (1, n) if isinstance(n, str) else (0, n)


def _contract(adj: dict[Node, set[Node]], pos: dict[Node, np.ndarray], fs: FreeSpace,
              spacing_m: float) -> nx.MultiGraph:
    junction = {n for n, nb in adj.items() if len(nb) != 2 or n in (START, GOAL)}
    out = nx.MultiGraph()
    ids: dict[Node, Node] = {}

    def nid(n: Node) -> Node:
        if n not in ids:
            ids[n] = n if n in (START, GOAL) else len(ids)
            out.add_node(ids[n], xy=np.asarray(pos[n], dtype=float))
        return ids[n]

    seen: set[tuple[Node, Node]] = set()
    chains: list[list[Node]] = []
    for j in sorted(junction, key=_node_order):
        nid(j)
        for first in sorted(adj[j], key=_node_order):
            if (j, first) in seen:
                continue
            chain = [j, first]
            prev, cur = j, first
            while cur not in junction:
                nxt = next(m for m in adj[cur] if m != prev)
                prev, cur = cur, nxt
                chain.append(cur)
            seen.add((chain[0], chain[1]))
            seen.add((chain[-1], chain[-2]))
            if chain[0] != chain[-1]:  # a loop back to the same junction is never on a best route
                chains.append(chain)
    lines = _simplify_all([np.array([pos[n] for n in c]) for c in chains], fs, spacing_m)
    for chain, xy in zip(chains, lines, strict=True):
        u, v = nid(chain[0]), nid(chain[-1])
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        out.add_edge(u, v, xy=xy, tail=u, length=length)
    return out


def _simplify_all(lines: list[np.ndarray], fs: FreeSpace, tolerance: float) -> list[np.ndarray]:
    """Douglas-Peucker every polyline as far as it stays collision-free.

    All lines are simplified and checked together (one vectorised collision test per
    tolerance); the ones that would cut into a buffer retry at half the tolerance, down to
    1/16 of it, and keep their full Voronoi geometry after that.
    """
    out = list(lines)
    pending = [i for i, xy in enumerate(lines) if len(xy) > 2]
    tol = tolerance
    while pending and tol > 0.05 * tolerance:
        flat = np.concatenate([lines[i] for i in pending])
        index = np.repeat(np.arange(len(pending)), [len(lines[i]) for i in pending])
        geoms = shapely.simplify(shapely.linestrings(flat, indices=index), tol, preserve_topology=False)
        coords, owner = shapely.get_coordinates(geoms, return_index=True)
        same = owner[1:] == owner[:-1]
        ok_seg = fs.segments_ok(coords[:-1][same], coords[1:][same])
        bad = np.zeros(len(pending), dtype=bool)
        bad[owner[:-1][same][~ok_seg]] = True
        starts = np.searchsorted(owner, np.arange(len(pending)))
        ends = np.searchsorted(owner, np.arange(len(pending)), side="right")
        still = []
        for k, i in enumerate(pending):
            if bad[k] or ends[k] - starts[k] < 2:
                still.append(i)
            else:
                out[i] = coords[starts[k]:ends[k]]
        pending = still
        tol /= 2
    return out
