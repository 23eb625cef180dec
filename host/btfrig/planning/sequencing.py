"""Order the captures so the rig spends as little time as possible moving.

This is an asymmetric travelling-salesman path: the cities are the capture poses, the
start is the rig's start pose, the cost of an edge is `MoveModel.move_time` (backlash
makes it asymmetric: a move ending downwards pays an overshoot and a return). The end
is free: the path is a cycle through the start whose closing edge costs nothing.

Method (construction plus local search, sized for the 6561 poses of the full Bonn
set; no N×N matrix is ever built):

1. candidate neighbours of every pose from a k-d tree in "time at full speed"
   coordinates (joint degrees / max speed; the turntable periodic), Chebyshev
   metric, since the slowest axis sets a move's time; their exact costs, vectorised;
2. nearest-neighbour construction from the start pose over those candidates (a
   vectorised scan of what is left when every candidate is taken);
3. local search with don't-look bits until nothing improves: 2-opt (reversing a
   stretch, priced exactly in the asymmetric case through prefix sums of forward and
   backward edge costs) and Or-opt (moving a run of 1 to 3 captures next to a
   neighbour, in either orientation), first improvement.

`order_poses` can price joints with a continuous range by their shortest turn
(`continuous`); the planner does not (see `btfrig.planning.planner.sequence`) and unwinds the
turntable along the chosen order afterwards (`unwind`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from btfrig.planning.motion_time import MoveModel

# Candidate neighbours per pose. Measured on `full` and azari22²: 5 to 12 give the
# same tours within 0.1 %; more only costs time.
NEIGHBOURS = 6
MAX_SEGMENT = 3
_EPS = 1e-9


def wrapped_delta(a: np.ndarray, b: np.ndarray, continuous: np.ndarray) -> np.ndarray:
    """b - a per joint; continuous joints take the shortest turn (in [-180, 180])."""
    d = np.asarray(b, float) - np.asarray(a, float)
    return np.where(continuous, d - 360.0 * np.round(d / 360.0), d)


class MoveCosts:
    """Move times between poses, node `depot` being the start (arriving there is free)."""

    def __init__(self, model: MoveModel, poses: np.ndarray, start: np.ndarray, continuous: np.ndarray):
        self.model = model
        self.poses = np.vstack([np.asarray(poses, float), np.asarray(start, float)[None, :]])
        self.depot = len(self.poses) - 1
        self.continuous = np.asarray(continuous, bool)
        self._rows = [tuple(p) for p in self.poses.tolist()]
        self._wrap = self.continuous.tolist()
        self._cache: dict[int, float] = {}
        self._n = len(self.poses)

    def many(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Vectorised cost of moves a[k] -> b[k]."""
        a, b = np.asarray(a), np.asarray(b)
        t = self.model.move_time(wrapped_delta(self.poses[a], self.poses[b], self.continuous))
        return np.where(b == self.depot, 0.0, t)

    def prefill(self, neigh: np.ndarray) -> None:
        """Price in one vectorised go every move the local search is likely to ask for.

        Its moves join a pose to a neighbour or to a neighbour's neighbour (the tour
        runs mostly between neighbours), so those pairs, both ways, cover nearly all
        of its questions; the rest are priced one by one.
        """
        n = len(neigh)
        two_hop = neigh[neigh].reshape(n, -1)  # neighbours of neighbours
        near = np.concatenate([neigh, two_hop], axis=1)
        a = np.repeat(np.arange(n), near.shape[1])
        b = near.ravel()
        keep = a != b
        a, b = np.concatenate([a[keep], b[keep]]), np.concatenate([b[keep], a[keep]])
        keys = a * self._n + b
        keys, first = np.unique(keys, return_index=True)
        self._cache.update(zip(keys.tolist(), self.many(a[first], b[first]).tolist()))

    def one(self, a: int, b: int) -> float:
        """Cost of one move, memoised."""
        key = a * self._n + b
        try:
            return self._cache[key]
        except KeyError:
            if b == self.depot:
                c = 0.0
            else:
                delta = [y - x - 360.0 * round((y - x) / 360.0) if w else y - x for x, y, w in zip(self._rows[a], self._rows[b], self._wrap)]
                c = self.model.move_time_one(delta)
            self._cache[key] = c
            return c


