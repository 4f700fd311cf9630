"""IK benchmark: puppet.solve_ik against ikpy and pinocchio's documented CLIK loop, same targets, same run.

Run from the repository root::

    python benchmarks/ik.py            # 200 targets per case (about 3-4 minutes)
    python benchmarks/ik.py --n 50     # quicker

Cases: a Panda-like 7-DoF arm (position and pose targets), a UR5-like 6-DoF arm (pose targets), the
marionette rig ``configs/rigs/marionette.yaml`` (5 effectors at once: hands and feet positions plus the
head pose) and one effector chain of it (left hand, so that single-chain ikpy can take part).
Targets: random q uniformly inside the limits, then FK. Seeds: the rest pose ("rest") and the true q
plus uniform noise of +-0.1 rad per DoF, clipped into the limits ("tracking").
Success, for every solver: every target within 1e-4 m and 1e-3 rad (measured with puppet's FK on the
returned q, which the tests hold against pinocchio's FK) AND q inside the joint limits.
Solvers take turns in blocks of 20 targets (warm caches within a block, machine-load changes spread over
all solvers alike); figures are medians/p95 and ratios against puppet measured in the same run.
"""
from __future__ import annotations

import argparse
import gc
import math
import os
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))   # run from a checkout without relying on how the package is installed

from puppet.kinematics import Effector, Joint, Skeleton, solve_ik  # noqa: E402
from puppet.kinematics.examples import panda_arm, six_dof_arm  # noqa: E402
from puppet.kinematics.transforms import rotation_angle  # noqa: E402
from puppet.kinematics.urdf_export import skeleton_to_urdf  # noqa: E402
from puppet.rig.loader import load_rig  # noqa: E402

PTOL, OTOL = 1e-4, 1e-3
BLOCK = 20


@dataclass
class Case:
    name: str
    skeleton: Skeleton
    effectors: list[str]
    pose: set[str]                      # effectors with a full pose target
    rest: np.ndarray
    ikpy_ok: bool = True                # single chain?
    note: str = ""


@dataclass
class Stats:
    times: list[float] = field(default_factory=list)
    ok: list[bool] = field(default_factory=list)
    iters: list[int] = field(default_factory=list)
    limit_violations: int = 0

    def row(self) -> tuple[float, float, float, str, int]:
        t = np.array(self.times) * 1e3
        it = f"{np.median(self.iters):.0f}" if self.iters else "-"
        return (float(np.median(t)), float(np.percentile(t, 95)), 100.0 * float(np.mean(self.ok)), it,
                self.limit_violations)


# ------------------------------------------------------------------------------------------- cases
def sub_chain(sk: Skeleton, effector: str) -> Skeleton:
    """The serial chain from the root to one effector (for single-chain solvers)."""
    eff = next(e for e in sk.effectors if e.name == effector)
    by_name = {j.name: j for j in sk.joints}
    path: list[Joint] = []
    name: str | None = eff.joint
    while name is not None:
        path.append(by_name[name])
        name = by_name[name].parent
    return Skeleton(path[::-1], [Effector(eff.name, eff.joint, eff.offset, eff.rotation)])


def make_cases() -> list[Case]:
    cases = [Case("7-DoF arm, position", panda_arm(), ["hand"], set(), panda_arm().rest),
             Case("7-DoF arm, pose", panda_arm(), ["hand"], {"hand"}, panda_arm().rest),
             Case("6-DoF arm, pose", six_dof_arm(), ["tool"], {"tool"}, six_dof_arm().rest)]
    rig = load_rig(ROOT / "configs" / "rigs" / "marionette.yaml")
    sk = rig.skeleton
    effs = [e.name for e in sk.effectors]
    cases.append(Case(f"marionette, {len(effs)} effectors", sk, effs, {"head"} & set(effs), rig.rest(), ikpy_ok=False,
                      note="ikpy: n/a (single chain only)"))
    if "left_hand" in effs:
        cases.append(Case("marionette left-hand chain", sk, ["left_hand"], set(), rig.rest()))
    return cases


def random_q(sk: Skeleton, rng: np.random.Generator) -> np.ndarray:
    span = np.where(sk.rotational, math.pi, 0.3)
    return rng.uniform(np.where(np.isfinite(sk.lower), sk.lower, -span),
                       np.where(np.isfinite(sk.upper), sk.upper, span))


