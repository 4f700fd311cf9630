"""The compiled IK kernel (numba): one ``solve_ik`` attempt -- FK, residual, Jacobian, active set, damped
step, Levenberg-Marquardt damping and stall test -- in one function, the same algorithm as
``puppet.kinematics.ik._Solver.attempt`` (the pure-numpy reference), plus a clip loop for
``solve_ik_batch``. Imported only when numba is importable (the ``fast`` extra); ``puppet.kinematics.backend``
chooses. Functions are compiled on first use and cached on disk (``cache=True``).

Data layout (built by ``ik._Static.kernel_data``): the chain's links in topological order (``parent``,
constant transforms ``P``, kind 0 fixed / 1 rotation about local z / 2 translation along local z, and for
DoF links the chain DoF ``lk`` with the mimic gain ``lmult`` and offset ``loff``); the Jacobian runs over
the DoF links ``dl`` (solved column ``dl_col`` or -1 when locked, gain, rotation flag, which targets each
one moves ``lmask``). Residual rows: per target x, y, z of ``w (p* - p)`` -- or, for an aim target
(``akind`` 1: at the point ``p*``, 2: along the direction ``p*``; local unit axis ``aax``), of
``w (u_hat - a_w)`` (see ``puppet.kinematics.aim``) --, then per pose target ``w_o log(R* R^T)``. The
orientation errors are the pose targets', then the aim targets' angles. Units: metres and radians.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

_NULL_CAP2 = 0.25      # (ik._NULL_CAP2)
_FULL_DAMPING_STEP = 1.0
_LAMBDA_DOWN, _LAMBDA_UP, _LAMBDA_MIN, _LAMBDA_MAX = 0.5, 4.0, 1e-4, 10.0
_STALL_STEPS, _STALL_RATIO = 4, 0.9


@njit(cache=True)
def fk(parent, P, lkind, lk, lmult, loff, full, W):  # pragma: no cover - compiled
    """World 4x4 transforms W (L, 4, 4) of the chain's links for the chain state ``full``."""
    T = np.empty((3, 4))
    for i in range(parent.shape[0]):
        for r in range(3):
            for c in range(4):
                T[r, c] = P[i, r, c]
        kind = lkind[i]
        if kind == 1:
            v = lmult[i] * full[lk[i]] + loff[i]
            cv = math.cos(v)
            sv = math.sin(v)
            for r in range(3):
                a = P[i, r, 0]
                b = P[i, r, 1]
                T[r, 0] = cv * a + sv * b
                T[r, 1] = cv * b - sv * a
        elif kind == 2:
            v = lmult[i] * full[lk[i]] + loff[i]
            for r in range(3):
                T[r, 3] = P[i, r, 3] + v * P[i, r, 2]
        p = parent[i]
        if p < 0:
            for r in range(3):
                for c in range(4):
                    W[i, r, c] = T[r, c]
        else:
            for r in range(3):
                w0 = W[p, r, 0]
                w1 = W[p, r, 1]
                w2 = W[p, r, 2]
                for c in range(4):
                    W[i, r, c] = w0 * T[0, c] + w1 * T[1, c] + w2 * T[2, c]
                W[i, r, 3] += W[p, r, 3]
        W[i, 3, 0] = 0.0
        W[i, 3, 1] = 0.0
        W[i, 3, 2] = 0.0
        W[i, 3, 3] = 1.0


