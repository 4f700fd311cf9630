"""IK benchmark: puppet.solve_ik against TRAC-IK, placo, ikpy and pinocchio's CLIK loop, same targets, same run.

Run from the repository root (``pip install -e '.[bench]'`` for the baselines and example-robot-data)::

    python benchmarks/ik.py --suite real --n 500     # issue 13's table: Panda, UR5, Talos arm URDFs
    python benchmarks/ik.py --suite clip             # marionette clip: solve_ik per frame vs solve_ik_batch
    python benchmarks/ik.py --suite classic          # the built-in arms and the marionette vs ikpy/pinocchio
    python benchmarks/ik.py --suite aim --n 300      # aim targets (Aim) against full poses, same q, same run
    python benchmarks/ik.py --suite overhead --n 100 # per-call cost of solve_ik: exact seed, one iteration
    python benchmarks/ik.py --suite compile          # the kernel's first compile from an empty numba cache
    python benchmarks/ik.py --n 50                   # everything, quicker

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


# ------------------------------------------------------------------------------------------- real URDFs
# issue 13: real robot URDFs of example-robot-data, TRAC-IK (pytracik), placo and ikpy in the same run.

@dataclass
class RealCase:
    name: str
    urdf: Path
    base: str
    tip: str
    skeleton: Skeleton


def robots_dir() -> Path | None:
    import importlib.metadata as md
    try:
        d = Path(str(md.distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
    except md.PackageNotFoundError:
        return None
    return d if d.is_dir() else None


def real_cases() -> list[RealCase]:
    from puppet.rig.urdf import load_urdf_rig
    root = robots_dir()
    if root is None:
        return []
    out = []
    for name, rel, tip in (("Panda", "panda_description/urdf/panda.urdf", "panda_hand"),
                           ("UR5", "ur_description/urdf/ur5_robot.urdf", "tool0"),
                           ("Talos left arm", "talos_data/robots/talos_left_arm.urdf", "arm_left_7_link")):
        path = root / rel
        sk = load_urdf_rig(path).skeleton
        out.append(RealCase(name, path, sk.joints[0].name, tip, sk))
    return out


def chain_dofs(case: RealCase) -> np.ndarray:
    """Indices (in q) of the DoFs between the base and the tip, in chain order."""
    ch = case.skeleton.chain((case.tip,))
    return ch.dofs.copy()


class TracIk:
    """TRAC-IK (pytracik): KDL chain from the URDF, Speed mode, eps 1e-5, timeout 5 ms (its default),
    joint limits set from the URDF (pytracik 0.0.3 does not read the lower ones)."""

    def __init__(self, case: RealCase) -> None:
        import pytracik
        self.pt = pytracik
        self.idx = chain_dofs(case)
        sk = case.skeleton
        self.solver = pytracik.TRAC_IK(case.base, case.tip, case.urdf.read_text(), 0.005, 1e-5,
                                       pytracik.SolveType.Speed)
        pytracik.set_joint_limits(self.solver, list(sk.lower[self.idx]), list(sk.upper[self.idx]))
        q = sk.neutral()
        q[self.idx] = np.clip(0.3, sk.lower[self.idx], sk.upper[self.idx])
        if not np.allclose(pytracik.fk(self.solver, q[self.idx]), sk.frame(q, case.tip), atol=1e-9):
            raise RuntimeError(f"TRAC-IK chain of {case.name} does not match puppet's FK")

    def solve(self, T: np.ndarray, seed: np.ndarray) -> np.ndarray:
        from puppet.kinematics.transforms import matrix_to_quat
        w, x, y, z = matrix_to_quat(T[:3, :3])
        out = self.pt.ik(self.solver, seed[self.idx], T[0, 3], T[1, 3], T[2, 3], x, y, z, w)
        q = seed.copy()
        if out[0] > 0:
            q[self.idx] = out[1:]
        return q


class Placo:
    """placo's KinematicsSolver: one soft frame task (position and orientation weights 1), joint limits on,
    ``solve(True)`` + ``update_kinematics()`` repeated until within the tolerances, at most 100 times."""

    IT_MAX = 100

    def __init__(self, case: RealCase) -> None:
        import placo
        os.environ.setdefault("ROS_PACKAGE_PATH", str(case.urdf.parents[3].parent))
        self.robot = placo.RobotWrapper(str(case.urdf), placo.Flags.ignore_collisions)
        self.solver = placo.KinematicsSolver(self.robot)
        self.solver.mask_fbase(True)
        self.task = self.solver.add_frame_task(case.tip, np.eye(4))
        self.task.configure(case.tip, "soft", 1.0, 1.0)
        self.case = case
        self.names = [n for n in case.skeleton.dof_names if n in list(self.robot.joint_names())]

    def solve(self, T: np.ndarray, seed: np.ndarray) -> tuple[np.ndarray, int]:
        sk = self.case.skeleton
        for n in self.names:
            self.robot.set_joint(n, float(seed[sk.index(n)]))
        self.robot.update_kinematics()
        self.task.T_world_frame = T
        it = 0
        while it < self.IT_MAX:
            F = self.robot.get_T_world_frame(self.case.tip)
            if (np.linalg.norm(F[:3, 3] - T[:3, 3]) <= PTOL and rotation_angle(F[:3, :3], T[:3, :3]) <= OTOL):
                break
            self.solver.solve(True)
            self.robot.update_kinematics()
            it += 1
        q = seed.copy()
        for n in self.names:
            q[sk.index(n)] = self.robot.get_joint(n)
        return q, it


class IkpyUrdf:
    """ikpy on the real URDF (``Chain.from_urdf_file``, base to tip, orientation_mode "all")."""

    def __init__(self, case: RealCase) -> None:
        import xml.etree.ElementTree as ET

        import ikpy.chain
        parent_of: dict[str, tuple[str, str]] = {}     # child link -> (joint, parent link)
        for j in ET.parse(case.urdf).getroot().findall("joint"):
            child, parent = j.find("child"), j.find("parent")
            if child is not None and parent is not None:
                parent_of[child.get("link", "")] = (j.get("name", ""), parent.get("link", ""))
        elements, link = [case.tip], case.tip
        while link != case.base:
            joint, link = parent_of[link]
            elements[:0] = [link, joint]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            probe = ikpy.chain.Chain.from_urdf_file(str(case.urdf), base_elements=elements)
            mask = [lk.joint_type != "fixed" for lk in probe.links]
            self.chain = ikpy.chain.Chain.from_urdf_file(str(case.urdf), base_elements=elements,
                                                         active_links_mask=mask)
        sk = case.skeleton
        self.slots = [(i, sk.index(lk.name)) for i, lk in enumerate(self.chain.links) if mask[i]]
        self.n_links = len(self.chain.links)
        # ikpy follows a lone child past the tip (e.g. Panda's panda_hand_tcp): its end frame is the tip's
        # times a constant offset, measured here
        from puppet.kinematics.transforms import transform_inverse
        q = sk.neutral()
        self.offset = transform_inverse(sk.frame(q, case.tip)) @ self.chain.forward_kinematics(self.init(q))

    def init(self, seed: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n_links)
        for i, d in self.slots:
            out[i] = seed[d]
        return out

    def solve(self, T: np.ndarray, seed: np.ndarray) -> np.ndarray:
        init = self.init(seed)
        G = T @ self.offset
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = self.chain.inverse_kinematics(G[:3, 3], G[:3, :3], orientation_mode="all", initial_position=init)
        q = seed.copy()
        for i, d in self.slots:
            q[d] = sol[i]
        return q


@dataclass
class RealStats:
    times: list[float] = field(default_factory=list)
    ok: list[bool] = field(default_factory=list)
    iters: list[int] = field(default_factory=list)

    def figures(self) -> tuple[float, float, float, float, float]:
        t = np.array(self.times) * 1e3
        return (100.0 * float(np.mean(self.ok)), float(np.median(t)), float(np.mean(t)), float(np.percentile(t, 95)),
                float(np.mean(self.iters)) if self.iters else float("nan"))


def real_ok(case: RealCase, q: np.ndarray, T: np.ndarray) -> bool:
    sk = case.skeleton
    F = sk.frame(q, case.tip)
    inside = bool(np.all(q >= sk.lower - 1e-9) and np.all(q <= sk.upper + 1e-9))
    return inside and bool(np.linalg.norm(F[:3, 3] - T[:3, 3]) <= PTOL and rotation_angle(F[:3, :3], T[:3, :3]) <= OTOL)


def _compiled() -> bool:
    """True when solve_ik runs the compiled kernel by default (numba installed, not forced off)."""
    from puppet.kinematics.backend import kernel
    return kernel("auto") is not None


def _backend(label: str) -> str:
    return "numpy" if label.endswith("(numpy)") else "auto"


def run_real(n: int, seed: int, only: str | None, skip: set[str]) -> list[tuple[str, str, dict[str, RealStats]]]:
    out = []
    for case in real_cases():
        if only and only.lower() not in case.name.lower():
            continue
        sk = case.skeleton
        solvers: dict[str, object] = {"puppet": None}
        if _compiled():
            solvers["puppet (numpy)"] = None          # the pure-numpy path in the same run
        for label, make in (("TRAC-IK", TracIk), ("placo", Placo), ("ikpy", IkpyUrdf)):
            if label.lower() in skip:
                continue
            try:
                solvers[label] = make(case)  # type: ignore[operator]
            except ImportError:
                print(f"{label} not installed: skipped", file=sys.stderr)
            except Exception as exc:        # a baseline that cannot load this robot is reported, not fatal
                print(f"{label} on {case.name}: {type(exc).__name__}: {exc}", file=sys.stderr)
        rng = np.random.default_rng(seed)
        idx = chain_dofs(case)
        problems = []
        for _ in range(n):
            q = sk.neutral()
            q[idx] = random_q(sk, rng)[idx]
            near = sk.clip(q + np.where(np.isin(np.arange(sk.n), idx), rng.uniform(-0.05, 0.05, sk.n), 0.0))
            problems.append((sk.frame(q, case.tip), near))
        for label in solvers:                           # (JIT-compile or load the kernel before timing)
            if label.startswith("puppet"):
                solve_ik(sk, {case.tip: problems[0][0]}, q0=sk.neutral(), backend=_backend(label))
        for mode in ("neutral seed", "tracking"):
            stats = {k: RealStats() for k in solvers}
            gc.collect()
            gc.disable()
            try:
                for b0 in range(0, n, BLOCK):
                    for label, s in solvers.items():
                        for T, near in problems[b0:b0 + BLOCK]:
                            start = sk.neutral() if mode == "neutral seed" else near
                            it = None
                            t0 = time.perf_counter()
                            if label.startswith("puppet"):
                                res = solve_ik(sk, {case.tip: T}, q0=start, backend=_backend(label))
                                q, it = res.q, res.iterations
                            elif label == "placo":
                                q, it = s.solve(T, start)  # type: ignore[attr-defined]
                            else:
                                q = s.solve(T, start)  # type: ignore[attr-defined]
                            dt = time.perf_counter() - t0
                            st = stats[label]
                            st.times.append(dt)
                            st.ok.append(real_ok(case, q, T))
                            if it is not None:
                                st.iters.append(it)
            finally:
                gc.enable()
            out.append((case.name, mode, stats))
            print(f"  done: {case.name} / {mode}", file=sys.stderr)
    return out


def report_real(results: list[tuple[str, str, dict[str, RealStats]]], n: int) -> None:
    print(f"\nReal URDFs (example-robot-data), pose targets, {n} per case; success = within {PTOL:g} m and "
          f"{OTOL:g} rad and inside the limits. Tracking seeds: the answer + U(-0.05, 0.05) rad per DoF.\n")
    print("| case | seed | solver | success [%] | median [ms] | mean [ms] | p95 [ms] | iterations (mean) "
          "| mean vs puppet |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    for name, mode, stats in results:
        ours = stats["puppet"].figures()
        for label, st in stats.items():
            succ, med, mean, p95, it = st.figures()
            ratio = "1" if label == "puppet" else f"{mean / ours[2]:.2f}"
            its = "-" if math.isnan(it) else f"{it:.1f}"
            print(f"| {name} | {mode} | {label} | {succ:.1f} | {med:.3f} | {mean:.3f} | {p95:.3f} | {its} | {ratio} |")
    print("\nTargets of issue 13:")
    for name, mode, stats in results:
        ours = stats["puppet"].figures()
        if "TRAC-IK" in stats and mode == "neutral seed":
            tr = stats["TRAC-IK"].figures()
            print(f"- [{'x' if ours[0] >= tr[0] else ' '}] {name} / {mode}: success {ours[0]:.1f} % >= TRAC-IK's "
                  f"{tr[0]:.1f} %")
            print(f"- [{'x' if ours[2] <= tr[2] else ' '}] {name} / {mode}: mean {ours[2]:.3f} ms <= TRAC-IK's "
                  f"{tr[2]:.3f} ms")
            print(f"- [{'x' if ours[3] <= tr[3] else ' '}] {name} / {mode}: p95 {ours[3]:.3f} ms <= TRAC-IK's "
                  f"{tr[3]:.3f} ms")
        if mode == "tracking" and name == "Panda":
            print(f"- [{'x' if ours[1] <= 0.15 else ' '}] Panda / tracking: median {ours[1]:.3f} ms <= 0.15 ms")
        print(f"- [{'x' if ours[0] == 100.0 else ' '}] {name} / {mode}: puppet success 100 %")


# ------------------------------------------------------------------------------------------- clips
def smooth_clip(sk: Skeleton, frames: int, seed: int, fps: float = 120.0) -> np.ndarray:
    """q per frame: per DoF a sine of 0.1-0.5 Hz over 60 % of its range (a brisk but smooth motion)."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(sk.lower), sk.lower, -math.pi)
    hi = np.where(np.isfinite(sk.upper), sk.upper, math.pi)
    t = np.arange(frames)[:, None] / fps
    return (lo + hi) / 2 + 0.6 * (hi - lo) / 2 * np.sin(2 * math.pi * rng.uniform(0.1, 0.5, sk.n) * t
                                                          + rng.uniform(0, 2 * math.pi, sk.n))


