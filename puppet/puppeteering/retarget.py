"""Retarget a BVH clip onto a rig: by joint angles, by IK on effector positions, or both; resample; limit.

Frames and units: the rig's world frame and SI units (rad, m, s); BVH values are [deg] and file
units, mapped through ``MocapMap.world_axes`` (``v_rig_world = P @ v_bvh_world``; BVH *world* axes).

Reference pose and bone alignment. ``mocap.reference`` picks the clip's reference pose: the rest pose
of the hierarchy (default) or one frame, with per-joint channel overrides. With ``align: bones``
(default) each mapped rig joint j (BVH joint b) gets an alignment rotation A_j (rig world) that takes
the directions from b to the BVH joints driving j's next mapped descendants at the reference pose,
mapped by P, onto the rig's directions from j to those descendants at neutral: Kabsch for two or
more directions, the smallest rotation for one. The last mapped joint of a limb (hand, foot, head)
takes its mapped ancestor's alignment: its angle to the parent bone is the reference pose's. So a
T-pose, an A-pose or a bones-along-X rest drive the rig's bones in the same world directions as the
performer's. ``align: none`` makes A = I: the reference pose *is* the puppet's neutral pose.

Angle retargeting. For a rig joint j driven by BVH joint b, let a be the nearest rig ancestor of j that
is itself driven, by BVH joint c (an ancestor of b; none: the world). R(t) is the rotation of b
relative to c (the product of the BVH local rotations on the path: unmapped joints in between, such
as a spine, a neck or a clavicle, are folded in), G_x the BVH world rotation of x at the reference
pose, G'_x = P G_x P^T, W_j the rig joint's world orientation at neutral. The rig joint's own
rotation is

    M_j = W_j^T (A_a G'_c) (P R(t) P^T) (A_j G'_b)^T W_j

which puts each rig bone along the performer's bone: at every frame, rig bone direction = P x BVH bone
direction, whatever the reference pose. (With the map's ``axes`` B for a joint: ``M = B R R0^T B^T``,
R0 = R at the reference pose, no alignment.) M_j is then split into the joint's DoFs (1 DoF: the
twist about its axis; 2 or 3 DoFs with orthogonal axes: Tait-Bryan angles in DoF order) and each
angle gets ``offset + sign * scale * angle``.

IK and hybrid retargeting: see ``effector_targets`` and ``track_ik``.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from puppet.errors import ConfigError
from puppet.puppeteering.bvh import BvhClip
from puppet.puppeteering.mapping import (DofTweak, JointLink, MapError, MocapMap, skeleton_joints)
from puppet.puppeteering.rotations import axis_rotations, rotations_about, split_rotation


@dataclass(frozen=True)
class Trajectory:
    """Joint values over time.

    Attributes:
        dof_names: column names (the skeleton's DoF order).
        times: sample times [s] from 0, increasing, shape (n,).
        q: values [rad or m], shape (n, len(dof_names)).
    """

    dof_names: tuple[str, ...]
    times: np.ndarray
    q: np.ndarray

    @property
    def duration(self) -> float:
        """Last sample time [s]."""
        return float(self.times[-1]) if len(self.times) else 0.0

    def column(self, dof: str) -> np.ndarray:
        """The values of one DoF [rad or m], shape (n,)."""
        return self.q[:, self.dof_names.index(dof)]

    def sample(self, t: float) -> dict[str, float]:
        """Linear interpolation at time ``t`` [s] (held at the ends), as {DoF: value}."""
        if len(self.times) == 1:
            row = self.q[0]
        else:
            i = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2))
            t0, t1 = self.times[i], self.times[i + 1]
            w = float(np.clip((t - t0) / (t1 - t0), 0.0, 1.0))
            row = (1 - w) * self.q[i] + w * self.q[i + 1]
        return dict(zip(self.dof_names, map(float, row)))

    def frames(self) -> list[dict[str, float]]:
        """Every sample as {DoF: value} (rad or m)."""
        return [dict(zip(self.dof_names, map(float, row))) for row in self.q]


@dataclass(frozen=True)
class LimitReport:
    """What ``limit`` changed, per DoF (only the DoFs it changed).

    Attributes:
        clamped: samples clamped to the joint limits.
        slewed: samples the slew limit held back.
        lag: the largest distance the slew limit held the DoF behind the clip [rad or m].
        held: the total time the slew limit held the DoF back [s].
        longest: the longest unbroken stretch of holding back [s].
    """

    clamped: dict[str, int] = field(default_factory=dict)
    slewed: dict[str, int] = field(default_factory=dict)
    lag: dict[str, float] = field(default_factory=dict)
    held: dict[str, float] = field(default_factory=dict)
    longest: dict[str, float] = field(default_factory=dict)


# ------------------------------------------------------------------------------- rig geometry


def _neutral_world_rotations(skeleton: Any) -> dict[str, np.ndarray]:
    """Rig joint name -> world orientation of its frame at q = 0 (3x3)."""
    out: dict[str, np.ndarray] = {}
    for name, j in skeleton_joints(skeleton).items():
        parent = np.eye(3) if j.parent is None else out[j.parent]
        out[name] = parent @ np.asarray(j.rotation, float)
    return out


def _split_rotation(m: np.ndarray, axes: Sequence[np.ndarray], where: str, file: str) -> np.ndarray:
    """Angles (n, k) [rad] with ``m = Rot(a1, q1) @ ... @ Rot(ak, qk)`` (best fit for k = 2)."""
    try:
        return split_rotation(m, list(axes))
    except ValueError as exc:
        raise MapError(file, where, f"angle retargeting cannot split this joint's rotation: {exc}") from None


_NO_TWEAK = DofTweak()


def _tweak(angles: np.ndarray, tweaks: Sequence[DofTweak]) -> np.ndarray:
    sign = np.array([t.sign * t.scale for t in tweaks])
    offset = np.array([t.offset for t in tweaks])
    return offset + sign * angles


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


def _violation(v: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return np.maximum(lower - v, 0) + np.maximum(v - upper, 0)


def _fit_turns(angles: np.ndarray, tweaks: Sequence[DofTweak], lower: np.ndarray,
               upper: np.ndarray) -> np.ndarray:
    """Angles (n, k) [rad] moved by whole turns to leave the DoF limits least (after the tweaks);
    DoFs without limits are unwrapped for continuity instead."""
    base = _wrap(angles)
    best = base.copy()
    best_cost = _violation(_tweak(base, tweaks), lower, upper)
    for turn in (-2 * np.pi, 2 * np.pi):
        cand = base + turn
        cost = _violation(_tweak(cand, tweaks), lower, upper)
        better = cost < best_cost - 1e-12
        best = np.where(better, cand, best)
        best_cost = np.minimum(cost, best_cost)
    free = ~(np.isfinite(lower) | np.isfinite(upper))
    if np.any(free):
        best[:, free] = np.unwrap(angles[:, free], axis=0)
    return best


#: |cos| of the middle angle of a 3-DoF joint below which the split of the outer two is taken
#: continuous from the previous frame: the gimbal lock (within 0.06 deg), where only their sum (or
#: difference) is defined
LOCK_COS = 1e-3


#: near the gimbal lock (|cos middle| < NEAR_LOCK) a frame whose exact split would move a DoF more than
#: JUMP [rad] from the previous frame is solved instead by a few regularised steps from it
NEAR_LOCK, JUMP, LOCK_DAMPING = 0.3, math.radians(10.0), 0.2


class _Continuity:
    """Per frame, the final values of a 3-DoF joint from the chosen exact split (see
    ``_choose_solution``): at the lock (|cos q2| < LOCK_COS) only ``q1 + s q3`` is defined, so move
    along that family to the split nearest the previous frame; near it (|cos q2| < NEAR_LOCK), where
    the exact split jumps by more than JUMP while the rotation barely moves, minimise
    ``|log(R(q)^T M)|^2 + LOCK_DAMPING^2 |q - q_prev|^2`` by Gauss-Newton from the previous frame
    instead (a little orientation error for continuity)."""

    def __init__(self, tweaks: Sequence[DofTweak], sign3: float, target: np.ndarray | None,
                 axes: Sequence[np.ndarray] | None) -> None:
        self.sign = [t.sign * t.scale for t in tweaks]
        self.offset = [t.offset for t in tweaks]
        self.family = abs(abs(self.sign[0]) - abs(self.sign[2])) < 1e-12
        self.k = sign3 * math.copysign(1.0, self.sign[0] * self.sign[2])
        self.target = target
        self.units = None if axes is None else [np.asarray(u, float) / np.linalg.norm(u) for u in axes]

    def __call__(self, i: int, v: list[float], prev: list[float]) -> list[float]:
        q2 = (v[1] - self.offset[1]) / self.sign[1]
        c = abs(math.cos(q2))
        if c >= NEAR_LOCK:
            return v
        if c < LOCK_COS and self.family:
            s = self.k * math.copysign(1.0, math.sin(q2))
            t = ((prev[0] - v[0]) - s * (prev[2] - v[2])) / 2
            v = [v[0] + t, v[1], v[2] - s * t]
        if self.target is None or self.units is None or \
                max(abs(v[0] - prev[0]), abs(v[1] - prev[1]), abs(v[2] - prev[2])) <= JUMP:
            return v
        from puppet.kinematics.transforms import rotation_log
        sign, offset, units = np.array(self.sign), np.array(self.offset), self.units
        start = (np.array(prev) - offset) / sign
        q = start.copy()
        lam2 = LOCK_DAMPING ** 2
        for _ in range(6):
            r = [rotations_about(u, np.array([a]))[0] for u, a in zip(units, q)]
            err = rotation_log((r[0] @ r[1] @ r[2]).T @ self.target[i])
            jac = np.stack([(r[1] @ r[2]).T @ units[0], r[2].T @ units[1], units[2]], axis=1)
            q = q + np.linalg.solve(jac.T @ jac + lam2 * np.eye(3), jac.T @ err - lam2 * (q - start))
        return (offset + sign * q).tolist()


def _choose_solution(angles: np.ndarray, tweaks: Sequence[DofTweak], lower: np.ndarray,
                     upper: np.ndarray, sign3: float = 1.0, target: np.ndarray | None = None,
                     axes: Sequence[np.ndarray] | None = None) -> np.ndarray:
    """Final DoF values (n, k): whole turns fitted to the limits and, of the two Tait-Bryan solutions
    of a 3-DoF joint, frame by frame the one that leaves the limits least plus stays nearest the
    previous frame's choice (1 rad of distance per rad outside the limits), so that the branch does
    not flip between frames; the first frame: least outside the limits, the principal one on a tie.
    At and near the gimbal lock, see ``_Continuity`` (``target``: the rotations split, (n, 3, 3))."""
    first = _fit_turns(angles, tweaks, lower, upper)
    if angles.shape[1] != 3:
        return _tweak(first, tweaks)
    alt = angles + np.array([np.pi, 0.0, np.pi])
    alt[:, 1] = np.pi - angles[:, 1]
    other = _fit_turns(alt, tweaks, lower, upper)
    t1, t2 = _tweak(first, tweaks), _tweak(other, tweaks)
    cost1 = _violation(t1, lower, upper).sum(axis=1).tolist()
    cost2 = _violation(t2, lower, upper).sum(axis=1).tolist()
    a1, a2 = t1.tolist(), t2.tolist()
    final: list[list[float]] = []
    keep = _Continuity(tweaks, sign3, target, axes)
    prev: list[float] | None = None
    for i, (x, y) in enumerate(zip(a1, a2)):   # plain floats: ~1 us a frame
        if prev is None:
            v = y if cost2[i] < cost1[i] - 1e-9 else x
        else:
            d1 = abs(x[0] - prev[0]) + abs(x[1] - prev[1]) + abs(x[2] - prev[2]) + cost1[i]
            d2 = abs(y[0] - prev[0]) + abs(y[1] - prev[1]) + abs(y[2] - prev[2]) + cost2[i]
            v = keep(i, y if d2 < d1 - 1e-12 else x, prev)
        final.append(v)
        prev = v
    return np.array(final)


@dataclass(frozen=True)
class ReferencePose:
    """The clip's reference pose: BVH joint -> world rotation (3x3, BVH world axes), and joint or
    ``"<joint>/end"`` -> world position [file units]."""

    rotations: dict[str, np.ndarray]
    positions: dict[str, np.ndarray]


def reference_pose(clip: BvhClip, mmap: MocapMap) -> ReferencePose:
    """The pose chosen by ``mocap.reference`` (the hierarchy's rest, or frame N with its position
    channels), with each mapped joint's ``reference`` channel values [deg] replacing the frame's."""
    n = mmap.reference_frame
    if n is not None and n >= clip.n_frames:
        raise MapError(mmap.file, "mocap.reference", f"frame {n} is past the clip's last frame "
                       f"({clip.n_frames - 1}; frames count from 0)")
    row = np.zeros(clip.frames.shape[1]) if n is None else clip.frames[n]
    overrides = {link.bvh: link.reference for link in mmap.joints if link.reference}
    rot: dict[str, np.ndarray] = {}
    pos: dict[str, np.ndarray] = {}
    for j in clip.joints:
        values = overrides.get(j.name, {})
        has_position = n is not None and any(c.endswith("position") for c in j.channels)
        r, t = np.eye(3), (np.zeros(3) if has_position else j.offset.astype(float))
        for k, ch in enumerate(j.channels):
            v = float(values.get(ch, row[j.first_channel + k]))
            if ch.endswith("rotation"):
                r = r @ axis_rotations(ch[0].lower(), np.radians([v]))[0]
            elif has_position:
                t["XYZ".index(ch[0])] = v
        if j.parent is None:
            rot[j.name], pos[j.name] = r, t
        else:
            rot[j.name] = rot[j.parent] @ r
            pos[j.name] = pos[j.parent] + rot[j.parent] @ t
        if j.end_site is not None:
            pos[f"{j.name}/end"] = pos[j.name] + rot[j.name] @ j.end_site
    return ReferencePose(rot, pos)


def smallest_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation (3x3) of least angle that turns direction ``a`` onto direction ``b``."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    if c < -1 + 1e-12:   # opposite: half a turn about any axis normal to a
        axis = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + (k @ k) / (1 + c)


def best_rotation(src: Sequence[np.ndarray], dst: Sequence[np.ndarray]) -> np.ndarray:
    """The rotation A (3x3) that best takes the directions ``src[i]`` onto ``dst[i]`` (least squares on
    unit vectors: Kabsch); the smallest rotation when they are all parallel; identity without any."""
    pairs = [(np.asarray(a, float), np.asarray(b, float)) for a, b in zip(src, dst)
             if np.linalg.norm(a) > 1e-9 and np.linalg.norm(b) > 1e-9]
    if not pairs:
        return np.eye(3)
    s = np.array([a / np.linalg.norm(a) for a, _ in pairs])
    d = np.array([b / np.linalg.norm(b) for _, b in pairs])
    u, sig, vt = np.linalg.svd(d.T @ s)
    if len(pairs) == 1 or sig[1] < 1e-6 * sig[0]:
        return smallest_rotation(s.sum(axis=0) if np.linalg.norm(s.sum(axis=0)) > 1e-9 else s[0],
                                 d.sum(axis=0) if np.linalg.norm(d.sum(axis=0)) > 1e-9 else d[0])
    fix = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(u @ vt)) or 1.0)])
    return u @ fix @ vt


def _rig_children(skeleton: Any) -> dict[str, list[str]]:
    children: dict[str, list[str]] = {name: [] for name in skeleton_joints(skeleton)}
    for name, j in skeleton_joints(skeleton).items():
        if j.parent is not None:
            children[j.parent].append(name)
    return children


def bone_alignments(clip: BvhClip, mmap: MocapMap, skeleton: Any,
                    ref: ReferencePose | None = None) -> dict[str, np.ndarray]:
    """Rig joint -> alignment rotation A_j (rig world, 3x3) for every mapped joint (see module doc)."""
    ref = reference_pose(clip, mmap) if ref is None else ref
    eye = {link.rig: np.eye(3) for link in mmap.joints}
    if mmap.align == "none":
        return eye
    joints = skeleton_joints(skeleton)
    children = _rig_children(skeleton)
    rig_pos = {k: T[:3, 3] for k, T in skeleton.fk(skeleton.neutral()).items()}
    driven = {link.rig: link for link in mmap.joints}
    p = mmap.world_axes
    out = {}
    for name in joints:   # depth-first: a parent's alignment is known before its children's
        if name not in driven:
            continue
        link = driven[name]
        if link.axes is not None or link.bvh not in ref.positions:
            out[name] = np.eye(3)
            continue
        here_rig, here_bvh = rig_pos[name], ref.positions[link.bvh]
        src, dst = [], []
        stack = list(children[name])
        while stack:
            c = stack.pop()
            if c in driven:
                if driven[c].bvh in ref.positions:
                    src.append(p @ (ref.positions[driven[c].bvh] - here_bvh))
                    dst.append(rig_pos[c] - here_rig)
                continue
            stack.extend(children[c])
        if src:
            out[name] = best_rotation(src, dst)
            continue
        # the last mapped joint of a limb (hand, foot, head): the mapped ancestor's alignment, so its
        # angle to the parent bone is the reference pose's (a puppet's foot or hand need not point
        # like a human's)
        anc = joints[name].parent
        while anc is not None and anc not in driven:
            anc = joints[anc].parent
        out[name] = out.get(anc, np.eye(3)) if anc is not None else np.eye(3)
    return out


def _check_links(clip: BvhClip, mmap: MocapMap, skeleton: Any) -> None:
    joints = skeleton_joints(skeleton)
    seen = set()
    for link in mmap.joints:
        key = f"mocap.joints.{link.rig}"
        if link.rig not in joints:
            raise MapError(mmap.file, key, "unknown rig joint", joints)
        if link.rig in seen:  # pragma: no cover - YAML mappings cannot repeat keys
            raise MapError(mmap.file, key, "mapped twice")
        seen.add(link.rig)
        if link.bvh not in clip.joint_names:
            raise MapError(mmap.file, f"{key}.bvh", f"unknown BVH joint {link.bvh!r}", clip.joint_names)
        bj = clip.joint(link.bvh)
        if not bj.rotation_channels and joints[link.rig].dofs:
            raise MapError(mmap.file, f"{key}.bvh", f"BVH joint {link.bvh!r} has no rotation channels")
        for ch in link.reference:
            if ch not in bj.rotation_channels:
                raise MapError(mmap.file, f"{key}.reference.{ch}", "not a rotation channel of "
                               f"{link.bvh!r}", bj.rotation_channels)
        own = [d.name for d in joints[link.rig].dofs if d.kind == "rotation"]
        if not own and joints[link.rig].dofs:
            raise MapError(mmap.file, key, "the rig joint has no rotation DoF to drive (only a fixed "
                           "joint may be mapped without DoFs, as the anchor of its descendants)")
        for dof in link.dofs:
            if dof not in own:
                raise MapError(mmap.file, f"{key}.dofs.{dof}", "not a rotation DoF of this joint", own)


def retarget_angles(clip: BvhClip, mmap: MocapMap, skeleton: Any,
                    q_base: np.ndarray | None = None,
                    links: Sequence[JointLink] | None = None) -> Trajectory:
    """Joint-angle retargeting of every frame (see module doc); undriven DoFs keep ``q_base``.

    Args:
        clip: the capture.
        mmap: the map (its ``joints`` are used, or ``links``).
        skeleton: the rig's ``Skeleton``.
        q_base: values [rad or m] for DoFs the map does not drive (default: neutral).
    Returns:
        a ``Trajectory`` at the clip's frame times; limits are not applied (see ``limit``).
    """
    links = tuple(mmap.joints if links is None else links)
    _check_links(clip, mmap, skeleton)
    joints = skeleton_joints(skeleton)
    names = tuple(skeleton.dof_names)
    col = {n: i for i, n in enumerate(names)}
    base = np.asarray(skeleton.neutral() if q_base is None else q_base, float)
    q = np.tile(base, (clip.n_frames, 1))
    w_rig = _neutral_world_rotations(skeleton)
    ref = reference_pose(clip, mmap)
    align = bone_alignments(clip, mmap, skeleton, ref)
    driven = {link.rig: link for link in mmap.joints}
    p = mmap.world_axes
    plans = []
    for link in links:
        key = f"mocap.joints.{link.rig}"
        anc = joints[link.rig].parent
        while anc is not None and anc not in driven:
            anc = joints[anc].parent
        bvh_anc = driven[anc].bvh if anc is not None else None
        path = clip.path_to_root(link.bvh)  # b ... root
        if bvh_anc is not None:
            if bvh_anc not in path[1:]:
                raise MapError(mmap.file, f"{key}.bvh", f"BVH joint {link.bvh!r} must descend from "
                               f"{bvh_anc!r}, which drives the rig ancestor {anc!r}")
            path = path[: path.index(bvh_anc)]
        plans.append((link, key, anc, bvh_anc, path))
    uses: dict[str, int] = {}
    for _link, _key, _anc, _bvh_anc, path in plans:
        for name in path:
            uses[name] = uses.get(name, 0) + 1
    cache: dict[str, np.ndarray] = {}

    def local(name: str) -> np.ndarray:   # cached while another link still needs it (long clips)
        r = cache.get(name)
        if r is None:
            r = clip.local_rotations(name)
        uses[name] -= 1
        if uses[name] > 0:
            cache[name] = r
        else:
            cache.pop(name, None)
        return r

    for link, key, anc, bvh_anc, path in plans:
        rot = [d for d in joints[link.rig].dofs if d.kind == "rotation"]
        if not rot:  # a fixed joint: only the reference frame of its descendants
            for name in path:
                local(name)
            continue
        rel: np.ndarray | None = None
        for name in reversed(path):  # from just below c down to b
            rel = local(name) if rel is None else rel @ local(name)
        assert rel is not None
        if link.axes is not None:
            g_c = ref.rotations[bvh_anc] if bvh_anc is not None else np.eye(3)
            rel0 = g_c.T @ ref.rotations[link.bvh]
            m = link.axes @ rel @ (link.axes @ rel0).T
        else:
            l_a = align[str(anc)] @ p @ ref.rotations[bvh_anc] @ p.T if bvh_anc is not None else np.eye(3)
            l_j = align[link.rig] @ p @ ref.rotations[link.bvh] @ p.T
            w_j = w_rig[link.rig]
            m = (w_j.T @ l_a @ p) @ rel @ (p.T @ l_j.T @ w_j)
        del rel
        angles = _split_rotation(m, [d.axis for d in rot], key, mmap.file)
        tweaks = [link.dofs.get(d.name, _NO_TWEAK) for d in rot]
        idx = [col[d.name] for d in rot]
        sign3 = float(np.sign(np.cross(rot[0].axis, rot[1].axis) @ rot[2].axis)) if len(rot) == 3 else 1.0
        values = _choose_solution(angles, tweaks, skeleton.lower[idx], skeleton.upper[idx], sign3,
                                  m if len(rot) == 3 else None, [d.axis for d in rot])
        del m
        q[:, idx] = values
    return Trajectory(names, clip.times(), q)


# --------------------------------------------------------------------------------------- IK mode


def _tree_path_length(parents: Mapping[str, str | None], lengths: Mapping[str, float], a: str,
                      b: str) -> float:
    """Sum of edge lengths on the tree path between nodes a and b (edge = node to its parent)."""
    def up(n: str) -> list[str]:
        chain: list[str] = [n]
        while parents[chain[-1]] is not None:
            chain.append(parents[chain[-1]])  # type: ignore[arg-type]
        return chain

    ua, ub = up(a), up(b)
    common = next(n for n in ua if n in set(ub))
    return float(sum(lengths[n] for n in ua[: ua.index(common)]) +
                 sum(lengths[n] for n in ub[: ub.index(common)]))


def _rig_tree(skeleton: Any) -> tuple[dict[str, str | None], dict[str, float]]:
    parents: dict[str, str | None] = {}
    lengths: dict[str, float] = {}
    for name, j in skeleton_joints(skeleton).items():
        parents[name], lengths[name] = j.parent, float(np.linalg.norm(j.offset))
    for e in skeleton.effectors:
        parents[e.name], lengths[e.name] = e.joint, float(np.linalg.norm(e.offset))
    return parents, lengths


def _bvh_tree(clip: BvhClip) -> tuple[dict[str, str | None], dict[str, float]]:
    parents: dict[str, str | None] = {}
    lengths: dict[str, float] = {}
    for j in clip.joints:
        parents[j.name], lengths[j.name] = j.parent, float(np.linalg.norm(j.offset))
        if j.end_site is not None:
            parents[f"{j.name}/end"], lengths[f"{j.name}/end"] = j.name, float(np.linalg.norm(j.end_site))
    return parents, lengths


@dataclass(frozen=True)
class EffectorTargets:
    """Per-frame world targets for rig effectors: positions [m] (n, 3), orientations (n, 3, 3) for the
    effectors with ``orientation: true``, and the scales used [m per file unit]."""

    times: np.ndarray
    positions: dict[str, np.ndarray]
    scales: dict[str, float]
    orientations: dict[str, np.ndarray] = field(default_factory=dict)


def effector_targets(clip: BvhClip, mmap: MocapMap, skeleton: Any,
                     via_positions: Mapping[str, np.ndarray] | None = None) -> EffectorTargets:
    """Rig-world targets of the mapped effectors for every frame.

    Frames: capture points are taken relative to the BVH anchor joint, in the anchor's own frame turned
    to its orientation at the reference pose (``mocap.reference``; a performer who turns or walks stays
    in place), mapped to rig axes by P (``world_axes``, BVH world -> rig world) and placed at the rig
    anchor frame's position at neutral (rig world frame, metres):

    - without ``via``: ``target = p_anchor + s * P d(point)``, s = rig chain length anchor -> effector
      over the BVH chain length anchor -> point (or the effector's ``scale``);
    - with ``via`` (a limb root such as the shoulder, measured in the same anchor frame): the limb root
      lands on the rig's limb root at neutral, moved by the capture's displacement of its own limb
      root from the reference pose (scaled by the anchor -> root chain ratio), and the limb is added
      scaled by the root -> effector chain ratio (or ``scale``): the puppet's own proportions, limb by
      limb. ``via_positions`` (rig frame -> (n, 3) [m]) replaces the limb root's place (hybrid mode:
      where the angle-driven trunk puts the puppet's shoulder).
    - ``orientation: true``: the target orientation is the rotation of the BVH joint carrying the
      point from the reference pose, in the same frame, applied to the rig effector's neutral
      orientation after the bone alignment (the last segment's direction at the reference pose onto
      the rig's at neutral).
    """
    file = mmap.file
    world = clip.world_transforms()
    if mmap.anchor_bvh not in world:
        raise MapError(file, "mocap.anchor.bvh", f"unknown BVH joint {mmap.anchor_bvh!r}", clip.joint_names)
    r_a, p_a = world[mmap.anchor_bvh]
    rparents, rlengths = _rig_tree(skeleton)
    bparents, blengths = _bvh_tree(clip)
    if mmap.anchor_rig not in rparents:
        raise MapError(file, "mocap.anchor.rig", f"unknown rig frame {mmap.anchor_rig!r}", rparents)
    neutral = skeleton.fk(skeleton.neutral())
    rig_rest = {k: v[:3, 3] for k, v in neutral.items()}
    ref = reference_pose(clip, mmap)
    p = mmap.world_axes
    # the anchor frame at t, turned to the anchor's reference orientation: v_ref = C(t) v_world
    turn = ref.rotations[str(mmap.anchor_bvh)][None] @ np.swapaxes(r_a, 1, 2)

    def auto_scale(key: str, bvh_a: str, bvh_b: str, rig_a: str, rig_b: str) -> float:
        bl = _tree_path_length(bparents, blengths, bvh_a, bvh_b)
        rl = _tree_path_length(rparents, rlengths, rig_a, rig_b)
        if bl <= 0:
            raise MapError(file, key, f"auto scale: BVH points {bvh_a!r} and {bvh_b!r} coincide")
        return rl / bl

    def segment(a: str, b: str) -> np.ndarray:  # BVH b - a in the turned anchor frame, shape (n, 3)
        return np.einsum("nij,nj->ni", turn, world[b][1] - world[a][1])

    positions, scales, orientations = {}, {}, {}
    for link in mmap.effectors:
        key = f"mocap.effectors.{link.effector}"
        if link.effector not in rparents:
            raise MapError(file, key, "unknown rig effector or joint frame", rparents)
        if link.bvh not in world:
            raise MapError(file, f"{key}.bvh", f"unknown BVH joint or end site {link.bvh!r}", list(world))
        start_bvh, start_rig = str(mmap.anchor_bvh), str(mmap.anchor_rig)
        base = np.broadcast_to(rig_rest[start_rig], (clip.n_frames, 3))
        if link.via_bvh is not None:
            if link.via_bvh not in clip.joint_names:
                raise MapError(file, f"{key}.via.bvh", f"unknown BVH joint {link.via_bvh!r}", clip.joint_names)
            if link.via_rig not in rparents:
                raise MapError(file, f"{key}.via.rig", f"unknown rig frame {link.via_rig!r}", rparents)
            via_rig = str(link.via_rig)
            if via_positions is not None and via_rig in via_positions:
                base = np.asarray(via_positions[via_rig], float)
            else:
                s0 = auto_scale(f"{key}.via", start_bvh, link.via_bvh, start_rig, via_rig)
                moved = segment(start_bvh, link.via_bvh) - (ref.positions[link.via_bvh] -
                                                             ref.positions[start_bvh])
                base = rig_rest[via_rig] + s0 * moved @ p.T
            start_bvh, start_rig = link.via_bvh, via_rig
        scale = link.scale
        if scale is None:
            scale = auto_scale(key, start_bvh, link.bvh, start_rig, link.effector)
        positions[link.effector] = base + scale * segment(start_bvh, link.bvh) @ p.T
        scales[link.effector] = float(scale)
        if link.orientation:
            carrier = link.bvh[:-4] if link.bvh.endswith("/end") else link.bvh
            root = carrier if link.bvh.endswith("/end") else bparents[carrier]
            src = ref.positions[link.bvh] - ref.positions[root] if root is not None else np.zeros(3)
            rig_parent = rparents[link.effector]
            dst = rig_rest[link.effector] - (rig_rest[rig_parent] if rig_parent is not None else 0.0)
            align = best_rotation([p @ src], [dst]) if mmap.align == "bones" else np.eye(3)
            delta = p @ (turn @ world[carrier][0] @ ref.rotations[carrier].T) @ p.T
            orientations[link.effector] = delta @ (align.T @ neutral[link.effector][:3, :3])
    return EffectorTargets(clip.times(), positions, scales, orientations)


IKSolver = Callable[..., Any]


@dataclass(frozen=True)
class TrackResult:
    """What ``track_ik`` returns: ``q`` [rad or m] per frame, and per frame the worst position error
    [m] and worst orientation error [rad] (0 without orientation targets)."""

    q: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray


#: temporal regularisation of IK retargeting: [m of effector error per rad of joint motion] per frame
SMOOTHNESS = 0.03


def track_ik(skeleton: Any, targets: EffectorTargets, q_start: np.ndarray, *,
             weights: Mapping[str, float] | None = None, locked: Sequence[str] = (),
             q_locked: np.ndarray | None = None, smoothness: float = SMOOTHNESS,
             orientation_weight: float = 0.2, iterations: int = 2, max_step: float = 0.1) -> TrackResult:
    """IK over a clip with temporal regularisation: each frame minimises

        sum_e w_e |p_e(q) - p*_e|^2 + (orientation_weight^2 w_e |log(R*_e R_e^T)|^2)
            + smoothness^2 |q - q_prev|^2

    by ``iterations`` damped Gauss-Newton steps from the previous frame's solution (the first frame
    from ``solve_ik`` started at ``q_start``), each step scaled down to move no DoF more than
    ``max_step`` [rad or m] and clipped into the joint limits. The last term keeps DoFs the targets
    barely constrain (the waist behind two hands, a near-straight arm) where they were instead of
    letting them swing: with a fixed number of steps the solution is a smooth function of the
    targets (a 1e-9 deg change of the input moves it by a like amount) while they are in reach.

    Args:
        skeleton: the rig's ``Skeleton``.
        targets: per-frame positions [m] (and orientations) in the rig world frame.
        q_start: the configuration before the first frame [rad or m].
        weights: effector -> weight (default 1).
        locked: DoF names that IK does not move (they keep ``q_start``, or ``q_locked`` per frame).
        q_locked: (n, dofs) values for the locked DoFs per frame (hybrid mode: the angle-driven trunk).
        smoothness: [m/rad] the weight of staying close to the previous frame.
    """
    names = list(targets.positions)
    n = len(targets.times)
    w = {e: float((weights or {}).get(e, 1.0)) for e in names}
    lower, upper = np.asarray(skeleton.lower, float), np.asarray(skeleton.upper, float)
    locked_idx = {skeleton.index(d) for d in locked}
    free = np.array([i for i in range(skeleton.n) if i not in locked_idx], dtype=int)
    q = np.clip(np.asarray(q_start, float).copy(), lower, upper)
    out = np.empty((n, skeleton.n))
    perr, oerr = np.zeros(n), np.zeros(n)
    mu2 = float(smoothness) ** 2
    from puppet.kinematics.transforms import rotation_error
    ow = float(orientation_weight)
    for i in range(n):
        if q_locked is not None and locked_idx:
            idx = sorted(locked_idx)
            q[idx] = np.clip(q_locked[i, idx], lower[idx], upper[idx])
        if i == 0:   # from q_start, maybe far away: a full solve (solve_ik), then the steps below
            from puppet.kinematics.ik import solve_ik
            first: dict[str, Any] = {}
            for e in names:
                if e in targets.orientations:
                    pose = np.eye(4)
                    pose[:3, :3], pose[:3, 3] = targets.orientations[e][0], targets.positions[e][0]
                    first[e] = pose
                else:
                    first[e] = targets.positions[e][0]
            q = np.asarray(solve_ik(skeleton, first, q0=q, weights=w, locked=tuple(
                skeleton.dof_names[k] for k in sorted(locked_idx)), restarts=0, max_iterations=100,
                orientation_weight=ow).q, float)
        prev = q.copy()
        # a fixed number of steps (a stopping test would make the result jump with the input)
        for _ in range(iterations):
            frames = skeleton.fk(q)
            rows, errs = [], []
            for e in names:
                sw = np.sqrt(w[e])
                orient = e in targets.orientations
                jac = skeleton.jacobian(q, e, "pose" if orient else "position")
                rows.append(sw * jac[:3])
                errs.append(sw * (targets.positions[e][i] - frames[e][:3, 3]))
                if orient:
                    rows.append(sw * ow * jac[3:])
                    errs.append(sw * ow * rotation_error(targets.orientations[e][i], frames[e][:3, :3]))
            jm = np.vstack(rows)[:, free]
            err = np.concatenate(errs)
            h = jm.T @ jm + mu2 * np.eye(len(free))
            g = jm.T @ err - mu2 * (q[free] - prev[free])
            dq = np.linalg.solve(h, g)
            longest = float(np.max(np.abs(dq), initial=0.0))
            if longest > max_step:   # a continuous cap: far (or unreachable) targets do not overshoot
                dq *= max_step / longest
            q[free] = np.clip(q[free] + dq, lower[free], upper[free])
        frames = skeleton.fk(q)
        perr[i] = max(float(np.linalg.norm(targets.positions[e][i] - frames[e][:3, 3])) for e in names)
        if targets.orientations:
            oerr[i] = max(float(np.linalg.norm(rotation_error(targets.orientations[e][i], frames[e][:3, :3])))
                          for e in targets.orientations)
        out[i] = q
    return TrackResult(out, perr, oerr)


def _locked_dofs(mmap: MocapMap, skeleton: Any) -> list[str]:
    """``mocap.locked`` as DoF names (a joint name stands for all its DoFs)."""
    joints = skeleton_joints(skeleton)
    names = list(skeleton.dof_names)
    out: list[str] = []
    for item in mmap.locked:
        if item in names:
            out.append(item)
        elif item in joints:
            out.extend(d.name for d in joints[item].dofs)
        else:
            raise MapError(mmap.file, "mocap.locked", f"unknown DoF or joint {item!r}",
                           names + list(joints))
    return out


def _clip_targets(targets: EffectorTargets) -> dict[str, np.ndarray]:
    """``solve_ik_batch``'s layout: effector -> (frames, 3) positions [m] or (frames, 4, 4) poses."""
    out: dict[str, np.ndarray] = {}
    for name, pos in targets.positions.items():
        rot = targets.orientations.get(name)
        if rot is None:
            out[name] = np.asarray(pos, float)
        else:
            poses = np.zeros((len(pos), 4, 4))
            poses[:, :3, :3], poses[:, :3, 3], poses[:, 3, 3] = rot, pos, 1.0
            out[name] = poses
    return out


def retarget_ik(clip: BvhClip, mmap: MocapMap, skeleton: Any, solve: IKSolver | None = None,
                q0: np.ndarray | None = None,
                **ik_options: Any) -> tuple[Trajectory, np.ndarray, EffectorTargets]:
    """IK retargeting of every frame (modes ``ik`` and ``hybrid``).

    Default (``solve=None``): ``track_ik`` with the map's ``weights`` and ``locked`` DoFs and temporal
    regularisation (``smoothness`` in ``ik_options``, default ``SMOOTHNESS``). In mode ``hybrid`` the
    map's ``joints`` are retargeted by angles first (trunk, head), their DoFs are locked to those values
    and limb roots given with ``via`` are placed where that trunk puts them; IK solves the rest.

    With a ``solve`` function (``solve_ik(skeleton, targets, q0=..., **options)`` returning ``q`` and
    ``position_error``), every frame is solved by it instead, warm-started from the last frame
    (``weights`` and ``locked`` passed through). ``solve=solve_ik_batch`` solves the whole clip in one
    call (``puppet.kinematics.solve_ik_batch``: each frame from the previous one's solution, the compiled
    kernel when numba is installed); in mode ``hybrid``, whose locked trunk changes from frame to frame,
    the frames are solved one by one by ``solve_ik`` instead.

    Returns:
        (trajectory, per-frame worst position error [m], the targets used).
    """
    q_start = np.asarray(skeleton.neutral() if q0 is None else q0, float)
    locked = _locked_dofs(mmap, skeleton)
    q_locked = None
    via_positions = None
    if mmap.mode == "hybrid":
        angles = retarget_angles(clip, mmap, skeleton, q_base=q_start)
        joints = skeleton_joints(skeleton)
        driven = [d.name for link in mmap.joints for d in joints[link.rig].dofs if d.kind == "rotation"]
        locked = list(dict.fromkeys(locked + driven))
        q_locked = angles.q
        vias = {str(e.via_rig) for e in mmap.effectors if e.via_rig is not None}
        if vias:
            fk = [skeleton.fk(row) for row in angles.q]
            via_positions = {v: np.array([f[v][:3, 3] for f in fk]) for v in vias}
    targets = effector_targets(clip, mmap, skeleton, via_positions)
    if solve is None:
        result = track_ik(skeleton, targets, q_start, weights=mmap.weights, locked=locked, q_locked=q_locked,
                          **ik_options)
        return Trajectory(tuple(skeleton.dof_names), clip.times(), result.q), result.position_error, targets
    q = q_start.copy()
    out = np.empty((clip.n_frames, len(q)))
    errors = np.empty(clip.n_frames)
    options = dict(ik_options)
    if mmap.weights:
        options.setdefault("weights", dict(mmap.weights))
    if locked:
        options.setdefault("locked", tuple(locked))
    from puppet.kinematics import solve_ik, solve_ik_batch
    if solve is solve_ik_batch:
        if q_locked is None:
            batch = solve_ik_batch(skeleton, _clip_targets(targets), q0=q, **options)
            return Trajectory(tuple(skeleton.dof_names), clip.times(), batch.q), batch.position_error, targets
        solve = solve_ik
    for i in range(clip.n_frames):
        frame_targets: dict[str, Any] = {name: pos[i] for name, pos in targets.positions.items()}
        for name, rot in targets.orientations.items():
            pose = np.eye(4)
            pose[:3, :3], pose[:3, 3] = rot[i], targets.positions[name][i]
            frame_targets[name] = pose
        if q_locked is not None:
            q[[skeleton.index(d) for d in locked]] = q_locked[i, [skeleton.index(d) for d in locked]]
        solved = solve(skeleton, frame_targets, q0=q, **options)
        q = np.asarray(solved.q, float)
        out[i] = q
        errors[i] = float(np.max(np.atleast_1d(solved.position_error)))
    return Trajectory(tuple(skeleton.dof_names), clip.times(), out), errors, targets


# ------------------------------------------------------------------------------- resample, limit


def resample(traj: Trajectory, rate: float) -> Trajectory:
    """Linear resampling at ``rate`` [Hz] from 0 to the last sample time (inclusive when it falls on it)."""
    if not (np.isfinite(rate) and rate > 0):
        raise ConfigError("resample", "rate", f"must be a positive number of Hz, got {rate!r}")
    n = int(np.floor(traj.duration * rate + 1e-9)) + 1
    times = np.arange(n) / rate
    q = np.empty((n, traj.q.shape[1]))
    for k in range(traj.q.shape[1]):
        q[:, k] = np.interp(times, traj.times, traj.q[:, k])
    return Trajectory(traj.dof_names, times, q)


def limit(traj: Trajectory, lower: np.ndarray, upper: np.ndarray,
          max_velocity: np.ndarray | None = None, start: np.ndarray | None = None
          ) -> tuple[Trajectory, LimitReport]:
    """Clamp to [lower, upper] and slew-limit to ``max_velocity`` [unit/s] per DoF.

    ``start`` (default: the first clamped sample) is where the slew limiter begins; the result never
    leaves the limits and never moves faster than ``max_velocity`` between samples. The report says,
    per DoF, how far (``lag``) and how long (``held``, ``longest``) the slew limit held it back.
    """
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    q = np.clip(traj.q, lower, upper)
    clamped = np.count_nonzero(q != traj.q, axis=0)
    k = q.shape[1]
    slewed = np.zeros(k, dtype=int)
    lag, held, longest, run = np.zeros(k), np.zeros(k), np.zeros(k), np.zeros(k)
    if max_velocity is not None and len(q):
        vmax = np.asarray(max_velocity, float)
        prev = np.clip(q[0] if start is None else np.asarray(start, float), lower, upper)
        dts = np.diff(traj.times, prepend=traj.times[0])
        period = float(np.median(np.diff(traj.times))) if len(q) > 1 else 0.0
        for i in range(len(q)):
            step = vmax * dts[i]
            want = q[i]
            got = np.clip(want, prev - step, prev + step)
            back = got != want
            slewed += back
            lag = np.maximum(lag, np.abs(want - got))
            held += back * period
            run = np.where(back, run + period, 0.0)
            longest = np.maximum(longest, run)
            q[i] = got
            prev = got
    names = traj.dof_names
    report = LimitReport({n: int(c) for n, c in zip(names, clamped) if c},
                         {n: int(c) for n, c in zip(names, slewed) if c},
                         {n: float(v) for n, v, c in zip(names, lag, slewed) if c},
                         {n: float(v) for n, v, c in zip(names, held, slewed) if c},
                         {n: float(v) for n, v, c in zip(names, longest, slewed) if c})
    return Trajectory(names, traj.times.copy(), q), report


def stretch(traj: Trajectory, factor: float) -> Trajectory:
    """The same motion ``factor`` times slower (sample times multiplied by it)."""
    return Trajectory(traj.dof_names, traj.times * float(factor), traj.q)


def needed_stretch(traj: Trajectory, lower: np.ndarray, upper: np.ndarray, max_velocity: np.ndarray,
                   max_acceleration: np.ndarray | None = None) -> float:
    """The least factor >= 1 that slows ``traj`` (clamped to the limits) to within ``max_velocity``
    [unit/s] and ``max_acceleration`` [unit/s^2] between its samples (velocity scales as 1/k,
    acceleration as 1/k^2)."""
    q = np.clip(traj.q, lower, upper)
    if len(q) < 2:
        return 1.0
    dt = np.diff(traj.times)
    v = np.diff(q, axis=0) / dt[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        k = float(np.nanmax(np.where(np.isfinite(max_velocity), np.abs(v).max(axis=0) / max_velocity, 0.0)))
        if max_acceleration is not None and len(q) > 2:
            a = np.diff(v, axis=0) / dt[1:, None]
            ka = np.where(np.isfinite(max_acceleration), np.abs(a).max(axis=0) / max_acceleration, 0.0)
            k = max(k, float(np.sqrt(np.nanmax(ka))))
    return max(1.0, k)


# ------------------------------------------------------------------------------------ one call


#: ``time_stretch="auto"`` slows a clip at most this much (a jump in the motion cannot be slowed away)
MAX_STRETCH = 4.0

#: IK options used for retargeting unless given: warm-started frames need few iterations; no restarts
IK_DEFAULTS: dict[str, Any] = {"restarts": 0, "max_iterations": 6, "position_tolerance": 1e-3}


@dataclass(frozen=True)
class RetargetResult:
    """The outcome of ``retarget_clip``.

    Attributes:
        trajectory: resampled to the control rate, clamped to the limits and slew-limited [rad or m].
        raw: at the clip's own frame times, before resampling and limits.
        report: what the limiter changed.
        ik_error: per clip frame, the worst effector position error [m] (IK mode), else ``None``.
        scales: effector -> scale used [m per BVH unit] (IK mode).
        stretch: how many times slower than the clip the trajectory plays (``time_stretch``).
    """

    trajectory: Trajectory
    raw: Trajectory
    report: LimitReport
    ik_error: np.ndarray | None = None
    scales: dict[str, float] = field(default_factory=dict)
    stretch: float = 1.0


def retarget_clip(clip: BvhClip, mmap: MocapMap, rig: Any, rate: float = 50.0, *,
                  start: np.ndarray | None = None, solve: IKSolver | None = None,
                  time_stretch: float | str | None = None, **ik_options: Any) -> RetargetResult:
    """Retarget a clip onto a ``Rig`` (by the map's mode), resample to ``rate`` [Hz], respect limits.

    Undriven DoFs hold the rig's rest pose; limits are the skeleton's; slew limits are the rig's
    ``safety.max_velocity`` (servo-driven DoFs). ``start`` is the configuration the slew limiter starts
    from (default: the first retargeted frame). Playing it live, the safety layer still applies
    (acceleration limits too). IK and hybrid modes use ``track_ik`` (``ik_options``: smoothness,
    orientation_weight, iterations), or ``solve`` (e.g. ``solve_ik``) with ``IK_DEFAULTS`` updated by
    ``ik_options``. ``time_stretch``: a factor >= 1 that slows the clip, or ``"auto"``: the least one
    that keeps every DoF within its velocity and acceleration limits, so the limiter and the safety
    layer hold nothing back (at most ``MAX_STRETCH``; the report then shows what is still held back).
    """
    skeleton = rig.skeleton
    if mmap.rig is not None and getattr(rig, "name", None) not in (None, mmap.rig):
        raise MapError(mmap.file, "mocap.rig", f"this map is for rig {mmap.rig!r}, not {rig.name!r}")
    rest = np.asarray(rig.rest(), float)
    ik_error = None
    scales: dict[str, float] = {}
    if mmap.mode == "angles":
        raw = retarget_angles(clip, mmap, skeleton, q_base=rest)
    else:
        options = dict(ik_options) if solve is None else {**IK_DEFAULTS, **ik_options}
        raw, ik_error, targets = retarget_ik(clip, mmap, skeleton, solve, q0=rest, **options)
        scales = targets.scales
    vmax = np.array([rig.safety.max_velocity.get(n, np.inf) for n in skeleton.dof_names], float)
    amax = np.array([rig.safety.max_acceleration.get(n, np.inf) for n in skeleton.dof_names], float)
    factor = 1.0
    if time_stretch == "auto":
        for _ in range(8):   # resampling moves the peaks a little: check on what the limiter sees
            sampled = resample(stretch(raw, factor), rate)
            more = needed_stretch(sampled, skeleton.lower, skeleton.upper, vmax, amax)
            if more <= 1.0 + 1e-9 or factor >= MAX_STRETCH:
                break
            factor = min(factor * more * 1.001, MAX_STRETCH)
    elif time_stretch is not None:
        factor = float(time_stretch)
        if not (np.isfinite(factor) and factor >= 1.0):
            raise ConfigError("--time-stretch", "", f"must be 'auto' or a factor >= 1, got {time_stretch!r}")
    traj, report = limit(resample(stretch(raw, factor), rate), skeleton.lower, skeleton.upper, vmax,
                         start=start)
    return RetargetResult(traj, raw, report, ik_error, scales, factor)
