"""[ours] The trial map: where the walls are, for the boundary follower and the map guard.

The boundary follower (boundary.py) keeps no map: round a wall island, or through a door it came in
by, its hand rule can lead it in circles, and its leave rule measures progress against one hit point.
The textbook remedy with a guarantee is *planning with the free-space assumption* (Stentz's D*;
Koenig and Likhachev, "Fast replanning for navigation in unknown terrain", 2005): treat every place
not yet seen blocked as free, take the shortest way to the goal, and replan when the sensors show the
way blocked. Every replan adds an obstacle that was not known, so in a finite world the robot reaches
the goal wherever a path exists (for exact sensing and position; here the positions are dead
reckoning, which can drift half a metre over a long trial: ``max_belief_error_m`` in the trial rows).

What goes into the map, all in the odometry frame (each trial's odometry starts in the same frame, so the
map is kept from trial to trial: ReflexConfig.map_across_trials, :meth:`TrialMap.weaken`):

* **infrared echoes** (ranges below ``ir_seen_m``): the precise near sensor. They block.
* **sonar echoes** (below ``sonar_seen_m``): they only cost (``sonar_weight``). The sonar places its
  echo on its beam's axis wherever in the 22.5 deg beam the reflector is, so a jamb seen obliquely
  puts a phantom across a doorway (echoes.py says the same); a cost lets the robot go and look.
* Each ray that passes a cell without an echo takes one of its hits back, and the body's own footprint
  clears the map, so a stray echo does not wall a door up for good.
* **bumps**: where the bumpers felt a step's collision (``StepReport.contact_deg``; straight ahead from a
  body that does not say): what the rangers cannot see (the door posts). Rays pass through those, so only
  the body takes a bump back.
* **the trodden way**: every cell the body's centre has crossed, this trial or an earlier one
  (ReflexConfig.map_trodden_way). The body fitted there, so only an infrared echo in the cell itself
  blocks it, not a margin or a bump nearby: a bump's place is as good as dead reckoning and the bumpers'
  18 deg, and one by a door post otherwise shuts a door the robot drove through in every trial before
  (docs/notes/2026-12-25-trodden-way.md, when bumps were put straight ahead of the body).
* A map that walls the robot in is forgotten (:func:`descend`): the robot got there, so dead reckoning
  drifted between the walls it holds.
* At a new trial every echo is weakened to one hit (:meth:`TrialMap.weaken`), so the first ray through
  takes back one that the last trial's drift misplaced.

:meth:`TrialMap.cost_to_go` is the length of the shortest way from a point to the goal that keeps the
body's centre ``radius_m + margin_m`` from every infrared echo (``radius_m + follow_margin_m`` on the
follower's way: a trapped robot squeezes; ``radius_m`` from a bump), with each cell's length weighed up
within ``soft_margin_m`` of one (the way through a door runs down its middle), on a 16-connected grid,
interpolated between cell centres. Two users: :func:`descend`, the boundary follower's step, and
:func:`guard`, the map guard, which replaces any step that leads away from the map's way by more than a
slack. The constants are ReflexConfig's ``map_*``
(docs/notes/2026-12-21-trial-map.md, docs/notes/2026-12-24-map-guard.md). Pure: numpy and scipy, no clock.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from services.learner.config import ReflexConfig
from services.learner.reflexes import ir_seen_m
from services.robot import NOMAD

#: each undirected edge once: the 8 neighbours and the knight moves (a 16-neighbour grid: a way at any angle
#: is at most 3% longer than the straight line, where 8 neighbours make it up to 8%)
_NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (2, -1), (1, -2))
_DEFAULT = ReflexConfig()


@dataclass(frozen=True)
class Weighing:
    """How a way on the map is weighed, beyond its length: up to 1 + ``soft_weight`` within ``soft_margin_m``
    beyond the clearance from the infrared echoes, ``sonar_weight`` more near a sonar echo, ``unseen_weight``
    more on a cell no ray has crossed. The clearance is the body's radius plus ``margin_m`` (None: the map's
    ``margin_m``)."""

    soft_weight: float
    soft_margin_m: float
    sonar_weight: float = 0.0
    unseen_weight: float = 0.0
    margin_m: float | None = None

    @classmethod
    def for_guard(cls, config: ReflexConfig) -> Weighing:
        """The map guard's (ReflexConfig.map_guard_*): no sonar weight, an unseen cell dearer."""
        return cls(config.map_guard_soft_weight, config.map_guard_soft_margin_m, 0.0, config.map_guard_unseen_weight)


