"""Aim a chain of DoFs at a point: the gaze shared by stages (eyes, neck, waist) by weight.

Angles are measured in the chain's root frame: ``yaw = atan2(y, x)`` of a direction and ``pitch`` its
elevation. Each stage DoF turns yaw or pitch by about ``gain`` rad per rad (the sign and size come from
a numeric derivative at the current pose, so axis directions and ``direction: -1`` servos need no
configuration). A solve iterates: the error between the line of sight and the direction from the eye to
the point is added to the chain's total, the total is split by weight, a stage at its limit passes the
rest on to the next stage in the chain (and back to the earlier ones), and FK gives the next error. The
eye's position moves with the neck; the iteration takes care of it. Vergence: each eye's own pan DoF
then turns that eye onto the point.
"""
from __future__ import annotations

import math

import numpy as np

from puppet.guiding.rigspec import GazeSpec
from puppet.kinematics.skeleton import Skeleton

TOLERANCE = 1e-5          # [rad] a solve stops when both errors are below this
ITERATIONS = 20


def angles(d: np.ndarray) -> tuple[float, float]:
    """(yaw, pitch) [rad] of direction ``d`` (pitch positive up)."""
    return math.atan2(d[1], d[0]), math.atan2(d[2], math.hypot(d[0], d[1]))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class GazeSolver:
    """Aims the gaze chain ``spec`` of ``skeleton`` at world points (pure; q in ``dof_names`` order)."""

    def __init__(self, skeleton: Skeleton, spec: GazeSpec) -> None:
        self.sk, self.spec = skeleton, spec
        self.lo, self.hi = skeleton.lower, skeleton.upper

    def sight(self, q: np.ndarray, frame: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(origin [m], unit direction) of the line of sight of ``frame`` (default: the gaze frame), world."""
        T = self.sk.frame(q, frame or self.spec.frame)
        return T[:3, 3].copy(), T[:3, :3] @ self.spec.axis

    def _root(self, q: np.ndarray) -> np.ndarray:
        if self.spec.root is None:
            return np.eye(3)
        return self.sk.frame(q, self.spec.root)[:3, :3]

    def error(self, q: np.ndarray, point: np.ndarray, frame: str | None = None,
              root: np.ndarray | None = None) -> tuple[float, float]:
        """(yaw, pitch) [rad] the line of sight of ``frame`` must still turn to point at ``point``;
        ``root``: the root frame's rotation when known (the stages do not move it)."""
        o, g = self.sight(q, frame)
        R = (self._root(q) if root is None else root).T
        ty, tp = angles(R @ (np.asarray(point, float) - o))
        gy, gp = angles(R @ g)
        return _wrap(ty - gy), tp - gp

    def angle_error(self, q: np.ndarray, point: np.ndarray, frame: str | None = None) -> float:
        """Angle [rad] between the line of sight of ``frame`` and the direction to ``point``."""
        o, g = self.sight(q, frame)
        d = np.asarray(point, float) - o
        c = float(np.dot(g, d) / max(np.linalg.norm(d) * np.linalg.norm(g), 1e-12))
        return math.acos(min(max(c, -1.0), 1.0))

    def _gains(self, q: np.ndarray, point: np.ndarray, dofs: list[int], frame: str | None,
               root: np.ndarray) -> np.ndarray:
        """d(error)/d(q_i) (2, n): how each DoF turns the line of sight (yaw row, pitch row), negated."""
        e0 = np.array(self.error(q, point, frame, root))
        out = np.zeros((2, len(dofs)))
        h = 1e-5
        for k, i in enumerate(dofs):
            qh = q.copy()
            qh[i] += h
            out[:, k] = (e0 - np.array(self.error(qh, point, frame, root))) / h
        return out

    def solve(self, q: np.ndarray, point: np.ndarray, free: list[int] | None = None) -> np.ndarray:
        """``q`` with the stages aimed at ``point`` [m, world]: shares by weight, limits redistributed.

        ``free``: indices of the stages allowed to move (default all; the others keep their values and
        the free ones share the whole remaining angle by their weights). Vergence DoFs are not touched
        (see ``converge``).
        """
        stages = list(range(len(self.spec.stages))) if free is None else list(free)
        q = np.array(q, dtype=float)
        gains_of: dict[int, np.ndarray] = {}           # per axis, from the first iteration (quasi-Newton)
        root = self._root(q)
        for _ in range(ITERATIONS):
            e = self.error(q, point, None, root)
            if abs(e[0]) < TOLERANCE and abs(e[1]) < TOLERANCE:
                break
            for axis in (0, 1):
                dofs = [(s, getattr(self.spec.stages[s], ("pan", "tilt")[axis])) for s in stages]
                dofs = [(s, i) for s, i in dofs if i is not None]
                if not dofs:
                    continue
                if axis not in gains_of:
                    gains_of[axis] = self._gains(q, point, [i for _, i in dofs], None, root)[axis]
                gains = gains_of[axis]
                use = [(s, i, g) for (s, i), g in zip(dofs, gains) if abs(g) > 0.2]
                if not use:
                    continue
                weights = np.array([self.spec.stages[s].weight for s, _, _ in use])
                if weights.sum() <= 0:
                    weights = np.ones(len(use))
                weights = weights / weights.sum()
                total = sum(g * q[i] for _, i, g in use) + e[axis]
                want = self._share(total, weights, [(g * self.lo[i], g * self.hi[i]) for _, i, g in use])
                for (_, i, g), c in zip(use, want):
                    q[i] = c / g
        return self.sk.clip(q)

    @staticmethod
    def _share(total: float, weights: np.ndarray, ranges: list[tuple[float, float]]) -> list[float]:
        """Split ``total`` by ``weights`` into contributions within ``ranges``; what a stage cannot take
        passes to the next stage in the chain, then back to the earlier ones."""
        n = len(weights)
        bounds = [(min(a, b), max(a, b)) for a, b in ranges]
        out = [0.0] * n
        carry = 0.0
        for k in range(n):
            want = weights[k] * total + carry
            out[k] = min(max(want, bounds[k][0]), bounds[k][1])
            carry = want - out[k]
        for k in range(n):
            if abs(carry) < 1e-12:
                break
            want = out[k] + carry
            new = min(max(want, bounds[k][0]), bounds[k][1])
            carry = want - new
            out[k] = new
        return out

    def converge(self, q: np.ndarray, point: np.ndarray) -> np.ndarray:
        """``q`` with each eye's own pan DoF turned onto ``point`` (vergence), within its limits."""
        q = np.array(q, dtype=float)
        root = self._root(q)
        for eye in self.spec.eyes:
            g = None
            for _ in range(6):
                ey, _ = self.error(q, point, eye.frame, root)
                if abs(ey) < TOLERANCE:
                    break
                if g is None:
                    g = self._gains(q, point, [eye.pan], eye.frame, root)[0, 0]
                if abs(g) < 0.2:
                    break
                q[eye.pan] = min(max(q[eye.pan] + ey / g, self.lo[eye.pan]), self.hi[eye.pan])
        return q

    def aim(self, q: np.ndarray, point: np.ndarray) -> np.ndarray:
        """The rest solution: every stage at its weighted share, then vergence."""
        return self.converge(self.solve(q, point), point)
