"""The modular network of section IV: exemplars with localized receptive fields, grouped in modules.

Storage is vectorised: exemplar k has centre ``V[k]`` (a point of the 40-d
input space), output weight ``w[k]`` and owner ``owner[k]`` (a module index,
or -1 for a *free* exemplar, section VI.C). Module j keeps the paper's four
adaptive values ``d[j]``, ``b[j]``, ``c[j]`` and ``pa[j]`` (an index in
0..15; the prototypical action is 22.5 * pa degrees from the goal vector).
A free exemplar keeps the field width of the module it was made in (``d_free``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.learner.config import LearnerConfig


@dataclass
class Classification:
    """How the network responds to one situation (section IV.A)."""

    activations: np.ndarray  # a_k for every exemplar, in [0, 1]
    winner: int | None  # module owning the exemplar with the maximum response, None: no module classifies
    best_exemplar: int | None  # that exemplar (may be free, then winner is None)
    classifying: np.ndarray  # modules with at least one exemplar whose field contains the situation
    #: modules with an exemplar within ``neighbour_scale`` field widths of the situation (IV.B's candidates)
    neighbours: np.ndarray

    @classmethod
    def none(cls, activations: np.ndarray | None = None) -> Classification:
        """No module classifies the situation (and none is a neighbour)."""
        empty = np.zeros(0, dtype=np.int64)
        return cls(np.zeros(0) if activations is None else activations, None, None, empty, empty)


class Network:
    def __init__(self, n_inputs: int, config: LearnerConfig):
        self.config = config
        self.n_inputs = n_inputs
        self._V = np.zeros((16, n_inputs))
        self._w = np.zeros(16)
        self._owner = np.zeros(16, dtype=np.int64)
        self._d_free = np.zeros(16)
        self._bump = np.full(16, -1, dtype=np.int64)  # [ours] a free exemplar's direction that collided
        self.n_exemplars = 0
        self.d = np.zeros(0)
        self.b = np.zeros(0)
        self.b0 = np.zeros(0)  # [ours] the estimate b_f each module was created with (growth's k_b test)
        self.c = np.zeros(0, dtype=np.int64)
        self.pa = np.zeros(0, dtype=np.int64)

    # -- views -------------------------------------------------------------------------
    @property
    def V(self) -> np.ndarray:
        return self._V[: self.n_exemplars]

    @property
    def w(self) -> np.ndarray:
        return self._w[: self.n_exemplars]

    @property
    def owner(self) -> np.ndarray:
        return self._owner[: self.n_exemplars]

    @property
    def n_modules(self) -> int:
        return len(self.d)

    @property
    def n_free(self) -> int:
        return int(np.count_nonzero(self.owner < 0))

    def members(self, j: int) -> np.ndarray:
        return np.flatnonzero(self.owner == j)

    def widths(self) -> np.ndarray:
        """Receptive-field width of every exemplar: its module's d_j, or its own for a free one."""
        owner = self.owner
        widths = self._d_free[: self.n_exemplars].copy()
        owned = owner >= 0
        widths[owned] = self.d[owner[owned]]
        return widths

    # -- response (section IV.A) ---------------------------------------------------------
    def distances(self, x: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Distance of x to every exemplar (or those in ``rows``): capped, weighted Euclidean, / metric_scale."""
        cfg = self.config
        diff = (self.V if rows is None else self.V[rows]) - x  # one (n, 40) temporary, worked on in place: the hot loop
        if cfg.metric_cap < 1.0:  # inputs are in [0, 1]: a cap of 1 or more never bites
            np.abs(diff, out=diff)
            np.minimum(diff, cfg.metric_cap, out=diff)
        if cfg.goal_weight != 1.0:
            diff[:, 32:] *= cfg.goal_weight  # the goal-distance code (section II)
        if cfg.ir_weight != 1.0:
            diff[:, :16] *= cfg.ir_weight  # the infrared: what is near
        return np.sqrt(np.einsum("ij,ij->i", diff, diff)) / cfg.metric_scale

    def activations(self, x: np.ndarray, ratio: np.ndarray | None = None) -> np.ndarray:
        """a_k in [0, 1]: 1 at the centre, 0 at the edge of the field of width d and outside."""
        if self.n_exemplars == 0:
            return np.zeros(0)
        if ratio is None:
            ratio = self.distances(x) / self.widths()
        if self.config.field_shape == "linear":
            return np.clip(1.0 - ratio, 0.0, 1.0)
        return np.clip(1.0 - ratio * ratio, 0.0, 1.0) ** 2  # biweight

    def classify(self, x: np.ndarray) -> Classification:
        if self.n_exemplars == 0:
            return Classification.none()
        ratio = self.distances(x) / self.widths()  # distance in field widths
        a = self.activations(x, ratio)
        owner = self.owner
        neighbours = np.unique(owner[(ratio < self.config.neighbour_scale) & (owner >= 0)])
        if a.max() <= 0.0:  # no field contains x: no winner, and neighbours only if config.neighbours_beyond_fields
            if not self.config.neighbours_beyond_fields:
                return Classification.none(a)
            return Classification(a, None, None, np.zeros(0, dtype=np.int64), neighbours)
        best = int(np.argmax(a))
        classifying = np.unique(owner[(a > 0.0) & (owner >= 0)])
        winner = int(owner[best]) if owner[best] >= 0 else None
        return Classification(a, winner, best, classifying, neighbours)

    # -- growth (section V.A) ------------------------------------------------------------
    def _append_exemplar(self, v: np.ndarray, owner: int, d_free: float = 0.0) -> int:
        k = self.n_exemplars
        if k == len(self._w):  # grow storage by doubling
            grow = len(self._w)
            self._V = np.vstack([self._V, np.zeros((grow, self.n_inputs))])
            self._w = np.concatenate([self._w, np.zeros(grow)])
            self._owner = np.concatenate([self._owner, np.zeros(grow, dtype=np.int64)])
            self._d_free = np.concatenate([self._d_free, np.zeros(grow)])
            self._bump = np.concatenate([self._bump, np.full(grow, -1, dtype=np.int64)])
        self._V[k] = v
        self._w[k] = 0.0  # "the weight of the link ... is initially set to zero"
        self._owner[k] = owner
        self._d_free[k] = d_free
        self._bump[k] = -1
        self.n_exemplars += 1
        return k

    def new_module(self, pa: int, b: float, b0: float | None = None) -> int:
        """A module f with d_f = 0.5, c_f = 0, pa_f = the selected reflex and b_f as estimated (V.A).

        ``b0`` is the map-free estimate at this place (defaults to ``b``), kept for growth's k_b test.
        """
        self.d = np.append(self.d, self.config.d_init)
        self.b = np.append(self.b, b)
        self.b0 = np.append(self.b0, b if b0 is None else b0)
        self.c = np.append(self.c, 0)
        self.pa = np.append(self.pa, pa)
        return self.n_modules - 1

    def overlapping_module(self, x: np.ndarray, pa: int, b: float | None = None,
                           k_b: float = np.inf) -> int | None:
        """A module whose exemplars' fields overlap a new field at x and whose pa is the reflex (V.A).

        Two fields of width d overlap when their centres are less than 2 d apart. The
        new exemplar takes the module's width. Among several, the nearest one. [ours] With ``b`` (the
        map-free estimate at x), only modules created with an estimate within ``k_b`` of it qualify: a
        module's rules must have "similar long-term consequences" (section III), so a chain of
        look-alike situations along a corridor does not become one module with one b. The estimates
        are compared, not the learned b_m, which experience moves away from any estimate.
        """
        owner = self.owner
        owned = owner >= 0
        if not owned.any():
            return None
        module = np.where(owned, owner, 0)
        keep = owned & (self.pa[module] == pa)
        if b is not None and np.isfinite(k_b):
            keep &= np.abs(self.b0[module] - b) <= k_b
        return self._nearest_overlapping(x, keep)

    def nearest_overlapping(self, x: np.ndarray) -> int | None:
        """The module owning the nearest exemplar whose field overlaps a new field at x (centres < 2 d)."""
        return self._nearest_overlapping(x, self.owner >= 0)

    def _nearest_overlapping(self, x: np.ndarray, keep: np.ndarray) -> int | None:
        """Among the exemplars in ``keep``, the owner of the nearest whose field overlaps one at x."""
        if not keep.any():
            return None
        dist = self.distances(x)
        overlap = np.flatnonzero(keep & (dist < 2.0 * self.widths()))
        if overlap.size == 0:
            return None
        return int(self.owner[overlap[np.argmin(dist[overlap])]])

    def add_exemplar(self, x: np.ndarray, module: int) -> int:
        return self._append_exemplar(np.asarray(x, dtype=float), module)

    def add_free_exemplar(self, x: np.ndarray, d: float, bump: int | None = None) -> int:
        """Section VI.C: an exemplar at the situation that no module owns.

        [ours] ``bump``: the direction (index) whose step from this situation collided, if one did;
        the reflexes do not take it where this exemplar's field contains the situation (:meth:`bumps_near`).
        """
        k = self._append_exemplar(np.asarray(x, dtype=float), -1, d_free=d)
        if bump is not None:
            self._bump[k] = bump
        return k

    def bumps_near(self, x: np.ndarray) -> np.ndarray:
        """Directions that collided from the exemplars whose fields contain x (ReflexConfig.remember_bumps)."""
        k = np.flatnonzero(self._bump[: self.n_exemplars] >= 0)
        if k.size == 0:
            return k
        near = self.distances(x, k) < self.widths()[k]
        return np.unique(self._bump[k[near]])

    def assign(self, k: int, module: int) -> None:
        """Give a free exemplar to a module (its weight stays 0: it never fired through a module)."""
        self._owner[k] = module

    # -- learning (section V) --------------------------------------------------------------
    def tune(self, j: int, x: np.ndarray, a: np.ndarray) -> None:
        """Eq. 4: v_k += epsilon * a_k * (x - v_k) for the exemplars of the winning module j."""
        k = self.members(j)
        self._V[k] += self.config.epsilon * a[k, None] * (x - self._V[k])

    def mu(self, j: int, a: np.ndarray) -> float:
        """Eq. 1: mu = sum_k w_k a_k over the exemplars of module j."""
        k = self.members(j)
        return float(self._w[k] @ a[k])

    def update_weights(self, j: int, step: np.ndarray) -> None:
        k = self.members(j)
        self._w[k] += step[k]

    # -- persistence -----------------------------------------------------------------------
    def state(self) -> dict:
        n = self.n_exemplars
        return {"V": self._V[:n].copy(), "w": self._w[:n].copy(), "owner": self._owner[:n].copy(),
                "d_free": self._d_free[:n].copy(), "bump": self._bump[:n].copy(), "d": self.d.copy(),
                "b": self.b.copy(), "b0": self.b0.copy(), "c": self.c.copy(), "pa": self.pa.copy()}

    def load_state(self, state: dict) -> None:
        n = len(state["w"])
        cap = max(16, 1 << max(n - 1, 1).bit_length())
        self._V = np.zeros((cap, self.n_inputs))
        self._w = np.zeros(cap)
        self._owner = np.zeros(cap, dtype=np.int64)
        self._d_free = np.zeros(cap)
        self._bump = np.full(cap, -1, dtype=np.int64)
        self._V[:n] = state["V"]
        self._w[:n] = state["w"]
        self._owner[:n] = state["owner"]
        self._d_free[:n] = state["d_free"]
        self._bump[:n] = state.get("bump", np.full(n, -1))
        self.n_exemplars = n
        self.d = np.asarray(state["d"], dtype=float).copy()
        self.b = np.asarray(state["b"], dtype=float).copy()
        self.b0 = np.asarray(state.get("b0", state["b"]), dtype=float).copy()
        self.c = np.asarray(state["c"], dtype=np.int64).copy()
        self.pa = np.asarray(state["pa"], dtype=np.int64).copy()