def success(case: Case, q: np.ndarray, targets: dict[str, np.ndarray]) -> tuple[bool, bool]:
    """(targets met, inside the limits) for a full q of the case's skeleton."""
    sk = case.skeleton
    F = sk.fk(q)
    met = True
    for name, T in targets.items():
        if T.shape == (4, 4):
            met &= bool(np.linalg.norm(F[name][:3, 3] - T[:3, 3]) <= PTOL
                        and rotation_angle(F[name][:3, :3], T[:3, :3]) <= OTOL)
        else:
            met &= bool(np.linalg.norm(F[name][:3, 3] - T) <= PTOL)
    inside = bool(np.all(q >= sk.lower - 1e-9) and np.all(q <= sk.upper + 1e-9))
    return met, inside


# ------------------------------------------------------------------------------------------- baselines
class IkpySolver:
    """ikpy on the URDF export of the case's (single) chain."""

    def __init__(self, case: Case, tmp: str) -> None:
        import ikpy.chain
        sk = sub_chain(case.skeleton, case.effectors[0]) if len(case.skeleton.effectors) > 1 else case.skeleton
        path = os.path.join(tmp, "chain.urdf")
        Path(path).write_text(skeleton_to_urdf(sk, "chain"))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            probe = ikpy.chain.Chain.from_urdf_file(path, base_elements=["world"])
            mask = [link.joint_type != "fixed" for link in probe.links]
            self.chain = ikpy.chain.Chain.from_urdf_file(path, base_elements=["world"], active_links_mask=mask)
        full = case.skeleton
        self.slots = [(i, full.index(link.name)) for i, link in enumerate(self.chain.links) if mask[i]]
        self.n_links = len(self.chain.links)
        self.case = case

    def solve(self, targets: dict[str, np.ndarray], seed: np.ndarray) -> tuple[np.ndarray, int | None]:
        (name, T), = targets.items()
        init = np.zeros(self.n_links)
        for i, d in self.slots:
            init[i] = seed[d]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if T.shape == (4, 4):
                sol = self.chain.inverse_kinematics(T[:3, 3], T[:3, :3], orientation_mode="all", initial_position=init)
            else:
                sol = self.chain.inverse_kinematics(T, initial_position=init)
        q = seed.copy()
        for i, d in self.slots:
            q[d] = sol[i]
        return q, None


class PinocchioClik:
    """Pinocchio's documented CLIK loop (examples/inverse-kinematics.py): frame Jacobians, damped
    ``v = -J^T solve(J J^T + damp I, err)``, ``q = integrate(q, v DT)``; DT = 0.1, damp = 1e-12,
    IT_MAX = 1000. Several targets are stacked (rows of J and err). It stops when every target is within
    1e-4 m / 1e-3 rad (the documented ``norm(err) < 1e-4`` would be stricter). It ignores joint limits."""

    DT, DAMP, IT_MAX = 1e-1, 1e-12, 1000

    def __init__(self, case: Case) -> None:
        import pinocchio as pin
        self.pin = pin
        sk = case.skeleton
        self.model = pin.buildModelFromXML(skeleton_to_urdf(sk, "case"))
        self.data = self.model.createData()
        self.joints = [self.model.joints[self.model.getJointId(n)] for n in sk.dof_names]
        self.case = case

    def to_pin(self, q: np.ndarray) -> np.ndarray:
        qp = self.pin.neutral(self.model)
        for j, v in zip(self.joints, q):
            if j.nq == 2:
                qp[j.idx_q:j.idx_q + 2] = [math.cos(v), math.sin(v)]
            else:
                qp[j.idx_q] = v
        return qp

    def from_pin(self, qp: np.ndarray) -> np.ndarray:
        return np.array([math.atan2(qp[j.idx_q + 1], qp[j.idx_q]) if j.nq == 2 else qp[j.idx_q] for j in self.joints])

    def solve(self, targets: dict[str, np.ndarray], seed: np.ndarray) -> tuple[np.ndarray, int]:
        pin, model, data = self.pin, self.model, self.data
        goals = []
        for name, T in targets.items():
            fid = model.getFrameId(name, pin.BODY)
            goals.append((fid, pin.SE3(T[:3, :3].copy(), T[:3, 3].copy()) if T.shape == (4, 4) else None,
                          None if T.shape == (4, 4) else T))
        q = self.to_pin(seed)
        i = 0
        while True:
            pin.framesForwardKinematics(model, data, q)
            errs, jacs, done = [], [], True
            for fid, oMdes, p in goals:
                oMf = data.oMf[fid]
                if oMdes is not None:
                    iMd = oMf.actInv(oMdes)
                    err = pin.log(iMd).vector
                    done &= bool(np.linalg.norm(iMd.translation) <= PTOL and np.linalg.norm(err[3:]) <= OTOL)
                    J = pin.computeFrameJacobian(model, data, q, fid)
                    J = -np.dot(pin.Jlog6(iMd.inverse()), J)
                else:
                    err = oMf.translation - p
                    done &= bool(np.linalg.norm(err) <= PTOL)
                    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
                errs.append(err)
                jacs.append(J)
            if done or i >= self.IT_MAX:
                break
            J = np.vstack(jacs)
            err = np.concatenate(errs)
            v = -J.T.dot(np.linalg.solve(J.dot(J.T) + self.DAMP * np.eye(len(err)), err))
            q = pin.integrate(model, q, v * self.DT)
            i += 1
        return self.from_pin(q), i