def candidate_neighbours(costs: MoveCosts, k: int) -> tuple[np.ndarray, np.ndarray]:
    """For each non-depot pose, up to k nearby poses (by move time) and those times."""
    poses = costs.poses[:-1]
    n = len(poses)
    k = min(k, n - 1)
    if k <= 0:
        return np.empty((n, 0), np.int64), np.empty((n, 0))
    speed = costs.model.speed
    x = poses / speed
    x = x - x.min(axis=0)
    span = x.max(axis=0)
    box = np.where(costs.continuous, 360.0 / speed, 2.0 * span + 1.0)
    x = np.where(costs.continuous, np.mod(x, box), x)
    tree = cKDTree(x, boxsize=box)
    # A few more than k by the proxy, then keep the k cheapest by the true cost.
    m = min(n, 2 * k + 1)
    _, idx = tree.query(x, k=m, p=np.inf)
    idx = np.asarray(idx, np.int64).reshape(n, m)
    src = np.repeat(np.arange(n), m).reshape(n, m)
    true = costs.many(src.ravel(), idx.ravel()).reshape(n, m)
    true[idx == src] = np.inf
    order = np.argsort(true, axis=1)[:, :k]
    return np.take_along_axis(idx, order, axis=1), np.take_along_axis(true, order, axis=1)


def nearest_neighbour(costs: MoveCosts, neigh: np.ndarray, neigh_cost: np.ndarray) -> np.ndarray:
    """Greedy path from the start pose: always go to the cheapest unvisited pose next."""
    n = costs.depot
    visited = np.zeros(n, bool)
    order = np.empty(n, np.int64)
    neigh_l, neigh_c = neigh.tolist(), neigh_cost.tolist()
    cur = costs.depot
    left = None
    for k in range(n):
        nxt = -1
        if cur != costs.depot:
            best = math.inf
            for cand, c in zip(neigh_l[cur], neigh_c[cur]):
                if not visited[cand] and c < best:
                    best, nxt = c, cand
        if nxt < 0:
            if left is None or visited[left].any():
                left = np.flatnonzero(~visited)
            row = costs.many(np.full(len(left), cur), left)
            nxt = int(left[int(np.argmin(row))])
        visited[nxt] = True
        order[k] = nxt
        cur = nxt
    return order


class _Tour:
    """The cycle as an array with the depot at position 0 and again at the end.

    `ef[m]` / `eb[m]` are the costs of edge m forwards (t[m] -> t[m+1]) and backwards;
    `fwd` / `bwd` their prefix sums, so a stretch's cost either way is O(1).
    """

    def __init__(self, costs: MoveCosts, order: np.ndarray):
        self.costs = costs
        d = costs.depot
        self.t = np.concatenate([[d], order, [d]]).astype(np.int64)
        self.pos = np.empty(len(self.t) - 1, np.int64)
        self.refresh()

    def refresh(self) -> None:
        t = self.t
        self.pos[t[:-1]] = np.arange(len(t) - 1)
        self.ef = self.costs.many(t[:-1], t[1:])
        self.eb = self.costs.many(t[1:], t[:-1])
        self._sums()

    def _sums(self) -> None:
        self.fwd = np.concatenate([[0.0], np.cumsum(self.ef)]).tolist()
        self.bwd = np.concatenate([[0.0], np.cumsum(self.eb)]).tolist()

    def reverse(self, i: int, j: int) -> None:
        """Reverse t[i+1..j]: edges i and j are replaced, the stretch's edges flip."""
        t, one = self.t, self.costs.one
        t[i + 1 : j + 1] = t[i + 1 : j + 1][::-1].copy()
        ef_mid = self.ef[i + 1 : j][::-1].copy()
        self.ef[i + 1 : j] = self.eb[i + 1 : j][::-1]
        self.eb[i + 1 : j] = ef_mid
        for m in (i, j):
            a, b = int(t[m]), int(t[m + 1])
            self.ef[m], self.eb[m] = one(a, b), one(b, a)
        self.pos[t[i + 1 : j + 1]] = np.arange(i + 1, j + 1)
        self._sums()

    def move(self, first: int, lastp: int, j: int, rev: bool) -> None:
        """Move the run t[first..lastp] into the gap after position j (outside it)."""
        t, ef, eb, one = self.t, self.ef, self.eb, self.costs.one
        seg = t[first : lastp + 1]
        seg_f, seg_b = ef[first:lastp], eb[first:lastp]
        if rev:
            seg, seg_f, seg_b = seg[::-1], seg_b[::-1], seg_f[::-1]
        s0, s1 = int(seg[0]), int(seg[-1])
        p, q, x, y = int(t[first - 1]), int(t[lastp + 1]), int(t[j]), int(t[j + 1])
        join = ([one(p, q)], [one(q, p)])
        into = ([one(x, s0)], [one(s0, x)])
        out = ([one(s1, y)], [one(y, s1)])
        if j < first:
            parts_t = (t[: j + 1], seg, t[j + 1 : first], t[lastp + 1 :])
            parts = [
                (ef[:j], into[0], seg_f, out[0], ef[j + 1 : first - 1], join[0], ef[lastp + 1 :]),
                (eb[:j], into[1], seg_b, out[1], eb[j + 1 : first - 1], join[1], eb[lastp + 1 :]),
            ]
            lo, hi = j + 1, lastp + 1
        else:
            parts_t = (t[:first], t[lastp + 1 : j + 1], seg, t[j + 1 :])
            parts = [
                (ef[: first - 1], join[0], ef[lastp + 1 : j], into[0], seg_f, out[0], ef[j + 1 :]),
                (eb[: first - 1], join[1], eb[lastp + 1 : j], into[1], seg_b, out[1], eb[j + 1 :]),
            ]
            lo, hi = first, j + 1
        self.t = np.concatenate(parts_t)
        self.ef = np.concatenate(parts[0])
        self.eb = np.concatenate(parts[1])
        self.pos[self.t[lo:hi]] = np.arange(lo, hi)
        self._sums()

    def cost(self) -> float:
        return self.fwd[-1]