def run_clip(frames: int, repeats: int, seed: int) -> None:
    """The marionette, 5 effectors (hands and feet positions, head pose), on a smooth clip: per frame from
    the previous frame's solution (solve_ik) against solve_ik_batch on the whole clip, alternating."""
    from puppet.kinematics import solve_ik_batch
    rig = load_rig(ROOT / "configs" / "rigs" / "marionette.yaml")
    sk = rig.skeleton
    effs = [e.name for e in sk.effectors]
    Q = smooth_clip(sk, frames, seed)
    targets = []
    for q in Q:
        F = sk.fk(q)
        targets.append({e: (F[e].copy() if e == "head" else F[e][:3, 3].copy()) for e in effs})
    q0 = sk.clip(Q[0] + 0.05)
    compiled = _compiled()
    numpy_times: list[float] = []
    numpy_ok, numpy_jump = 0, 0.0
    t0 = time.perf_counter()
    solve_ik_batch(sk, targets[:3], q0=q0)            # JIT-compile or load the kernel before timing
    print(f"first solve_ik_batch call (kernel {'compiled' if compiled else 'off'}): "
          f"{(time.perf_counter() - t0) * 1e3:.0f} ms")
    per_frame: list[float] = []
    seq_times, batch_times = [], []
    seq_ok = batch_ok = 0
    fallbacks = 0
    jumps = (0.0, 0.0)
    for _ in range(repeats):
        gc.collect()
        gc.disable()
        try:
            q = q0
            t_all = time.perf_counter()
            ok = 0
            seq_q = []
            for tg in targets:
                t0 = time.perf_counter()
                res = solve_ik(sk, tg, q0=q)
                per_frame.append(time.perf_counter() - t0)
                q = res.q
                seq_q.append(q)
                ok += res.converged
            seq_times.append(time.perf_counter() - t_all)
            seq_ok = ok
            t0 = time.perf_counter()
            b = solve_ik_batch(sk, targets, q0=q0)
            batch_times.append(time.perf_counter() - t0)
            if compiled:
                t0 = time.perf_counter()
                bn = solve_ik_batch(sk, targets, q0=q0, backend="numpy")
                numpy_times.append(time.perf_counter() - t0)
                numpy_ok, numpy_jump = int(bn.converged.sum()), float(np.abs(np.diff(bn.q, axis=0)).max())
            batch_ok, fallbacks = int(b.converged.sum()), b.fallbacks
            jumps = (float(np.abs(np.diff(np.array(seq_q), axis=0)).max()), float(np.abs(np.diff(b.q, axis=0)).max()))
        finally:
            gc.enable()
    pf = np.array(per_frame) * 1e3
    print(f"\nMarionette clip: {frames} frames at 120 fps, 5 effectors (4 positions + head pose), {repeats} runs "
          "alternating\n")
    print("| method | converged | time per clip [ms] (min-max) | per frame [ms] | largest step between frames [rad] |")
    print("|---|---:|---:|---:|---:|")
    print(f"| solve_ik, each frame from the previous one | {seq_ok}/{frames} | {min(seq_times) * 1e3:.1f}-"
          f"{max(seq_times) * 1e3:.1f} | median {np.median(pf):.3f}, p95 {np.percentile(pf, 95):.3f} "
          f"| {jumps[0]:.2f} |")
    print(f"| solve_ik_batch | {batch_ok}/{frames} ({fallbacks} frames via solve_ik) | {min(batch_times) * 1e3:.1f}-"
          f"{max(batch_times) * 1e3:.1f} | {np.median(batch_times) * 1e3 / frames:.3f} (mean) | {jumps[1]:.2f} |")
    if compiled:
        print(f"| solve_ik_batch, numpy path | {numpy_ok}/{frames} | {min(numpy_times) * 1e3:.1f}-"
              f"{max(numpy_times) * 1e3:.1f} | {np.median(numpy_times) * 1e3 / frames:.3f} (mean) | {numpy_jump:.2f} |")
    print(f"\n(the source clip's largest step: {np.abs(np.diff(Q, axis=0)).max():.3f} rad)")
    print(f"\n- [{'x' if np.median(pf) <= 0.5 else ' '}] marionette from the previous frame: median "
          f"{np.median(pf):.3f} ms <= 0.5 ms")
    print(f"- [{'x' if np.median(batch_times) <= 0.05 else ' '}] solve_ik_batch {frames} frames: median "
          f"{np.median(batch_times) * 1e3:.1f} ms <= 50 ms (sequential/batch = "
          f"{np.median(seq_times) / np.median(batch_times):.1f}x)")