@njit(cache=True)
def log3(m00, m01, m02, m10, m11, m12, m20, m21, m22):  # pragma: no cover - compiled
    """Rotation vector of a rotation matrix given by its entries (as ``transforms._log3``)."""
    vx = m21 - m12
    vy = m02 - m20
    vz = m10 - m01
    c = 0.5 * (m00 + m11 + m22 - 1.0)
    s = 0.5 * math.sqrt(vx * vx + vy * vy + vz * vz)
    theta = math.atan2(s, c)
    if c > 0.0 or s > 0.3:
        f = 0.5 if s < 1e-9 else 0.5 * theta / s
        return f * vx, f * vy, f * vz
    one_c = 1.0 - c
    # (scalars and branches only: a tuple indexed by a variable or a list costs seconds of first compile)
    a0 = max((m00 - c) / one_c, 0.0)
    a1 = max((m11 - c) / one_c, 0.0)
    a2 = max((m22 - c) / one_c, 0.0)
    s01 = 0.5 * (m01 + m10)
    s02 = 0.5 * (m02 + m20)
    s12 = 0.5 * (m12 + m21)
    if a0 >= a1 and a0 >= a2:                      # the largest diagonal entry (the first on ties)
        ai = math.sqrt(a0)
        a0, a1, a2 = ai, s01 / (one_c * ai), s02 / (one_c * ai)
    elif a1 >= a2:
        ai = math.sqrt(a1)
        a0, a1, a2 = s01 / (one_c * ai), ai, s12 / (one_c * ai)
    else:
        ai = math.sqrt(a2)
        a0, a1, a2 = s02 / (one_c * ai), s12 / (one_c * ai), ai
    n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    sign = 1.0 if a0 * vx + a1 * vy + a2 * vz >= 0.0 else -1.0
    f = sign * theta / n
    return a0 * f, a1 * f, a2 * f


@njit(cache=True)
def aim_dir(W, f, kind, ax, gp, i):  # pragma: no cover - compiled
    """(a_w, u_hat, J_p scale) of aim target i on link f: the aimed world axis, the unit direction to the
    point (or the direction) and 1 / distance (0 for a direction, or an undefined point: u_hat = -a_w)."""
    a0 = W[f, 0, 0] * ax[i, 0] + W[f, 0, 1] * ax[i, 1] + W[f, 0, 2] * ax[i, 2]
    a1 = W[f, 1, 0] * ax[i, 0] + W[f, 1, 1] * ax[i, 1] + W[f, 1, 2] * ax[i, 2]
    a2 = W[f, 2, 0] * ax[i, 0] + W[f, 2, 1] * ax[i, 1] + W[f, 2, 2] * ax[i, 2]
    if kind == 1:
        u0 = gp[i, 0] - W[f, 0, 3]
        u1 = gp[i, 1] - W[f, 1, 3]
        u2 = gp[i, 2] - W[f, 2, 3]
    else:
        u0 = gp[i, 0]
        u1 = gp[i, 1]
        u2 = gp[i, 2]
    n = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    if n < 1e-12:
        return a0, a1, a2, -a0, -a1, -a2, 0.0
    inv = 1.0 / n if kind == 1 else 0.0
    return a0, a1, a2, u0 / n, u1 / n, u2 / n, inv


@njit(cache=True)
def residual(W, fidx, pfi, akind, aax, gp, gR, wp, wo, e, perr, oerr):  # pragma: no cover - compiled
    """Weighted residual into e (m,), errors into perr (t,) [m] / oerr (tp + ta,) [rad]; returns |e|^2."""
    t = fidx.shape[0]
    tp = pfi.shape[0]
    cost = 0.0
    na = 0
    for i in range(t):
        f = fidx[i]
        if akind[i] > 0:
            a0, a1, a2, u0, u1, u2, _ = aim_dir(W, f, akind[i], aax, gp, i)
            d0 = u0 - a0
            d1 = u1 - a1
            d2 = u2 - a2
            c0 = a1 * u2 - a2 * u1
            c1 = a2 * u0 - a0 * u2
            c2 = a0 * u1 - a1 * u0
            oerr[tp + na] = math.atan2(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2), a0 * u0 + a1 * u1 + a2 * u2)
            na += 1
            perr[i] = 0.0
            w = wp[i]
            e[3 * i] = w * d0
            e[3 * i + 1] = w * d1
            e[3 * i + 2] = w * d2
            cost += w * w * (d0 * d0 + d1 * d1 + d2 * d2)
            continue
        dx = gp[i, 0] - W[f, 0, 3]
        dy = gp[i, 1] - W[f, 1, 3]
        dz = gp[i, 2] - W[f, 2, 3]
        d2 = dx * dx + dy * dy + dz * dz
        perr[i] = math.sqrt(d2)
        w = wp[i]
        e[3 * i] = w * dx
        e[3 * i + 1] = w * dy
        e[3 * i + 2] = w * dz
        cost += w * w * d2
    for j in range(pfi.shape[0]):
        f = pfi[j]
        M = np.empty((3, 3))
        for a in range(3):
            for b in range(3):
                M[a, b] = gR[j, a, 0] * W[f, b, 0] + gR[j, a, 1] * W[f, b, 1] + gR[j, a, 2] * W[f, b, 2]
        rx, ry, rz = log3(M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2], M[2, 0], M[2, 1], M[2, 2])
        o2 = rx * rx + ry * ry + rz * rz
        oerr[j] = math.sqrt(o2)
        w = wo[j]
        r0 = 3 * t + 3 * j
        e[r0] = w * rx
        e[r0 + 1] = w * ry
        e[r0 + 2] = w * rz
        cost += w * w * o2
    return cost