@dataclass
class TrialMap:
    """The obstacle cells seen so far (module docstring). :meth:`see` every step, :meth:`bump` on a collision,
    :meth:`cost_to_go` when the follower asks for a way."""

    cell_m: float = _DEFAULT.map_cell_m
    ir_seen_m: float = ir_seen_m()
    sonar_seen_m: float = _DEFAULT.map_sonar_seen_m
    margin_m: float = _DEFAULT.map_margin_m
    soft_margin_m: float = _DEFAULT.map_soft_margin_m
    soft_weight: float = _DEFAULT.map_soft_weight
    sonar_weight: float = _DEFAULT.map_sonar_weight
    pad_m: float = _DEFAULT.map_pad_m
    follow_margin_m: float = _DEFAULT.map_follow_margin_m
    radius_m: float = NOMAD.radius_m
    ir: dict[tuple[int, int], int] = field(default_factory=dict)  # infrared hits minus passes, per cell
    sonar: dict[tuple[int, int], int] = field(default_factory=dict)  # the same for the sonar
    bumps: set[tuple[int, int]] = field(default_factory=set)
    seen_free: set[tuple[int, int]] = field(default_factory=set)  # cells a ray has passed or the body stood on
    #: cells the body's centre has crossed, this trial and the earlier ones (:attr:`trodden_way`)
    trodden: set[tuple[int, int]] = field(default_factory=set)
    trodden_way: bool = _DEFAULT.map_trodden_way
    _last_xy: tuple[float, float] | None = None  # the centre at the last :meth:`see` of this trial
    #: origin, goal cell, and the cost-to-go fields computed since the last change, by their weights
    _field: tuple[tuple[int, int], tuple[int, int], dict[Weighing, np.ndarray]] | None = None
    _changed: bool = True

    @classmethod
    def from_config(cls, config: ReflexConfig, ir_seen_m: float) -> TrialMap:
        return cls(cell_m=config.map_cell_m, ir_seen_m=ir_seen_m, sonar_seen_m=config.map_sonar_seen_m,
                   margin_m=config.map_margin_m, soft_margin_m=config.map_soft_margin_m,
                   soft_weight=config.map_soft_weight, sonar_weight=config.map_sonar_weight, pad_m=config.map_pad_m,
                   trodden_way=config.map_trodden_way, follow_margin_m=config.map_follow_margin_m)

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return math.floor(x / self.cell_m), math.floor(y / self.cell_m)

    def see(self, xy: tuple[float, float], bearing_deg: np.ndarray, ir_m: np.ndarray, sonar_m: np.ndarray) -> None:
        """One step's rangers: ``ir_m`` and ``sonar_m`` (m from the body's surface) along the absolute
        bearings ``bearing_deg`` (odometry frame), seen from the centre at ``xy``."""
        self._body(xy)
        if self.trodden_way:
            self._tread(xy)
        for bearing, ir, sonar in zip(np.radians(bearing_deg), np.asarray(ir_m, dtype=float),
                                      np.asarray(sonar_m, dtype=float), strict=True):
            c, s = math.cos(bearing), math.sin(bearing)
            self._ray(self.ir, xy, c, s, ir, self.ir_seen_m)
            self._ray(self.sonar, xy, c, s, sonar, self.sonar_seen_m)

    def _body(self, xy: tuple[float, float]) -> None:
        """The body stands at ``xy``: nothing is within its radius (less a cell for dead reckoning's drift).
        This takes back a bump placed on the wrong side of the body, and a phantom echo in a doorway."""
        r = self.radius_m - self.cell_m
        reach = math.ceil(r / self.cell_m)
        cx, cy = self.cell(*xy)
        for dx in range(-reach, reach + 1):
            for dy in range(-reach, reach + 1):
                cell = (cx + dx, cy + dy)
                if math.hypot(dx, dy) * self.cell_m <= r:
                    self._pass(cell)
                    held = self.ir.pop(cell, 0) > 0
                    held = self.sonar.pop(cell, 0) > 0 or held
                    if held or cell in self.bumps:
                        self.bumps.discard(cell)
                        self._changed = True

    def _tread(self, xy: tuple[float, float]) -> None:
        """The centre went from the last step's position to ``xy``: every cell on the segment is trodden. A
        jump longer than two steps is a position fix (a localiser's), not a move: only ``xy`` is trodden."""
        a = xy if self._last_xy is None else self._last_xy
        length = math.hypot(xy[0] - a[0], xy[1] - a[1])
        if length > 2.0 * NOMAD.step_m:
            a, length = xy, 0.0
        n = max(1, math.ceil(2.0 * length / self.cell_m))
        for t in np.linspace(0.0, 1.0, n + 1):
            cell = self.cell(a[0] + t * (xy[0] - a[0]), a[1] + t * (xy[1] - a[1]))
            if cell not in self.trodden:
                self.trodden.add(cell)
                self._changed = True
        self._last_xy = (float(xy[0]), float(xy[1]))

    def _ray(self, evidence: dict[tuple[int, int], int], xy, c: float, s: float, r: float, seen_m: float) -> None:
        """One ray: a hit where it ended (if nearer than ``seen_m``), one hit taken back from each cell it
        passed."""
        hit = r < seen_m
        reach = self.radius_m + (r if hit else seen_m)
        end = self.cell(xy[0] + reach * c, xy[1] + reach * s)
        for d in np.arange(self.radius_m, reach - self.cell_m, self.cell_m / 2.0):
            cell = self.cell(xy[0] + d * c, xy[1] + d * s)
            if cell == end:
                continue
            self._pass(cell)
            if evidence.get(cell, 0) > 0:
                evidence[cell] -= 1
                self._changed |= evidence[cell] == 0  # the way depends only on which cells hold a hit
        if hit:
            evidence[end] = evidence.get(end, 0) + 1
            self._changed |= evidence[end] == 1

    def _pass(self, cell: tuple[int, int]) -> None:
        if cell not in self.seen_free:
            self.seen_free.add(cell)
            self._changed = True

    def bump(self, xy: tuple[float, float], bearing_deg: float) -> None:
        """A collision with the body's centre at ``xy``: something touches the body along ``bearing_deg``
        (absolute: where the bumpers felt it, or the step's heading)."""
        h = math.radians(bearing_deg)
        reach = self.radius_m + self.cell_m / 2.0
        cell = self.cell(xy[0] + reach * math.cos(h), xy[1] + reach * math.sin(h))
        self._changed |= cell not in self.bumps
        self.bumps.add(cell)

    def weaken(self) -> None:
        """A new trial: every echo held is kept as one hit, so that the first ray through takes it back (an
        echo that dead reckoning put in the wrong place in an earlier trial does not stay)."""
        for evidence in (self.ir, self.sonar):
            for cell, n in evidence.items():
                evidence[cell] = min(n, 1)
        self._last_xy = None

    def forget(self) -> None:
        """Everything the map holds, gone (:func:`descend`, when the map walls the robot in)."""
        self.ir.clear()
        self.sonar.clear()
        self.bumps.clear()
        self.seen_free.clear()
        self.trodden.clear()
        self._last_xy = None
        self._changed = True

    def state(self) -> dict:
        """What the map holds, for a checkpoint (the learner's state, with ReflexConfig.map_across_trials)."""
        return {"ir": _cells(self.ir), "sonar": _cells(self.sonar),
                "bumps": np.asarray(sorted(self.bumps), dtype=np.int64).reshape(-1, 2),
                "seen_free": np.asarray(sorted(self.seen_free), dtype=np.int64).reshape(-1, 2),
                "trodden": np.asarray(sorted(self.trodden), dtype=np.int64).reshape(-1, 2)}

    def load_state(self, state: dict) -> None:
        self.ir = {(int(a), int(b)): int(n) for a, b, n in state["ir"]}
        self.sonar = {(int(a), int(b)): int(n) for a, b, n in state["sonar"]}
        self.bumps = {(int(a), int(b)) for a, b in state["bumps"]}
        self.seen_free = {(int(a), int(b)) for a, b in state["seen_free"]}
        self.trodden = {(int(a), int(b)) for a, b in state.get("trodden", ())}  # a checkpoint from before it: none
        self._changed = True

    def obstacles(self) -> list[tuple[int, int]]:
        return sorted(self.bumps | {c for c, n in self.ir.items() if n > 0} | {c for c, n in self.sonar.items() if n > 0})

    @property
    def weighing(self) -> Weighing:
        """The follower's: the map's soft band and sonar weight, the unseen as cheap as the seen, and the
        follower's squeeze (ReflexConfig.map_follow_margin_m)."""
        return Weighing(self.soft_weight, self.soft_margin_m, self.sonar_weight, margin_m=self.follow_margin_m)

    def cost_to_go(self, goal: tuple[float, float], points: np.ndarray, robot: tuple[float, float],
                   weighing: Weighing | None = None) -> np.ndarray:
        """The length (m, weighed) of the shortest way from each of ``points`` ((m, 2), odometry frame) to
        ``goal`` through what is not known blocked; inf where there is none. ``robot``: where the robot is
        (the map's extent covers it). ``weighing``: :attr:`weighing` by default."""
        weighing = self.weighing if weighing is None else weighing
        origin, field_ = self._cost_field(goal, robot, points, weighing)
        rc = self._index(points, origin)
        inside = np.all((rc >= 0) & (rc < np.asarray(field_.shape)), axis=1)
        out = np.full(len(rc), np.inf)
        out[inside] = field_[rc[inside, 0], rc[inside, 1]]
        # between the four nearest cell centres, bilinearly (a cell's value alone is 0.1 m coarse, as much as a
        # step 25 deg off the way loses): where all four are known free
        u = np.asarray(points, dtype=float) / self.cell_m - 0.5 - np.asarray(origin)
        lo = np.floor(u).astype(int)
        f = u - lo
        ok = np.all((lo >= 0) & (lo + 1 < np.asarray(field_.shape)), axis=1)
        if ok.any():
            i, j, fi, fj = lo[ok, 0], lo[ok, 1], f[ok, 0], f[ok, 1]
            corners = np.stack([field_[i, j], field_[i + 1, j], field_[i, j + 1], field_[i + 1, j + 1]])
            blend = ((1 - fi) * (1 - fj) * corners[0] + fi * (1 - fj) * corners[1] + (1 - fi) * fj * corners[2]
                     + fi * fj * corners[3])
            finite = np.all(np.isfinite(corners), axis=0)
            out[np.flatnonzero(ok)[finite]] = blend[finite]
        return out

    def _index(self, points: np.ndarray, origin: tuple[int, int]) -> np.ndarray:
        """The (m, 2) grid indices of ``points`` in a field whose cell (0, 0) is ``origin``."""
        return np.floor(np.asarray(points) / self.cell_m).astype(int) - np.asarray(origin)

    def _cost_field(self, goal, robot, points, weighing: Weighing) -> tuple[tuple[int, int], np.ndarray]:
        goal_cell = self.cell(*goal)
        kept: tuple[tuple[int, int], dict[Weighing, np.ndarray]] = ((0, 0), {})  # same map and goal
        if self._field is not None and not self._changed and self._field[1] == goal_cell:
            origin, _, fields = self._field
            kept = (origin, fields)
            if weighing in fields:
                rc = self._index(points, origin)
                if rc.min() >= 0 and np.all(rc < np.asarray(fields[weighing].shape)):
                    return origin, fields[weighing]
        seen = sorted(c for c, n in self.ir.items() if n > 0)
        soft = sorted(c for c, n in self.sonar.items() if n > 0)
        known = np.asarray([*self.bumps, *seen, *soft, goal_cell, self.cell(*robot)])
        pad = math.ceil(self.pad_m / self.cell_m)
        lo, hi = known.min(axis=0) - pad, known.max(axis=0) + pad + 1
        origin = (int(lo[0]), int(lo[1]))
        # the fields of another weighing are kept if they cover the same box
        fields = {k: f for k, f in kept[1].items() if kept[0] == origin and f.shape == tuple(hi - lo)}
        reach = self.radius_m + (self.margin_m if weighing.margin_m is None else weighing.margin_m)
        seen_clearance = self._clearance(seen, lo, hi)
        # a bump (a door post, which stands inside a door's jambs) keeps only the body's radius off, or a door
        # whose posts were both hit would close
        blocked = (seen_clearance < reach) | (self._clearance(sorted(self.bumps), lo, hi) < self.radius_m)
        if self.trodden:
            # the trodden way: where the centre has been, the body fits; only an echo in the cell itself blocks
            # (a bump's place is a guess, and a margin is a guess about the body's room)
            trodden = _mask(self.trodden, lo, hi)
            blocked &= ~trodden | (seen_clearance < self.cell_m)
        blocked[goal_cell[0] - lo[0], goal_cell[1] - lo[1]] = False
        band = weighing.soft_margin_m
        weight = 1.0 + weighing.soft_weight * np.clip((reach + band - seen_clearance) / band, 0.0, 1.0)
        if weighing.sonar_weight:
            # a sonar echo alone does not block (it may be a phantom: module docstring), it costs
            weight += weighing.sonar_weight * (self._clearance(soft, lo, hi) < reach)
        if weighing.unseen_weight:
            # the free-space assumption, tempered: a cell no ray has crossed costs more than one seen free
            weight += weighing.unseen_weight * ~_mask(self.seen_free, lo, hi)
        field_ = _shortest_ways(blocked, weight, (goal_cell[0] - origin[0], goal_cell[1] - origin[1]), self.cell_m)
        self._field, self._changed = (origin, goal_cell, {**fields, weighing: field_}), False
        return origin, field_

    def _clearance(self, cells: list[tuple[int, int]], lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Each cell's distance (m) to the nearest of ``cells``, over the box ``lo``..``hi``."""
        if not cells:
            return np.full(tuple(hi - lo), np.inf)
        return distance_transform_edt(~_mask(cells, lo, hi)) * self.cell_m


def _mask(cells, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The box ``lo``..``hi`` as a grid, True at each of ``cells`` inside it."""
    mask = np.zeros(tuple(hi - lo), dtype=bool)
    at = np.asarray(list(cells), dtype=int).reshape(-1, 2) - lo
    at = at[np.all((at >= 0) & (at < np.asarray(mask.shape)), axis=1)]
    mask[at[:, 0], at[:, 1]] = True
    return mask


def _cells(evidence: dict[tuple[int, int], int]) -> np.ndarray:
    """(n, 3) rows of x index, y index, hits, for the cells that hold any."""
    return np.asarray(sorted((*c, n) for c, n in evidence.items() if n > 0), dtype=np.int64).reshape(-1, 3)


def _shortest_ways(blocked: np.ndarray, weight: np.ndarray, source: tuple[int, int], cell_m: float) -> np.ndarray:
    """Dijkstra from ``source`` over the 16-connected free cells; an edge costs its length times the mean of
    its two cells' weights."""
    h, w = blocked.shape
    a, b, length, order, indices, indptr = _grid_edges(h, w)
    cost = length * cell_m * 0.5 * (weight.ravel()[a] + weight.ravel()[b])
    cost[blocked.ravel()[a] | blocked.ravel()[b]] = np.inf  # an edge into a blocked cell: never taken
    graph = csr_matrix((np.concatenate([cost, cost])[order], indices, indptr), shape=(h * w, h * w))
    return dijkstra(graph, directed=True, indices=source[0] * w + source[1]).reshape(h, w)


@functools.lru_cache(maxsize=8)
def _grid_edges(h: int, w: int) -> tuple[np.ndarray, ...]:
    """The (h, w) grid's undirected edges once each (cells ``a``, ``b``, ``length`` in cells), and the
    both-ways CSR structure of them (``order`` of the edge list, ``indices``, ``indptr``): the same for
    every field of a box this shape, so only the costs change from step to step."""
    index = np.arange(h * w).reshape(h, w)
    a, b, length = [], [], []
    for dr, dc in _NEIGHBOURS:
        a.append(index[0:h - dr, max(0, -dc):w - max(0, dc)].ravel())
        b.append(index[dr:h, max(0, dc):w - max(0, -dc)].ravel())
        length.append(np.full(a[-1].size, math.hypot(dr, dc)))
    a_, b_ = np.concatenate(a), np.concatenate(b)
    rows, cols = np.concatenate([a_, b_]), np.concatenate([b_, a_])
    order = np.argsort(rows, kind="stable")
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=h * w))])
    return a_, b_, np.concatenate(length), order, cols[order], indptr


