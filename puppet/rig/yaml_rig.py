"""Build a ``Rig`` from a parsed YAML rig document (format: docs/rig-format.md)."""
from __future__ import annotations

import dataclasses

import math
from collections.abc import Mapping, Set
from pathlib import Path
from typing import Any

import numpy as np

from puppet.kinematics.model import JOINT_TYPES, Dof, Effector, Joint
from puppet.kinematics.skeleton import Skeleton
from puppet.kinematics.transforms import quat_to_matrix, rpy_to_matrix
from puppet.rig.fields import Fields
from puppet.rig.yaml_io import LineDict, line_of
from puppet.rig.model import BusSpec, NetworkSpec, Rig, SafetySpec, ServoSpec, pose_vector
from puppet.servos.models import MODELS, ServoModel
from puppet.servos.protocols import drivers, protocols
from puppet.servos.units import JointMapping

TOP_KEYS = ["name", "description", "buses", "joints", "urdf", "servos", "limits", "effectors", "poses", "ik",
            "safety", "guiding", "network"]
JOINT_KEYS = ["parent", "type", "offset", "orientation", "axis", "limits", "servo", "max_velocity",
              "max_acceleration", "dofs", "description"]
DOF_KEYS = ["name", "axis", "limits", "servo", "max_velocity", "max_acceleration"]
SERVO_KEYS = ["bus", "id", "model", "zero", "zero_deg", "direction", "ratio"]
BUS_KEYS = ["driver", "protocol", "port", "baud", "timeout_ms", "retries"]
SAFETY_KEYS = ["max_velocity", "max_acceleration", "startup_duration", "on_exit", "watchdog_ms",
               "outside_limits_at_start"]
TYPE_ALIASES = {"hinge": "revolute", "slider": "prismatic", "saddle": "universal", "spherical": "ball"}
DEFAULT_DOFS = {
    "ball": [("rx", (1, 0, 0)), ("ry", (0, 1, 0)), ("rz", (0, 0, 1))],
    "planar": [("tx", (1, 0, 0)), ("ty", (0, 1, 0))],
    "free": [("tx", (1, 0, 0)), ("ty", (0, 1, 0)), ("tz", (0, 0, 1)),
             ("rx", (1, 0, 0)), ("ry", (0, 1, 0)), ("rz", (0, 0, 1))],
}
#: driver -> protocols and protocol -> highest unicast ID, from the one protocol table (protocols.yaml)
DRIVERS = drivers()
#: baud rates the vendor SDKs' PortHandler accepts (docs/servo-facts.md 3.6 and 4.7)
SDK_BAUDS = {
    "dynamixel": [9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000,
                  1152000, 2000000, 2500000, 3000000, 3500000, 4000000],
    "feetech": [4800, 9600, 14400, 19200, 38400, 57600, 115200, 128000, 250000, 500000, 1000000],
}
MAX_ID = {protocol: p.max_id for (_, protocol), p in protocols().items()}
DEFAULT_SAFETY = {"rotation": (120.0, 720.0), "translation": (0.1, 1.0)}  # (deg/s, deg/s^2) | (m/s, m/s^2)


def _unit(kind: str) -> float:
    """YAML -> SI factor for a DoF value: degrees -> rad, metres stay metres."""
    return math.pi / 180.0 if kind == "rotation" else 1.0


