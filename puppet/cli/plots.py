"""Plots and renders (matplotlib, the optional ``plot`` extra, imported lazily; Agg backend, files only).

* ``plot_run``: the dry-run report: per joint, the script's value, the goal the safety layer sent and
  the present position read back (degrees), clamp/slew marks, the effector paths, and the flags.
* ``render_pose`` / ``render_animation``: the skeleton as a 3D stick figure with joint frames (x red,
  y green, z blue) and effectors, at one pose (PNG) or over a script (GIF).
"""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import PuppetError


#: a DoF whose script or goal values span more than this [rad or m] gets its own panel
MOVING = 0.01


def available() -> bool:
    """Whether matplotlib can be imported."""
    return importlib.util.find_spec("matplotlib") is not None


def _plt() -> Any:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - checked by available()
        raise PuppetError(f"matplotlib is not installed ({exc}): pip install 'puppet[plot]'") from None
    return plt


# ---------------------------------------------------------------------------------------------- run
def _moving(log: Any) -> list[int]:
    cmd, goals = log.array("commanded"), log.array("goals")
    span = np.maximum(np.ptp(cmd, axis=0), np.ptp(goals, axis=0)) if len(cmd) else np.zeros(len(log.dofs))
    idx = [i for i, s in enumerate(span) if s > MOVING]
    flagged = {i for i, d in enumerate(log.dofs) if any(d in c for c in log.clamped)}
    return sorted(set(idx) | flagged) or list(range(min(len(log.dofs), 1)))


def plot_run(log: Any, stats: Any, timeline: Any, rig: Any, path: str | Path) -> Path:
    """Write the dry-run report figure of a run to ``path`` (PNG/PDF/SVG by suffix)."""
    plt = _plt()
    sk = rig.skeleton
    cols = _moving(log)
    t = np.array(log.t)
    cmd, goals, present = log.array("commanded"), log.array("goals"), log.array("present")
    effectors = sorted(log.targets)
    n_joint = len(cols)
    ncols = 4 if n_joint > 6 else 3 if n_joint > 2 else max(n_joint, 1)
    nrows = math.ceil(n_joint / ncols) + 1
    fig = plt.figure(figsize=(4.0 * ncols, 2.4 * nrows), constrained_layout=True)
    gs = fig.add_gridspec(nrows, ncols)
    for k, c in enumerate(cols):
        ax = fig.add_subplot(gs[k // ncols, k % ncols])
        dof = log.dofs[c]
        rot = sk.dofs[sk.index(dof)].kind == "rotation"
        f = 180 / math.pi if rot else 1.0
        ax.plot(t, cmd[:, c] * f, "--", color="0.55", lw=1, label="script")
        ax.plot(t, goals[:, c] * f, color="tab:blue", lw=1.3, label="goal sent")
        if log.read_back:
            ax.plot(t, present[:, c] * f, ".", color="tab:orange", ms=2, label="present")
        i = sk.index(dof)
        for lim in (sk.lower[i], sk.upper[i]):
            if math.isfinite(lim):
                ax.axhline(lim * f, color="tab:red", lw=0.6, ls=":")
        cl = [j for j, s in enumerate(log.clamped) if dof in s]
        if cl:
            ax.plot(t[cl], goals[cl, c] * f, "x", color="tab:red", ms=4, label="clamped")
        sl = [j for j, s in enumerate(log.slew_limited) if dof in s]
        if sl:
            ax.plot(t[sl], goals[sl, c] * f, ".", color="tab:purple", ms=1.5, label="slew-limited")
        peak = stats.requested_peak_velocity_rad_s.get(dof, 0.0) * f
        title = f"{dof}  peak {peak:.0f} {'deg' if rot else 'm'}/s"
        if dof in stats.too_fast_for_servo:
            title += "  TOO FAST"
        ax.set_title(title, fontsize=9, color="tab:red" if dof in stats.too_fast_for_servo else "black")
        ax.tick_params(labelsize=7)
        ax.set_ylabel("deg" if rot else "m", fontsize=8)
        if k == 0:
            ax.legend(fontsize=6, loc="best")
    # bottom row: effector paths and the flags
    ax3 = (fig.add_subplot(gs[nrows - 1, : max(ncols - 1, 1)], projection="3d")
           if ncols > 1 and effectors else None)
    if ax3 is not None:
        servo_cols = [(k, sk.index(d)) for k, d in enumerate(log.dofs)]
        for name in effectors:
            pts = np.array([p for _, p in log.targets[name]])
            ax3.plot(pts[:, 0], pts[:, 1], pts[:, 2], "--", lw=1, label=f"{name} target")
            if log.read_back:
                reached = []
                for k, _ in log.targets[name]:
                    qq = log.q[k].copy()
                    for c, i in servo_cols:
                        if not math.isnan(present[k, c]):
                            qq[i] = present[k, c]
                    reached.append(sk.frame(qq, name)[:3, 3])
                r = np.array(reached)
                ax3.plot(r[:, 0], r[:, 1], r[:, 2], lw=1.2, label=f"{name} reached")
        ax3.legend(fontsize=6)
        _equal_3d(ax3, np.vstack([np.array([p for _, p in log.targets[n]]) for n in effectors]))
        ax3.set_title("effector paths [m]", fontsize=9)
        ax3.tick_params(labelsize=6)
    axt = fig.add_subplot(gs[nrows - 1, ncols - 1] if ax3 is not None else gs[nrows - 1, :])
    axt.axis("off")
    load = f"{100 * stats.bus_load:.0f}%" if stats.bus_load else "-"
    lines = [f"{stats.script} on {stats.rig}",
             f"{stats.frames} frames, {stats.achieved_rate_hz:.1f}/{stats.rate_hz:g} Hz",
             f"deadline misses: {stats.deadline_misses}",
             f"bus load: {load} of the baud ({', '.join(f'{b} {v}' for b, v in stats.bauds.items())})",
             f"IK failures: {stats.ik_failures}/{stats.ik_frames}",
             f"clamped frames: {stats.clamped_frames}",
             f"slew-limited frames: {stats.slew_limited_frames}",
             f"max tracking error: {math.degrees(stats.max_tracking_error_rad):.2f} deg",
             f"max safety lag (script - goal): {math.degrees(stats.max_lag_rad):.2f} deg",
             "too fast for the servo: " + (", ".join(stats.too_fast_for_servo) or "none")]
    axt.text(0, 1, "\n".join(lines), va="top", fontsize=8, family="monospace")
    fig.suptitle(f"puppet run {stats.script}: commanded vs present", fontsize=11)
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _equal_3d(ax: Any, pts: np.ndarray) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)


# ---------------------------------------------------------------------------------------------- render
def _draw(ax: Any, rig: Any, q: np.ndarray, scale: float, paths: dict[str, np.ndarray] | None = None) -> None:
    sk = rig.skeleton
    T = sk.fk(q)
    for j in sk.joints:
        p = T[j.name][:3, 3]
        if j.parent is not None:
            a = T[j.parent][:3, 3]
            ax.plot([a[0], p[0]], [a[1], p[1]], [a[2], p[2]], color="0.25", lw=2.5)
        if j.dofs:
            for axis, color in enumerate(("tab:red", "tab:green", "tab:blue")):
                e = p + T[j.name][:3, axis] * scale
                ax.plot([p[0], e[0]], [p[1], e[1]], [p[2], e[2]], color=color, lw=1)
        ax.scatter(*p, color="0.1", s=10 if j.dofs else 4)
    for e in sk.effectors:
        p = T[e.name][:3, 3]
        a = T[e.joint][:3, 3]
        ax.plot([a[0], p[0]], [a[1], p[1]], [a[2], p[2]], color="0.5", lw=1.2)
        ax.scatter(*p, color="tab:orange", s=28, marker="o")
        ax.text(p[0], p[1], p[2], f" {e.name}", fontsize=7, color="tab:orange")
    for name, pts in (paths or {}).items():
        if len(pts):
            ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], ":", color="tab:purple", lw=1)


