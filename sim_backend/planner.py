"""Global planner: cost-weighted Dijkstra on the costmap grid, then path smoothing.

The search runs on an 8-connected graph of the non-lethal cells inside the bounding box
of the static map's non-lethal cells (the dynamic layer only ever adds lethal cells, so
nothing outside that box is ever traversable). The graph is built with numpy and solved
with ``scipy.sparse.csgraph.dijkstra`` (C), which is far faster than a Python heap A*
over the 147k cells of the vg12 map.

On a large map (a 50 m x 30 m floor at 0.03 m has 1.7 million cells) a graph of every
cell costs seconds and hundreds of MB per plan, so the search first runs in a window:
the box around start and goal grown by ``window_margin`` (at least, and a quarter of
their distance). The window's best path is taken when it keeps clear of the window's
edge (a path that had to run along the edge may have been cut off); else the window
grows three times over until it is the whole search box. On vg12 the first window
already covers the room. A window of more than ``coarse_above`` cells is searched coarse
to fine: first on cells ``coarse_factor`` times larger (passable where any of its cells
is, at their mean cost), then on the fine grid inside ``coarse_band`` metres of that
path; only when the band holds no path does the fine search take the whole window.

Edge cost: ``length * (1 + cost_weight * mean_cost / 253)``, so a step next to a wall
(cost 253) costs ``1 + cost_weight`` times a step in open space, which keeps paths in
the middle of passages. Diagonal steps are not allowed to cut between two cells that
are lethal or unknown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from sim_backend.costmap import INSCRIBED, LETHAL, Costmap

# The four "forward" neighbour offsets (drow, dcol); each edge is added both ways.
_OFFSETS = ((0, 1), (1, 0), (1, 1), (1, -1))


@dataclass(frozen=True)
class PlannerParams:
    """Planner tuning.

    ``cost_weight``: extra cost per metre of a step through a cost-253 cell, relative to
    a free one. ``start_escape``: when the start cell is lethal (robot pressed against an
    obstacle), the search starts from the nearest non-lethal cell within this distance.
    ``smooth_iterations``, ``w_data``, ``w_smooth``: gradient smoothing of the grid path
    (see :func:`smooth_path`). ``spacing``: distance between output points (m).
    """

    cost_weight: float = 3.0
    start_escape: float = 0.4
    smooth_iterations: int = 80
    w_data: float = 0.1
    w_smooth: float = 0.3
    spacing: float = 0.05
    window_margin: float = 2.0
    coarse_above: int = 150_000
    coarse_factor: int = 4
    coarse_band: float = 1.0


def check_goal(
    costmap: Costmap,
    goal_xy: tuple[float, float],
    yaw: float | None = None,
    dynamic: bool = False,
) -> str | None:
    """``"invalid_goal"`` when the robot cannot stand at the goal, else None.

    Invalid: off the map, in an obstacle or unknown cell, closer to an obstacle than the
    inscribed radius, or where the footprint collides at ``yaw`` (or, without a yaw, at
    every one of 16 headings). Only the static map is considered unless ``dynamic``:
    a transient obstacle on a goal is a blockage, not a bad goal. The refusal is a
    :class:`~eva_backend.driver.Rejection`: it equals ``"invalid_goal"`` and its
    ``message`` says which of these it was (the send_goal reply carries it).
    """
    x, y = float(goal_xy[0]), float(goal_xy[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        return _invalid("the goal is not a finite point")
    ix, iy = costmap.world_to_cell(x, y)
    if not costmap.in_bounds(ix, iy):
        x0, y0 = costmap.origin
        h, w = costmap.shape
        x1, y1 = x0 + w * costmap.resolution, y0 + h * costmap.resolution
        return _invalid(
            f"({x:g}, {y:g}) is off the map (it covers x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f})"
        )
    cost = costmap.cost if dynamic else costmap.static_cost
    if cost[iy, ix] >= LETHAL:
        return _invalid(_lethal_why(costmap, ix, iy, x, y, dynamic))
    yaws = np.array([yaw]) if yaw is not None else np.linspace(0.0, math.pi, 16, endpoint=False)
    poses = np.column_stack([np.full(yaws.size, x), np.full(yaws.size, y), yaws])
    hits = [costmap.footprint_collides(p, dynamic=dynamic) for p in poses]
    if not all(hits):
        return None
    heading = "at that heading" if yaw is not None else "at every heading"
    return _invalid(f"({x:g}, {y:g}): the robot's footprint hits an obstacle {heading}")


def _invalid(message: str) -> str:
    from eva_backend.driver import Rejection

    return Rejection("invalid_goal", message)


def _lethal_why(costmap: Costmap, ix: int, iy: int, x: float, y: float, dynamic: bool) -> str:
    """Why a lethal cell is lethal: unknown space, a wall, or too close to one."""
    where = f"({x:g}, {y:g})"
    if costmap.unknown[iy, ix]:
        return f"{where} is in unknown space (a cell the map does not know)"
    if costmap.static_obstacle[iy, ix] or (dynamic and costmap.dynamic[iy, ix]):
        return f"{where} is in a wall (an occupied cell of the map)"
    return f"{where} is too close to a wall for the robot to stand there"


def plan(
    costmap: Costmap,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    params: PlannerParams | None = None,
    dynamic: bool = True,
) -> np.ndarray | None:
    """Smoothed ``(N, 2)`` path from start to goal in map coordinates, or None.

    None when the goal cell is lethal or off the map, or no non-lethal route connects
    them. ``dynamic=False`` plans on the static layer alone (to tell a transient blockage
    from a goal that can never be reached). The path starts at ``start_xy`` and ends at
    ``goal_xy`` exactly.
    """
    params = params or PlannerParams()
    cost = costmap.cost if dynamic else costmap.static_cost
    full_rows, full_cols = costmap.search_box
    margin = max(params.window_margin, 0.25 * math.dist(start_xy, goal_xy))
    for rows, cols in _windows(costmap, start_xy, goal_xy, full_rows, full_cols, margin):
        found = None
        if (rows.stop - rows.start) * (cols.stop - cols.start) > params.coarse_above:
            band = _coarse_band(costmap, cost, rows, cols, start_xy, goal_xy, params)
            if band is not None:
                found = _search(costmap, cost, *band[:2], start_xy, goal_xy, params, band[2])
        if found is None:
            found = _search(costmap, cost, rows, cols, start_xy, goal_xy, params)
        whole = (rows, cols) == (full_rows, full_cols)
        if found is None and whole:
            return None
        if found is not None and (whole or not _touches_edge(found, rows, cols, costmap)):
            break
    if found is None:  # no window at all (the whole search box always decides)
        return None
    cells = found  # (row, col) in map cells
    xs, ys = costmap.map.cell_to_world(cells[:, 1], cells[:, 0])
    pts = np.column_stack([xs, ys])
    ends = np.asarray([start_xy, goal_xy], dtype=float)
    pts = np.vstack([ends[:1], pts[1:-1], ends[1:]])
    return resample(smooth_path(pts, cost, costmap, params), params.spacing)


def _windows(
    costmap: Costmap,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    rows: slice,
    cols: slice,
    margin: float,
) -> list[tuple[slice, slice]]:
    """Search windows, smallest first, ending with the whole box ``(rows, cols)``."""
    out: list[tuple[slice, slice]] = []
    if all(math.isfinite(v) for v in (*start_xy, *goal_xy)):
        (x0, x1), (y0, y1) = sorted((start_xy[0], goal_xy[0])), sorted((start_xy[1], goal_xy[1]))
        while True:
            (c0, r0), (c1, r1) = (
                costmap.world_to_cell(x0 - margin, y0 - margin),
                costmap.world_to_cell(x1 + margin, y1 + margin),
            )
            window = (
                slice(max(r0, rows.start), min(r1 + 1, rows.stop)),
                slice(max(c0, cols.start), min(c1 + 1, cols.stop)),
            )
            if window == (rows, cols):
                break
            out.append(window)
            margin *= 3.0
    out.append((rows, cols))
    return out


def _touches_edge(cells: np.ndarray, rows: slice, cols: slice, costmap: Costmap) -> bool:
    """Whether a path (map cells) runs within two cells of a window edge that is not
    the search box's own edge (beyond which nothing is passable anyway)."""
    box_rows, box_cols = costmap.search_box
    r, c = cells[:, 0], cells[:, 1]
    return bool(
        (rows.start > box_rows.start and r.min() - rows.start < 2)
        or (rows.stop < box_rows.stop and rows.stop - 1 - r.max() < 2)
        or (cols.start > box_cols.start and c.min() - cols.start < 2)
        or (cols.stop < box_cols.stop and cols.stop - 1 - c.max() < 2)
    )


