"""Batched IK for whole clips: ``solve_ik_batch(skeleton, targets_per_frame, q0=None, **options)``.

Many frames of the same targets (same frames, kinds and weights). Frame 0 is solved by ``solve_ik`` from
``q0``; then, with the compiled kernel (``puppet.kinematics.backend``):

* frame after frame, each one ``solve_ik`` attempt from the previous frame's solution, the whole clip in
  one kernel call (``_kernel.frames``); a frame that attempt leaves unconverged goes to ``solve_ik`` with
  its restarts and the clip goes on from it (``_solve_compiled``).

On the numpy path (``_solve_levels``):

1. every ``_COARSE``-th frame (32) by ``solve_ik`` from the solution 32 frames before it;
2. in levels of halving stride ``s`` = 16, 8, 4, 2, 1: every frame ``i = (2m + 1) s`` from the mean of its
   neighbours ``i - s`` and ``i + s`` (the left one alone at the end of the clip), every level one
   vectorised Levenberg-Marquardt loop over its frames (``_Batch.solve``: residuals and Jacobians as in
   ``solve_ik``, ``dq = (J^T J + mu I)^-1 J^T e`` batched, active set at the limits, at most ``max_step``
   per DoF, restarts of stalled frames for the DoFs of their missed targets, no null-space term);
3. frames a level leaves unconverged go to ``solve_ik`` from their best attempt.

On both paths a branch switch (a jump between two converged frames) is then spread over the frames before
it (``_smooth_switches``).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import ModuleType

import numpy as np
import numpy.typing as npt

from puppet.errors import KinematicsError, UnknownNameError
from puppet.kinematics.aim import AIM_POINT, Aim, aim_rows
from puppet.kinematics.backend import kernel as _kernel_for
from puppet.kinematics.chain import Chain, Frames, forward_batch
from puppet.kinematics.ik import _NULL_FAR, _OPTION_NAMES, IKOptions, IKResult, _parse_targets, _Static, solve_ik
from puppet.kinematics.skeleton import Skeleton
from puppet.kinematics.transforms import rotation_log_batch

__all__ = ["solve_ik_batch", "BatchIKResult"]


@dataclass(frozen=True)
class BatchIKResult:
    """The outcome of ``solve_ik_batch``.

    Attributes:
        q: (frames, n) solutions [rad or m] in ``dof_names`` order, always within the joint limits.
        converged: (frames,) every target of the frame met its tolerances.
        position_error: (frames,) max position error over the targets [m].
        orientation_error: (frames,) max orientation error over the pose and aim targets [rad] (0 without any).
        iterations: vectorised linearisations per frame (frames,), plus those of ``solve_ik`` fallbacks.
        fallbacks: how many frames the vectorised loop left to ``solve_ik``.
        dof_names: names of the columns of q.
        smoothed: branch switches spread over the frames before them (see ``_smooth_switches``).
    """

    q: np.ndarray
    converged: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    fallbacks: int
    dof_names: tuple[str, ...]
    smoothed: int = 0

    @property
    def all_converged(self) -> bool:
        """True when every frame converged."""
        return bool(self.converged.all())


# ------------------------------------------------------------------------------------------ problem
AimKinds = dict[str, tuple[int, tuple[float, float, float]]]    # target -> (AIM_POINT | AIM_DIRECTION, axis)


def _take_aims(targets_per_frame: object) -> tuple[object, AimKinds]:
    """Aim targets -> their goals ((frames, 3) points [m] or directions), with each one's kind and axis, which
    must stay the same over the clip (only the point or direction moves). Other targets pass unchanged."""
    def goals(name: str, values: Sequence[object]) -> tuple[list[tuple[float, float, float]], tuple]:
        first = values[0]
        if not isinstance(first, Aim):
            raise KinematicsError(f"target {name!r}: frame 0 is not an Aim, a later frame is; keep one kind of "
                                  "target per name over the clip")
        for i, v in enumerate(values):
            if not isinstance(v, Aim):
                raise KinematicsError(f"target {name!r}: frame {i} is not an Aim, frame 0 is; keep one kind of "
                                      "target per name over the clip")
            if v.kind != first.kind or v.axis != first.axis:
                raise KinematicsError(f"target {name!r}: frame {i} changes the aim's axis or its kind (point / "
                                      "direction); only the point or direction may move over a clip")
        return [v.goal for v in values if isinstance(v, Aim)], (first.kind, first.axis)

    aims: AimKinds = {}
    if isinstance(targets_per_frame, Mapping):
        out: dict[str, object] = dict(targets_per_frame)
        for n, v in targets_per_frame.items():
            if isinstance(v, Aim):
                raise KinematicsError(f"target {n!r}: one Aim for the whole clip; give one per frame (a list)")
            if (isinstance(v, Sequence) and not isinstance(v, (str, bytes)) and len(v)
                    and any(isinstance(x, Aim) for x in v)):
                out[n], aims[n] = goals(n, v)
        return out, aims
    if isinstance(targets_per_frame, Sequence) and not isinstance(targets_per_frame, (str, bytes)):
        frames = list(targets_per_frame)
        if not frames or not isinstance(frames[0], Mapping):
            return targets_per_frame, aims
        names = [n for n in frames[0] if any(isinstance(f, Mapping) and isinstance(f.get(n), Aim) for f in frames)]
        if not names:
            return targets_per_frame, aims
        cols = {}
        for n in names:
            if not all(isinstance(f, Mapping) and n in f for f in frames):
                return targets_per_frame, aims                 # (_stack_targets names the frame that lacks it)
            cols[n], aims[n] = goals(n, [f[n] for f in frames])
        return [{n: (cols[n][i] if n in cols else v) for n, v in f.items()} for i, f in enumerate(frames)], aims
    return targets_per_frame, aims


def _stack_targets(skeleton: Skeleton, targets_per_frame: object
                   ) -> tuple[list[str], dict[str, np.ndarray], int, AimKinds]:
    """Frame-major targets -> (names, name -> (F, 3) or (F, 4, 4) array, F, aim targets' kinds and axes);
    validated. An aim target's array holds its points [m] or directions."""
    targets_per_frame, aims = _take_aims(targets_per_frame)
    if isinstance(targets_per_frame, Mapping):
        names = list(targets_per_frame)
        try:
            arrays = {n: np.asarray(targets_per_frame[n], dtype=float) for n in names}
        except (TypeError, ValueError):
            raise KinematicsError("targets_per_frame: every target must be a numeric array") from None
    elif isinstance(targets_per_frame, Sequence) and not isinstance(targets_per_frame, (str, bytes)):
        frames = list(targets_per_frame)
        if not frames or not isinstance(frames[0], Mapping):
            raise KinematicsError("targets_per_frame: expected a non-empty list of {frame: target} mappings "
                                  "or a mapping frame -> (frames, 3) / (frames, 4, 4) array")
        names = list(frames[0])
        for i, f in enumerate(frames):
            if not isinstance(f, Mapping) or list(f) != names:
                raise KinematicsError(f"targets_per_frame[{i}]: every frame needs the same targets "
                                      f"{names} in the same order")
        try:
            arrays = {n: np.asarray([f[n] for f in frames], dtype=float) for n in names}
        except (TypeError, ValueError):
            raise KinematicsError("targets_per_frame: a target is not numeric or changes shape") from None
    else:
        raise KinematicsError(f"targets_per_frame: expected a list of mappings or a mapping of arrays, got "
                              f"{type(targets_per_frame).__name__}")
    if not names:
        raise KinematicsError("targets_per_frame: no targets")
    lengths = {a.shape[0] if a.ndim else -1 for a in arrays.values()}
    if len(lengths) != 1 or -1 in lengths:
        raise KinematicsError("targets_per_frame: every target needs the same number of frames")
    F = lengths.pop()
    if F == 0:
        raise KinematicsError("targets_per_frame: no frames")
    for n, a in arrays.items():
        if a.shape[1:] not in ((3,), (4, 4)):
            raise KinematicsError(f"target {n!r}: expected (frames, 3) positions or (frames, 4, 4) poses, "
                                  f"got shape {a.shape}")
        if not np.isfinite(a).all():
            bad = int(np.flatnonzero(~np.isfinite(a.reshape(F, -1)).all(axis=1))[0])
            raise KinematicsError(f"target {n!r}: NaN or inf in frame {bad}")
        if a.shape[1:] == (4, 4):
            R = a[:, :3, :3]
            err = np.abs(R @ R.transpose(0, 2, 1) - np.eye(3)).max(axis=(1, 2))
            rigid = (err <= 1e-5) & (np.linalg.det(R) > 0) & (np.abs(a[:, 3] - [0, 0, 0, 1]).max(axis=1) <= 1e-5)
            if not rigid.all():
                raise KinematicsError(f"target {n!r}: frame {int(np.flatnonzero(~rigid)[0])} is not a rigid "
                                      "transform (rotation block orthonormal with det +1, last row 0 0 0 1)")
    return names, arrays, F, aims


def _aim(kind_axis: tuple[int, tuple[float, float, float]], goal: np.ndarray) -> Aim:
    kind, axis = kind_axis
    return Aim(axis, point=goal) if kind == AIM_POINT else Aim(axis, direction=goal)


class _BatchProblem:
    """The data of one batched IK problem: chain, solved DoFs, limits, weights and the stacked targets.

    Built once per call (the per-chain parts come from ``solve_ik``'s cached ``_Static``).
    """

    def __init__(self, sk: Skeleton, names: list[str], arrays: dict[str, np.ndarray], opts: IKOptions,
                 q_start: np.ndarray, aims: AimKinds) -> None:
        first = {n: (_aim(aims[n], arrays[n][0]) if n in aims else arrays[n][0]) for n in names}
        pb = _parse_targets(sk, first, opts)      # validates names and weights, gives kinds and weights
        chain: Chain = pb.chain
        locked = frozenset(sk.index(name) for name in opts.locked)
        cols = None
        if locked:
            keep = np.array([int(d) not in locked for d in chain.dofs], dtype=bool)
            if not keep.all():
                cols = np.flatnonzero(keep)
        st = _Static(sk, pb, cols)
        self.chain, self.cols, self.static = chain, cols, st
        self.dofs = st.dofs
        self.k = len(st.dofs)
        self.lo, self.hi = st.lo, st.hi
        self.full0 = q_start[chain.dofs].copy()            # chain state with the locked DoFs at q0
        self.rest = sk.rest[st.dofs]                       # (the compiled kernel's argument; no null space)
        self.pose = st.pose
        self.t, self.n_pose = st.t, st.n_pose
        self.aim, self.n_aim, self.n_orient = st.aim, st.n_aim, st.n_orient
        self.aim_idx, self.aim_fi = st.aim_idx, st.aim_fi
        self.aim_axes, self.aim_pt = st.aim_axes, st.aim_pt
        self.P = np.stack([arrays[n][:, :3, 3] if arrays[n].ndim == 3 else arrays[n] for n in names], axis=1)
        self.R = (np.stack([arrays[n][:, :3, :3] for n, p in zip(names, pb.pose) if p], axis=1)
                  if st.n_pose else np.zeros((len(self.P), 0, 3, 3)))
        self.wp = np.array(pb.wp)                          # (t,)
        self.wo = np.array(pb.wo)                          # (tp,)
        self.ptol, self.otol = opts.position_tolerance, opts.orientation_tolerance
        # Jacobian structure per DoF link (as in solve_ik: masked link columns summed through S)
        ch = chain
        if ch.mimic or cols is not None:
            S = ch.S if cols is None else ch.S[:, cols]
            used = np.flatnonzero(np.any(S != 0.0, axis=1))
            self.links = ch.dof_links[used]
            self.link_rot = ch.link_rot[used]
            self.link_mask = ch.link_mask[:, used]
            self.S: np.ndarray | None = S[used]
        else:
            self.links, self.link_rot, self.link_mask, self.S = ch.dof_links, ch.link_rot, ch.link_mask, None
        self.frame_index = ch.frame_index
        self.pose_index = ch.frame_index[self.pose]
        self.lin_scale = (self.link_mask * self.wp[:, None])[:, :, None]                  # (t, l, 1)
        self.ang_scale = ((self.link_mask[self.pose] & self.link_rot) * self.wo[:, None])[:, None, :]  # (tp, 1, l)
        self.aim_ang = (self.link_mask[self.aim] & self.link_rot) * self.wp[self.aim][:, None]      # (ta, l)


# ------------------------------------------------------------------------------------------ kernels
class _Batch:
    """Residuals, Jacobians and the vectorised LM loop of one ``_BatchProblem``."""

    def __init__(self, bp: _BatchProblem, opts: IKOptions) -> None:
        self.bp, self.opts = bp, opts

    def state(self, Qk: np.ndarray) -> np.ndarray:
        """Chain states (B, chain k) from solved states (B, k): locked DoFs at q0."""
        bp = self.bp
        if bp.cols is None:
            return Qk
        full = np.broadcast_to(bp.full0, (len(Qk), len(bp.full0))).copy()
        full[:, bp.cols] = Qk
        return full

    def _aims(self, W: Frames, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                            np.ndarray]:
        """``aim_rows`` of the aim targets, (ta, B, ...) each."""
        bp = self.bp
        fi = bp.aim_fi
        return aim_rows(W.R[fi], W.p[fi], bp.aim_axes[:, None], bp.P[frames][:, bp.aim_idx].transpose(1, 0, 2),
                        bp.aim_pt[:, None])

    def residual(self, W: Frames, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Weighted residuals e (B, m), costs (B,), position errors (B, t) [m], orientation errors (B, tp + ta)
        [rad] (the pose targets', then the aim targets')."""
        bp = self.bp
        B = len(frames)
        dP = bp.P[frames] - W.p[bp.frame_index].transpose(1, 0, 2)          # (B, t, 3)
        perr = np.sqrt(np.einsum("bti,bti->bt", dP, dP))
        ep = (dP * bp.wp[:, None]).reshape(B, -1)
        aerr = np.zeros((B, 0))
        if bp.n_aim:                                   # aim rows in place of the position rows
            d, theta, _, _, _ = self._aims(W, frames)
            ep = ep.reshape(B, bp.t, 3)
            ep[:, bp.aim_idx] = (d * bp.wp[bp.aim_idx][:, None, None]).transpose(1, 0, 2)
            ep = ep.reshape(B, -1)
            perr[:, bp.aim_idx] = 0.0
            aerr = theta.T
        if not bp.n_pose:
            return ep, np.einsum("bi,bi->b", ep, ep), perr, aerr
        Rw = W.R[bp.pose_index].transpose(1, 0, 2, 3)                        # (B, tp, 3, 3)
        w = rotation_log_batch(bp.R[frames] @ Rw.transpose(0, 1, 3, 2))             # (B, tp, 3)
        oerr = np.sqrt(np.einsum("bti,bti->bt", w, w))
        e = np.concatenate((ep, (w * bp.wo[:, None]).reshape(B, -1)), axis=1)
        return e, np.einsum("bi,bi->b", e, e), perr, np.concatenate((oerr, aerr), axis=1)

    def jacobian(self, W: Frames, frames: np.ndarray) -> np.ndarray:
        """Weighted Jacobians (B, m, k) (``frames``: the clip frames of W, for the aim targets' goals)."""
        bp = self.bp
        z = W.R[bp.links, :, :, 2]                                           # (l, B, 3)
        o = W.p[bp.links]                                                    # (l, B, 3)
        p = W.p[bp.frame_index]                                              # (t, B, 3)
        B = z.shape[1]
        r = p[:, None] - o[None]                                             # (t, l, B, 3)
        lin = np.empty((3, bp.t, len(bp.links), B))
        np.subtract(z[..., 1] * r[..., 2], z[..., 2] * r[..., 1], out=lin[0])
        np.subtract(z[..., 2] * r[..., 0], z[..., 0] * r[..., 2], out=lin[1])
        np.subtract(z[..., 0] * r[..., 1], z[..., 1] * r[..., 0], out=lin[2])
        if not bp.link_rot.all():
            lin[:, :, ~bp.link_rot] = z[~bp.link_rot].transpose(2, 0, 1)[:, None]
        lin *= bp.lin_scale                                                  # (t, l, 1) mask * weight
        if bp.n_aim:    # w (omega_j x a_w + (I - u_hat u_hat^T) J_p,j / |c - p|), J_p already weighted, masked
            _, _, a, uh, inv = self._aims(W, frames)                         # (ta, B, 3), (ta, B)
            za = np.cross(z[None], a[:, None])                               # (ta, l, B, 3)
            za *= bp.aim_ang[:, :, None, None]
            Jp = lin[:, bp.aim_idx]                                          # (3, ta, l, B)
            along = np.einsum("tbi,itlb->tlb", uh, Jp)
            proj = Jp - uh.transpose(2, 0, 1)[:, :, None] * along[None]
            lin[:, bp.aim_idx] = za.transpose(3, 0, 1, 2) + proj * inv[None, :, None, :]
        lin = lin.transpose(3, 1, 0, 2)                                      # (B, t, 3, l)
        if bp.S is not None:
            lin = lin @ bp.S
        J = lin.reshape(B, 3 * bp.t, -1)
        if bp.n_pose:
            ang = z.transpose(1, 2, 0)[:, None] * bp.ang_scale                # (B, tp, 3, l)
            if bp.S is not None:
                ang = ang @ bp.S
            J = np.concatenate((J, ang.reshape(B, 3 * bp.n_pose, -1)), axis=1)
        return J

    def converged(self, perr: np.ndarray, oerr: np.ndarray) -> np.ndarray:
        """(B,) True where every target is within its tolerances."""
        ok = np.asarray((perr <= self.bp.ptol).all(axis=1))
        if oerr.shape[1]:
            ok &= (oerr <= self.bp.otol).all(axis=1)
        return ok

    def solve(self, Qk: np.ndarray, frames: np.ndarray, budget: int, rng: np.random.Generator
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised LM from Qk (B, k) for the given clip frames: (Q, converged, perr, oerr, iterations).

        A frame whose attempt stalls (damping saturated, or ``_ATTEMPT`` iterations without converging)
        restarts, up to ``_RESTARTS`` times, from a random q inside the limits for the DoFs that move its
        missed targets (the others stay); each frame keeps its best attempt."""
        bp, ch = self.bp, self.bp.chain
        Q = Qk.copy()
        B = len(Q)
        W = forward_batch(ch, self.state(Q))
        e, cost, perr, oerr = self.residual(W, frames)
        done = self.converged(perr, oerr)
        best = (Q.copy(), cost.copy(), perr.copy(), oerr.copy())
        lam = np.full(B, _LAMBDA0)
        iters = np.zeros(B, dtype=int)
        attempt_it = np.zeros(B, dtype=int)
        restarts = np.zeros(B, dtype=int)
        eye = np.eye(bp.k)
        max_step = self.opts.max_step
        act = np.flatnonzero(~done)
        tail = max(1, int(_TAIL * B))
        for it in range(budget):
            if not len(act) or (len(act) <= tail and it >= _TAIL_AFTER):
                break          # a few hard frames left: solve_ik (null space, restarts) takes them
            iters[act] += 1
            attempt_it[act] += 1
            J = self.jacobian(W.take(act), frames[act])
            ea = e[act]
            Qa = Q[act]
            # active set: a DoF on a limit whose descent direction points outwards leaves the step
            g = np.einsum("bmk,bm->bk", J, ea)
            blocked = ((Qa <= bp.lo) & (g < 0.0)) | ((Qa >= bp.hi) & (g > 0.0))
            if blocked.any():
                J = J * ~blocked[:, None, :]
                g = g * ~blocked
            A = J.transpose(0, 2, 1) @ J
            mu = lam[act] ** 2 * (np.einsum("bii->b", A) / max(bp.k, 1)) + 1e-12
            dq = np.linalg.solve(A + mu[:, None, None] * eye, g[..., None])[..., 0]
            mx = np.abs(dq).max(axis=1)
            big = mx > max_step
            if big.any():
                dq[big] *= (max_step / mx[big])[:, None]
            Qn = np.minimum(np.maximum(Qa + dq, bp.lo), bp.hi)
            Wn = forward_batch(ch, self.state(Qn))
            en, cn, pn, on = self.residual(Wn, frames[act])
            better = cn < cost[act]
            ia = act[better]
            W.put(ia, Wn, better)
            Q[ia], e[ia], cost[ia], perr[ia], oerr[ia] = Qn[better], en[better], cn[better], pn[better], on[better]
            lam[ia] = np.maximum(lam[ia] * _LAMBDA_DOWN, _LAMBDA_MIN)
            lam[act[~better]] *= _LAMBDA_UP
            done[ia] = self.converged(pn[better], on[better])
            act = act[~done[act]]
            stalled = act[(lam[act] > _LAMBDA_MAX) | (attempt_it[act] >= _ATTEMPT)]
            if len(stalled):
                # keep each stalled frame's best attempt, then restart those with restarts left
                improve = stalled[cost[stalled] < best[1][stalled]]
                for arr, cur in zip(best, (Q, cost, perr, oerr)):
                    arr[improve] = cur[improve]
                again = stalled[restarts[stalled] < _RESTARTS]
                gone = np.setdiff1d(stalled, again)
                for arr, cur in zip((Q, cost, perr, oerr), best):     # finished: back to the best
                    arr[gone] = cur[gone]
                if len(again):
                    restarts[again] += 1
                    missed = best[2][again] > bp.ptol                     # (r, t)
                    if bp.n_pose:
                        missed[:, bp.pose] |= best[3][again][:, :bp.n_pose] > bp.otol
                    if bp.n_aim:
                        missed[:, bp.aim] |= best[3][again][:, bp.n_pose:] > bp.otol
                    moving = (missed.astype(float) @ bp.static.mask.astype(float)) > 0   # (r, k)
                    lo = np.where(np.isfinite(bp.lo), bp.lo, best[0][again] - math.pi)
                    hi = np.where(np.isfinite(bp.hi), bp.hi, best[0][again] + math.pi)
                    Qr = np.where(moving, rng.uniform(lo, hi), best[0][again])
                    Q[again] = Qr
                    Wr = forward_batch(ch, self.state(Qr))
                    W.put(again, Wr, np.arange(len(again)))
                    e[again], cost[again], perr[again], oerr[again] = self.residual(Wr, frames[again])
                    lam[again] = _LAMBDA0
                    attempt_it[again] = 0
                    done[again] = self.converged(perr[again], oerr[again])
                act = np.setdiff1d(act, gone[~done[gone]] if len(gone) else gone)
                act = act[~done[act]]
        # frames still active at the end of the budget: their best attempt
        rest = np.flatnonzero(~done)
        improve = rest[best[1][rest] < cost[rest]]
        for arr, cur in zip((Q, cost, perr, oerr), best):
            arr[improve] = cur[improve]
        return Q, done, perr, oerr, iters


_LAMBDA0, _LAMBDA_DOWN, _LAMBDA_UP, _LAMBDA_MIN, _LAMBDA_MAX = 1e-3, 1.0 / 3.0, 4.0, 1e-6, 1e3
_ATTEMPT, _RESTARTS = 15, 6      # iterations per vectorised attempt, restarts per frame
_LEVEL_BUDGET = 60               # vectorised iterations per level before the leftovers go to solve_ik
_COARSE = 32                     # stride of the frames solved first (from frame 0's solution)
_TAIL, _TAIL_AFTER = 0.05, 3     # a level stops when <= 5 % of its frames are left after 3 iterations


def _levels(F: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(frames, left, right) per vectorised level, after the coarse frames (multiples of ``_COARSE``):
    the stride s halves from ``_COARSE / 2`` to 1; frame (2m + 1) s lies between frames 2m s and
    (2m + 2) s, both solved before it (``right`` is -1 past the end of the clip)."""
    out = []
    s = _COARSE // 2
    while s >= 1:
        frames = np.arange(s, F, 2 * s)
        if len(frames):
            right = frames + s
            out.append((frames, frames - s, np.where(right < F, right, -1)))
        s //= 2
    return out


class _Clip:
    """The per-frame arrays of a clip (q (F, n), converged, position/orientation errors, iterations) and one
    way to fill them: solve chosen frames from chosen seeds, one ``solve_ik``-style attempt each (no
    restarts), in the compiled kernel or, without it, by ``solve_ik(restarts=0)``."""

    def __init__(self, sk: Skeleton, bp: _BatchProblem, opts: IKOptions, options: Mapping[str, object],
                 frame_targets: Callable[[int], dict[str, np.ndarray | Aim]], names: list[str], F: int,
                 kern: ModuleType | None) -> None:
        self.sk, self.bp, self.opts, self.kern = sk, bp, opts, kern
        self.frame_targets, self.names = frame_targets, names
        self.options = {**options, "restarts": 0}
        self.q = np.empty((F, sk.n))
        self.conv = np.zeros(F, dtype=np.bool_)
        self.perr = np.zeros((F, bp.t))
        self.oerr = np.zeros((F, bp.n_orient))
        self.iters = np.zeros(F, dtype=np.int64)
        self._Q = np.zeros((F, bp.k))                 # the kernel's solved-DoF rows

    def copy(self) -> _Clip:
        c = object.__new__(_Clip)
        c.__dict__.update(self.__dict__)
        for k in ("q", "conv", "perr", "oerr", "iters", "_Q"):
            setattr(c, k, getattr(self, k).copy())
        return c

    def store(self, i: int, res: IKResult) -> None:
        """Frame i from a ``solve_ik`` result (its iterations added to the frame's)."""
        self.q[i], self.conv[i] = res.q, res.converged
        self.iters[i] += res.iterations
        self.perr[i] = [res.residuals[n].position_error for n in self.names]
        self.oerr[i] = ([res.residuals[n].orientation_error for n, p in zip(self.names, self.bp.pose) if p]
                        + [res.residuals[n].orientation_error for n, a in zip(self.names, self.bp.aim) if a])

    def run(self, order: np.ndarray, seeds: np.ndarray, chained: bool, stop: bool,
            rest: np.ndarray | None = None, full: np.ndarray | None = None) -> int:
        """Solve frames ``order`` from ``seeds`` (full q, one per frame, or only the first when ``chained``:
        then each frame starts from the previous one's solution); with ``stop``, stop after the first frame
        that does not converge. ``rest``: the null space's rest of the solved DoFs (default the problem's);
        ``full``: the chain state with the locked DoFs' values (default q0's). Returns how many frames of
        ``order`` were solved."""
        bp, opts = self.bp, self.opts
        if self.kern is None:
            q = seeds[0]
            for n, i in enumerate(order.tolist()):
                self.iters[i] = 0
                res = solve_ik(self.sk, self.frame_targets(i), q0=q if chained else seeds[n],
                               **self.options)  # type: ignore[arg-type]
                self.store(i, res)
                q = res.q
                if stop and not res.converged:
                    return n + 1
            return len(order)
        kch, kst, ksv = bp.static.kdata
        self.q[order] = seeds[0] if chained else seeds              # locked DoFs and DoFs moving no target
        sq = np.minimum(np.maximum(np.ascontiguousarray(seeds[:, bp.dofs]), bp.lo), bp.hi)
        rest = bp.rest if rest is None else rest
        full = bp.full0.copy() if full is None else full
        done = self.kern.frames(*kch, *kst, *ksv, rest, bp.P, bp.R, bp.wp, bp.wo, full,
                                np.ascontiguousarray(order, dtype=np.int64), sq, chained, stop,
                                int(opts.max_iterations), float(opts.position_tolerance),
                                float(opts.orientation_tolerance), float(opts.null_space_gain), _NULL_FAR,
                                float(opts.max_step), float(opts.damping), self._Q, self.perr, self.oerr,
                                self.iters, self.conv)
        rows = order[:done]
        self.q[rows[:, None], bp.dofs[None, :]] = self._Q[rows]
        return int(done)


def _solve_compiled(clip: _Clip) -> int:
    """Frames 1.. one after the other, each one attempt from the previous frame's solution; a frame that
    attempt leaves unconverged goes to ``solve_ik`` (restarts) from the previous frame's solution, and the
    next frames go on from it. Returns the number of such fallbacks."""
    F = len(clip.q)
    fallbacks = 0
    i = 1
    while i < F:
        done = clip.run(np.arange(i, F), clip.q[i - 1:i], chained=True, stop=True)
        last = i + done - 1
        if not clip.conv[last]:
            fallbacks += 1
            clip.store(last, solve_ik(clip.sk, clip.frame_targets(last), q0=clip.q[last - 1],
                                      **{**clip.options, "restarts": clip.opts.restarts}))  # type: ignore
        i = last + 1
    return fallbacks


def solve_ik_batch(skeleton: Skeleton, targets_per_frame: Sequence[Mapping[str, npt.ArrayLike]]
                   | Mapping[str, npt.ArrayLike], q0: npt.ArrayLike | None = None, *,
                   rest_follows: npt.ArrayLike | None = None, smooth: bool = True,
                   **options: object) -> BatchIKResult:
    """Solve the same IK targets over many frames (a clip), vectorised across frames.

    Args:
        skeleton: the kinematic model.
        targets_per_frame: either a list (one entry per frame) of ``{frame name: target}`` with the same
            names in every frame, or ``{frame name: array}`` with (frames, 3) world positions [m] or
            (frames, 4, 4) world poses per target; an aim target is an ``Aim`` per frame (a list), its axis
            and kind (point or direction) the same in every frame.
        q0: initial guess of frame 0 [rad or m] (default ``skeleton.rest``); locked DoFs and DoFs that
            move none of the targets keep its (clipped) value in every frame. Per frame, (frames, n): frame
            i's locked DoFs and DoFs that move no target keep ``q0[i]`` (the solved DoFs start from frame
            i - 1's solution, frame 0 from ``q0[0]``), in the per-frame mode of ``rest`` below.
        **options: those of ``solve_ik`` (``IKOptions``); ``max_iterations``, ``restarts`` and ``seed``
            apply to the ``solve_ik`` calls (frame 0 and the fallbacks); ``null_space_gain`` and ``rest``
            only there too (the vectorised loop has no null-space term). ``rest`` may also be per frame,
            (frames, n) [rad or m]: then (and with ``rest_follows`` or a per-frame q0) every frame is one
            ``solve_ik`` attempt warm-started from the previous frame's solution with that frame's rest
            (the compiled kernel one frame per call; ``solve_ik`` with its restarts where the attempt
            misses; on the numpy path ``solve_ik`` per frame): what a per-frame loop of ``solve_ik`` gives.
        rest_follows: (frames, n) or (n,) booleans: where True, frame i's rest entry is frame i - 1's
            solution plus ``rest[i]`` (an offset; for frame 0, q0 plus it), e.g. a null space that pulls
            toward where the previous frame ended. The rest is clipped into the joint limits.
        smooth: spread branch switches over the frames before them (``_smooth_switches``); False keeps
            every frame as its warm-started solve left it.

    Returns:
        BatchIKResult (per-frame q, convergence and errors); q is always within the joint limits.

    Raises:
        KinematicsError / UnknownNameError: as ``solve_ik`` (bad targets, frames, options, locked names),
            and frames whose targets differ in names or shapes, or an aim target's axis or kind.
    """
    if not isinstance(skeleton, Skeleton):
        raise KinematicsError(f"solve_ik_batch: expected a Skeleton, got {type(skeleton).__name__}")
    for key in options:
        if key not in _OPTION_NAMES:
            raise UnknownNameError("IK option", key, _OPTION_NAMES)
    names, arrays, F, aims = _stack_targets(skeleton, targets_per_frame)
    per_frame = _rest_rows(skeleton, options.get("rest"), rest_follows, F, np.ndim(q0) == 2)  # type: ignore
    if per_frame is not None:
        options = {k: v for k, v in options.items() if k != "rest"}
    opts = IKOptions(**options)  # type: ignore[arg-type]
    Q0 = None
    if np.ndim(q0) == 2:                          # type: ignore[arg-type]
        Q0 = _q0_rows(skeleton, q0, F)
        q_start = Q0[0].copy()
    else:
        q_start = skeleton.rest.copy() if q0 is None else skeleton.clip(skeleton.check_q(q0, "q0"))
    bp = _BatchProblem(skeleton, names, arrays, opts, q_start, aims)

    def frame_targets(i: int) -> dict[str, np.ndarray | Aim]:
        return {n: (_aim(aims[n], arrays[n][i]) if n in aims else arrays[n][i]) for n in names}

    kern = _kernel_for(opts.backend)
    clip = _Clip(skeleton, bp, opts, options, frame_targets, names, F, kern)
    clip.q[:] = q_start
    if per_frame is not None:
        fallbacks = _solve_rest_chain(clip, options, np.broadcast_to(q_start, (F, skeleton.n)) if Q0 is None
                                      else Q0, *per_frame)
    else:
        clip.store(0, solve_ik(skeleton, frame_targets(0), q0=q_start, **options))  # type: ignore[arg-type]
        fallbacks = _solve_compiled(clip) if kern is not None else _solve_levels(clip, _Batch(bp, opts))
    smoothed = 0
    for _ in range(_SWITCH_PASSES if smooth else 0):   # a second pass takes what the first left
        n = _smooth_switches(clip)
        smoothed += n
        if not n:
            break
    return BatchIKResult(q=clip.q, converged=clip.conv, position_error=clip.perr.max(axis=1),
                         orientation_error=clip.oerr.max(axis=1) if bp.n_orient else np.zeros(F),
                         iterations=clip.iters, fallbacks=fallbacks, dof_names=skeleton.dof_tuple,
                         smoothed=smoothed)


def _q0_rows(sk: Skeleton, q0: object, F: int) -> np.ndarray:
    """Per-frame q0 rows (F, n), clipped into the limits."""
    try:
        Q = np.asarray(q0, dtype=float)
    except (TypeError, ValueError):
        raise KinematicsError("q0: expected numbers, (n,) or (frames, n)") from None
    if Q.shape != (F, sk.n):
        raise KinematicsError(f"q0: expected shape ({sk.n},) or ({F}, {sk.n}) (frames, DoFs), got {Q.shape}")
    if not np.isfinite(Q).all():
        raise KinematicsError("q0: contains NaN or inf")
    return np.minimum(np.maximum(Q, sk.lower), sk.upper)


def _rest_rows(sk: Skeleton, rest: object, follows: npt.ArrayLike | None, F: int, q0_rows: bool = False
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-frame rest rows (F, n) and follow flags (F, n), or None when the rest is one q and q0 too."""
    if follows is None and not q0_rows and (rest is None or np.ndim(rest) < 2):  # type: ignore[arg-type]
        return None
    try:
        R = np.asarray(sk.rest if rest is None else rest, dtype=float)
    except (TypeError, ValueError):
        raise KinematicsError("IK option rest: expected numbers, (n,) or (frames, n)") from None
    if R.shape not in ((sk.n,), (F, sk.n)):
        raise KinematicsError(f"IK option rest: expected shape ({sk.n},) or ({F}, {sk.n}) (frames, DoFs), "
                              f"got {R.shape}")
    if not np.isfinite(R).all():
        raise KinematicsError("IK option rest: contains NaN or inf")
    fl = np.zeros((F, sk.n), dtype=bool) if follows is None else np.asarray(follows)
    if fl.dtype != np.bool_ or fl.shape not in ((sk.n,), (F, sk.n)):
        raise KinematicsError(f"rest_follows: expected booleans of shape ({sk.n},) or ({F}, {sk.n}), "
                              f"got {fl.dtype} {fl.shape}")
    return np.broadcast_to(R, (F, sk.n)), np.broadcast_to(fl, (F, sk.n))


def _solve_rest_chain(clip: _Clip, options: Mapping[str, object], Q0: np.ndarray, R: np.ndarray,
                      follows: np.ndarray) -> int:
    """Frame after frame with a rest (and q0) per frame: frame i starts from ``Q0[i]`` with the solved DoFs
    at frame i - 1's solution (frame 0: ``Q0[0]``), one attempt (the compiled kernel's ``attempt``, the
    function ``solve_ik`` calls, so nothing more to load or compile), then ``solve_ik`` with its restarts
    where that attempt misses (frame 0 and the numpy path: ``solve_ik`` directly), as a per-frame loop of
    ``solve_ik`` does. Returns the fallbacks."""
    sk, bp, opts, kern = clip.sk, clip.bp, clip.opts, clip.kern
    F = len(clip.q)
    lower, upper = sk.lower, sk.upper

    def rest_of(i: int) -> np.ndarray:
        prev = Q0[0] if i == 0 else clip.q[i - 1]
        return np.minimum(np.maximum(np.where(follows[i], prev + R[i], R[i]), lower), upper)

    def by_solve_ik(i: int) -> None:
        seed = Q0[i].copy()
        if i:
            seed[bp.dofs] = clip.q[i - 1, bp.dofs]
        clip.store(i, solve_ik(sk, clip.frame_targets(i), q0=seed, rest=rest_of(i),
                               **options))  # type: ignore[arg-type]

    by_solve_ik(0)
    if kern is None:
        for i in range(1, F):
            by_solve_ik(i)
        return 0
    kch, kst, ksv = bp.static.kdata
    attempt = kern.attempt
    dofs, cdofs = bp.dofs, bp.chain.dofs
    W = np.empty((bp.chain.n_links, 4, 4))
    args = (int(opts.max_iterations), float(opts.position_tolerance), float(opts.orientation_tolerance),
            float(opts.null_space_gain), _NULL_FAR, float(opts.max_step), float(opts.damping))
    fallbacks = 0
    for i in range(1, F):
        rest = rest_of(i)[dofs]
        seed = clip.q[i - 1, dofs]
        q = clip._Q[i]
        _, it, ok = attempt(*kch, *kst, *ksv, rest, bp.P[i], bp.R[i], bp.wp, bp.wo, Q0[i, cdofs], seed, *args, q,
                            W, clip.perr[i], clip.oerr[i])
        clip.q[i] = Q0[i]
        clip.q[i, dofs] = q
        clip.iters[i], clip.conv[i] = it, ok
        if not ok:
            fallbacks += 1
            by_solve_ik(i)
    return fallbacks


def _solve_levels(clip: _Clip, batch: _Batch) -> int:
    """The numpy path: coarse frames by ``solve_ik``, then the vectorised levels (module docstring)."""
    bp, opts, Qall = clip.bp, clip.opts, clip.q
    F = len(Qall)
    fallbacks = 0

    def scalar(i: int, seed: np.ndarray) -> None:
        clip.store(i, solve_ik(clip.sk, clip.frame_targets(i), q0=seed,
                               **{**clip.options, "restarts": opts.restarts}))  # type: ignore[arg-type]

    for i in range(_COARSE, F, _COARSE):           # the coarse frames, each from the one before
        scalar(i, Qall[i - _COARSE])
    rng = np.random.default_rng(opts.seed)
    for frames, left, right in _levels(F):
        # start from the mean of the two neighbours (the left one alone at the end of the clip): the
        # damped steps from there stay close to both, so the clip stays continuous
        seeds = Qall[left].copy()
        both = right >= 0
        seeds[both] = 0.5 * (seeds[both] + Qall[right[both]])
        Qk = np.minimum(np.maximum(seeds[:, bp.dofs], bp.lo), bp.hi)
        Q, done, pe, oe, it = batch.solve(Qk, frames, _LEVEL_BUDGET, rng)
        Qall[frames[:, None], bp.dofs[None, :]] = Q
        clip.conv[frames], clip.perr[frames], clip.oerr[frames], clip.iters[frames] = done, pe, oe, it
        for j in np.flatnonzero(~done):
            fallbacks += 1
            scalar(int(frames[j]), Qall[frames[j]])      # from the vectorised loop's best attempt
    return fallbacks


_SWITCH_FACTOR, _SWITCH_MIN = 8.0, 0.1   # a branch switch: a step > 8x the clip's median step and > 0.1 rad
_SWITCH_SPAN = 60                        # frames over which a switch is spread (0.5 s at 120 fps)
_SWITCH_PASSES = 2


def _smooth_switches(clip: _Clip) -> int:
    """Spread each branch switch (a jump between consecutive converged frames) over the frames before it.

    At a jump from frame i - 1 to i (solution branch A before, B from i on): solve frames i - 1, i - 2, ...
    backwards from frame i's solution (branch B, up to ``_SWITCH_SPAN`` frames, while they converge), then
    re-solve those frames from the blend ``(1 - a) A_j + a B_j``, ``a`` rising from 0 to 1 over the span.
    The repair is kept only if every frame of it converged and the span's largest step shrank.
    Returns the number of switches smoothed."""
    Q = clip.q
    F = len(Q)
    if F < 3:
        return 0
    step = np.abs(np.diff(Q, axis=0)).max(axis=1)                  # step[i - 1]: from frame i - 1 to i
    limit = max(_SWITCH_FACTOR * float(np.median(step)), _SWITCH_MIN)
    smoothed = 0
    for i in (np.flatnonzero(step > limit) + 1).tolist():
        if not (clip.conv[i] and clip.conv[i - 1]):
            continue
        back = clip.copy()
        order = np.arange(i - 1, max(0, i - _SWITCH_SPAN) - 1, -1)
        done = back.run(order, Q[i:i + 1], chained=True, stop=True)
        if not back.conv[order[done - 1]]:
            done -= 1
        if done < 2:
            continue
        first = int(order[done - 1])
        span = np.arange(first, i)
        a = ((span - first + 1) / (i - first + 1))[:, None]
        new = back.copy()
        new.run(span, (1.0 - a) * Q[span] + a * back.q[span], chained=False, stop=False)
        for j in span[~new.conv[span]].tolist():        # keep branch B where the blend did not converge
            new.q[j], new.conv[j], new.perr[j], new.oerr[j] = back.q[j], True, back.perr[j], back.oerr[j]
        lo = max(first - 1, 0)
        if np.abs(np.diff(new.q[lo:i + 1], axis=0)).max() >= np.abs(np.diff(Q[lo:i + 1], axis=0)).max():
            continue
        for arr in ("q", "conv", "perr", "oerr", "iters"):
            getattr(clip, arr)[span] = getattr(new, arr)[span]
        smoothed += 1
    return smoothed


