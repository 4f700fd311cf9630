"""Helpers for the guiding tests: the shipped folders and what the servos received (traffic log)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
RIGS = ROOT / "configs" / "rigs"
SCRIPTS = ROOT / "configs" / "scripts"


def received(live, rig) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """The simulator's traffic log as the ground truth: (times [s], ticks (writes, DoFs), the tick column of
    each DoF) of every Goal Position write any servo received, each row carrying the DoFs a write left out
    forward from the row before (first rows: the lowest tick of the DoF until it was first written)."""
    dofs = list(rig.servos)
    col = {d: k for k, d in enumerate(dofs)}
    by_id = {(s.bus, s.id): s.dof for s in rig.servos.values()}
    rows, times = [], []
    cur = np.full(len(dofs), np.nan)
    records = []
    for bus, sim in live.simulator.items():
        records += [(r["t"], bus, r) for r in sim.log_records
                    if r.get("register") == "goal_position" and r.get("values")]
    records.sort(key=lambda x: x[0])
    for t, bus, r in records:
        for sid, v in r["values"].items():
            if isinstance(v, int):
                cur[col[by_id[(bus, int(sid))]]] = v
        rows.append(cur.copy())
        times.append(t)
    return np.array(times), np.array(rows), col


def ticks_to_q(live, rig, ticks_row: np.ndarray, col: dict[str, int]) -> np.ndarray:
    """Whole-body q [rad] from one row of goal ticks (DoFs without a servo at the rest pose)."""
    q = rig.rest().copy()
    for d, k in col.items():
        if np.isfinite(ticks_row[k]):
            q[rig.skeleton.index(d)] = live.limits[d].mapping.to_joint(float(ticks_row[k]))
    return q