def _coarse_band(
    costmap: Costmap,
    cost: np.ndarray,
    rows: slice,
    cols: slice,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    params: PlannerParams,
) -> tuple[slice, slice, np.ndarray] | None:
    """``(rows, cols, allowed)``: the fine cells within ``coarse_band`` of the coarse
    path (``allowed`` over that window), or None when the coarse search finds none."""
    k = params.coarse_factor
    sub = cost[rows, cols]
    h, w = sub.shape
    hc, wc = -(-h // k), -(-w // k)
    padded = np.full((hc * k, wc * k), LETHAL, dtype=np.float64)
    padded[:h, :w] = np.minimum(sub, LETHAL)
    blocks = padded.reshape(hc, k, wc, k)
    open_cells = blocks < LETHAL
    passable = np.asarray(open_cells.any(axis=(1, 3)))
    coarse_cost = np.where(open_cells, blocks, 0).sum(axis=(1, 3)) / np.maximum(
        open_cells.sum(axis=(1, 3)), 1
    )
    start = _local_cell(costmap, start_xy, rows, cols)
    goal = _local_cell(costmap, goal_xy, rows, cols)
    if start is None or goal is None:
        return None
    start, goal = (start[0] // k, start[1] // k), (goal[0] // k, goal[1] // k)
    if not passable[start] or not passable[goal]:
        return None
    cells = _dijkstra_cells(
        coarse_cost, passable, start, goal, params.cost_weight, costmap.resolution * k
    )
    if cells is None:
        return None
    band = np.zeros((hc, wc), dtype=np.uint8)
    band[cells[:, 0], cells[:, 1]] = 1
    radius = max(1, int(math.ceil(params.coarse_band / (costmap.resolution * k))))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    band = cv2.dilate(band, disc) > 0
    fine = np.repeat(np.repeat(band, k, axis=0), k, axis=1)[:h, :w]
    rr, cc = np.nonzero(fine)
    r0, r1, c0, c1 = rr.min(), rr.max() + 1, cc.min(), cc.max() + 1
    window = (slice(rows.start + r0, rows.start + r1), slice(cols.start + c0, cols.start + c1))
    return window[0], window[1], fine[r0:r1, c0:c1]


def _search(
    costmap: Costmap,
    cost: np.ndarray,
    rows: slice,
    cols: slice,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    params: PlannerParams,
    allowed: np.ndarray | None = None,
) -> np.ndarray | None:
    """Cheapest cell path (map ``(row, col)``) inside the window (and its ``allowed``
    cells), or None."""
    sub = cost[rows, cols]
    passable = sub < LETHAL
    if allowed is not None:
        passable &= allowed
    start = _local_cell(costmap, start_xy, rows, cols)
    goal = _local_cell(costmap, goal_xy, rows, cols)
    if goal is None or not passable[goal] or start is None:
        return None
    if not passable[start]:
        start = _escape_cell(passable, start, params.start_escape / costmap.resolution)
        if start is None:
            return None
    cells = _dijkstra_cells(sub, passable, start, goal, params.cost_weight, costmap.resolution)
    if cells is None:
        return None
    return cells + np.array([rows.start, cols.start])


def smooth_path(
    points: np.ndarray, cost: np.ndarray, costmap: Costmap, params: PlannerParams
) -> np.ndarray:
    """Gradient smoothing with fixed end points, that never moves a point into danger.

    Each iteration pulls points toward their neighbours' midpoint (``w_smooth``) and back
    toward the grid path (``w_data``). A point whose smoothed cell would be lethal, or
    costlier than both INSCRIBED - 50 and its original cell, keeps its original place.
    """
    if len(points) < 3:
        return points
    orig = points.copy()
    p = points.copy()
    for _ in range(params.smooth_iterations):
        p[1:-1] += params.w_data * (orig[1:-1] - p[1:-1]) + params.w_smooth * (
            p[:-2] + p[2:] - 2.0 * p[1:-1]
        )
    ix, iy = costmap.map.world_to_cell(p[:, 0], p[:, 1])
    jx, jy = costmap.map.world_to_cell(orig[:, 0], orig[:, 1])
    new_cost = cost[iy, ix].astype(int)
    old_cost = cost[jy, jx].astype(int)
    bad = (new_cost >= LETHAL) | ((new_cost > INSCRIBED - 50) & (new_cost > old_cost))
    p[bad] = orig[bad]
    return p


def resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points at (about) equal arc-length ``spacing`` along the polyline, ends kept."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 1e-9:
        return points[[0, -1]].copy()
    n = max(2, int(math.ceil(arc[-1] / spacing)) + 1)
    s = np.linspace(0.0, arc[-1], n)
    return np.column_stack([np.interp(s, arc, points[:, 0]), np.interp(s, arc, points[:, 1])])


def path_cost(costmap: Costmap, path: np.ndarray, cost_weight: float = 3.0) -> float:
    """The planner's cost of a polyline (edge-cost formula of the module docstring).

    Each segment is charged at the cost of its start point's cell; +inf when any point
    is lethal or off the map. Used to decide whether a new plan is worth switching to.
    """
    if len(path) < 2:
        return 0.0
    ix, iy = costmap.map.world_to_cell(path[:, 0], path[:, 1])
    if not costmap.map.in_bounds(ix, iy).all():
        return math.inf
    cost = costmap.cost[iy, ix].astype(np.float64)
    if (cost >= LETHAL).any():
        return math.inf
    seg = np.hypot(*np.diff(path, axis=0).T)
    return float((seg * (1.0 + cost_weight * cost[:-1] / INSCRIBED)).sum())


def path_length(path: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0


# -- internals ---------------------------------------------------------------------------
def _local_cell(
    costmap: Costmap, xy: tuple[float, float], rows: slice, cols: slice
) -> tuple[int, int] | None:
    if not (math.isfinite(xy[0]) and math.isfinite(xy[1])):
        return None
    ix, iy = costmap.world_to_cell(xy[0], xy[1])
    r, c = iy - rows.start, ix - cols.start
    if 0 <= r < rows.stop - rows.start and 0 <= c < cols.stop - cols.start:
        return (r, c)
    return None


def _escape_cell(
    passable: np.ndarray, cell: tuple[int, int], radius_cells: float
) -> tuple[int, int] | None:
    """Nearest passable cell within ``radius_cells`` of ``cell``, or None."""
    rr, cc = np.nonzero(passable)
    if rr.size == 0:
        return None
    d2 = (rr - cell[0]) ** 2 + (cc - cell[1]) ** 2
    k = int(np.argmin(d2))
    return (int(rr[k]), int(cc[k])) if d2[k] <= radius_cells**2 else None


def _dijkstra_cells(
    cost: np.ndarray,
    passable: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    cost_weight: float,
    resolution: float,
) -> np.ndarray | None:
    """Cheapest 8-connected cell sequence ``(K, 2)`` of (row, col), or None."""
    ids = np.full(passable.shape, -1, dtype=np.int64)
    ids[passable] = np.arange(int(passable.sum()))
    c = cost.astype(np.float64) / INSCRIBED
    src, dst, weight = [], [], []
    h, w = passable.shape
    for dr, dc in _OFFSETS:
        a = (slice(0, h - dr), slice(max(-dc, 0), w - max(dc, 0)))
        b = (slice(dr, h), slice(max(dc, 0), w - max(-dc, 0)))
        ok = passable[a] & passable[b]
        if dr and dc:  # no corner cutting between two blocked orthogonal neighbours
            ok &= passable[(a[0], b[1])] | passable[(b[0], a[1])]
        length = resolution * (math.sqrt(2.0) if dr and dc else 1.0)
        wgt = length * (1.0 + cost_weight * 0.5 * (c[a][ok] + c[b][ok]))
        ia, ib = ids[a][ok], ids[b][ok]
        src += [ia, ib]
        dst += [ib, ia]
        weight += [wgt, wgt]
    n = int(ids.max()) + 1
    # scipy.sparse costs ~0.17 s to import: loaded on the first plan, not at start-up
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    graph = csr_matrix((np.concatenate(weight), (np.concatenate(src), np.concatenate(dst))), (n, n))
    s, g = int(ids[start]), int(ids[goal])
    _, pred = dijkstra(graph, directed=True, indices=s, return_predecessors=True)
    if s != g and pred[g] < 0:
        return None
    chain = [g]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    flat = np.flatnonzero(passable)[np.array(chain[::-1])]
    return np.column_stack(np.unravel_index(flat, passable.shape))