class MinimalDLS:
    """A minimal numpy damped least-squares loop, the issue's third reference point: FK by 4x4 products
    (Rodrigues per DoF), geometric Jacobian by cross products, ``dq = J^T solve(J J^T + l^2 I, e)`` with
    fixed l = 0.05, clipped into the limits, at most 500 iterations; one effector chain, no restarts."""

    LAMBDA, IT_MAX = 0.05, 500

    def __init__(self, case: Case) -> None:
        sk = sub_chain(case.skeleton, case.effectors[0]) if len(case.skeleton.effectors) > 1 else case.skeleton
        full = case.skeleton
        self.steps = []           # per joint: fixed 4x4, [(axis, full q index)]
        for j in sk.joints:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = j.rotation, j.offset
            self.steps.append((T, [(np.asarray(d.axis, float) / np.linalg.norm(d.axis), full.index(d.name))
                                   for d in j.dofs]))
        eff = sk.effectors[0]
        self.T_eff = np.eye(4)
        self.T_eff[:3, :3], self.T_eff[:3, 3] = eff.rotation, eff.offset
        self.idx = [i for _, dofs in self.steps for _, i in dofs]
        self.lo, self.hi = full.lower[self.idx], full.upper[self.idx]

    @staticmethod
    def rot(axis: np.ndarray, a: float) -> np.ndarray:
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        M = np.eye(4)
        M[:3, :3] = np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * (K @ K)
        return M

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
        T = np.eye(4)
        axes = []
        k = 0
        for T_fix, dofs in self.steps:
            T = T @ T_fix
            for axis, _ in dofs:
                axes.append((T[:3, :3] @ axis, T[:3, 3].copy()))
                T = T @ self.rot(axis, q[k])
                k += 1
        return T @ self.T_eff, axes

    def solve(self, targets: dict[str, np.ndarray], seed: np.ndarray) -> tuple[np.ndarray, int]:
        from puppet.kinematics.transforms import rotation_log
        (_, G), = targets.items()
        pose = G.shape == (4, 4)
        p_goal = G[:3, 3] if pose else G
        q = np.clip(seed[self.idx], self.lo, self.hi)
        for it in range(self.IT_MAX + 1):
            T, axes = self.fk(q)
            e = p_goal - T[:3, 3]
            ok = np.linalg.norm(e) <= PTOL
            if pose:
                w = rotation_log(G[:3, :3] @ T[:3, :3].T)
                ok &= np.linalg.norm(w) <= OTOL
                e = np.concatenate((e, w))
            if ok or it == self.IT_MAX:
                break
            J = np.array([np.concatenate((np.cross(z, T[:3, 3] - o), z)) if pose else np.cross(z, T[:3, 3] - o)
                          for z, o in axes]).T
            q = np.clip(q + J.T @ np.linalg.solve(J @ J.T + self.LAMBDA ** 2 * np.eye(len(e)), e), self.lo, self.hi)
        out = seed.copy()
        out[self.idx] = q
        return out, it


class Puppet:
    def solve(self, case: Case, targets: dict[str, np.ndarray], seed: np.ndarray) -> tuple[np.ndarray, int]:
        res = solve_ik(case.skeleton, targets, q0=seed)
        return res.q, res.iterations