def build_rig(doc: Any, path: Path, calibration: dict[str, dict] | None = None) -> Rig:
    """Validate a parsed YAML rig and build the ``Rig`` (SI units). ``calibration`` overrides servo
    ``zero``/``direction`` per DoF name."""
    f = Fields(str(path))
    doc = f.mapping(doc, "", TOP_KEYS)
    buses = _buses(f, doc.get("buses"))
    if "urdf" in doc:
        joints, urdf_effectors, dof_docs = _urdf_skeleton(f, doc, path)
        joint_names = {j.name: None for j in joints}
    else:
        for key in ("servos", "limits"):
            if key in doc:
                raise f.fail(key, "only used with `urdf:` (in a joints rig, put it on the joint)",
                             container=doc, item=key)
        if "joints" not in doc:
            raise f.fail("joints", "missing: a rig needs at least one joint (or `urdf: FILE`)")
        joints_doc = f.mapping(doc["joints"], "joints", container=doc, item="joints")
        if not joints_doc:
            raise f.fail("joints", "empty: a rig needs at least one joint", container=doc, item="joints")
        parsed = [_joint(f, str(name), spec, joints_doc) for name, spec in joints_doc.items()]
        _check_tree(f, parsed, joints_doc)
        joints = [j for j, _ in parsed]
        dof_docs = {dof_name: extra for _, extras in parsed for dof_name, extra in extras.items()}
        joint_names, urdf_effectors = joints_doc, []

    servos = _servos(f, joints, dof_docs, buses, calibration or {})
    joints = _apply_servo_ranges(f, joints, servos, dof_docs)
    effectors = urdf_effectors + _effectors(f, doc.get("effectors"), joint_names, doc,
                                            {e.name for e in urdf_effectors})
    skeleton = Skeleton(joints, effectors)
    kinds = {d.name: d.kind for d in skeleton.all_dofs}     # followers (mimic) too: a servo may drive one
    poses = _poses(f, doc.get("poses"), skeleton, doc)
    ik = f.mapping(doc.get("ik"), "ik", ["rest_pose"], container=doc, item="ik")
    rest_pose = ik.get("rest_pose", "rest" if "rest" in poses else None)
    if rest_pose is not None:
        rest_pose = f.name(rest_pose, "ik.rest_pose", ik, "rest_pose")
    if rest_pose is not None and rest_pose not in poses:
        raise f.fail("ik.rest_pose", f"unknown pose {rest_pose!r}", poses, container=ik, item="rest_pose")
    safety = _safety(f, doc.get("safety"), kinds, dof_docs, poses, doc)
    if rest_pose is not None:
        rest = pose_vector(skeleton, poses[rest_pose])
        skeleton = Skeleton(joints, effectors, rest=rest)
    name = doc.get("name", path.stem)
    from puppet.guiding.rigspec import parse_guiding   # the guiding: section (docs/motion.md)

    guiding = parse_guiding(f, doc.get("guiding"), skeleton, doc)
    return Rig(name=str(name), path=path, skeleton=skeleton, buses=buses, servos=servos, poses=poses,
               rest_pose=rest_pose, safety=safety, guiding=guiding,
               network=_network(f, doc.get("network"), poses, doc))


def _urdf_skeleton(f: Fields, doc: dict, path: Path) -> tuple[list[Joint], list[Effector], dict]:
    """The joints and link effectors of the URDF a YAML rig names, with its ``servos``/``limits`` sections."""
    from puppet.rig.urdf import load_urdf_rig

    if "joints" in doc:
        raise f.fail("joints", "give either `joints` or `urdf`, not both", container=doc, item="joints")
    urdf_path = path.parent / f.string(doc["urdf"], "urdf", doc, "urdf")
    if not urdf_path.is_file():
        raise f.fail("urdf", f"no such file {str(urdf_path)!r}", container=doc, item="urdf")
    base = load_urdf_rig(urdf_path).skeleton
    names = base.all_dof_names         # a mimic (follower) DoF may have a servo: it gets the mimic value
    servos_doc = f.mapping(doc.get("servos"), "servos", names, container=doc, item="servos")
    limits_doc = f.mapping(doc.get("limits"), "limits", names, container=doc, item="limits")
    joints, extras = [], {}
    for j in base.joints:
        dofs = []
        for d in j.dofs:
            spec = LineDict()
            spec.line, spec.key_lines = getattr(servos_doc, "line", None), {}
            if d.name in servos_doc:
                spec["servo"] = servos_doc[d.name]
                spec.key_lines["servo"] = line_of(servos_doc, d.name)
            lo, hi = d.lower, d.upper
            if d.name in limits_doc:
                lo, hi = _limits(f, limits_doc[d.name], f"limits.{d.name}", d.kind, limits_doc, d.name)
            dofs.append(Dof(name=d.name, kind=d.kind, axis=d.axis, lower=lo, upper=hi, mimic=d.mimic))
            extras[d.name] = {"spec": spec, "key": f"servos.{d.name}", "kind": d.kind,
                              "servo_key": f"servos.{d.name}", "limits_key": f"limits.{d.name}"}
        joints.append(Joint(name=j.name, parent=j.parent, type=j.type, offset=j.offset, rotation=j.rotation,
                            dofs=tuple(dofs)))
    return joints, list(base.effectors), extras