def run_aim(n: int, seed: int) -> None:
    """Aim targets (``Aim``: an axis at a point, roll free) against the full pose of the same q, same run:
    the Panda hand's z axis at a point 0.2-1 m along it and along a direction, the head's nose (x) at a
    point 0.3-2 m ahead; from the rest pose ("neutral") and from the answer + U(-0.05, 0.05) rad
    ("tracking"). Success: the angle from FK of the returned q <= 1e-3 rad (pose: also <= 1e-4 m) and q
    inside the limits. Solvers take turns in blocks of ``BLOCK`` targets."""
    from puppet.kinematics import Aim
    from puppet.kinematics.aim import aim_angle
    head = load_rig(ROOT / "configs" / "rigs" / "animatronic_head.yaml").skeleton
    cases = [("Panda hand z at a point", panda_arm(), "hand", (0, 0, 1), "point"),
             ("Panda hand z along a direction", panda_arm(), "hand", (0, 0, 1), "direction"),
             ("head nose x at a point", head, "nose", (1, 0, 0), "point")]
    labels = ["aim", "pose (same q)", "aim (numpy)", "pose (numpy)"] if _compiled() else ["aim", "pose (same q)"]
    print(f"\nAim targets, {n} per case; success = aim angle <= {OTOL} rad (pose also <= {PTOL} m) from FK, inside "
          "the limits\n")
    print("| case | seed | target | success [%] | median [ms] | p95 [ms] | iterations (mean) | median vs aim |")
    print("|---|---|---|---:|---:|---:|---:|---:|")
    for name, sk, eff, axis, kind in cases:
        rng = np.random.default_rng(seed)
        chain = sk.chain([eff])
        work = []
        for _ in range(n):
            q = sk.rest.copy()
            q[chain.dofs] = random_q(sk, rng)[chain.dofs]
            T = sk.frame(q, eff)
            a = T[:3, :3] @ np.array(axis, dtype=float)
            aim = (Aim(axis, point=T[:3, 3] + a * rng.uniform(0.2, 2.0 if sk is head else 1.0))
                   if kind == "point" else Aim(axis, direction=a))
            noisy = sk.clip(q + np.where(np.isin(np.arange(sk.n), chain.dofs), rng.uniform(-0.05, 0.05, sk.n), 0))
            work.append((aim, T, q, noisy))
        for seed_name in ("neutral", "tracking"):
            stats: dict[str, list] = {k: [[], [], 0] for k in labels}
            for b0 in range(0, n, BLOCK):
                for label in labels:
                    be = "numpy" if label.endswith("(numpy)") else "auto"
                    times, its, ok = stats[label]
                    for aim, T, _q, noisy in work[b0:b0 + BLOCK]:
                        goal = aim if label.startswith("aim") else T
                        q0 = sk.rest if seed_name == "neutral" else noisy
                        t0 = time.perf_counter()
                        r = solve_ik(sk, {eff: goal}, q0, backend=be)
                        times.append(time.perf_counter() - t0)
                        its.append(r.iterations)
                        F = sk.frame(r.q, eff)
                        good = aim_angle(F[:3, :3], F[:3, 3], aim) <= OTOL
                        if not label.startswith("aim"):
                            good = bool(rotation_angle(F[:3, :3], T[:3, :3]) <= OTOL) and \
                                bool(np.linalg.norm(F[:3, 3] - T[:3, 3]) <= PTOL)
                        good = good and bool(np.all(r.q >= sk.lower) and np.all(r.q <= sk.upper))
                        stats[label][2] = ok = ok + good
            base = float(np.median(stats["aim"][0]))
            for label in labels:
                times, its, ok = stats[label]
                t = np.array(times) * 1e3
                print(f"| {name} | {seed_name} | {label} | {100 * ok / n:.1f} | {np.median(t):.3f} | "
                      f"{np.percentile(t, 95):.3f} | {np.mean(its):.1f} | {np.median(t) / (base * 1e3):.2f} |")


