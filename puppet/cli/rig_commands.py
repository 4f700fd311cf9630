"""``puppet check``, ``puppet fk``, ``puppet ik``: validate a rig, forward and inverse kinematics."""
from __future__ import annotations

import argparse
import json
import math

import numpy as np

from puppet.errors import KinematicsError, UnknownNameError
from puppet.kinematics.transforms import matrix_to_quat, matrix_to_rpy, quat_to_matrix
from puppet.rig.loader import load_rig
from puppet.rig.model import Rig


def register(sub: argparse._SubParsersAction) -> None:
    """Add check, fk and ik."""
    p = sub.add_parser("check", help="validate a rig; print its joint tree, DoFs, limits and servos")
    p.add_argument("rig", help="rig file (.yaml or .urdf)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("fk", help="forward kinematics: frame positions (and orientations) at a pose")
    p.add_argument("rig")
    p.add_argument("--q", action="append", default=[], metavar="NAME=DEG",
                   help="a DoF value in degrees (metres for a translation DoF); repeatable")
    p.add_argument("--pose", help="start from this named pose (default: neutral)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=cmd_fk)

    p = sub.add_parser("ik", help="inverse kinematics: joint angles that reach effector targets")
    p.add_argument("rig")
    p.add_argument("--target", action="append", default=[], required=True,
                   metavar="EFFECTOR=x,y,z[,qw,qx,qy,qz]",
                   help="position [m] (and orientation quaternion) in the world frame; repeatable")
    p.add_argument("--seed-pose", help="named pose to start from (default: the rest pose)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=cmd_ik)


def _unit(rig: Rig, dof: str) -> tuple[float, str]:
    kind = rig.dof(dof).kind                                    # a mimic (follower) DoF too
    return (math.pi / 180.0, "deg") if kind == "rotation" else (1.0, "m")


def _fmt_limit(v: float, unit: float) -> str:
    return "-inf" if v == -math.inf else ("inf" if v == math.inf else f"{v / unit:g}")


def cmd_check(args: argparse.Namespace) -> int:
    rig = load_rig(args.rig)
    sk = rig.skeleton
    print(f"rig {rig.name!r} ({rig.path}): OK")
    print(f"  {len(sk.dof_names)} DoF, {len(rig.servos)} servo-driven, {len(rig.buses)} bus(es), "
          f"{len(sk.effectors)} effector(s), poses: {', '.join(rig.poses) or '-'}"
          f"{f' (rest: {rig.rest_pose})' if rig.rest_pose else ''}")
    for b in rig.buses.values():
        n = len(rig.servos_on(b.name))
        print(f"  bus {b.name}: {b.driver} protocol {b.protocol}, {b.baud} baud, "
              f"port {b.port or '(simulator by default)'}, {n} servo(s)")
    children: dict[str | None, list] = {}
    for j in sk.joints:
        children.setdefault(j.parent, []).append(j)
    effectors: dict[str, list] = {}
    for e in sk.effectors:
        effectors.setdefault(e.joint, []).append(e)

    def show(joint, prefix: str, last: bool, root: bool) -> None:
        branch = "" if root else ("└─ " if last else "├─ ")
        print(f"{prefix}{branch}{joint.name} ({joint.type})")
        inner = prefix + ("" if root else ("   " if last else "│  "))
        for d in joint.dofs:
            unit, u = _unit(rig, d.name)
            line = (f"{inner}    · {d.name}: {d.kind} about/along {np.round(d.axis, 4).tolist()}, limits "
                    f"[{_fmt_limit(d.lower, unit)}, {_fmt_limit(d.upper, unit)}] {u}")
            mimic = rig.mimic(d.name)
            if mimic is not None:
                leader, gain, shift = mimic
                line += f"  = {gain:g} x {leader} {'+' if shift >= 0 else '-'} {abs(shift) / unit:g} {u} (mimic)"
            s = rig.servos.get(d.name)
            if s is not None:
                m = s.mapping
                line += (f"  <- {s.bus}#{s.id} {s.model.name} zero {m.zero:g} dir {m.direction:+d} "
                         f"ratio {m.ratio:g}")
            print(line)
        for e in effectors.get(joint.name, []):
            print(f"{inner}    ◦ effector {e.name} at {np.round(e.offset, 4).tolist()}")
        kids = children.get(joint.name, [])
        for i, c in enumerate(kids):
            show(c, inner, i == len(kids) - 1, False)

    print("joints:")
    for r in children.get(None, []):
        show(r, "  ", True, True)
    return 0


def _parse_q(rig: Rig, items: list[str], pose: str | None) -> np.ndarray:
    q = rig.pose(pose) if pose else rig.skeleton.neutral()
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise KinematicsError(f"--q {item!r}: expected NAME=VALUE")
        i = rig.skeleton.index(name)  # UnknownNameError lists the DoFs
        try:
            v = float(value)
        except ValueError:
            raise KinematicsError(f"--q {item!r}: {value!r} is not a number") from None
        q[i] = v * _unit(rig, name)[0]
    return q


def _q_dict(rig: Rig, q: np.ndarray) -> dict[str, float]:
    return {n: float(q[i] / _unit(rig, n)[0]) for i, n in enumerate(rig.skeleton.dof_names)}


def cmd_fk(args: argparse.Namespace) -> int:
    rig = load_rig(args.rig)
    q = _parse_q(rig, args.q, args.pose)
    outside = [n for i, n in enumerate(rig.skeleton.dof_names)
               if not rig.skeleton.lower[i] <= q[i] <= rig.skeleton.upper[i]]
    frames = rig.skeleton.fk(q)
    if args.json:
        out = {"rig": rig.name, "q": _q_dict(rig, q), "outside_limits": outside, "frames": {
            name: {"position": T[:3, 3].tolist(), "quaternion": matrix_to_quat(T[:3, :3]).tolist(),
                   "rpy_deg": np.degrees(matrix_to_rpy(T[:3, :3])).tolist()} for name, T in frames.items()}}
        print(json.dumps(out))
        return 0
    if outside:
        print(f"warning: outside the limits: {', '.join(outside)}")
    print(f"{'frame':<20} {'x [m]':>10} {'y [m]':>10} {'z [m]':>10}   rpy [deg]")
    for name, T in frames.items():
        rpy = np.degrees(matrix_to_rpy(T[:3, :3]))
        print(f"{name:<20} {T[0, 3]:>10.4f} {T[1, 3]:>10.4f} {T[2, 3]:>10.4f}   "
              f"{rpy[0]:7.2f} {rpy[1]:7.2f} {rpy[2]:7.2f}")
    return 0


def _parse_target(rig: Rig, item: str) -> tuple[str, np.ndarray]:
    name, sep, value = item.partition("=")
    frames = rig.skeleton.frame_names
    if not sep:
        raise KinematicsError(f"--target {item!r}: expected EFFECTOR=x,y,z[,qw,qx,qy,qz]")
    if name not in frames:
        raise UnknownNameError("effector", name, [e.name for e in rig.skeleton.effectors] or frames)
    try:
        nums = [float(x) for x in value.split(",")]
    except ValueError:
        raise KinematicsError(f"--target {item!r}: values must be numbers") from None
    if len(nums) == 3:
        return name, np.array(nums)
    if len(nums) == 7:
        quat = np.array(nums[3:])
        if not np.isfinite(quat).all() or np.linalg.norm(quat) < 1e-9:
            raise KinematicsError(f"--target {item!r}: the quaternion must be finite and non-zero")
        T = np.eye(4)
        T[:3, :3] = quat_to_matrix(quat / np.linalg.norm(quat))
        T[:3, 3] = nums[:3]
        return name, T
    raise KinematicsError(f"--target {item!r}: expected 3 numbers (x,y,z) or 7 (x,y,z,qw,qx,qy,qz), "
                          f"got {len(nums)}")


def cmd_ik(args: argparse.Namespace) -> int:
    from puppet.kinematics.ik import solve_ik

    rig = load_rig(args.rig)
    targets = dict(_parse_target(rig, t) for t in args.target)
    q0 = rig.pose(args.seed_pose) if args.seed_pose else rig.rest()
    res = solve_ik(rig.skeleton, targets, q0=q0)
    if args.json:
        out = {"rig": rig.name, "converged": bool(res.converged), "q": _q_dict(rig, res.q),
               "position_error": float(res.position_error), "orientation_error": float(res.orientation_error),
               "iterations": int(res.iterations)}
        print(json.dumps(out))
    else:
        print(f"{'converged' if res.converged else 'NOT converged (closest solution)'} after "
              f"{res.iterations} iterations: position error {res.position_error:.3g} m, orientation error "
              f"{res.orientation_error:.3g} rad")
        for n, v in _q_dict(rig, res.q).items():
            print(f"  {n:<24} {v:10.4f} {_unit(rig, n)[1]}")
    return 0 if res.converged else 1
