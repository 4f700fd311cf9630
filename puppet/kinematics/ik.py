"""Multi-effector inverse kinematics: damped least squares on an SVD, with limits and a rest-pose pull.

``solve_ik(skeleton, targets, q0=None, **options) -> IKResult``

Method (Levenberg-Marquardt flavoured damped least squares):
    1. Stack the weighted residuals of all targets: position ``w (p* - p)`` [m] and, for pose targets,
       orientation ``w * orientation_weight * log(R* R^T)`` [rad, world frame]; for aim targets
       (``puppet.kinematics.aim.Aim``) ``w * orientation_weight * (u_hat - a_w)`` in place of the position
       rows; the Jacobian rows alike.
    2. Active set: DoFs on a limit whose gradient points outwards (and DoFs with lower == upper) are
       taken out of the step; a rotation whose range spans a full turn wraps around instead.
    3. Step ``dq = V diag(s / (s^2 + (lambda s_max)^2)) U^T e`` from the SVD of the active Jacobian (no
       normal equations, no explicit inverse), plus ``(I - J+ J) k (rest - q)`` while far from the goal
       (at most half as long as the task step), scaled so that no DoF moves more than ``max_step``;
       every iterate is clipped into the joint limits.
    4. Accept the step if the weighted error decreased (lambda halves); otherwise drop the null-space
       term and grow lambda 4x, and retry. The first lambda is small when the expected step is short.
    5. When an attempt stalls (the worst relative error stops shrinking, lambda saturates or the budget
       is spent), restart from a seeded random q inside the limits, on odd restarts only for the DoFs that
       move the targets still missed; keep the best attempt.

DoFs that move none of the targets, and the ``locked`` ones, are left at their ``q0`` value; locked
DoFs are taken out of the problem altogether (no Jacobian columns, no state entries).
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from typing import NamedTuple, TypeVar

import numpy as np
import numpy.typing as npt

from puppet.errors import KinematicsError, UnknownNameError
from puppet.kinematics.aim import AIM_POINT, TARGET_KINDS, Aim, aim_one, aim_rows
from puppet.kinematics.backend import BACKENDS
from puppet.kinematics.backend import kernel as _kernel_for
from puppet.kinematics.chain import Chain, forward_batch
from puppet.kinematics.skeleton import Skeleton
from puppet.kinematics.transforms import _log3, rotation_log_batch

__all__ = ["solve_ik", "IKResult", "IKOptions", "TargetResidual", "Aim"]

_T = TypeVar("_T")


@dataclass(frozen=True)
class IKOptions:
    """Options of ``solve_ik`` (pass them as keyword arguments).

    Attributes:
        weights: target name -> weight (default 1.0 each); a higher weight wins when targets conflict.
        orientation_weight: scale of orientation (pose and aim) residuals against position residuals [m/rad].
        position_tolerance: convergence threshold on every position error [m].
        orientation_tolerance: convergence threshold on every orientation or aim error [rad].
        max_iterations: linearisations per attempt (the first attempt and each restart).
        restarts: how many random restarts may follow a stalled first attempt.
        damping: initial damping lambda, relative to the largest singular value of the weighted Jacobian
            (so it does not depend on the rig's size); adapted on the way (Levenberg-Marquardt).
        max_step: largest change of any DoF per iteration [rad or m].
        null_space_gain: fraction of ``rest - q`` added per iteration in the null space (0 disables).
        rest: the q the null space pulls toward [rad or m] (default ``skeleton.rest``).
        seed: seed of the restart generator (results are deterministic for a given seed).
        locked: names of DoFs that keep their ``q0`` value; they are excluded from the solve (stored
            as a tuple; unknown names raise ``UnknownNameError`` in ``solve_ik``).
        backend: ``"auto"`` (the compiled kernel when numba imports, unless ``PUPPET_IK_BACKEND=numpy``),
            ``"numpy"`` (the pure-numpy reference) or ``"numba"`` (an error without numba).
    """

    weights: Mapping[str, float] | None = None
    orientation_weight: float = 0.2
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-3
    max_iterations: int = 100
    restarts: int = 20
    damping: float = 0.5
    max_step: float = 2.0
    null_space_gain: float = 0.1
    rest: npt.ArrayLike | None = None
    seed: int = 0
    locked: Iterable[str] = ()
    backend: str = "auto"

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise KinematicsError(f"IK option backend: expected one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if isinstance(self.locked, (str, bytes)) or not isinstance(self.locked, Iterable):
            raise KinematicsError(f"IK option locked: expected an iterable of DoF names, got {self.locked!r}")
        locked = tuple(self.locked)
        for name in locked:
            if not isinstance(name, str):
                raise KinematicsError(f"IK option locked: DoF names must be strings, got {name!r}")
        object.__setattr__(self, "locked", locked)
        for name in ("orientation_weight", "position_tolerance", "orientation_tolerance", "damping",
                     "max_step", "null_space_gain"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
                raise KinematicsError(f"IK option {name}: expected a finite number >= 0, got {v!r}")
        for name in ("position_tolerance", "orientation_tolerance", "max_step"):
            if getattr(self, name) <= 0:
                raise KinematicsError(f"IK option {name}: must be > 0, got {getattr(self, name)!r}")
        for name in ("max_iterations", "restarts", "seed"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 0:
                raise KinematicsError(f"IK option {name}: expected an integer >= 0, got {v!r}")


_OPTION_NAMES = [f.name for f in fields(IKOptions)]


@dataclass(frozen=True)
class TargetResidual:
    """How far one target is from its goal at the solution.

    Attributes:
        kind: ``"position"``, ``"pose"`` or ``"aim"``.
        position_error: distance [m] between the frame's origin and the target position (0.0 for aim targets).
        orientation_error: geodesic angle [rad] to the target orientation; for an aim target the angle
            between the aimed axis and the direction to its point (or its direction); 0.0 for position targets.
        position: the frame's world position reached [m].
    """

    kind: str
    position_error: float
    orientation_error: float
    position: np.ndarray


@dataclass(frozen=True)
class IKResult:
    """The outcome of ``solve_ik``.

    Attributes:
        q: the solution [rad or m] in ``dof_names`` order, always within the joint limits.
        converged: every target met its tolerances.
        position_error: max position error over the targets [m].
        orientation_error: max orientation error over the pose and aim targets [rad] (0.0 if there are none).
        iterations: linearisations used, summed over all attempts.
        restarts: random restarts used.
        residuals: target name -> TargetResidual.
        dof_names: names of the entries of q.
    """

    q: np.ndarray
    converged: bool
    position_error: float
    orientation_error: float
    iterations: int
    restarts: int
    residuals: dict[str, TargetResidual] = field(default_factory=dict)
    dof_names: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, float]:
        """The solution as DoF name -> value [rad or m]."""
        return dict(zip(self.dof_names, (float(v) for v in self.q)))


@dataclass
class _Problem:
    chain: Chain
    pose: tuple[bool, ...]           # (t,) pose target?
    positions: np.ndarray            # (t, 3) target positions [m]; aim targets: their point [m] or direction
    rotations: np.ndarray            # (t_pose, 3, 3) target rotations of the pose targets
    wp: tuple[float, ...]            # (t,) position weights (aim targets: weight * orientation_weight)
    wo: tuple[float, ...]            # (t_pose,) orientation weights (weight * orientation_weight)
    key: tuple                       # (pose flags, weights, aim kinds and axes): the solver cache key
    aim: tuple[int, ...] = ()        # (t,) 0, AIM_POINT or AIM_DIRECTION
    axes: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))   # (t_aim, 3) aimed local unit axes


def _is_rigid(a: np.ndarray, tol: float = 1e-5) -> bool:
    """A 4x4 with an orthonormal, right-handed rotation block and last row 0 0 0 1 (plain floats: fast)."""
    return _is_rigid_rows(a.tolist(), tol)


def _is_rigid_rows(m: list[list[float]], tol: float = 1e-5) -> bool:
    """``_is_rigid`` of a 4x4 given as nested lists (``ndarray.tolist()``)."""
    (a0, a1, a2, _), (b0, b1, b2, _), (c0, c1, c2, _), (d0, d1, d2, d3) = m
    if abs(d0) > tol or abs(d1) > tol or abs(d2) > tol or abs(d3 - 1.0) > tol:
        return False
    if (abs(a0 * a0 + a1 * a1 + a2 * a2 - 1.0) > tol or abs(b0 * b0 + b1 * b1 + b2 * b2 - 1.0) > tol
            or abs(c0 * c0 + c1 * c1 + c2 * c2 - 1.0) > tol or abs(a0 * b0 + a1 * b1 + a2 * b2) > tol
            or abs(a0 * c0 + a1 * c1 + a2 * c2) > tol or abs(b0 * c0 + b1 * c1 + b2 * c2) > tol):
        return False
    det = a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0)
    return det > 0.0


def _parse_targets(skeleton: Skeleton, targets: Mapping[str, npt.ArrayLike | Aim], opts: IKOptions) -> _Problem:
    """The problem of one call. Fast path: float64 ndarray targets of a (names, kinds) already seen with
    default weights reuse the cached structure; only the target values are checked and copied."""
    if opts.weights is None and type(targets) is dict:
        cache = skeleton.__dict__.setdefault("_ik_parse_cache", {})
        kinds: list[tuple] = []
        for name, a in targets.items():
            ta = type(a)
            if ta is np.ndarray and a.dtype is _F64:        # (identity: dtype == float64 costs a conversion)
                kinds.append((name, a.shape))
            elif ta is Aim:
                kinds.append((name, a.kind, a.axis))
            else:
                break
        else:
            key = (tuple(kinds), opts.orientation_weight)
            hit = cache.get(key)
            if hit is not None:
                chain, pose, wp, wo, pkey, aimk, axes = hit
                poss: list = []
                rots: list = []
                for kind, a in zip(kinds, targets.values()):
                    if len(kind) == 3:                  # an Aim (validated when it was made)
                        poss.append(a.goal)
                        continue
                    m = a.tolist()                      # (one conversion; the checks run on plain floats)
                    if len(m) == 4:
                        r0, r1, r2, r3 = m
                        if not math.isfinite(sum(r0) + sum(r1) + sum(r2) + sum(r3)):   # (NaN/inf propagate)
                            raise KinematicsError(f"target {kind[0]!r}: contains NaN or inf")
                        if not _is_rigid_rows(m):
                            raise KinematicsError(f"target {kind[0]!r}: a 4x4 target must be a rigid transform "
                                                  "(rotation block orthonormal with det +1, last row 0 0 0 1)")
                        rots.append((r0[:3], r1[:3], r2[:3]))
                        poss.append((r0[3], r1[3], r2[3]))
                    else:
                        if not math.isfinite(sum(m)):
                            raise KinematicsError(f"target {kind[0]!r}: contains NaN or inf")
                        poss.append(m)
                return _Problem(chain, pose, np.array(poss, dtype=float),
                                np.array(rots, dtype=float) if rots else np.empty((0, 3, 3)), wp, wo, pkey, aimk, axes)
            pb = _parse_targets_full(skeleton, targets, opts)
            if len(cache) > 256:
                cache.clear()
            cache[key] = (pb.chain, pb.pose, pb.wp, pb.wo, pb.key, pb.aim, pb.axes)
            return pb
    return _parse_targets_full(skeleton, targets, opts)


def _parse_targets_full(skeleton: Skeleton, targets: Mapping[str, npt.ArrayLike | Aim], opts: IKOptions
                        ) -> _Problem:
    if not isinstance(targets, Mapping):
        raise KinematicsError(f"targets: expected a mapping frame name -> {TARGET_KINDS}, got "
                              f"{type(targets).__name__}")
    if not targets:
        raise KinematicsError(f"targets: empty; give at least one frame name -> {TARGET_KINDS} "
                              f"(frames: {', '.join(skeleton.frame_names)})")
    if opts.weights is not None and not isinstance(opts.weights, Mapping):
        raise KinematicsError(f"IK option weights: expected a mapping target name -> weight, got "
                              f"{type(opts.weights).__name__}")
    weights = dict(opts.weights or {})
    for name in weights:
        if name not in targets:
            raise UnknownNameError("weighted target", str(name), list(targets))
    names = list(targets)
    chain = skeleton.chain(names)  # raises UnknownNameError listing the frames
    pose, rots, poss, wp, wo, aim = [], [], [], [], [], []
    axes: list[tuple[float, float, float]] = []
    for name in names:
        value = targets[name]
        w = weights.get(name, 1.0)
        if not isinstance(w, (int, float)) or isinstance(w, bool) or not math.isfinite(w) or w <= 0:
            raise KinematicsError(f"weight of target {name!r}: expected a finite number > 0, got {w!r}")
        if isinstance(value, Aim):
            pose.append(False)
            aim.append(value.kind)
            axes.append(value.axis)
            poss.append(np.array(value.goal))
            wp.append(float(w) * opts.orientation_weight)
            continue
        aim.append(0)
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise KinematicsError(f"target {name!r}: not numeric: {value!r}; expected {TARGET_KINDS}") from None
        if not np.isfinite(a).all():
            raise KinematicsError(f"target {name!r}: contains NaN or inf")
        if a.shape == (3,):
            pose.append(False)
            poss.append(a)
        elif a.shape == (4, 4):
            if not _is_rigid(a):
                raise KinematicsError(f"target {name!r}: a 4x4 target must be a rigid transform "
                                      "(rotation block orthonormal with det +1, last row 0 0 0 1)")
            pose.append(True)
            rots.append(a[:3, :3])
            poss.append(a[:3, 3])
            wo.append(float(w) * opts.orientation_weight)
        else:
            raise KinematicsError(f"target {name!r}: expected {TARGET_KINDS}, got shape {a.shape}")
        wp.append(float(w))
    pose_t, wp_t, wo_t, aim_t, axes_t = tuple(pose), tuple(wp), tuple(wo), tuple(aim), tuple(axes)
    return _Problem(chain, pose_t, np.array(poss), np.array(rots).reshape(len(rots), 3, 3), wp_t, wo_t,
                    (pose_t, wp_t, wo_t, aim_t, axes_t), aim_t, np.array(axes, dtype=np.float64).reshape(len(axes), 3))


class _Static:
    """Per (chain, target kinds, weights, locked DoFs) data of the solver, cached on the chain.

    ``cols`` selects the chain DoFs that are solved for (None: all of them); the others are locked.
    """

    def __init__(self, sk: Skeleton, pb: _Problem, cols: np.ndarray | None) -> None:
        ch = pb.chain
        pose, wp, wo = np.array(pb.pose, dtype=bool), np.array(pb.wp), np.array(pb.wo)
        self.pose = pose
        if cols is None:
            dofs, rot, mask, di = ch.dofs, ch.rot, ch.mask, ch.dof_index
        else:
            dofs, rot, mask, di = ch.dofs[cols], ch.rot[cols], ch.mask[:, cols], ch.dof_index[cols]
        # mimic joints: the Jacobian is formed per DoF link, masked, then summed into DoF columns by S
        self.S: np.ndarray | None = None
        link_rot, link_mask = rot, mask
        if ch.mimic:
            S = ch.S if cols is None else ch.S[:, cols]
            used = np.flatnonzero(np.any(S != 0.0, axis=1))
            di, link_rot, link_mask = ch.dof_links[used], ch.link_rot[used], ch.link_mask[:, used]
            self.S = S[used]
        self.link_rot = link_rot
        self.link_mask_lin = link_mask[:, None, :].astype(float)                       # (t, 1, l)
        self.link_mask_ang = (link_mask[pose] & link_rot)[:, None, :].astype(float)   # (tp, 1, l)
        self.dofs = dofs                 # global indices of the solved DoFs (the solver's state)
        self.mask = mask                 # (t, solved DoFs): True where the DoF moves the target
        self.lo = sk.lower[dofs]
        self.hi = sk.upper[dofs]
        self.rot = rot
        self.trans = ~rot
        self.any_trans = bool(self.trans.any()) or not bool(link_rot.all())
        # a rotation whose range spans a full turn wraps around instead of stopping at its limit
        self.wrap = rot & (self.hi - self.lo >= 2 * math.pi - 1e-9)
        self.any_wrap = bool(self.wrap.any())
        self.pinned = (self.hi - self.lo <= 1e-12) & ~self.wrap
        self.any_pinned = bool(self.pinned.any())
        self.pose_fi = ch.frame_index[pose]
        self.n_pose = int(pose.sum())
        self.t = len(ch.frame_index)
        self.m = 3 * self.t + 3 * self.n_pose
        # aim targets: their 3 rows replace the position rows; their errors follow the pose ones in oerr
        aimk = np.array(pb.aim or (0,) * self.t, dtype=np.int64)
        aim = aimk > 0
        self.aimk, self.aim = aimk, aim
        self.n_aim = int(aim.sum())
        self.n_orient = self.n_pose + self.n_aim
        self.aim_idx = np.flatnonzero(aim)
        self.aim_fi = ch.frame_index[aim]
        self.aim_axes = np.asarray(pb.axes, dtype=float).reshape(self.n_aim, 3)
        self.aim_pt = (aimk[aim] == AIM_POINT).astype(float)
        self.any_aim_point = bool((aimk == AIM_POINT).any())
        self.aim_w = wp[aim][:, None]                                                 # (ta, 1)
        self.aim_mask_lin = link_mask[aim][:, None, :].astype(float)                  # (ta, 1, l)
        self.aim_mask_ang = (link_mask[aim] & link_rot)[:, None, :].astype(float)     # (ta, 1, l)
        self.wp2_pos = np.square(wp) * ~aim                                           # (t,) position costs
        self.g_aim = np.array([[f * 16 + r * 4 + c for r in range(3) for c in range(4)] for f in self.aim_fi.tolist()],
                              dtype=np.int64).reshape(self.n_aim, 12)[:, [0, 1, 2, 4, 5, 6, 8, 9, 10, 3, 7, 11]]
        self.aim_list = [(tuple(ax), bool(pt), float(w)) for ax, pt, w in
                         zip(self.aim_axes.tolist(), self.aim_pt.tolist(), wp[aim].tolist())]
        self.lin_scale = (mask * wp[:, None])[:, None, :]                             # (t, 1, k)
        self.ang_scale = ((mask[pose] & rot) * wo[:, None])[:, None, :]               # (tp, 1, k)
        self.wp_col = wp[:, None]
        self.unit_wp = bool(np.all(wp == 1.0))
        self.one_position = self.t == 1 and not self.n_pose and not self.n_aim
        self.one_pose = self.t == 1 and self.n_pose == 1
        f0 = int(ch.frame_index[0])
        self.g_frame12 = np.array([f0 * 16 + r * 4 + c for r in range(3) for c in range(3)]
                                  + [f0 * 16 + r * 4 + 3 for r in range(3)])
        self.w0 = float(wp[0])
        self.wo_list = wo.tolist()
        # (with mimic the link mask is applied before S: only the weights remain to apply)
        self.scale_lin = not self.unit_wp or (self.S is None and not mask.all())
        # flat indices into the (links, 4, 4) transforms: axes z, origins o of the DoF links, frame
        # positions p, in the component orders (y, z, x) and (z, x, y) used by the cross product
        fi = ch.frame_index
        yzx, zxy = np.array([1, 2, 0]), np.array([2, 0, 1])
        z_of = lambda comp: di[None, :] * 16 + comp[:, None] * 4 + 2         # noqa: E731  (3, k)
        o_of = lambda comp: di[None, :] * 16 + comp[:, None] * 4 + 3         # noqa: E731
        p_of = lambda comp: (fi[:, None] * 16 + comp[None, :] * 4 + 3)[:, :, None]   # noqa: E731  (t, 3, 1)
        g_z = np.stack((z_of(yzx), z_of(zxy)))[:, None]                      # (2, 1, 3, k)
        g_o = np.stack((o_of(zxy), o_of(yzx)))[:, None]                      # (2, 1, 3, k)
        g_p = np.stack((p_of(zxy), p_of(yzx)))                               # (2, t, 3, 1)
        self.g_zpo = np.stack(np.broadcast_arrays(g_z, g_p, g_o))            # (3, 2, t, 3, k): one gather
        self.g_axis = z_of(np.arange(3))                                     # (3, k)
        self.g_pos = fi[:, None] * 16 + np.arange(3)[None, :] * 4 + 3        # (t, 3)
        self.wp_arr, self.wo_arr = wp.astype(float), wo.astype(float).reshape(-1)
        self.kdata = _kernel_arrays(ch, pose, cols, self)
        self.kargs = self.kdata[0] + self.kdata[1] + self.kdata[2]   # (the kernel's leading arguments)
        self.rest_src, self.rest_of_src = sk.rest, sk.rest[dofs]   # the default rest's solved entries
        # per target (name, kind, index into oerr or -1), for the result
        oslot = [-1] * self.t
        for i, j in enumerate(np.flatnonzero(pose).tolist() + self.aim_idx.tolist()):
            oslot[j] = i
        self.res_spec = tuple((name, "pose" if pose[i] else "aim" if aim[i] else "position", oslot[i])
                              for i, name in enumerate(ch.frames))


def _kernel_arrays(ch: Chain, pose: np.ndarray, cols: np.ndarray | None, st: _Static) -> tuple[tuple, tuple, tuple]:
    """The compiled kernel's view of a problem (see ``puppet/kinematics/_kernel.py``): (chain arrays,
    Jacobian structure, solved-DoF arrays)."""
    L = ch.n_links
    parent = np.array([p for _, p in ch.order], dtype=np.int64)
    lkind = np.array(ch.link_kind, dtype=np.int64)
    lk = np.full(L, -1, dtype=np.int64)
    lmult, loff = np.ones(L), np.zeros(L)
    lk[ch.dof_links] = ch.link_k
    lmult[ch.dof_links] = ch.link_mult
    loff[ch.dof_links] = ch.link_off
    col_of = np.full(ch.k, -1, dtype=np.int64)
    solved = np.arange(ch.k) if cols is None else np.asarray(cols, dtype=np.int64)
    col_of[solved] = np.arange(len(solved))
    pslot = np.full(len(pose), -1, dtype=np.int64)
    pslot[pose] = np.arange(int(pose.sum()))
    chain = (parent, np.ascontiguousarray(ch.P), lkind, lk, lmult, loff)
    aax = np.zeros((len(pose), 3))
    aax[st.aim_idx] = st.aim_axes
    structure = (ch.frame_index.astype(np.int64), pslot, ch.frame_index[pose].astype(np.int64),
                 st.aimk.astype(np.int64), aax, ch.dof_links.astype(np.int64), col_of[ch.link_k],
                 ch.link_mult.astype(float),
                 ch.link_rot.astype(np.bool_), np.ascontiguousarray(ch.link_mask, dtype=np.bool_))
    solved_arrays = (solved.astype(np.int64), st.lo.astype(float), st.hi.astype(float),
                     st.wrap.astype(np.bool_), st.pinned.astype(np.bool_))
    return chain, structure, solved_arrays


class _Attempt(NamedTuple):
    q: np.ndarray          # chain DoF values
    W: np.ndarray          # chain link transforms at q
    cost: float            # squared norm of the weighted residual
    perr: np.ndarray       # (t,) [m]
    oerr: np.ndarray       # (t_pose + t_aim,) [rad]: the pose targets', then the aim targets'
    iterations: int
    converged: bool


class _Solver(_Static):
    """One IK problem on one chain: residuals, Jacobians and the damped least-squares iteration.

    The state is the vector ``qk`` of the solved DoFs ``self.dofs``: the chain's DoFs (those that move
    a target) without the locked ones, which stay at their values in ``q_start``.
    """

    def __init__(self, sk: Skeleton, pb: _Problem, opts: IKOptions, rest: np.ndarray,
                 q_start: np.ndarray, locked: frozenset[int] = frozenset()) -> None:
        ch = pb.chain
        cols = None
        if locked:
            keep = np.array([int(d) not in locked for d in ch.dofs], dtype=bool)
            if not keep.all():
                cols = np.flatnonzero(keep)
        key = pb.key if cols is None else pb.key + (tuple(cols.tolist()),)
        cache = ch.cache.setdefault("ik", {})
        st = cache.get(key)
        if st is None:
            if len(cache) > 64:
                cache.clear()
            st = cache[key] = _Static(sk, pb, cols)
        self.__dict__.update(st.__dict__)
        self.pb, self.opts, self.chain = pb, opts, ch
        self.rest = self.rest_of_src if rest is self.rest_src else rest[self.dofs]
        self.cols, self.q_chain = cols, q_start[ch.dofs]
        if cols is None:
            self.forward = ch.forward
        else:                                       # FK of the whole chain, locked DoFs at q_start
            full = q_start[ch.dofs]
            chain_forward = ch.forward

            def forward(qk: np.ndarray) -> np.ndarray:
                full[cols] = qk
                return chain_forward(full)
            self.forward = forward
        self.ptol, self.otol = opts.position_tolerance, opts.orientation_tolerance
        self.kernel = _kernel_for(opts.backend)
        if self.kernel is not None:        # the compiled attempt (same algorithm, see _kernel.py)
            self.attempt = self._attempt_compiled          # type: ignore[method-assign]
            self.costs = self._costs_compiled              # type: ignore[method-assign]
        elif self.one_pose:               # the fused residual's target, as plain floats
            self.goal = pb.rotations[0].ravel().tolist() + pb.positions[0].tolist()
            self.residual = self._residual_one_pose        # type: ignore[method-assign]

    def _attempt_compiled(self, qk: np.ndarray, budget: int) -> _Attempt:
        """``attempt`` in the compiled kernel."""
        pb, opts = self.pb, self.opts
        q = np.empty(len(qk))
        W = np.empty((self.chain.n_links, 4, 4))
        perr, oerr = np.empty(self.t), np.empty(self.n_orient)
        assert self.kernel is not None
        cost, it, ok = self.kernel.attempt(*self.kargs, self.rest, pb.positions, pb.rotations, self.wp_arr,
                                           self.wo_arr, self.q_chain, qk, budget, self.ptol, self.otol,
                                           float(opts.null_space_gain), _NULL_FAR, float(opts.max_step),
                                           float(opts.damping), q, W, perr, oerr)
        return _Attempt(q, W, cost, perr, oerr if self.n_orient else _NO_ERR, it, ok)

    def _costs_compiled(self, Qk: np.ndarray) -> np.ndarray:
        """``costs`` in the compiled kernel."""
        kch, kst, ksv = self.kdata
        pb = self.pb
        assert self.kernel is not None
        return self.kernel.costs(*kch, *kst[:5], ksv[0], pb.positions, pb.rotations, self.wp_arr,
                                 self.wo_arr, self.q_chain, np.ascontiguousarray(Qk))

    def _residual_one_pose(self, W: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """``residual`` for a single pose target, fused into plain-float arithmetic (one gather, one array)."""
        r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = W.reshape(-1)[self.g_frame12].tolist()
        g00, g01, g02, g10, g11, g12, g20, g21, g22, gx, gy, gz = self.goal
        dx, dy, dz = gx - px, gy - py, gz - pz
        # M = R* R^T
        rx, ry, rz = _log3(g00 * r00 + g01 * r01 + g02 * r02, g00 * r10 + g01 * r11 + g02 * r12,
                           g00 * r20 + g01 * r21 + g02 * r22, g10 * r00 + g11 * r01 + g12 * r02,
                           g10 * r10 + g11 * r11 + g12 * r12, g10 * r20 + g11 * r21 + g12 * r22,
                           g20 * r00 + g21 * r01 + g22 * r02, g20 * r10 + g21 * r11 + g22 * r12,
                           g20 * r20 + g21 * r21 + g22 * r22)
        w, wo = self.w0, self.wo_list[0]
        p2, o2 = dx * dx + dy * dy + dz * dz, rx * rx + ry * ry + rz * rz
        e = np.array((w * dx, w * dy, w * dz, wo * rx, wo * ry, wo * rz))
        return e, w * w * p2 + wo * wo * o2, np.array((math.sqrt(p2),)), np.array((math.sqrt(o2),))

    def residual(self, W: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """Weighted residual e (m,), its squared norm, position errors (t,) [m], orientation errors
        (t_pose,) [rad]."""
        pb = self.pb
        dP = pb.positions - W.reshape(-1)[self.g_pos]
        if self.one_position:                     # one position target: e = w dP, its error |e| / w
            ep = dP.ravel() if self.unit_wp else (dP * self.wp_col).ravel()
            cost = float(ep @ ep)
            return ep, cost, np.array((math.sqrt(cost) / self.w0,)), _NO_ERR
        perr = np.sqrt(np.add.reduce(dP * dP, axis=1))
        ep = dP.ravel() if self.unit_wp else (dP * self.wp_col).ravel()
        if not self.n_orient:
            return ep, float(ep @ ep), perr, _NO_ERR
        e = np.empty(self.m)
        e[:3 * self.t] = ep
        oerr = np.empty(self.n_orient)
        if self.n_aim:                            # aim rows in place of the position rows
            goals = pb.positions[self.aim_idx].tolist()
            for k, (v, (axis, point, w)) in enumerate(zip(W.reshape(-1)[self.g_aim].tolist(), self.aim_list)):
                a0, a1, a2, u0, u1, u2, _, theta = aim_one(v, axis, goals[k], point)
                i = int(self.aim_idx[k])
                e[3 * i] = w * (u0 - a0)
                e[3 * i + 1] = w * (u1 - a1)
                e[3 * i + 2] = w * (u2 - a2)
                perr[i] = 0.0
                oerr[self.n_pose + k] = theta
        M = pb.rotations @ W[self.pose_fi, :3, :3].transpose(0, 2, 1)
        wo = self.wo_list
        for i, m in enumerate(M.tolist()):
            rx, ry, rz = _log3(*m[0], *m[1], *m[2])
            oerr[i] = math.sqrt(rx * rx + ry * ry + rz * rz)
            o = 3 * (self.t + i)
            w = wo[i]
            e[o] = rx * w
            e[o + 1] = ry * w
            e[o + 2] = rz * w
        return e, float(e @ e), perr, oerr

    def ratio(self, perr: np.ndarray, oerr: np.ndarray) -> float:
        """Largest error relative to its tolerance (<= 1: converged)."""
        if self.one_position:
            return perr.item(0) / self.ptol
        r = max(perr.tolist()) / self.ptol              # (tolist + max: cheaper than ndarray.max here)
        if self.n_orient:
            r = max(r, max(oerr.tolist()) / self.otol)
        return r

    def jacobian(self, W: np.ndarray) -> np.ndarray:
        """Weighted Jacobian (m, k) of the residual rows (per target x, y, z; then the orientation rows).

        The cross products ``z x (p - o)`` are formed from flat gathers of W in cyclically permuted
        component order, so the whole block costs a handful of numpy calls whatever t and k are.
        """
        Wf = W.reshape(-1)
        z, p, o = Wf[self.g_zpo]
        prod = z * (p - o)                                                    # (2, t, 3, k)
        lin = prod[0] - prod[1]                                               # (t, 3, k)
        if self.any_trans:
            lin = np.where(self.link_rot, lin, Wf[self.g_axis])
        S = self.S
        aim = self._aim_jacobian(W, Wf, lin) if self.n_aim else None
        if S is not None:
            lin = (lin * self.link_mask_lin) @ S
        if self.scale_lin:
            lin *= self.lin_scale
        if aim is not None:
            lin[self.aim_idx] = aim if S is None else aim @ S
        if not self.n_pose:
            return lin.reshape(3 * self.t, -1)
        if S is not None:
            ang = ((Wf[self.g_axis] * self.link_mask_ang) @ S) * self.ang_scale
        else:
            ang = Wf[self.g_axis] * self.ang_scale                           # (tp, 3, k)
        return np.concatenate((lin.reshape(3 * self.t, -1), ang.reshape(3 * self.n_pose, -1)))

    def _aim_jacobian(self, W: np.ndarray, Wf: np.ndarray, lin: np.ndarray) -> np.ndarray:
        """Weighted, masked aim rows (ta, 3, DoF links) from the frames' linear Jacobian columns ``lin``
        (t, 3, links, unweighted, unmasked): ``w (omega_j x a_w + (I - u_hat u_hat^T) J_p,j / |c - p|)``."""
        goals = self.pb.positions[self.aim_idx].tolist()
        rows = [aim_one(v, axis, goals[k], point) for k, (v, (axis, point, _)) in
                enumerate(zip(Wf[self.g_aim].tolist(), self.aim_list))]
        A = np.array(rows)                                                   # (ta, 8): a_w, u_hat, scale, theta
        a, uh, inv = A[:, 0:3, None], A[:, 3:6], A[:, 6]
        z = Wf[self.g_axis]                                                  # (3, l) DoF link axes
        out = np.empty((len(A), 3, z.shape[1]))                              # omega_j x a_w
        out[:, 0] = z[1] * a[:, 2] - z[2] * a[:, 1]
        out[:, 1] = z[2] * a[:, 0] - z[0] * a[:, 2]
        out[:, 2] = z[0] * a[:, 1] - z[1] * a[:, 0]
        out *= self.aim_mask_ang
        if self.any_aim_point:
            Jp = lin[self.aim_idx] * self.aim_mask_lin                       # (ta, 3, l)
            along = (uh[:, :, None] * Jp).sum(axis=1)                        # u_hat . J_p (ta, l)
            out += (Jp - uh[:, :, None] * along[:, None, :]) * inv[:, None, None]
        return out * self.aim_w[:, :, None]

    def attempt(self, qk: np.ndarray, budget: int) -> _Attempt:
        """Iterate from qk (inside the limits) for at most ``budget`` linearisations."""
        opts = self.opts
        forward, residual, jacobian = self.forward, self.residual, self.jacobian
        W = forward(qk)
        e, cost, perr, oerr = residual(W)
        ratio = self.ratio(perr, oerr)
        lam = -1.0
        gain = opts.null_space_gain
        max_step = opts.max_step
        lo, hi, pinned, wrap, any_wrap = self.lo, self.hi, self.pinned, self.wrap, self.any_wrap
        any_pinned = self.any_pinned
        redundant = len(qk) > self.m // 2
        minimum, maximum, absolute = np.minimum, np.maximum, np.abs
        nonzero = np.count_nonzero          # (faster than ndarray.any on these tiny arrays)
        two_pi = 2.0 * math.pi
        # which DoFs sit on a limit (None: none); known exactly from the clipping of each step
        at_lo, at_hi = qk <= lo, qk >= hi
        at_limit = (at_lo, at_hi) if (nonzero(at_lo) or nonzero(at_hi)) else None
        it = 0
        stall = 0
        while True:
            if ratio <= 1.0:
                return _Attempt(qk, W, cost, perr, oerr, it, True)
            if it >= budget or not len(qk):
                return _Attempt(qk, W, cost, perr, oerr, it, False)
            it += 1
            J = jacobian(W)
            free = None
            if at_limit is not None:
                at_lo, at_hi = at_limit
                g = e @ J
                blocked = (at_lo & (g < 0)) | (at_hi & (g > 0))
                if any_pinned:
                    blocked |= pinned
                if any_wrap:
                    blocked &= ~wrap
                n_blocked = nonzero(blocked)
                if n_blocked:
                    if n_blocked == len(qk):
                        return _Attempt(qk, W, cost, perr, oerr, it, False)
                    free = ~blocked
                    J = J[:, free]
            use_null = gain > 0.0 and redundant and ratio > _NULL_FAR
            zf = None
            if use_null:
                zf = gain * (self.rest - qk)
                if free is not None:
                    zf = zf[free]
                if not float(zf @ zf) > 0.0:
                    use_null, zf = False, None
            step = _STEP(J, e, zf)
            if step.scale2 < 1e-24:                       # nothing moves the targets (any more)
                return _Attempt(qk, W, cost, perr, oerr, it, False)
            if lam < 0.0:    # first step: damp less when the expected step (~|e| / s_max [rad]) is small
                lam = opts.damping * min(1.0, math.sqrt(cost / step.scale2) / _FULL_DAMPING_STEP) ** 2
                lam = max(lam, _LAMBDA_MIN)
            while True:
                dq = step(lam, use_null)
                mx = max(absolute(dq).tolist())
                if mx > max_step:
                    dq *= max_step / mx
                if free is None:
                    qn = qk + dq
                else:
                    qn = qk.copy()
                    qn[free] += dq
                below, above = qn <= lo, qn >= hi
                limits_now: tuple[np.ndarray, np.ndarray] | None
                if nonzero(below) or nonzero(above):
                    limits_now = (below, above)
                    if any_wrap:                      # full-turn rotations wrap around instead
                        qn = qn - two_pi * (wrap & (qn > hi)) + two_pi * (wrap & (qn < lo))
                        below, above = qn <= lo, qn >= hi
                        limits_now = (below, above) if (nonzero(below) or nonzero(above)) else None
                    qc = minimum(maximum(qn, lo), hi)
                else:
                    qc, limits_now = qn, None
                Wn = forward(qc)
                en, cn, pn, on = residual(Wn)
                if cn < cost:
                    qk, W, e, perr, oerr, cost = qc, Wn, en, pn, on, cn
                    at_limit = limits_now
                    new_ratio = self.ratio(perr, oerr)
                    stall = stall + 1 if new_ratio > _STALL_RATIO * ratio else 0
                    ratio = new_ratio
                    lam = max(lam * _LAMBDA_DOWN, _LAMBDA_MIN)
                    break
                use_null = False                          # a failed step: no null-space term, more damping
                lam *= _LAMBDA_UP
                if lam > _LAMBDA_MAX:
                    return _Attempt(qk, W, cost, perr, oerr, it, False)
            if stall >= _STALL_STEPS:
                return _Attempt(qk, W, cost, perr, oerr, it, False)

    def costs(self, Qk: np.ndarray) -> np.ndarray:
        """Squared weighted residual norms (B,) of a batch of states (B, k) (one vectorised FK)."""
        ch, pb = self.chain, self.pb
        if self.cols is None:
            full = Qk
        else:
            full = np.tile(self.q_chain, (len(Qk), 1))
            full[:, self.cols] = Qk
        F = forward_batch(ch, full)
        dP = pb.positions[:, None, :] - F.p[ch.frame_index]                  # (t, B, 3)
        c = np.einsum("tbi,tbi,t->b", dP, dP, self.wp2_pos)
        if self.n_aim:
            fi = self.aim_fi
            d, _, _, _, _ = aim_rows(F.R[fi], F.p[fi], self.aim_axes[:, None], pb.positions[self.aim_idx][:, None],
                                     self.aim_pt[:, None])
            c += np.einsum("tbi,tbi,t->b", d, d, np.square(self.aim_w[:, 0]))
        if self.n_pose:
            M = pb.rotations[:, None] @ F.R[self.pose_fi].transpose(0, 1, 3, 2)
            w = rotation_log_batch(M)                                         # (tp, B, 3)
            c += np.einsum("tbi,tbi,t->b", w, w, np.square(pb.wo))
        return np.asarray(c)

    def random_start(self, rng: np.random.Generator, around: np.ndarray, count: int | None = None) -> np.ndarray:
        """Uniform random q inside the limits (+-pi or +-0.5 m around ``around`` where unlimited): one
        (k,), or ``count`` of them (count, k)."""
        span = np.where(self.rot, math.pi, 0.5)
        lo = np.where(np.isfinite(self.lo), self.lo, around - span)
        hi = np.where(np.isfinite(self.hi), self.hi, around + span)
        size = None if count is None else (count, len(lo))
        return np.minimum(np.maximum(rng.uniform(lo, hi, size), self.lo), self.hi)


class _SvdStep:
    """Damped least-squares steps from the SVD of J (m x k): ``dq = V diag(s / (s^2 + l^2 s_max^2)) U^T e``,
    plus ``a (I - J+ J) z`` with the same damped pseudo-inverse (the reference form)."""

    def __init__(self, J: np.ndarray, e: np.ndarray, z: np.ndarray | None) -> None:
        U, s, self.Vt = _svd(J)
        self.sUte = s * (e @ U)
        self.s2 = s * s
        self.scale2 = float(self.s2[0]) if len(s) else 0.0   # damping relative to the largest singular value
        if z is not None:
            self.z, self.nz, self.s2Vtz = z, float(z @ z), self.s2 * (self.Vt @ z)

    def __call__(self, lam: float, use_null: bool) -> np.ndarray:
        d = self.s2 + (lam * lam * self.scale2)
        if not use_null:
            return (self.sUte / d) @ self.Vt
        # dq = J+ e + (I - J+ J) a z, a <= 1 keeping |a z| (>= its projection) under _NULL_CAP of the task
        # step: the secondary goal never outweighs the task
        t = self.sUte / d
        a = min(1.0, math.sqrt(_NULL_CAP2 * float(t @ t) / self.nz))
        dq = (t - (a / d) * self.s2Vtz) @ self.Vt
        dq += self.z if a == 1.0 else a * self.z
        return dq


class _NormalStep:
    """The same damped steps from the normal equations of the smaller side, with one LAPACK solve of an
    SPD system (m x m when m <= k, else k x k) instead of an SVD: ``dq = J^T (J J^T + mu I)^-1 e`` and the
    null-space term ``(I - J^T (J J^T + mu I)^-1 J) z``, ``mu = l^2 trace(J J^T)`` (the trace bounds
    s_max^2 from above: the damping is relative to the Jacobian's scale as in the SVD form)."""

    def __init__(self, J: np.ndarray, e: np.ndarray, z: np.ndarray | None) -> None:
        self.J, self.e, self.z = J, e, z
        m, k = J.shape
        self.wide = m <= k
        self.A = J @ J.T if self.wide else J.T @ J
        self.scale2 = float(self.A.trace())
        self.eye = _EYE[len(self.A)] if len(self.A) < len(_EYE) else np.eye(len(self.A))
        n = len(self.A)
        self.rhs = rhs = np.empty((n, 1 if z is None else 2))
        if self.wide:
            rhs[:, 0] = e
        else:
            rhs[:, 0] = e @ J
        if z is not None:
            self.nz = float(z @ z)
            if self.wide:
                rhs[:, 1] = J @ z
            else:
                rhs[:, 1] = z

    def __call__(self, lam: float, use_null: bool) -> np.ndarray:
        mu = lam * lam * self.scale2
        Y = _solve(self.A + mu * self.eye, self.rhs if use_null else self.rhs[:, :1])
        if self.wide:
            t = self.J.T @ Y[:, 0]
        else:
            t = Y[:, 0]
        if not use_null:
            return t
        a = min(1.0, math.sqrt(_NULL_CAP2 * float(t @ t) / self.nz))
        z = self.z
        assert z is not None
        proj = z - self.J.T @ Y[:, 1] if self.wide else mu * Y[:, 1]     # (I - J+ J) z
        return t + (a * proj if a != 1.0 else proj)


def _pick_solve():
    """``np.linalg.solve`` without its wrapper (as for the SVD, checked at import; NaNs fall back)."""
    try:
        from numpy.linalg import _umath_linalg
        raw = _umath_linalg.solve
        A = np.array([[4.0, 1.0], [1.0, 3.0]])
        b = np.array([[1.0], [2.0]])
        if not np.allclose(raw(A, b), np.linalg.solve(A, b)):
            return np.linalg.solve
    except Exception:
        return np.linalg.solve

    def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
        x = raw(A, b)
        if not math.isfinite(float(x.sum())):
            return np.linalg.lstsq(A, b, rcond=None)[0]
        return x
    return solve


_EYE = [np.eye(i) for i in range(33)]
_NO_ERR = np.zeros(1)
_NULL_FAR = 10.0     # the null-space term acts while the worst error exceeds this many tolerances
_NULL_CAP2 = 0.25   # the null-space step is at most half as long as the task step


def _svd_public(J: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.linalg.svd(J, full_matrices=False)


def _pick_svd():
    """The reduced SVD. numpy's public wrapper costs about as much as the LAPACK call itself on these
    tiny matrices, so the underlying gufunc is used when it is there and agrees with the public one;
    any non-finite result falls back to the public function (which raises on non-convergence)."""
    try:
        from numpy.linalg import _umath_linalg
        raw = _umath_linalg.svd_s
        probe = np.random.default_rng(0).normal(size=(3, 5))
        U, s, Vt = raw(probe)
        if not np.allclose((U * s) @ Vt, probe) or not np.allclose(s, np.linalg.svd(probe, compute_uv=False)):
            return _svd_public
    except Exception:
        return _svd_public

    def svd(J: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        U, s, Vt = raw(J)                         # (J is float64; a LAPACK failure gives NaNs, caught here)
        if not s[0] < math.inf:
            return _svd_public(J)
        return U, s, Vt
    return svd


_svd = _pick_svd()
_solve = _pick_solve()
_STEP: type[_SvdStep] | type[_NormalStep] = _NormalStep     # (benchmarks/ik.py --step svd measures the other)
_FULL_DAMPING_STEP = 1.0   # [rad]: expected first steps at least this long get the full initial damping
_LAMBDA_DOWN, _LAMBDA_UP, _LAMBDA_MIN, _LAMBDA_MAX = 0.5, 4.0, 1e-4, 10.0   # Levenberg-Marquardt damping schedule
#: stuck: this many accepted steps in a row each keep more than this share of the worst relative error
_STALL_STEPS, _STALL_RATIO = 4, 0.9
_DEFAULT_OPTIONS = IKOptions()
_sum = np.add.reduce      # (ndarray.sum without its Python wrapper)
_F64 = np.dtype(np.float64)
_NO_LOCKED: frozenset[int] = frozenset()
_RESTART_DRAWS = 8     # random draws per restart (the lowest-error one is the start)


def _check_aim_points(pb: _Problem, st: _Solver, q_start: np.ndarray) -> None:
    """Refuse an aim point on its frame's origin at q0 (no direction to aim along there), once the first
    attempt has not converged (one that found its way off it is a valid answer)."""
    ch = pb.chain
    full = q_start[ch.dofs]
    if st.kernel is not None:                    # (the compiled FK: a few microseconds)
        W = np.empty((ch.n_links, 4, 4))
        st.kernel.fk(*st.kdata[0], full, W)
    else:
        W = ch.forward(full)
    origins = W.reshape(-1)[st.g_aim[:, 9:]].tolist()
    for k, (goal, origin, (_, point, _)) in enumerate(zip(pb.positions[st.aim_idx].tolist(), origins, st.aim_list)):
        if point and math.dist(goal, origin) < 1e-9:
            raise KinematicsError(f"target {ch.frames[int(st.aim_idx[k])]!r}: the aim point {goal} is at the frame's "
                                  "origin (at q0): there is no direction to aim along; aim at a point away from the "
                                  "frame or along a direction (Aim(axis, direction=...))")


def solve_ik(skeleton: Skeleton, targets: Mapping[str, npt.ArrayLike | Aim], q0: npt.ArrayLike | None = None,
             **options: object) -> IKResult:
    """Joint values that bring effector (or joint) frames to targets, within the joint limits.

    Args:
        skeleton: the kinematic model.
        targets: frame name -> world position [m] (3-vector), world pose (4x4 rigid transform [m]) or
            ``Aim(axis, point=...)`` / ``Aim(axis, direction=...)``: the frame's local unit axis pointed at a
            world point [m] or along a world direction, roll about it free (see ``puppet.kinematics.aim``).
        q0: initial guess [rad or m], ``dof_names`` order (default ``skeleton.rest``); clipped into the limits.
            DoFs that move none of the targets keep their ``q0`` value.
        **options: see ``IKOptions`` (weights, orientation_weight, position_tolerance=1e-4 m,
            orientation_tolerance=1e-3 rad, max_iterations, restarts, damping, max_step,
            null_space_gain, rest, seed, locked).
            ``locked``: DoF names (an iterable of str, e.g. ``("waist",)``) that keep their (clipped)
            ``q0`` value; they are excluded from the solve (no Jacobian columns; cheaper than pinning
            them with lower == upper). A target that only locked DoFs move is not reached:
            ``converged=False`` with its residuals.

    Returns:
        IKResult; ``converged=False`` (with the residuals of the closest solution found) when the targets
        cannot be met, e.g. out of reach or moved only by locked DoFs.

    Raises:
        KinematicsError: NaN/inf or wrongly shaped targets or q0, bad options, an aim point on its
            frame's origin at q0 that the first attempt could not get off.
        UnknownNameError: unknown frame names, option names or locked DoF names (lists the valid ones).
    """
    if not isinstance(skeleton, Skeleton):
        raise KinematicsError(f"solve_ik: expected a Skeleton, got {type(skeleton).__name__}")
    if options:
        for key in options:
            if key not in _OPTION_NAMES:
                raise UnknownNameError("IK option", key, _OPTION_NAMES)
        opts = IKOptions(**options)  # type: ignore[arg-type]
    else:
        opts = _DEFAULT_OPTIONS
    pb = _parse_targets(skeleton, targets, opts)
    locked = (frozenset(skeleton.index(name) for name in opts.locked)   # UnknownNameError lists the DoFs
              if opts.locked else _NO_LOCKED)
    rest = skeleton.rest if opts.rest is None else skeleton.clip(skeleton.check_q(opts.rest, "rest"))
    if q0 is None:
        q_start = skeleton.rest.copy()
    else:
        q_start = np.asarray(q0, dtype=float) if isinstance(q0, np.ndarray) else skeleton.check_q(q0, "q0")
        if q_start.shape != (skeleton.n,) or not math.isfinite(_sum(q_start)):   # (NaN/inf propagate)
            skeleton.check_q(q0, "q0")            # raises with the full message
        q_start = np.minimum(np.maximum(q_start, skeleton.lower), skeleton.upper)
    solver = _Solver(skeleton, pb, opts, rest, q_start, locked)
    qk = q_start[solver.dofs]
    best = solver.attempt(qk, opts.max_iterations)
    if not best.converged and solver.any_aim_point:   # (checked only then: a compiled FK call costs ~30 us)
        _check_aim_points(pb, solver, q_start)
    iterations = best.iterations
    used = 0
    if not best.converged and opts.restarts and len(qk):
        rng = np.random.default_rng(opts.seed)
        for used in range(1, opts.restarts + 1):
            # each restart starts from the best of a few random draws (lowest weighted error, one
            # vectorised FK for all): cheap next to an attempt that fails
            cands = solver.random_start(rng, qk, _RESTART_DRAWS)
            if used % 2:
                # odd restarts re-draw only the DoFs that move the targets still missed, from the best so far
                missed = (best.perr > solver.ptol)
                if solver.n_pose:
                    missed[solver.pose] |= best.oerr[:solver.n_pose] > solver.otol
                if solver.n_aim:
                    missed[solver.aim] |= best.oerr[solver.n_pose:] > solver.otol
                moving = solver.mask[missed].any(axis=0)
                cands = np.where(moving, cands, best.q)
            start = cands[int(np.argmin(solver.costs(cands)))] if _RESTART_DRAWS > 1 else cands[0]
            trial = solver.attempt(start, opts.max_iterations)
            iterations += trial.iterations
            if trial.converged or trial.cost < best.cost:
                best = trial
            if trial.converged:
                break
    q = q_start.copy()
    q[solver.dofs] = best.q
    perr_l, oerr_l = best.perr.tolist(), best.oerr.tolist()
    reached = best.W.reshape(-1)[solver.g_pos]                 # (t, 3) the frames' world positions
    residuals: dict[str, TargetResidual] = {}
    for t, (name, kind, o) in enumerate(solver.res_spec):
        residuals[name] = _new(TargetResidual, kind=kind, position_error=perr_l[t],
                               orientation_error=oerr_l[o] if o >= 0 else 0.0, position=reached[t])
    return _new(IKResult, q=q, converged=best.converged, position_error=max(perr_l),
                orientation_error=max(oerr_l) if solver.n_orient else 0.0, iterations=int(iterations),
                restarts=int(used), residuals=residuals, dof_names=skeleton.dof_tuple)


def _new(cls: type[_T], **values: object) -> _T:
    """A frozen dataclass instance from all its field values, without the per-field ``object.__setattr__``
    of the generated ``__init__`` (a few microseconds per call; same object, no ``__post_init__``)."""
    obj = object.__new__(cls)
    obj.__dict__.update(values)
    return obj
