"""The compiled clip loop of ``solve_ik_batch``'s per-frame mode (numba): frame after frame one
``_kernel.attempt`` from the previous frame's solution, each frame with its own null-space rest and its own
chain state (locked DoFs' values). Imported only with the compiled kernel; cached on disk like it.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from puppet.kinematics._kernel import attempt


@njit(cache=True)
def frames_rest(parent, P, lkind, lk, lmult, loff, fidx, pslot, pfi, dl, dl_col, dl_mult, dl_rot, lmask,
                cols, lo, hi, wrap, pinned, R, follows, GP, GR, wp, wo, FULL, first, seed, budget, ptol, otol,
                gain, null_far, max_step, damping, Q, perr, oerr, iters, conv):  # pragma: no cover - compiled
    """Frames ``first``, ``first + 1``, ... of the clip: frame i starts from the previous solution (``seed``
    for ``first``; solved DoFs, inside the limits), pulls in the null space toward
    ``clip(follows[i] ? previous + R[i] : R[i])`` (solved DoFs, (F, ks)), and runs on the chain state
    ``FULL[i]`` (the locked DoFs' values; the solved ones are overwritten). Writes Q, perr, oerr, iters, conv
    at each frame's row; stops after the first frame that does not converge. Returns the next frame."""
    L = parent.shape[0]
    F = GP.shape[0]
    ks = seed.shape[0]
    W = np.empty((L, 4, 4))
    q = seed.copy()
    rest = np.empty(ks)
    full = np.empty(FULL.shape[1])
    for i in range(first, F):
        for c in range(ks):
            r = q[c] + R[i, c] if follows[i, c] else R[i, c]
            rest[c] = min(max(r, lo[c]), hi[c])
        full[:] = FULL[i]
        _, it, ok = attempt(parent, P, lkind, lk, lmult, loff, fidx, pslot, pfi, dl, dl_col, dl_mult, dl_rot,
                            lmask, cols, lo, hi, wrap, pinned, rest, GP[i], GR[i], wp, wo, full, q, budget,
                            ptol, otol, gain, null_far, max_step, damping, Q[i], W, perr[i], oerr[i])
        iters[i] = it
        conv[i] = ok
        if not ok:
            return i + 1
        q[:] = Q[i]
    return F