def _buses(f: Fields, doc: Any) -> dict[str, BusSpec]:
    doc = f.mapping(doc, "buses")
    out = {}
    for name, spec in doc.items():
        key = f"buses.{name}"
        spec = f.mapping(spec, key, BUS_KEYS, container=doc, item=name)
        if "driver" not in spec:
            raise f.fail(f"{key}.driver", "missing", DRIVERS, container=spec)
        driver = f.string(spec["driver"], f"{key}.driver", spec, "driver", DRIVERS)
        protocol = spec.get("protocol", 2 if driver == "dynamixel" else None)
        if protocol is not None and protocol not in DRIVERS[driver]:
            raise f.fail(f"{key}.protocol", f"{protocol!r} is not a {driver} protocol", DRIVERS[driver],
                         container=spec, item="protocol")
        port = spec.get("port")
        if port is not None:
            port = f.string(port, f"{key}.port", spec, "port")
        baud = f.integer(spec.get("baud", 1_000_000), f"{key}.baud", spec, "baud")
        if baud not in SDK_BAUDS[driver]:
            raise f.fail(f"{key}.baud", f"{baud} is not a baud rate the {driver} SDK accepts",
                         SDK_BAUDS[driver], container=spec, item="baud")
        timeout = f.number(spec.get("timeout_ms", 20), f"{key}.timeout_ms", spec, "timeout_ms",
                           minimum=1, maximum=1000) / 1000.0
        retries = f.integer(spec.get("retries", 2), f"{key}.retries", spec, "retries", 0, 10)
        # a Feetech bus may leave `protocol` out: "" until its servos' models say it (``_servos``)
        out[str(name)] = BusSpec(name=str(name), driver=driver, protocol=protocol or "", port=port, baud=baud,
                                 timeout=timeout, retries=retries)
    return out


def _rotation(f: Fields, value: Any, key: str, container: Any, item: Any) -> np.ndarray:
    if value is None:
        return np.eye(3)
    spec = f.mapping(value, key, ["rpy", "quaternion", "matrix"], container=container, item=item)
    if len(spec) != 1:
        raise f.fail(key, "give exactly one of rpy, quaternion, matrix", ["rpy", "quaternion", "matrix"],
                     container=container, item=item)
    kind, v = next(iter(spec.items()))
    if kind == "rpy":
        roll, pitch, yaw = np.radians(f.vector(v, f"{key}.rpy", 3, spec, kind))
        return rpy_to_matrix(roll, pitch, yaw)
    if kind == "quaternion":
        quat = f.vector(v, f"{key}.quaternion", 4, spec, kind)
        norm = float(np.linalg.norm(quat))
        if norm < 1e-9:
            raise f.fail(f"{key}.quaternion", "zero quaternion", container=spec, item=kind)
        if abs(norm - 1.0) > 1e-3:
            raise f.fail(f"{key}.quaternion", f"not a unit quaternion [w, x, y, z] (norm {norm:.6g})",
                         container=spec, item=kind)
        return quat_to_matrix(quat / norm)
    rows = v if isinstance(v, list) else None
    if rows is None or len(rows) != 4:
        raise f.fail(f"{key}.matrix", "expected a 4x4 matrix (4 rows of 4 numbers)", container=spec, item=kind)
    m = np.array([f.vector(r, f"{key}.matrix[{i}]", 4, spec, kind) for i, r in enumerate(rows)])
    rot = m[:3, :3]
    if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
        raise f.fail(f"{key}.matrix", "the upper-left 3x3 block is not a rotation", container=spec, item=kind)
    if np.any(np.abs(m[:3, 3]) > 0) or not np.allclose(m[3], [0, 0, 0, 1]):
        raise f.fail(f"{key}.matrix", "orientation matrix must have zero translation and last row "
                     "[0, 0, 0, 1] (put translations in offset)", container=spec, item=kind)
    return rot