# ------------------------------------------------------------------------------------------- per-call cost
def run_overhead(n: int, seed: int, repeats: int) -> None:
    """Issue 13's per-call figures on the Panda URDF (example-robot-data; the built-in Panda-like arm
    without it): an exact-seed call (q0 is the answer: no iteration, the fixed cost of a call), a tracking
    call (the answer + U(-0.05, 0.05) rad) and the cost of one iteration = (tracking - exact) / its
    iterations, per target. Each figure per target is the fastest of ``repeats`` calls (the noise of a
    loaded machine only adds); the table gives the median over the targets, and for the compiled path the
    split of an exact-seed call into its parts (each timed alone, so the parts need not add up)."""
    from puppet.kinematics import ik as ik_module
    cases = real_cases()
    panda = next((c for c in cases if c.name == "Panda"), None)
    if panda is not None:
        sk, tip, idx, name = panda.skeleton, panda.tip, chain_dofs(panda), "Panda URDF"
    else:
        sk, tip, name = panda_arm(), "hand", "Panda-like arm (example-robot-data not installed)"
        idx = sk.chain([tip]).dofs.copy()
    rng = np.random.default_rng(seed)
    work = []
    for _ in range(n):
        q = sk.neutral()
        q[idx] = random_q(sk, rng)[idx]
        near = sk.clip(q + np.where(np.isin(np.arange(sk.n), idx), rng.uniform(-0.05, 0.05, sk.n), 0.0))
        work.append((sk.frame(q, tip), q, near))

    def fastest(f, *args, **kwargs) -> float:
        best = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            f(*args, **kwargs)
            best = min(best, time.perf_counter() - t0)
        return best * 1e6

    print(f"\nPer-call cost, {name}, pose targets, {n} targets, fastest of {repeats} calls each, median over the "
          "targets [us]\n")
    print("| path | exact seed | tracking | iterations (mean) | one iteration |")
    print("|---|---:|---:|---:|---:|")
    for backend in (["auto", "numpy"] if _compiled() else ["numpy"]):
        solve_ik(sk, {tip: work[0][0]}, q0=work[0][1], backend=backend)        # (load the kernel first)
        exact, track, per_it, its = [], [], [], []
        gc.collect()
        gc.disable()
        try:
            for T, q, near in work:
                te = fastest(solve_ik, sk, {tip: T}, q0=q, backend=backend)
                tt = fastest(solve_ik, sk, {tip: T}, q0=near, backend=backend)
                it = solve_ik(sk, {tip: T}, q0=near, backend=backend).iterations
                exact.append(te)
                track.append(tt)
                its.append(it)
                if it:
                    per_it.append((tt - te) / it)
        finally:
            gc.enable()
        label = "compiled kernel" if backend == "auto" else "numpy"
        print(f"| {label} | {np.median(exact):.1f} | {np.median(track):.1f} | {np.mean(its):.2f} | "
              f"{np.median(per_it):.1f} |")
    if not _compiled():
        return
    opts = ik_module._DEFAULT_OPTIONS
    parts: dict[str, list[float]] = {"target parsing": [], "solver set-up": [], "attempt (kernel call + "
                                     "its arrays)": [], "the rest (q0 checks, result building, and what the parts "
                                     "cost more inside a whole call)": []}
    for T, q, _ in work:
        targets = {tip: T}
        pb = ik_module._parse_targets(sk, targets, opts)
        solver = ik_module._Solver(sk, pb, opts, sk.rest, q)
        qk = q[solver.dofs]
        total = fastest(solve_ik, sk, targets, q0=q)
        a = fastest(ik_module._parse_targets, sk, targets, opts)
        b = fastest(ik_module._Solver, sk, pb, opts, sk.rest, q)
        c = fastest(solver.attempt, qk, opts.max_iterations)
        for key, v in zip(parts, (a, b, c, total - a - b - c)):
            parts[key].append(v)
    print("\nSplit of an exact-seed call on the compiled path (median over the targets [us]): "
          + ", ".join(f"{k} {np.median(v):.1f}" for k, v in parts.items()))