# ------------------------------------------------------------------------------------------- run
def run(n: int, seed: int, use_ikpy: bool, use_pin: bool, only: str | None = None
        ) -> list[tuple[Case, str, dict[str, Stats]]]:
    results = []
    tmp = tempfile.mkdtemp(prefix="puppet-ik-bench-")
    for case in make_cases():
        if only and only.lower() not in case.name.lower():
            continue
        solvers: dict[str, object] = {"puppet": Puppet()}
        if use_ikpy and case.ikpy_ok:
            solvers["ikpy"] = IkpySolver(case, tmp)
        if use_pin:
            solvers["pinocchio CLIK"] = PinocchioClik(case)
        if case.ikpy_ok and not case.pose:      # the reference point is a position target
            solvers["minimal numpy DLS"] = MinimalDLS(case)
        rng = np.random.default_rng(seed)
        problems = []
        for _ in range(n):
            q = random_q(case.skeleton, rng)
            F = case.skeleton.fk(q)
            targets = {e: (F[e].copy() if e in case.pose else F[e][:3, 3].copy()) for e in case.effectors}
            near = case.skeleton.clip(q + rng.uniform(-0.1, 0.1, case.skeleton.n))
            problems.append((targets, near))
        for mode in ("rest", "tracking"):
            stats = {k: Stats() for k in solvers}
            for name, s in solvers.items():       # warm-up (caches, imports)
                if name == "puppet":
                    s.solve(case, *problems[0])  # type: ignore[attr-defined]
                else:
                    s.solve(problems[0][0], case.rest)  # type: ignore[attr-defined]
            gc.collect()
            gc.disable()
            try:
                # blocks of BLOCK targets per solver, solvers taking turns: each block runs with warm
                # caches, and the turns spread machine-load changes over all solvers alike
                for b0 in range(0, len(problems), BLOCK):
                    for name, s in solvers.items():
                        for targets, near in problems[b0:b0 + BLOCK]:
                            start = case.rest if mode == "rest" else near
                            t0 = time.perf_counter()
                            if name == "puppet":
                                q, it = s.solve(case, targets, start)  # type: ignore[attr-defined]
                            else:
                                q, it = s.solve(targets, start)  # type: ignore[attr-defined]
                            dt = time.perf_counter() - t0
                            met, inside = success(case, q, targets)
                            st = stats[name]
                            st.times.append(dt)
                            st.ok.append(met and inside)
                            st.limit_violations += not inside
                            if it is not None:
                                st.iters.append(it)
            finally:
                gc.enable()
            results.append((case, mode, stats))
            print(f"  done: {case.name} / {mode}", file=sys.stderr)
    return results


def report(results: list[tuple[Case, str, dict[str, Stats]]], n: int) -> bool:
    print(f"\n{n} targets per case; success = within {PTOL:g} m and {OTOL:g} rad and inside the joint limits\n")
    print("| case | seed | solver | median [ms] | p95 [ms] | success [%] | iterations (median) "
          "| limit violations | median vs puppet |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    all_ok = True
    checks = []
    for case, mode, stats in results:
        ours = stats["puppet"].row()
        for name, st in stats.items():
            med, p95, succ, it, viol = st.row()
            ratio = "1" if name == "puppet" else f"{med / ours[0]:.1f}x slower"
            print(f"| {case.name} | {mode} | {name} | {med:.3f} | {p95:.3f} | {succ:.1f} | {it} | {viol} | {ratio} |")
        checks.append((f"{case.name} / {mode}: puppet success >= 99.5 %", ours[2] >= 99.5))
        if "ikpy" in stats:
            checks.append((f"{case.name} / {mode}: >= 40x faster than ikpy (median)",
                           stats["ikpy"].row()[0] >= 40 * ours[0]))
        if "pinocchio CLIK" in stats:
            checks.append((f"{case.name} / {mode}: faster than pinocchio's CLIK loop (median)",
                           stats["pinocchio CLIK"].row()[0] > ours[0]))
        if case.name.startswith("7-DoF") and mode == "tracking":
            checks.append((f"{case.name} / tracking: median <= 0.3 ms", ours[0] <= 0.3))
    print("\nTargets of issue 2, section 8:")
    for text, ok in checks:
        all_ok &= ok
        print(f"- [{'x' if ok else ' '}] {text}")
    return all_ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="targets per case (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random targets")
    ap.add_argument("--no-ikpy", action="store_true", help="skip ikpy")
    ap.add_argument("--no-pinocchio", action="store_true", help="skip pinocchio")
    ap.add_argument("--case", help="only the cases whose name contains this text (e.g. '7-DoF arm, position')")
    args = ap.parse_args()
    use_ikpy = use_pin = False
    try:
        import ikpy  # noqa: F401
        use_ikpy = not args.no_ikpy
    except ImportError:
        print("ikpy not installed: skipped", file=sys.stderr)
    try:
        import pinocchio  # noqa: F401
        use_pin = not args.no_pinocchio
    except ImportError:
        print("pinocchio not installed: skipped", file=sys.stderr)
    import platform
    print(f"python {platform.python_version()}, numpy {np.__version__}", end="")
    if use_ikpy:
        import ikpy
        print(f", ikpy {ikpy.__version__}", end="")
    if use_pin:
        import pinocchio
        print(f", pinocchio {pinocchio.__version__}", end="")
    print(f", {platform.machine()}, {os.cpu_count()} CPUs")
    results = run(args.n, args.seed, use_ikpy, use_pin, args.case)
    report(results, args.n)
    return 0


if __name__ == "__main__":
    sys.exit(main())