def _limits(f: Fields, value: Any, key: str, kind: str, container: Any, item: Any) -> tuple[float, float]:
    if value is None:
        return (-np.inf, np.inf)
    unit = _unit(kind)
    if isinstance(value, dict):
        spec = f.mapping(value, key, ["min", "max", "min_enabled", "max_enabled"], container, item)
        lo, hi = spec.get("min"), spec.get("max")
        if spec.get("min_enabled", True) is False:
            lo = None
        if spec.get("max_enabled", True) is False:
            hi = None
    elif isinstance(value, list) and len(value) == 2:
        lo, hi = value
    else:
        raise f.fail(key, "expected [min, max] or {min, max, min_enabled, max_enabled}",
                     container=container, item=item)
    lo = -np.inf if lo is None else f.number(lo, f"{key}.min", container, item) * unit
    hi = np.inf if hi is None else f.number(hi, f"{key}.max", container, item) * unit
    if lo > hi:
        u = "deg" if kind == "rotation" else "m"
        raise f.fail(key, f"min {lo / unit:g} {u} > max {hi / unit:g} {u}", container=container, item=item)
    return (lo, hi)


def _joint(f: Fields, name: str, spec: Any, joints_doc: dict) -> tuple[Joint, dict[str, dict]]:
    """Parse one joint; returns it and, per DoF name, the raw DoF spec (servo, speed limits)."""
    key = f"joints.{name}"
    spec = f.mapping(spec, key, JOINT_KEYS, container=joints_doc, item=name)
    if "type" not in spec:
        raise f.fail(f"{key}.type", "missing", list(JOINT_TYPES), container=spec)
    jtype = spec["type"]
    jtype = TYPE_ALIASES.get(jtype, jtype) if isinstance(jtype, str) else jtype
    f.string(jtype, f"{key}.type", spec, "type", [*JOINT_TYPES, *TYPE_ALIASES])
    kinds = JOINT_TYPES[jtype]
    offset = f.vector(spec["offset"], f"{key}.offset", 3, spec, "offset") if "offset" in spec else np.zeros(3)
    rotation = _rotation(f, spec.get("orientation"), f"{key}.orientation", spec, "orientation")
    parent = spec.get("parent")
    if parent is not None:
        parent = str(parent)

    per_dof_keys = [k for k in ("axis", "limits", "servo", "max_velocity", "max_acceleration") if k in spec]
    if "dofs" in spec:
        raw = spec["dofs"]
        if not isinstance(raw, list):
            raise f.fail(f"{key}.dofs", "expected a list of DoFs", container=spec, item="dofs")
        if per_dof_keys and len(kinds) != 1:
            raise f.fail(f"{key}.{per_dof_keys[0]}", f"a {jtype} joint sets this per DoF, under dofs",
                         container=spec, item=per_dof_keys[0])
        dof_specs = [f.mapping(d, f"{key}.dofs[{i}]", DOF_KEYS, container=raw) for i, d in enumerate(raw)]
    elif len(kinds) == 1:
        dof_specs = [{k: spec[k] for k in per_dof_keys}]
    elif jtype in DEFAULT_DOFS:
        if per_dof_keys:
            raise f.fail(f"{key}.{per_dof_keys[0]}", f"a {jtype} joint sets this per DoF, under dofs",
                         container=spec, item=per_dof_keys[0])
        dof_specs = [{"name": n, "axis": list(a)} for n, a in DEFAULT_DOFS[jtype]]
    elif kinds:
        raise f.fail(f"{key}.dofs", f"a {jtype} joint needs its {len(kinds)} DoFs listed, each with an axis",
                     container=spec, item="type")
    else:
        if per_dof_keys:
            raise f.fail(f"{key}.{per_dof_keys[0]}", "a fixed joint has no DoF", container=spec,
                         item=per_dof_keys[0])
        dof_specs = []
    if len(dof_specs) != len(kinds):
        raise f.fail(f"{key}.dofs", f"a {jtype} joint has {len(kinds)} DoF(s), {len(dof_specs)} listed",
                     container=spec, item="dofs")

    dofs, extras = [], {}
    for i, (kind, d) in enumerate(zip(kinds, dof_specs)):
        dkey = key if "dofs" not in spec else f"{key}.dofs[{i}]"
        if len(kinds) == 1:
            dof_name = name if "name" not in d else f"{name}.{f.string(d['name'], f'{dkey}.name', d, 'name')}"
        else:
            default = DEFAULT_DOFS.get(jtype, [(str(i), None)] * 6)[i][0]
            dof_name = f"{name}.{f.string(d.get('name', default), f'{dkey}.name', d, 'name')}"
        if "axis" not in d:
            raise f.fail(f"{dkey}.axis", f"missing: every {kind} DoF needs its axis (a unit vector)",
                         container=d if d else spec)
        axis = f.unit_axis(d["axis"], f"{dkey}.axis", d, "axis")
        lo, hi = _limits(f, d.get("limits"), f"{dkey}.limits", kind, d, "limits")
        dofs.append(Dof(name=dof_name, kind=kind, axis=axis, lower=lo, upper=hi))
        extras[dof_name] = {"spec": d, "key": dkey, "kind": kind, "servo_key": f"{dkey}.servo",
                            "limits_key": f"{dkey}.limits"}
    names = [x.name for x in dofs]
    if len(set(names)) != len(names):
        raise f.fail(f"{key}.dofs", f"duplicate DoF names {names}", container=spec, item="dofs")
    return Joint(name=name, parent=parent, type=jtype, offset=offset, rotation=rotation,
                 dofs=tuple(dofs)), extras