def _bounds(rig: Any, qs: list[np.ndarray]) -> tuple[np.ndarray, float]:
    pts = np.vstack([np.array([T[:3, 3] for T in rig.skeleton.fk(q).values()]) for q in qs])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo + hi) / 2, max(float((hi - lo).max()) / 2 * 1.1, 1e-3)


def _axes(fig: Any, center: np.ndarray, r: float, title: str) -> Any:
    ax = fig.add_subplot(projection="3d")
    _axes_reset(ax, center, r, title)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.set_zlabel("z [m]", fontsize=8)
    ax.view_init(elev=15, azim=25)
    return ax


def render_pose(rig: Any, q: np.ndarray, path: str | Path, title: str = "",
                paths: dict[str, np.ndarray] | None = None) -> Path:
    """Draw the skeleton at q [rad or m] as a 3D stick figure to ``path`` (PNG/PDF/SVG)."""
    plt = _plt()
    center, r = _bounds(rig, [q])
    fig = plt.figure(figsize=(6, 6))
    ax = _axes(fig, center, r, title or rig.name)
    _draw(ax, rig, q, 0.15 * r, paths)
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def render_animation(rig: Any, frames: list[Any], path: str | Path, fps: float = 15.0, title: str = "") -> Path:
    """Animate the skeleton over evaluated script frames (``Frame.q``) into a GIF at ``path``."""
    plt = _plt()
    from matplotlib.animation import FuncAnimation, PillowWriter

    qs = [rig.skeleton.clip(f.q) for f in frames]
    center, r = _bounds(rig, qs[:: max(len(qs) // 20, 1)] + [qs[-1]])
    fig = plt.figure(figsize=(5, 5))
    ax = _axes(fig, center, r, title or rig.name)

    def draw(k: int) -> None:
        ax.cla()
        _axes_reset(ax, center, r, f"{title or rig.name}  t = {frames[k].t:.2f} s")
        _draw(ax, rig, qs[k], 0.15 * r)

    anim = FuncAnimation(fig, draw, frames=len(qs), interval=1000.0 / fps)
    path = Path(path)
    anim.save(str(path), writer=PillowWriter(fps=fps), dpi=70)
    plt.close(fig)
    return path


def _axes_reset(ax: Any, center: np.ndarray, r: float, title: str) -> None:
    ax.set_xlim(center[0] - r, center[0] + r)
    ax.set_ylim(center[1] - r, center[1] + r)
    ax.set_zlim(center[2] - r, center[2] + r)
    ax.tick_params(labelsize=6)
    ax.set_title(title, fontsize=9)
