"""Exact 2-D contact model: the robot's disc swept against rectangles and circles (numpy, no pybullet).

The rangers are cast in pybullet (``scene.py``); contacts are computed here in
closed form because it is exact (the disc stops *at* the contact, never inside
it), cheap (one vectorised pass per sub-step) and deterministic. A test checks
that pybullet's own ``getClosestPoints`` agrees at the contact poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Primitives:
    """The world as 2-D primitives for the contact model: rectangles (walls, boxes) and circles (posts).

    ``*_owner`` index into :meth:`World.obstacles`. The rectangles' edges are
    precomputed as segments, since the disc sweep works on edges.
    """

    rects: np.ndarray  # (R, 4, 2) corners, counter-clockwise
    rect_owner: np.ndarray  # (R,)
    circ_c: np.ndarray  # (C, 2)
    circ_r: np.ndarray  # (C,)
    circ_owner: np.ndarray  # (C,)

    @property
    def seg_a(self) -> np.ndarray:
        return self.rects.reshape(-1, 2)

    @property
    def seg_b(self) -> np.ndarray:
        return np.roll(self.rects, -1, axis=1).reshape(-1, 2)

    @property
    def seg_owner(self) -> np.ndarray:
        return np.repeat(self.rect_owner, 4)


_TOUCH = 1e-9  # metres: a gap below this counts as touching (float noise at a contact pose)


class ContactModel:
    """Sweeps and contacts of a disc of ``radius`` against a world's primitives."""

    def __init__(self, prims: Primitives, radius: float):
        self.radius = radius
        self.a = prims.seg_a
        d = prims.seg_b - self.a
        self.length = np.linalg.norm(d, axis=1)
        self.tangent = d / np.maximum(self.length, 1e-300)[:, None]
        self.normal = np.stack([-self.tangent[:, 1], self.tangent[:, 0]], axis=1)
        self.seg_owner = prims.seg_owner
        # Circles to sweep against: every rectangle corner (radius r) and every post (r + its radius).
        self.circ_c = np.concatenate([self.a, prims.circ_c])
        self.circ_rr = np.concatenate([np.full(len(self.a), radius), prims.circ_r + radius])
        self.post_c, self.post_r, self.post_owner = prims.circ_c, prims.circ_r, prims.circ_owner
        self.rects, self.rect_owner = prims.rects, prims.rect_owner

    def sweep(self, p: np.ndarray, u: np.ndarray, length: float) -> float:
        """How far (<= ``length``) the disc at ``p`` can translate along unit ``u`` before it touches anything."""
        best = length
        if len(self.a):
            d0 = np.einsum("ij,ij->i", p - self.a, self.normal)
            dd = self.normal @ u
            side = np.where(d0 != 0.0, np.sign(d0), -np.sign(dd))
            approaching = side * dd < 0.0
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.maximum((side * self.radius - d0) / dd, 0.0)
            tau = np.einsum("ij,ij->i", p + s[:, None] * u - self.a, self.tangent)
            ok = approaching & (tau >= -1e-12) & (tau <= self.length + 1e-12)
            if ok.any():
                best = min(best, float(s[ok].min()))
        m = p - self.circ_c
        b = m @ u
        c = np.einsum("ij,ij->i", m, m) - self.circ_rr ** 2
        disc = b * b - c
        hit = (b < 0.0) & (disc >= 0.0)
        if hit.any():
            s = np.where(c[hit] <= 0.0, 0.0, -b[hit] - np.sqrt(np.maximum(disc[hit], 0.0)))
            best = min(best, float(np.maximum(s, 0.0).min()))
        return max(best, 0.0)

    def contacts(self, p: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
        """World angles (deg) of the points where the disc at ``p`` touches something (gap <= eps), and owners."""
        angles, owners = [], []
        if len(self.a):
            w = p - self.a
            t = np.clip(np.einsum("ij,ij->i", w, self.tangent), 0.0, self.length)
            q = self.a + t[:, None] * self.tangent
            dist = np.linalg.norm(p - q, axis=1)
            touch = dist <= self.radius + eps
            if touch.any():
                v = q[touch] - p
                angles.append(np.degrees(np.arctan2(v[:, 1], v[:, 0])))
                owners.append(self.seg_owner[touch])
        if len(self.post_c):
            v = self.post_c - p
            dist = np.linalg.norm(v, axis=1) - self.post_r
            touch = dist <= self.radius + eps
            if touch.any():
                angles.append(np.degrees(np.arctan2(v[touch, 1], v[touch, 0])))
                owners.append(self.post_owner[touch])
        if not angles:
            return np.zeros(0), np.zeros(0, dtype=int)
        return np.concatenate(angles), np.concatenate(owners)

    def clearance(self, p: np.ndarray) -> tuple[float, int]:
        """Gap between the disc at ``p`` and the nearest obstacle (negative: overlap), and that obstacle's index."""
        return clearance_of(self, p)


def clearance_of(model: ContactModel, p: np.ndarray) -> tuple[float, int]:
    best, owner = np.inf, -1
    r = model.radius
    if len(model.a):
        w = p - model.a
        t = np.clip(np.einsum("ij,ij->i", w, model.tangent), 0.0, model.length)
        dist = np.linalg.norm(w - t[:, None] * model.tangent, axis=1)
        k = int(np.argmin(dist))
        best, owner = float(dist[k]) - r, int(model.seg_owner[k])
        # A centre inside a rectangle is far from its edges but deep inside it.
        edges = np.roll(model.rects, -1, axis=1) - model.rects
        rel = p - model.rects
        cross = edges[..., 0] * rel[..., 1] - edges[..., 1] * rel[..., 0]
        inside = np.all(cross >= 0.0, axis=1)
        if inside.any():
            return -r - 1.0, int(model.rect_owner[np.argmax(inside)])
    if len(model.post_c):
        dist = np.linalg.norm(model.post_c - p, axis=1) - model.post_r
        k = int(np.argmin(dist))
        if dist[k] - r < best:
            best, owner = float(dist[k]) - r, int(model.post_owner[k])
    return best, owner


def clearance(prims: Primitives, p: np.ndarray, radius: float) -> tuple[float, int]:
    """Gap between a disc of ``radius`` at ``p`` and the nearest obstacle (negative: overlap or inside)."""
    return clearance_of(ContactModel(prims, radius), np.asarray(p, dtype=float))


def ray_distances(prims: Primitives, visible: np.ndarray, origins: np.ndarray, dirs: np.ndarray,
                  max_range: float) -> np.ndarray:
    """Distance along each unit ray ``origins[i] + t dirs[i]`` to the first edge or post it meets, in 2-D
    (inf when none within ``max_range``); ``visible[owner]`` says which obstacles the ranger sees.

    The exact geometry of a flat ranger, for bodies without pybullet (examples/bridge_skeleton.py) and
    for the conformance suite, which compares a body's ranges with it (the simulator casts in 3-D)."""
    origins, dirs = np.atleast_2d(origins).astype(float), np.atleast_2d(dirs).astype(float)
    best = np.full(len(origins), np.inf)
    seg = visible[prims.seg_owner] if len(prims.seg_owner) else np.zeros(0, dtype=bool)
    a, b = prims.seg_a[seg], prims.seg_b[seg]
    if len(a):
        e = b - a  # o + t d = a + s e: Cramer's rule on the 2x2 system, every ray against every edge
        w = a[None, :, :] - origins[:, None, :]
        den = dirs[:, None, 0] * -e[None, :, 1] + dirs[:, None, 1] * e[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * -e[None, :, 1] + w[..., 1] * e[None, :, 0]) / den
            s = (dirs[:, None, 0] * w[..., 1] - dirs[:, None, 1] * w[..., 0]) / den
        hit = (np.abs(den) > 1e-12) & (t >= 0.0) & (s >= 0.0) & (s <= 1.0)
        best = np.minimum(best, np.where(hit, t, np.inf).min(axis=1))
    posts = visible[prims.circ_owner] if len(prims.circ_owner) else np.zeros(0, dtype=bool)
    c, r = prims.circ_c[posts], prims.circ_r[posts]
    if len(c):
        m = origins[:, None, :] - c[None, :, :]
        bb = np.einsum("ijk,ik->ij", m, dirs)
        disc = bb * bb - (np.einsum("ijk,ijk->ij", m, m) - r[None, :] ** 2)
        with np.errstate(invalid="ignore"):
            t = -bb - np.sqrt(disc)
        best = np.minimum(best, np.where((disc >= 0.0) & (t >= 0.0), t, np.inf).min(axis=1))
    return np.where(best <= max_range, best, np.inf)


def visibility(world, ranger: str) -> np.ndarray:
    """Per obstacle of ``world.obstacles()``: whether ``ranger`` ("sonar" or "ir") sees it."""
    return np.array([getattr(obstacle, f"{ranger}_visible") for _, obstacle in world.obstacles()], dtype=bool)