def _check_tree(f: Fields, parsed: list, joints_doc: dict) -> None:
    names = [j.name for j, _ in parsed]
    roots = [j.name for j, _ in parsed if j.parent is None]
    for j, _ in parsed:
        if j.parent is not None and j.parent not in joints_doc:
            raise f.fail(f"joints.{j.name}.parent", f"unknown joint {j.parent!r}",
                         [n for n in names if n != j.name], container=joints_doc[j.name], item="parent")
        if j.parent == j.name:
            raise f.fail(f"joints.{j.name}.parent", "a joint cannot be its own parent",
                         container=joints_doc[j.name], item="parent")
    parents = {j.name: j.parent for j, _ in parsed}
    for start in names:
        seen: list[str] = []
        n: str | None = start
        while n is not None:
            if n in seen:
                cycle = " -> ".join([*seen[seen.index(n):], n])
                raise f.fail(f"joints.{start}.parent", f"cycle in the joint tree: {cycle}",
                             container=joints_doc[start], item="parent")
            seen.append(n)
            n = parents[n]
    if len(roots) != 1:
        problem = ("no root: every joint has a parent (the root is the joint without one)" if not roots
                   else f"exactly one root joint (without parent) allowed, found {len(roots)}: {roots}")
        raise f.fail("joints", problem, container=joints_doc)
    all_dofs: dict[str, str] = {}
    for j, extras in parsed:
        for dof_name in extras:
            if dof_name in all_dofs or (dof_name in parents and dof_name != j.name):
                raise f.fail(f"joints.{j.name}", f"DoF name {dof_name!r} is used twice", container=joints_doc,
                             item=j.name)
            all_dofs[dof_name] = j.name