def _local_search(costs: MoveCosts, tour: _Tour, neigh: np.ndarray, max_moves: int) -> int:
    """2-opt and Or-opt over neighbour lists until no move improves; returns moves made."""
    one = costs.one
    neigh_l = neigh.tolist()
    moves = 0
    queue = list(range(costs.depot))
    queued = set(queue)

    def wake(*nodes: int) -> None:
        for x in nodes:
            if x != costs.depot and x not in queued:
                queue.append(x)
                queued.add(x)

    while queue and moves < max_moves:
        a = queue.pop()
        queued.discard(a)
        t, pos, fwd, bwd = tour.t, tour.pos, tour.fwd, tour.bwd
        last = len(t) - 1  # the depot's second copy
        i = int(pos[a])
        done = False
        # 2-opt, a = t[i] and c = t[j] become adjacent.
        for c in neigh_l[a]:
            j = int(pos[c])
            if j > i + 1:  # new edges a->c, t[i+1]->t[j+1]; t[i+1..j] reversed
                b, d = int(t[i + 1]), int(t[j + 1])
                old = tour.ef[i] + tour.ef[j] + (fwd[j] - fwd[i + 1])
                new = one(a, c) + one(b, d) + (bwd[j] - bwd[i + 1])
                if new < old - _EPS:
                    tour.reverse(i, j)
                    wake(a, b, c, d)
                    done = True
                    break
            elif j < i - 1:  # new edges c->a, t[j+1]->t[i+1]; t[j+1..i] reversed
                b, d = int(t[j + 1]), int(t[i + 1])
                old = tour.ef[j] + tour.ef[i] + (fwd[i] - fwd[j + 1])
                new = one(c, a) + one(b, d) + (bwd[i] - bwd[j + 1])
                if new < old - _EPS:
                    tour.reverse(j, i)
                    wake(a, b, c, d)
                    done = True
                    break
        if done:
            moves += 1
            continue
        # Or-opt: move the run t[first..lastp] that starts or ends at a next to a
        # neighbour c, so that a and c become adjacent (the only placements the
        # neighbour list argues for).
        for length in range(1, MAX_SEGMENT + 1):
            for first in ((i,) if length == 1 else (i, i - length + 1)):
                lastp = first + length - 1
                if first < 1 or lastp > last - 1:
                    continue
                s0, s1 = int(t[first]), int(t[lastp])
                p, q = int(t[first - 1]), int(t[lastp + 1])
                flip = (bwd[lastp] - bwd[first]) - (fwd[lastp] - fwd[first])
                removed = tour.ef[first - 1] + tour.ef[lastp] - one(p, q)
                # (offset of the gap from c, reversed?): a first -> c before a (forward) or
                # after a (reversed); a last -> the mirror.
                if length == 1:
                    placements = ((0, False), (-1, False))
                elif a == s0:
                    placements = ((0, False), (-1, True))
                else:
                    placements = ((-1, False), (0, True))
                best = None
                for c in neigh_l[a]:
                    pc = int(pos[c])
                    for offset, rev in placements:
                        j = pc + offset
                        if first - 1 <= j <= lastp or j < 0 or j >= last:
                            continue
                        x, y = int(t[j]), int(t[j + 1])
                        if rev:
                            add = one(x, s1) + one(s0, y) + flip - tour.ef[j]
                        else:
                            add = one(x, s0) + one(s1, y) - tour.ef[j]
                        if add < removed - _EPS and (best is None or add - removed < best[0]):
                            best = (add - removed, j, rev)
                if best is not None:
                    _, j, rev = best
                    x, y = int(t[j]), int(t[j + 1])
                    tour.move(first, lastp, j, rev)
                    wake(p, q, s0, s1, x, y)
                    done = True
                    break
            if done:
                break
        if done:
            moves += 1
    return moves


