"""Which IK kernel runs: the compiled one (numba, the ``fast`` extra) or the pure-numpy reference.

``"auto"`` (the default of the ``backend`` IK option) picks numba when it imports, unless the environment
variable ``PUPPET_IK_BACKEND=numpy`` (read on the first IK call) forces the numpy path; ``"numpy"`` and
``"numba"`` ask for one.
numba is imported on the first solve that wants it, not when puppet is imported; its functions compile on
their first call and are cached on disk (see docs/kinematics.md for what that costs).
"""
from __future__ import annotations

import os
from types import ModuleType

from puppet.errors import KinematicsError

BACKENDS = ("auto", "numpy", "numba")
ENV_VAR = "PUPPET_IK_BACKEND"

_state: dict[str, ModuleType | None | str] = {}


def _load() -> ModuleType | None:
    if "kernel" not in _state:
        try:
            from puppet.kinematics import _kernel
            _state["kernel"] = _kernel
        except ImportError as exc:        # numba missing (or broken): the numpy path
            _state["kernel"] = None
            _state["why"] = str(exc)
    k = _state["kernel"]
    return k if isinstance(k, ModuleType) else None


def kernel(choice: str = "auto") -> ModuleType | None:
    """The compiled kernel module for ``choice``, or None for the numpy path.

    Raises:
        KinematicsError: an unknown choice (``PUPPET_IK_BACKEND`` included), or ``"numba"`` without numba.
    """
    if choice == "auto":
        env = _state.get("env")
        if not isinstance(env, str):           # read once (an environment lookup costs microseconds per call)
            env = _state["env"] = os.environ.get(ENV_VAR, "").strip().lower()
        if env in ("", "auto"):
            return _load()
        if env not in BACKENDS:
            raise KinematicsError(f"environment variable {ENV_VAR}={env!r}: expected one of {', '.join(BACKENDS)}")
        choice = env
    if choice == "numpy":
        return None
    if choice == "numba":
        k = _load()
        if k is None:
            raise KinematicsError(f"IK backend 'numba': numba is not importable ({_state.get('why')}); "
                                  "install the fast extra (pip install 'puppet[fast]') or use backend='numpy'")
        return k
    raise KinematicsError(f"IK option backend: expected one of {', '.join(BACKENDS)}, got {choice!r}")


def reread_environment() -> None:
    """Read ``PUPPET_IK_BACKEND`` again on the next call (it is read once, on the first IK call)."""
    _state.pop("env", None)


def available() -> bool:
    """True when the compiled kernel imports."""
    return _load() is not None


def warm_up(choice: str = "auto") -> float:
    """Load (or compile, on a machine's first run) the kernel now; returns the seconds it took.

    Call it before a real-time loop that solves IK: the first compiled solve of a process otherwise pays
    numba's import and the kernel's load (about a second; tens of seconds to compile with no disk cache)
    inside the loop. Does nothing (0.0) on the numpy path or when already done. ``compile_script`` calls it
    for scripts with IK targets (before ``puppet run`` connects), the motion ``Player`` too.
    """
    import time
    t0 = time.perf_counter()
    k = kernel(choice)
    if k is None or _state.get("warm") is k:
        return 0.0
    import numpy as np

    from puppet.kinematics.examples import panda_arm
    from puppet.kinematics.ik import solve_ik
    sk = panda_arm()
    far = np.eye(4)
    far[:3, 3] = (5.0, 0.0, 0.0)                  # out of reach: one attempt, one restart (both kernels)
    solve_ik(sk, {"hand": far}, restarts=1, max_iterations=3, backend=choice)
    _state["warm"] = k
    return time.perf_counter() - t0