def run_compile() -> None:
    """The kernel's first compile, as on a machine's first run: a fresh process with an empty numba cache
    (``NUMBA_CACHE_DIR`` a new temporary directory) times importing numba, ``warm_up()`` (solve_ik's
    attempt and the restart cost function) and a first ``solve_ik_batch`` (its clip loop)."""
    import subprocess
    code = (
        "import os, time, sys\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "t0 = time.perf_counter()\n"
        "import numba\n"
        "t1 = time.perf_counter()\n"
        "from puppet.kinematics import solve_ik_batch\n"
        "from puppet.kinematics.backend import warm_up\n"
        "from puppet.kinematics.examples import panda_arm\n"
        "w = warm_up()\n"
        "sk = panda_arm()\n"
        "qs = [sk.rest + 0.01 * i for i in range(5)]\n"
        "t2 = time.perf_counter()\n"
        "solve_ik_batch(sk, [{'hand': sk.frame(q, 'hand')} for q in qs], qs[0])\n"
        "print(f'{t1 - t0:.1f} {w:.1f} {time.perf_counter() - t2:.1f}')\n")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PUPPET_IK_BACKEND": "numba"}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    numba_s, warm_s, batch_s = out.stdout.split()
    print(f"\nFirst compile (empty numba cache): importing numba {numba_s} s, warm_up() (solve_ik) {warm_s} s, "
          f"first solve_ik_batch {batch_s} s more")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="targets per case (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random targets")
    ap.add_argument("--no-ikpy", action="store_true", help="skip ikpy")
    ap.add_argument("--no-pinocchio", action="store_true", help="skip pinocchio")
    ap.add_argument("--case", help="only the cases whose name contains this text (e.g. '7-DoF arm, position')")
    ap.add_argument("--suite", choices=["real", "clip", "classic", "aim", "overhead", "compile", "all"], default="all",
                    help="real: example-robot-data URDFs vs TRAC-IK/placo/ikpy (issue 13); clip: marionette clip, "
                    "solve_ik vs solve_ik_batch; classic: the built-in arms and the marionette vs ikpy/pinocchio; "
                    "overhead: the per-call cost of solve_ik (exact seed, one iteration); compile: the kernel's "
                    "first compile from an empty cache (not part of all)")
    ap.add_argument("--skip", default="", help="comma-separated baselines to leave out of the real suite "
                    "(trac-ik, placo, ikpy)")
    ap.add_argument("--frames", type=int, default=1000, help="clip length (default 1000)")
    ap.add_argument("--repeats", type=int, default=3, help="clip runs (default 3)")
    ap.add_argument("--calls", type=int, default=20, help="overhead suite: calls per target, the fastest "
                    "counts (default 20)")
    ap.add_argument("--step", choices=["normal", "svd"], default="normal",
                    help="solve_ik's damped step: normal equations (default) or the SVD form")
    args = ap.parse_args()
    if args.step == "svd":
        import puppet.kinematics.ik as ik_module
        ik_module._STEP = ik_module._SvdStep
        if _compiled():
            print("--step svd changes the numpy path only; the compiled kernel has one step (set "
                  "PUPPET_IK_BACKEND=numpy to measure the SVD form)", file=sys.stderr)
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} (1/5/15 min)")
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
    if _compiled():
        import numba
        print(f", numba {numba.__version__} (puppet = the compiled kernel)", end="")
    if use_ikpy:
        import ikpy
        print(f", ikpy {ikpy.__version__}", end="")
    if use_pin:
        import pinocchio
        print(f", pinocchio {pinocchio.__version__}", end="")
    print(f", {platform.machine()}, {os.cpu_count()} CPUs")
    if args.suite in ("real", "all"):
        if robots_dir() is None:
            print("example-robot-data not installed: real suite skipped (pip install -e '.[bench]')", file=sys.stderr)
        else:
            skip = {x.strip().lower() for x in args.skip.split(",") if x.strip()}
            report_real(run_real(args.n, args.seed, args.case, skip), args.n)
    if args.suite in ("clip", "all"):
        run_clip(args.frames, args.repeats, args.seed)
    if args.suite in ("classic", "all"):
        results = run(args.n, args.seed, use_ikpy, use_pin, args.case)
        report(results, args.n)
    if args.suite in ("aim", "all"):
        run_aim(args.n, args.seed)
    if args.suite in ("overhead", "all"):
        run_overhead(args.n, args.seed, args.calls)
    if args.suite == "compile":
        run_compile()
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} (1/5/15 min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
