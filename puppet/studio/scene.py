"""The studio's 3D view: the rig drawn from present positions, the goals as a ghost, joint frames, effectors
with drag handles, and the limits of a DoF as an arc.

Pure geometry (``RigGeometry``) is separate from the viser scene nodes (``RigScene``) so it can be tested
without a browser. World frame: the rig's (x forward, y left, z up) [m].
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from puppet.rig.model import Rig

#: colours [RGB 0..255]: bones read from the bus, the goal ghost, effectors, limit arcs
BONE_COLOR = (40, 40, 48)
GHOST_COLOR = (80, 160, 255)
EFFECTOR_COLOR = (255, 140, 0)
ARC_COLOR = (220, 50, 160)
#: a bone's goal ghost shows when an end of it is this far (a fraction of the rig's size) from where it is
GHOST_DISTANCE = 0.01
#: points per limit arc
ARC_POINTS = 48


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) as w, x, y, z."""
    R = np.asarray(R, dtype=float)
    m = R.reshape(-1, 3, 3)
    out = np.empty((len(m), 4))
    for i, r in enumerate(m):
        t = np.trace(r)
        if t > 0:
            s = math.sqrt(t + 1.0) * 2
            out[i] = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
            out[i] = ((r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s)
        elif r[1, 1] > r[2, 2]:
            s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
            out[i] = ((r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s)
        else:
            s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
            out[i] = ((r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out.reshape(R.shape[:-2] + (4,))


def _axis_angle(axis: np.ndarray, a: float) -> np.ndarray:
    x, y, z = axis / np.linalg.norm(axis)
    c, s, C = math.cos(a), math.sin(a), 1 - math.cos(a)
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


class RigGeometry:
    """Stick-figure geometry of a rig at a whole-body q [rad or m] (``skeleton.dof_names`` order)."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        sk = rig.skeleton
        self.joints = [j.name for j in sk.joints]
        self.effectors = [e.name for e in sk.effectors]
        self.bones = [(j.parent, j.name) for j in sk.joints if j.parent is not None]
        self.bones += [(e.joint, e.name) for e in sk.effectors]
        self._joint_of = {d.name: j for j in sk.joints for d in j.dofs}
        self._children = {j.name: [c.name for c in sk.joints if c.parent == j.name] for j in sk.joints}
        pts = np.array([T[:3, 3] for T in sk.fk(rig.rest()).values()])
        self.size = max(float(np.ptp(pts, axis=0).max()), 0.05)     # the rig's extent [m]

    def frames(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World transforms (4x4) of every joint and effector."""
        return self.rig.skeleton.fk(q)

    def segments(self, T: dict[str, np.ndarray]) -> np.ndarray:
        """Bone segments (n, 2, 3) [m]."""
        return np.array([[T[a][:3, 3], T[b][:3, 3]] for a, b in self.bones], dtype=np.float32).reshape(-1, 2, 3)

    def ghost_segments(self, present: np.ndarray, goal_q: np.ndarray) -> np.ndarray:
        """The bones (k, 2, 3) [m] at the goals that are away from the present bones ``present`` (an end more
        than ``GHOST_DISTANCE`` of the rig's size apart): the ghost of where the goals are."""
        goal = self.segments(self.frames(goal_q))
        far = np.linalg.norm(goal - present, axis=2).max(axis=1) > GHOST_DISTANCE * self.size
        return goal[far]

    def limit_arc(self, dof: str, q: np.ndarray) -> np.ndarray:
        """The limits of ``dof`` as a polyline (n, 3) [m]: for a rotation, the arc its child bone would sweep
        from the lower to the upper limit (radius: the bone, or a tenth of the rig); for a translation, the
        segment from the lower to the upper limit along its axis."""
        sk = self.rig.skeleton
        j = self._joint_of[dof]
        T = sk.frame(q, j.name)
        k = [d.name for d in j.dofs].index(dof)
        d = j.dofs[k]
        value = float(q[sk.index(dof)]) if dof in sk.dof_names else 0.0
        lo, hi = float(d.lower), float(d.upper)
        if d.kind == "translation":
            axis = T[:3, :3] @ d.axis
            lo, hi = (x if math.isfinite(x) else value + s * 0.1 * self.size for x, s in ((lo, -1), (hi, 1)))
            return np.array([T[:3, 3] + (lo - value) * axis, T[:3, 3] + (hi - value) * axis], dtype=np.float32)
        later = np.eye(3)
        for dd in j.dofs[k + 1:]:
            v = float(q[sk.index(dd.name)]) if dd.name in sk.dof_names else 0.0
            later = later @ _axis_angle(dd.axis, v) if dd.kind == "rotation" else later
        R = T[:3, :3] @ later.T                       # the frame the DoF rotates about (its axis is fixed)
        axis = R @ (d.axis / np.linalg.norm(d.axis))
        kids = self._children.get(j.name, [])
        ref = sk.frame(q, kids[0])[:3, 3] - T[:3, 3] if kids else T[:3, :3] @ np.array([0.0, 0.0, -1.0])
        ref = ref - axis * float(ref @ axis)
        if np.linalg.norm(ref) < 1e-6:
            ref = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
        ref = ref / np.linalg.norm(ref) * max(min(float(np.linalg.norm(ref)), 0.3 * self.size), 0.05 * self.size)
        lo = lo if math.isfinite(lo) else -math.pi
        hi = hi if math.isfinite(hi) else math.pi
        angles = np.linspace(lo - value, hi - value, ARC_POINTS)
        return np.array([T[:3, 3] + _axis_angle(axis, a) @ ref for a in angles], dtype=np.float32)


def _colors(rgb: tuple[int, int, int], n: int) -> np.ndarray:
    """One colour for ``n`` segments, as viser wants it: (n, 2, 3) uint8."""
    return np.tile(np.array(rgb, dtype=np.uint8), (n, 2, 1))


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """A polyline (n, 3) as segments (n - 1, 2, 3)."""
    p = np.asarray(points, dtype=np.float32)
    return np.stack([p[:-1], p[1:]], axis=1) if len(p) > 1 else np.zeros((0, 2, 3), np.float32)


class RigScene:
    """The viser scene nodes of one rig, shared by every tab (``server.scene``)."""

    def __init__(self, server: Any, rig: Rig) -> None:
        self.geo = RigGeometry(rig)
        self.server = server
        s = self.geo.size
        sc = server.scene
        sc.set_up_direction("+z")
        sc.add_grid("/grid", width=2 * s, height=2 * s, cell_size=s / 10, position=(0.0, 0.0, 0.0))
        n = len(self.geo.bones)
        zeros = np.zeros((n, 2, 3), np.float32)
        self.bones = sc.add_line_segments("/rig/bones", zeros, BONE_COLOR, thickness=s * 0.012)
        self.ghost = sc.add_line_segments("/rig/ghost", zeros, GHOST_COLOR, thickness=s * 0.008, visible=False)
        nj = len(self.geo.joints)
        self.axes = sc.add_batched_axes("/rig/frames", np.tile([1.0, 0, 0, 0], (nj, 1)), np.zeros((nj, 3)),
                                        axes_length=s * 0.06, axes_radius=s * 0.004)
        self.effectors = {e: sc.add_icosphere(f"/rig/effectors/{e}", radius=s * 0.02, color=EFFECTOR_COLOR)
                          for e in self.geo.effectors}
        self.labels = {e: sc.add_label(f"/rig/effectors/{e}/label", e) for e in self.geo.effectors}
        self.arcs = sc.add_line_segments("/rig/limits", np.zeros((1, 2, 3), np.float32), ARC_COLOR,
                                         thickness=s * 0.006, visible=False)
        self.handles = {e: sc.add_transform_controls(f"/handles/{e}", scale=s * 0.12, disable_rotations=True)
                        for e in self.geo.effectors}
        pts = np.array([T[:3, 3] for T in rig.skeleton.fk(rig.rest()).values()])
        center = (pts.min(axis=0) + pts.max(axis=0)) / 2
        cam = server.initial_camera
        cam.look_at = tuple(float(x) for x in center)
        cam.position = tuple(float(x) for x in center + np.array([1.6, 0.9, 0.5]) * s)
        self.dragging: set[str] = set()
        self.updates = 0

    def draw(self, present_q: np.ndarray, goal_q: np.ndarray | None, arc_dofs: list[str],
             target_q: np.ndarray | None = None) -> None:
        """Redraw from present positions (and the goals' ghost when they differ); move the drag handles to
        where the targets put the effectors (not while a handle is being dragged)."""
        T = self.geo.frames(present_q)
        self.bones_now = self.geo.segments(T)
        with self.server.atomic():
            self.bones.points = self.bones_now
            names = self.geo.joints
            self.axes.batched_positions = np.array([T[n][:3, 3] for n in names], dtype=np.float32)
            self.axes.batched_wxyzs = quat_wxyz(np.array([T[n][:3, :3] for n in names])).astype(np.float32)
            for e, h in self.effectors.items():
                h.position = tuple(float(x) for x in T[e][:3, 3])
            ghost = self.geo.ghost_segments(self.bones_now, goal_q) if goal_q is not None else None
            if ghost is not None and len(ghost):
                self.ghost.points = ghost
                self.ghost.colors = _colors(GHOST_COLOR, len(ghost))
            self.ghost.visible = ghost is not None and len(ghost) > 0
            arcs = [polyline_segments(self.geo.limit_arc(d, present_q)) for d in arc_dofs]
            if arcs:
                self.arcs.points = np.concatenate(arcs)
                self.arcs.colors = _colors(ARC_COLOR, len(self.arcs.points))
            self.arcs.visible = bool(arcs)
            if target_q is not None:
                Tt = self.geo.frames(target_q)
                for e, h in self.handles.items():
                    if e not in self.dragging:
                        h.position = tuple(float(x) for x in Tt[e][:3, 3])
        self.updates += 1