@njit(cache=True)
def jacobian(W, fidx, pslot, akind, aax, dl, dl_col, dl_mult, dl_rot, lmask, gp, wp, wo, J):  # pragma: no cover
    """Weighted Jacobian J (m, solved DoFs) of ``residual``'s rows (mimic gains summed per DoF); aim rows:
    ``w (omega_j x a_w + (I - u_hat u_hat^T) J_p,j / |c - p|)``."""
    t = fidx.shape[0]
    J[:, :] = 0.0
    for i in range(t):
        f = fidx[i]
        px = W[f, 0, 3]
        py = W[f, 1, 3]
        pz = W[f, 2, 3]
        s = pslot[i]
        if akind[i] > 0:
            a0, a1, a2, u0, u1, u2, inv = aim_dir(W, f, akind[i], aax, gp, i)
            for j in range(dl.shape[0]):
                col = dl_col[j]
                if col < 0 or not lmask[i, j]:
                    continue
                li = dl[j]
                zx = W[li, 0, 2]
                zy = W[li, 1, 2]
                zz = W[li, 2, 2]
                w = wp[i] * dl_mult[j]
                if dl_rot[j]:
                    rx = px - W[li, 0, 3]
                    ry = py - W[li, 1, 3]
                    rz = pz - W[li, 2, 3]
                    j0 = zy * rz - zz * ry
                    j1 = zz * rx - zx * rz
                    j2 = zx * ry - zy * rx
                    g0 = zy * a2 - zz * a1
                    g1 = zz * a0 - zx * a2
                    g2 = zx * a1 - zy * a0
                else:
                    j0 = zx
                    j1 = zy
                    j2 = zz
                    g0 = 0.0
                    g1 = 0.0
                    g2 = 0.0
                if inv > 0.0:
                    along = u0 * j0 + u1 * j1 + u2 * j2
                    g0 += (j0 - u0 * along) * inv
                    g1 += (j1 - u1 * along) * inv
                    g2 += (j2 - u2 * along) * inv
                J[3 * i, col] += w * g0
                J[3 * i + 1, col] += w * g1
                J[3 * i + 2, col] += w * g2
            continue
        for j in range(dl.shape[0]):
            col = dl_col[j]
            if col < 0 or not lmask[i, j]:
                continue
            li = dl[j]
            zx = W[li, 0, 2]
            zy = W[li, 1, 2]
            zz = W[li, 2, 2]
            w = wp[i] * dl_mult[j]
            if dl_rot[j]:
                rx = px - W[li, 0, 3]
                ry = py - W[li, 1, 3]
                rz = pz - W[li, 2, 3]
                J[3 * i, col] += w * (zy * rz - zz * ry)
                J[3 * i + 1, col] += w * (zz * rx - zx * rz)
                J[3 * i + 2, col] += w * (zx * ry - zy * rx)
                if s >= 0:
                    wa = wo[s] * dl_mult[j]
                    r0 = 3 * t + 3 * s
                    J[r0, col] += wa * zx
                    J[r0 + 1, col] += wa * zy
                    J[r0 + 2, col] += wa * zz
            else:
                J[3 * i, col] += w * zx
                J[3 * i + 1, col] += w * zy
                J[3 * i + 2, col] += w * zz