@dataclass
class Ordering:
    order: np.ndarray  # capture indices in shooting order
    cost_s: float  # motion time (s) of that order under the cost model
    construction_cost_s: float  # after nearest neighbour, before local search
    moves: int  # improving local-search moves made


def order_poses(
    model: MoveModel,
    poses: np.ndarray,
    start: np.ndarray,
    continuous: np.ndarray,
    *,
    neighbours: int = NEIGHBOURS,
) -> Ordering:
    """Order capture poses (N, 4 degrees) for least motion time from `start` (4,)."""
    poses = np.asarray(poses, float)
    n = len(poses)
    if n == 0:
        return Ordering(np.empty(0, np.int64), 0.0, 0.0, 0)
    costs = MoveCosts(model, poses, start, continuous)
    neigh, neigh_cost = candidate_neighbours(costs, neighbours)
    order = nearest_neighbour(costs, neigh, neigh_cost)
    costs.prefill(neigh)
    tour = _Tour(costs, order)
    built = tour.cost()
    moves = _local_search(costs, tour, neigh, max_moves=50 * n) if n > 2 else 0
    tour.refresh()
    return Ordering(tour.t[1:-1].copy(), tour.cost(), built, moves)


def path_time(model: MoveModel, poses: np.ndarray, start: np.ndarray, continuous: np.ndarray, order: np.ndarray) -> float:
    """Motion time of visiting poses[order] from `start`, under the same cost model."""
    costs = MoveCosts(model, poses, start, continuous)
    seq = np.concatenate([[costs.depot], np.asarray(order, np.int64)])
    return float(np.sum(costs.many(seq[:-1], seq[1:])))


def unwind(
    model: MoveModel,
    poses: np.ndarray,
    start: np.ndarray,
    continuous: np.ndarray,
    travel: np.ndarray,
) -> np.ndarray:
    """Absolute angles for the continuous joints along a fixed order, least motion time.

    Each continuous joint (the turntable) may take any angle ≡ its pose (mod 360)
    inside its travel ((4, 2) array of min, max). Always taking the nearest
    equivalent can wind the cable to its end and then force a long way round; a
    dynamic programme over the few equivalents of every pose picks the cheapest
    sequence instead.
    """
    poses = np.array(poses, float)
    cols = np.flatnonzero(continuous)
    if len(poses) == 0 or len(cols) == 0:
        return poses
    turns = np.arange(-2, 3)
    # options[k, s, :] is the pose of capture k in state s (every combination of turns).
    grids = np.stack(np.meshgrid(*[turns] * len(cols), indexing="ij"), axis=-1).reshape(-1, len(cols))
    options = np.repeat(poses[:, None, :], len(grids), axis=1)
    options[:, :, cols] += 360.0 * grids[None, :, :]
    lo, hi = travel[cols, 0], travel[cols, 1]
    inside = np.all((options[:, :, cols] >= lo - 1e-9) & (options[:, :, cols] <= hi + 1e-9), axis=2)
    first = model.move_time(options[0] - np.asarray(start, float))
    best = np.where(inside[0], first, np.inf)
    back = np.zeros((len(poses), len(grids)), np.int64)
    for k in range(1, len(poses)):
        step = model.move_time(options[k][None, :, :] - options[k - 1][:, None, :])  # (from, to)
        total = best[:, None] + step
        back[k] = np.argmin(total, axis=0)
        best = np.where(inside[k], total[back[k], np.arange(len(grids))], np.inf)
    state = int(np.argmin(best))
    out = np.empty_like(poses)
    for k in range(len(poses) - 1, -1, -1):
        out[k] = options[k, state]
        state = int(back[k, state])
    return out