def _servos(f: Fields, joints: list[Joint], dof_docs: dict, buses: dict[str, BusSpec],
            calibration: dict[str, dict]) -> dict[str, ServoSpec]:
    out: dict[str, ServoSpec] = {}
    used: dict[tuple[str, int], str] = {}
    bus_protocols: dict[str, set] = {b: set() for b in buses}
    for dof_name, extra in dof_docs.items():
        d = extra["spec"]
        if "servo" not in d:
            continue
        key = extra["servo_key"]
        s = f.mapping(d["servo"], key, SERVO_KEYS, container=d, item="servo")
        for required in ("bus", "id", "model"):
            if required not in s:
                raise f.fail(f"{key}.{required}", "missing", list(buses) if required == "bus" else
                             (list(MODELS) if required == "model" else None), container=s)
        bus = f.string(str(s["bus"]), f"{key}.bus", s, "bus", buses)
        model: ServoModel = MODELS[f.string(s["model"], f"{key}.model", s, "model", MODELS)]
        spec = buses[bus]
        if model.family != spec.driver:
            raise f.fail(f"{key}.model", f"{model.name} is a {model.family} servo but bus {bus!r} uses the "
                         f"{spec.driver} driver", [m for m, x in MODELS.items() if x.family == spec.driver],
                         container=s, item="model")
        if spec.protocol and model.protocol != spec.protocol:
            raise f.fail(f"{key}.model", f"{model.name} speaks protocol {model.protocol!r}, bus {bus!r} is "
                         f"protocol {spec.protocol!r}",
                         [m for m, x in MODELS.items() if x.protocol == spec.protocol], container=s, item="model")
        bus_protocols[bus].add(model.protocol)
        sid = f.integer(s["id"], f"{key}.id", s, "id", 0, MAX_ID[model.protocol])
        if (bus, sid) in used:
            raise f.fail(f"{key}.id", f"servo ID {sid} on bus {bus!r} is already used by DoF "
                         f"{used[(bus, sid)]!r}", container=s, item="id")
        used[(bus, sid)] = dof_name
        if "zero" in s and "zero_deg" in s:
            raise f.fail(f"{key}.zero", "give zero (ticks) or zero_deg (degrees), not both", container=s,
                         item="zero")
        if "zero" in s:
            zero = f.number(s["zero"], f"{key}.zero", s, "zero", *model.position)
        elif "zero_deg" in s:
            zero = model.position[0] + math.radians(f.number(s["zero_deg"], f"{key}.zero_deg", s, "zero_deg",
                                                             0, model.span_deg)) * model.ticks_per_rad
        else:
            zero = float(model.center)
        direction = f.sign(s.get("direction", 1), f"{key}.direction", s, "direction")
        ratio = f.number(s.get("ratio", 1.0), f"{key}.ratio", s, "ratio")
        if ratio <= 0:
            raise f.fail(f"{key}.ratio", f"must be > 0, got {ratio:g} (use direction for the sense)",
                         container=s, item="ratio")
        registers: dict[str, int] = {}
        if dof_name in calibration:
            zero = float(calibration[dof_name].get("zero", zero))
            direction = int(calibration[dof_name].get("direction", direction))
            registers = dict(calibration[dof_name].get("registers", {}))
        out[dof_name] = ServoSpec(dof=dof_name, bus=bus, id=sid, model=model,
                                  mapping=JointMapping(model=model, zero=zero, direction=direction, ratio=ratio),
                                  registers=registers)
    for bus, protos in bus_protocols.items():
        if len(protos) > 1:
            raise f.fail(f"buses.{bus}", f"mixes servo protocols {sorted(map(str, protos))} on one bus; "
                         "scservo_sdk switches byte order process-wide: put STS and SCS servos on separate buses")
        if not buses[bus].protocol:
            # a Feetech bus without `protocol`: the servos' models say it (the runtime needs it to open the bus)
            if not protos:
                raise f.fail(f"buses.{bus}.protocol", f"missing: a {buses[bus].driver} bus with no servo "
                             f"cannot tell its protocol", DRIVERS[buses[bus].driver])
            buses[bus] = dataclasses.replace(buses[bus], protocol=next(iter(protos)))
    return out