@njit(cache=True)
def _cholesky_solve(A, n, Y, nrhs):  # pragma: no cover - compiled
    """Solve (A[:n, :n]) X = Y[:n, :nrhs] in place (A overwritten by its Cholesky factor); False if not SPD."""
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for c in range(nrhs):
        for i in range(n):
            s = Y[i, c]
            for k in range(i):
                s -= A[i, k] * Y[k, c]
            Y[i, c] = s / A[i, i]
        for i in range(n - 1, -1, -1):
            s = Y[i, c]
            for k in range(i + 1, n):
                s -= A[k, i] * Y[k, c]
            Y[i, c] = s / A[i, i]
    return True


@njit(cache=True)
def _ratio(perr, oerr, ptol, otol):  # pragma: no cover - compiled
    r = 0.0
    for i in range(perr.shape[0]):
        r = max(r, perr[i] / ptol)
    for i in range(oerr.shape[0]):
        r = max(r, oerr[i] / otol)
    return r


@njit(cache=True)
def _copy1(src, dst):  # pragma: no cover - compiled
    """dst[:] = src for 1-D arrays of equal length."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(cache=True)
def attempt(parent, P, lkind, lk, lmult, loff, fidx, pslot, pfi, akind, aax, dl, dl_col, dl_mult, dl_rot, lmask,
            cols, lo, hi, wrap, pinned, rest, gp, gR, wp, wo, full, q0, budget, ptol, otol, gain, null_far,
            max_step, damping, q_out, W_out, perr_out, oerr_out):  # pragma: no cover - compiled
    """One attempt from q0 (solved DoFs, inside the limits) for at most ``budget`` linearisations.

    ``full`` is the chain state (locked DoFs at their values; the solved ones are overwritten). Writes the
    attempt's end state into q_out, W_out, perr_out, oerr_out; returns (cost, iterations, converged).
    The null-space pull (``gain``) acts while the worst error exceeds ``null_far`` tolerances.
    """
    ks = q0.shape[0]
    t = fidx.shape[0]
    tp = pfi.shape[0]
    m = 3 * t + 3 * tp
    to = tp
    for i in range(t):
        if akind[i] > 0:
            to += 1
    L = parent.shape[0]
    q = q0.copy()
    qn = np.empty(ks)
    for c in range(ks):
        full[cols[c]] = q[c]
    W = np.empty((L, 4, 4))
    Wn = np.empty((L, 4, 4))
    fk(parent, P, lkind, lk, lmult, loff, full, W)
    e = np.empty(m)
    en = np.empty(m)
    perr = np.empty(t)
    pn = np.empty(t)
    oerr = np.empty(to)
    on = np.empty(to)
    cost = residual(W, fidx, pfi, akind, aax, gp, gR, wp, wo, e, perr, oerr)
    ratio = _ratio(perr, oerr, ptol, otol)
    lam = -1.0
    redundant = ks > m // 2
    at_lo = np.empty(ks, dtype=np.bool_)
    at_hi = np.empty(ks, dtype=np.bool_)
    below = np.empty(ks, dtype=np.bool_)
    above = np.empty(ks, dtype=np.bool_)
    for c in range(ks):
        at_lo[c] = q[c] <= lo[c]
        at_hi[c] = q[c] >= hi[c]
    J = np.empty((m, ks))
    Jf = np.empty((m, ks))
    free = np.empty(ks, dtype=np.int64)
    zf = np.empty(ks)
    dq = np.empty(ks)
    tv = np.empty(ks)
    nmax = max(m, ks)
    A = np.empty((nmax, nmax))
    M = np.empty((nmax, nmax))
    rhs = np.empty((nmax, 2))
    Y = np.empty((nmax, 2))
    two_pi = 2.0 * math.pi
    it = 0
    stall = 0
    converged = False
    while True:
        if ratio <= 1.0:
            converged = True
            break
        if it >= budget or ks == 0:
            break
        it += 1
        jacobian(W, fidx, pslot, akind, aax, dl, dl_col, dl_mult, dl_rot, lmask, gp, wp, wo, J)
        # active set: DoFs on a limit whose descent direction points outwards leave the step
        nf = 0
        for c in range(ks):
            blocked = pinned[c]
            if not blocked and (at_lo[c] or at_hi[c]):
                g = 0.0
                for r in range(m):
                    g += e[r] * J[r, c]
                blocked = (at_lo[c] and g < 0.0) or (at_hi[c] and g > 0.0)
            if wrap[c]:
                blocked = False
            if not blocked:
                free[nf] = c
                nf += 1
        if nf == 0:
            break
        for r in range(m):
            for j in range(nf):
                Jf[r, j] = J[r, free[j]]
        use_null = gain > 0.0 and redundant and ratio > null_far
        nz = 0.0
        if use_null:
            for j in range(nf):
                zf[j] = gain * (rest[free[j]] - q[free[j]])
                nz += zf[j] * zf[j]
            if not nz > 0.0:
                use_null = False
        wide = m <= nf
        n = m if wide else nf
        if wide:                                   # A = Jf Jf^T (m x m); rhs = e, Jf z
            for a in range(m):
                for b in range(a + 1):
                    s = 0.0
                    for j in range(nf):
                        s += Jf[a, j] * Jf[b, j]
                    A[a, b] = s
                    A[b, a] = s
                rhs[a, 0] = e[a]
                if use_null:
                    s = 0.0
                    for j in range(nf):
                        s += Jf[a, j] * zf[j]
                    rhs[a, 1] = s
        else:                                      # A = Jf^T Jf (nf x nf); rhs = Jf^T e, z
            for a in range(nf):
                for b in range(a + 1):
                    s = 0.0
                    for r in range(m):
                        s += Jf[r, a] * Jf[r, b]
                    A[a, b] = s
                    A[b, a] = s
                s = 0.0
                for r in range(m):
                    s += Jf[r, a] * e[r]
                rhs[a, 0] = s
                if use_null:
                    rhs[a, 1] = zf[a]
        scale2 = 0.0
        for a in range(n):
            scale2 += A[a, a]
        if scale2 < 1e-24:                         # nothing moves the targets (any more)
            break
        if lam < 0.0:   # first step: damp less when the expected step (~|e| / s_max [rad]) is small
            lam = damping * min(1.0, math.sqrt(cost / scale2) / _FULL_DAMPING_STEP) ** 2
            lam = max(lam, _LAMBDA_MIN)
        failed = False
        while True:
            mu = lam * lam * scale2
            nrhs = 2 if use_null else 1
            for a in range(n):
                for b in range(n):
                    M[a, b] = A[a, b]
                M[a, a] += mu
                Y[a, 0] = rhs[a, 0]
                Y[a, 1] = rhs[a, 1]
            if not _cholesky_solve(M, n, Y, nrhs):
                failed = True
                break
            if wide:
                for j in range(nf):
                    s = 0.0
                    for r in range(m):
                        s += Jf[r, j] * Y[r, 0]
                    tv[j] = s
            else:
                for j in range(nf):
                    tv[j] = Y[j, 0]
            if use_null:
                tt = 0.0
                for j in range(nf):
                    tt += tv[j] * tv[j]
                alpha = min(1.0, math.sqrt(_NULL_CAP2 * tt / nz))
                for j in range(nf):
                    if wide:
                        s = 0.0
                        for r in range(m):
                            s += Jf[r, j] * Y[r, 1]
                        proj = zf[j] - s
                    else:
                        proj = mu * Y[j, 1]
                    dq[j] = tv[j] + alpha * proj
            else:
                for j in range(nf):
                    dq[j] = tv[j]
            mx = 0.0
            for j in range(nf):
                mx = max(mx, abs(dq[j]))
            if mx > max_step:
                f = max_step / mx
                for j in range(nf):
                    dq[j] *= f
            for c in range(ks):
                qn[c] = q[c]
            for j in range(nf):
                qn[free[j]] += dq[j]
            hit = False
            for c in range(ks):
                if wrap[c]:                        # full-turn rotations wrap around instead
                    if qn[c] > hi[c]:
                        qn[c] -= two_pi
                    elif qn[c] < lo[c]:
                        qn[c] += two_pi
                below[c] = qn[c] <= lo[c]
                above[c] = qn[c] >= hi[c]
                if below[c] or above[c]:
                    hit = True
                    qn[c] = min(max(qn[c], lo[c]), hi[c])
            for c in range(ks):
                full[cols[c]] = qn[c]
            fk(parent, P, lkind, lk, lmult, loff, full, Wn)
            cn = residual(Wn, fidx, pfi, akind, aax, gp, gR, wp, wo, en, pn, on)
            if cn < cost:
                q, qn = qn, q
                W, Wn = Wn, W
                e, en = en, e
                perr, pn = pn, perr
                oerr, on = on, oerr
                cost = cn
                for c in range(ks):
                    at_lo[c] = below[c] and hit
                    at_hi[c] = above[c] and hit
                new_ratio = _ratio(perr, oerr, ptol, otol)
                stall = stall + 1 if new_ratio > _STALL_RATIO * ratio else 0
                ratio = new_ratio
                lam = max(lam * _LAMBDA_DOWN, _LAMBDA_MIN)
                break
            use_null = False                       # a failed step: no null-space term, more damping
            lam *= _LAMBDA_UP
            if lam > _LAMBDA_MAX:
                failed = True
                break
        if failed or stall >= _STALL_STEPS:
            break
    _copy1(q, q_out)          # (explicit loops: a slice assignment compiles numba's shape-mismatch message,
    _copy1(perr, perr_out)    # about 6 s of the first compile)
    _copy1(oerr, oerr_out)
    for i in range(L):
        for r in range(4):
            for c in range(4):
                W_out[i, r, c] = W[i, r, c]
    return cost, it, converged


@njit(cache=True)
def costs(parent, P, lkind, lk, lmult, loff, fidx, pslot, pfi, akind, aax, cols, gp, gR, wp, wo, full,
          Q):  # pragma: no cover
    """Squared weighted residual norms (B,) of the solved states Q (B, solved DoFs)."""
    L = parent.shape[0]
    t = fidx.shape[0]
    tp = pfi.shape[0]
    W = np.empty((L, 4, 4))
    e = np.empty(3 * t + 3 * tp)
    perr = np.empty(t)
    oerr = np.empty(tp + t)
    out = np.empty(Q.shape[0])
    for b in range(Q.shape[0]):
        for c in range(cols.shape[0]):
            full[cols[c]] = Q[b, c]
        fk(parent, P, lkind, lk, lmult, loff, full, W)
        out[b] = residual(W, fidx, pfi, akind, aax, gp, gR, wp, wo, e, perr, oerr)
    return out


@njit(cache=True)
def frames(parent, P, lkind, lk, lmult, loff, fidx, pslot, pfi, akind, aax, dl, dl_col, dl_mult, dl_rot, lmask,
           cols, lo, hi, wrap, pinned, rest, GP, GR, wp, wo, full, order, seeds, chained, stop, budget, ptol,
           otol, gain, null_far, max_step, damping, Q, perr, oerr, iters, conv):  # pragma: no cover
    """One attempt for each clip frame ``order[n]`` (targets GP (F, t, 3), GR (F, tp, 3, 3)), from
    ``seeds[n]``, or when ``chained`` from the previous frame's solution (``seeds[0]`` for the first). Writes
    Q (F, solved), perr (F, t), oerr (F, tp), iters, conv at the frame's row; with ``stop``, stops after the
    first frame that does not converge. Returns how many entries of ``order`` were done."""
    L = parent.shape[0]
    W = np.empty((L, 4, 4))
    q = seeds[0].copy()
    for n in range(order.shape[0]):
        i = order[n]
        if n > 0 and not chained:
            _copy1(seeds[n], q)
        _, it, ok = attempt(parent, P, lkind, lk, lmult, loff, fidx, pslot, pfi, akind, aax, dl, dl_col, dl_mult,
                            dl_rot, lmask, cols, lo, hi, wrap, pinned, rest, GP[i], GR[i], wp, wo, full, q, budget,
                            ptol, otol, gain, null_far, max_step, damping, Q[i], W, perr[i], oerr[i])
        iters[i] = it
        conv[i] = ok
        if stop and not ok:
            return n + 1
        _copy1(Q[i], q)
    return order.shape[0]