def landing_costs(trial_map: TrialMap, xy: tuple[float, float], goal_bearing_deg: float, goal_distance_m: float,
                  directions_deg: np.ndarray, step_m: float = NOMAD.step_m,
                  weighing: Weighing | None = None) -> np.ndarray:
    """The way to the goal on ``trial_map`` (m; :meth:`TrialMap.cost_to_go`) from where a step toward each of
    ``directions_deg`` (goal-relative) lands; inf where there is none."""
    b = math.radians(goal_bearing_deg)
    goal = (xy[0] + goal_distance_m * math.cos(b), xy[1] + goal_distance_m * math.sin(b))
    angles = b + np.radians(np.asarray(directions_deg, dtype=float))
    ahead = np.stack([xy[0] + step_m * np.cos(angles), xy[1] + step_m * np.sin(angles)], axis=1)
    return trial_map.cost_to_go(goal, ahead, xy, weighing)


def descend(trial_map: TrialMap, xy: tuple[float, float], goal_bearing_deg: float, goal_distance_m: float,
            safe: np.ndarray, step_m: float = NOMAD.step_m) -> int | None:
    """The safe direction index (goal-relative, as in reflexes.py) whose next step lands where the way to
    the goal is shortest on ``trial_map``; None when no safe step leads anywhere (the boundary follower's
    own rule then)."""
    directions = np.arange(len(safe)) * 360.0 / len(safe)
    cost = landing_costs(trial_map, xy, goal_bearing_deg, goal_distance_m, directions, step_m)
    if not np.isfinite(cost).any():
        # no way from anywhere here: the map walls the robot in, which the world does not (the robot got
        # here). Dead reckoning drifted between the walls it holds; start it afresh from what is seen now.
        trial_map.forget()
        cost = landing_costs(trial_map, xy, goal_bearing_deg, goal_distance_m, directions, step_m)
    cost[~safe] = np.inf
    if not np.isfinite(cost).any():
        return None
    return int(np.argmin(cost))


def guard(trial_map: TrialMap, xy: tuple[float, float], goal_bearing_deg: float, goal_distance_m: float,
          direction_deg: float, safe: np.ndarray, slack_m: float, weighing: Weighing,
          step_m: float = NOMAD.step_m) -> int | None:
    """[ours] The map guard: None if a step toward ``direction_deg`` (goal-relative) lands where the way to
    the goal, weighed by ``weighing`` (:meth:`Weighing.for_guard`), is at most ``slack_m`` longer than from
    the best safe step's landing, else that best step. None too when no safe step leads anywhere (the map
    knows nothing to guard with)."""
    n = len(safe)
    directions = np.r_[direction_deg, np.arange(n) * 360.0 / n]
    cost = landing_costs(trial_map, xy, goal_bearing_deg, goal_distance_m, directions, step_m, weighing)
    landing = np.where(safe, cost[1:], np.inf)
    best = int(np.argmin(landing))
    if not np.isfinite(landing[best]) or cost[0] <= landing[best] + slack_m:
        return None
    return best