def _apply_servo_ranges(f: Fields, joints: list[Joint], servos: dict[str, ServoSpec],
                        dof_docs: dict) -> list[Joint]:
    """Reject limits the servo cannot reach; bound disabled limits by the servo's range."""
    out = []
    for j in joints:
        dofs = []
        for d in j.dofs:
            if d.name not in servos:
                dofs.append(d)
                continue
            s = servos[d.name]
            lo_r, hi_r = s.mapping.joint_range()
            unit = _unit(d.kind)
            u = "deg" if d.kind == "rotation" else "m"
            key = dof_docs[d.name]["limits_key"]
            spec = dof_docs[d.name]["spec"]
            for value, side in ((d.lower, "min"), (d.upper, "max")):
                if math.isfinite(value) and not (lo_r - 1e-9 <= value <= hi_r + 1e-9):
                    raise f.fail(key, f"{side} {value / unit:g} {u} maps to tick "
                                 f"{s.mapping.zero + s.mapping.scale * value:.0f}, outside {s.model.name}'s range "
                                 f"{s.model.position[0]}..{s.model.position[1]} (zero {s.mapping.zero:g}, direction "
                                 f"{s.mapping.direction:+d}, ratio {s.mapping.ratio:g}): reachable "
                                 f"{lo_r / unit:g}..{hi_r / unit:g} {u}; move zero or narrow the limits "
                                 "(travel may not cross the encoder seam)", container=spec, item="limits")
            lo = d.lower if math.isfinite(d.lower) else lo_r
            hi = d.upper if math.isfinite(d.upper) else hi_r
            dofs.append(Dof(name=d.name, kind=d.kind, axis=d.axis, lower=lo, upper=hi, mimic=d.mimic))
        out.append(Joint(name=j.name, parent=j.parent, type=j.type, offset=j.offset, rotation=j.rotation,
                         dofs=tuple(dofs)))
    return out


def _effectors(f: Fields, doc: Any, joints_doc: dict, top: dict, taken: Set[str] = frozenset()) -> list[Effector]:
    doc = f.mapping(doc, "effectors", container=top, item="effectors")
    out = []
    for name, spec in doc.items():
        key = f"effectors.{name}"
        spec = f.mapping(spec, key, ["joint", "offset", "orientation"], container=doc, item=name)
        if str(name) in joints_doc or str(name) in taken:
            raise f.fail(key, f"name {name!r} is already a joint or URDF link (frame names must be unique)",
                         container=doc, item=name)
        if "joint" not in spec:
            raise f.fail(f"{key}.joint", "missing", joints_doc, container=spec)
        joint = f.string(str(spec["joint"]), f"{key}.joint", spec, "joint", joints_doc)
        offset = f.vector(spec["offset"], f"{key}.offset", 3, spec, "offset") if "offset" in spec else np.zeros(3)
        rotation = _rotation(f, spec.get("orientation"), f"{key}.orientation", spec, "orientation")
        out.append(Effector(name=str(name), joint=joint, offset=offset, rotation=rotation))
    return out


def _poses(f: Fields, doc: Any, skeleton: Skeleton, top: dict) -> dict[str, dict[str, float]]:
    doc = f.mapping(doc, "poses", container=top, item="poses")
    dofs = {d.name: d for d in skeleton.dofs}
    out = {}
    for name, spec in doc.items():
        key = f"poses.{name}"
        spec = f.mapping(spec, key, dofs, container=doc, item=name)
        pose = {}
        for dof_name, value in spec.items():
            d = dofs[dof_name]
            v = f.number(value, f"{key}.{dof_name}", spec, dof_name) * _unit(d.kind)
            if not d.lower - 1e-9 <= v <= d.upper + 1e-9:
                unit, u = _unit(d.kind), ("deg" if d.kind == "rotation" else "m")
                raise f.fail(f"{key}.{dof_name}", f"{v / unit:g} {u} is outside the limits "
                             f"{d.lower / unit:g}..{d.upper / unit:g} {u}", container=spec, item=dof_name)
            pose[dof_name] = v
        out[str(name)] = pose
    return out


def _safety(f: Fields, doc: Any, kinds: Mapping[str, str], dof_docs: dict, poses: dict, top: dict) -> SafetySpec:
    doc = f.mapping(doc, "safety", SAFETY_KEYS, container=top, item="safety")
    vmax: dict[str, float] = {}
    amax: dict[str, float] = {}
    for dof_name, kind in kinds.items():
        unit = _unit(kind)
        default_v, default_a = DEFAULT_SAFETY[kind]
        spec, dkey = dof_docs[dof_name]["spec"], dof_docs[dof_name]["key"]
        for what, default, out in (("max_velocity", default_v, vmax), ("max_acceleration", default_a, amax)):
            where, wkey = (spec, f"{dkey}.{what}") if what in spec else (doc, f"safety.{what}")
            out[dof_name] = f.number(where.get(what, default), wkey, where, what) * unit
            if out[dof_name] <= 0:
                raise f.fail(wkey, "must be > 0", container=where, item=what)
    startup = f.number(doc.get("startup_duration", 1.0), "safety.startup_duration", doc, "startup_duration",
                       minimum=0.0)
    on_exit = f.mapping(doc.get("on_exit"), "safety.on_exit", ["pose", "torque"], container=doc, item="on_exit")
    exit_pose = on_exit.get("pose")
    if exit_pose is not None:
        exit_pose = f.string(str(exit_pose), "safety.on_exit.pose", on_exit, "pose", poses)
    torque = on_exit.get("torque", "off")
    if isinstance(torque, bool):                         # YAML 1.1 reads bare off/on as booleans
        torque = "hold" if torque else "off"
    torque = f.string(torque, "safety.on_exit.torque", on_exit, "torque", ["off", "hold"])
    watchdog = f.number(doc.get("watchdog_ms", 500), "safety.watchdog_ms", doc, "watchdog_ms", 0, 2540) / 1000.0
    outside = f.string(doc.get("outside_limits_at_start", "ramp"), "safety.outside_limits_at_start", doc,
                       "outside_limits_at_start", ["ramp", "refuse"])
    return SafetySpec(max_velocity=vmax, max_acceleration=amax, startup_duration=startup, exit_pose=exit_pose,
                      exit_torque=torque, watchdog=watchdog, outside_limits_at_start=outside)


def _network(f: Fields, doc: Any, poses: dict, top: dict) -> NetworkSpec:
    """``network:``: the deadman of ``puppet serve`` (``timeout_ms``; ``on_timeout``: hold or a pose name)."""
    doc = f.mapping(doc, "network", ["timeout_ms", "on_timeout"], container=top, item="network")
    timeout = f.number(doc.get("timeout_ms", 250), "network.timeout_ms", doc, "timeout_ms", 10, 10000) / 1000.0
    on_timeout = f.string(doc.get("on_timeout", "hold"), "network.on_timeout", doc, "on_timeout",
                          ["hold", *poses])
    return NetworkSpec(timeout=timeout, on_timeout=on_timeout)
