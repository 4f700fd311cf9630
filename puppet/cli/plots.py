"""Plots and renders (matplotlib, the optional ``plot`` extra, imported lazily; Agg backend, files only).

* ``plot_run``: the dry-run report: per joint, the script's value, the goal the safety layer sent and
  the present position read back (degrees), clamp/slew marks, the effector paths, and the flags.
* ``render_pose``: the skeleton as a 3D stick figure with joint frames (x red, y green, z blue) and
  effectors at one pose (PNG); ``render_animation``: a stick figure over a script (GIF, a fixed
  orthographic view, artists moved frame to frame: fast); ``render_mocap_preview``: the capture and
  the puppet side by side over time (GIF).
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
        spec = next(x for x in sk.all_dofs if x.name == dof)      # a mimic follower's servo too
        rot = spec.kind == "rotation"
        f = 180 / math.pi if rot else 1.0
        ax.plot(t, cmd[:, c] * f, "--", color="0.55", lw=1, label="script")
        ax.plot(t, goals[:, c] * f, color="tab:blue", lw=1.3, label="goal sent")
        if log.read_back:
            ax.plot(t, present[:, c] * f, ".", color="tab:orange", ms=2, label="present")
        for lim in (spec.lower, spec.upper):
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
        mimic = rig.followers.get(dof)
        if mimic is not None:                   # a servo on a mimic joint: say what it follows
            title += f"  (= {mimic[1]:g} x {mimic[0]})"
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
        # the readings of independent DoFs place q (a mimic follower's reading is not part of q)
        servo_cols = [(k, sk.index(d)) for k, d in enumerate(log.dofs) if d in sk.dof_names]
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
    for _name, pts in (paths or {}).items():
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


class _View:
    """A fixed orthographic camera (elevation, azimuth [deg], matplotlib's convention): world points
    (n, 3) [m] -> screen points (n, 2)."""

    def __init__(self, elev: float = 15.0, azim: float = 25.0) -> None:
        e, a = math.radians(elev), math.radians(azim)
        self.right = np.array([-math.sin(a), math.cos(a), 0.0])
        self.up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])

    def __call__(self, pts: np.ndarray) -> np.ndarray:
        return np.stack([pts @ self.right, pts @ self.up], axis=-1)


class _Stick:
    """One stick figure on a 2D axes, redrawn by moving its artists (no re-creation per frame)."""

    def __init__(self, ax: Any, bones: list[tuple[int, int]], color: str, dots: str) -> None:
        from matplotlib.collections import LineCollection
        self.bones = np.array(bones, dtype=int).reshape(-1, 2)
        self.lines = LineCollection([], colors=color, linewidths=2.2)
        ax.add_collection(self.lines)
        (self.points,) = ax.plot([], [], "o", color=dots, ms=3)

    def set(self, xy: np.ndarray) -> None:
        self.lines.set_segments(xy[self.bones] if len(self.bones) else [])
        self.points.set_data(xy[:, 0], xy[:, 1])


def _rig_points(rig: Any, q: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
    sk = rig.skeleton
    T = sk.fk(q)
    names = [j.name for j in sk.joints] + [e.name for e in sk.effectors]
    index = {n: i for i, n in enumerate(names)}
    bones = [(index[j.parent], index[j.name]) for j in sk.joints if j.parent is not None]
    bones += [(index[e.joint], index[e.name]) for e in sk.effectors]
    return np.array([T[n][:3, 3] for n in names]), bones


def _limits(ax: Any, xy: np.ndarray) -> None:
    lo, hi = xy.reshape(-1, 2).min(axis=0), xy.reshape(-1, 2).max(axis=0)
    c, r = (lo + hi) / 2, max(float((hi - lo).max()) / 2 * 1.1, 1e-3)
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _write_gif(fig: Any, n: int, draw: Any, path: Path, fps: float,
               progress: Any = None) -> Path:
    """Draw frames 0..n-1 with ``draw(k)`` on ``fig`` and write them as a GIF (Pillow)."""
    from PIL import Image
    images = []
    for k in range(n):
        draw(k)
        fig.canvas.draw()
        buf = np.asarray(fig.canvas.buffer_rgba())
        images.append(Image.fromarray(buf[..., :3]).quantize(colors=32, method=Image.Quantize.FASTOCTREE))
        if progress is not None:
            progress(k + 1, n)
    if not images:
        raise PuppetError(f"{path}: nothing to draw (no frames)")
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return path


def render_animation(rig: Any, frames: list[Any], path: str | Path, fps: float = 15.0, title: str = "",
                     progress: Any = None) -> Path:
    """Animate the skeleton over evaluated script frames (``Frame.q``, ``Frame.t``) into a GIF at ``path``:
    a fixed orthographic view (elevation 15, azimuth 25 deg); ``progress(done, total)`` after each frame."""
    plt = _plt()
    view = _View()
    qs = [rig.skeleton.clip(f.q) for f in frames]
    pts = [_rig_points(rig, q) for q in qs]
    xy = np.array([view(p) for p, _ in pts])
    fig, ax = plt.subplots(figsize=(4.2, 4.2), dpi=70)
    _limits(ax, xy)
    stick = _Stick(ax, pts[0][1] if pts else [], "0.25", "tab:orange")
    label = ax.set_title("", fontsize=9)

    def draw(k: int) -> None:
        stick.set(xy[k])
        label.set_text(f"{title or rig.name}  t = {frames[k].t:.2f} s")

    out = _write_gif(fig, len(qs), draw, Path(path), fps, progress)
    plt.close(fig)
    return out


def render_mocap_preview(rig: Any, times: np.ndarray, q: np.ndarray, source: np.ndarray,
                         source_bones: list[tuple[int, int]], path: str | Path, fps: float = 15.0,
                         title: str = "", progress: Any = None) -> Path:
    """Side by side over time: the capture's skeleton (``source`` (n, joints, 3), already in rig axes,
    any unit) and the puppet at ``q`` (n, dofs) [rad or m], at ``times`` [s], into a GIF."""
    plt = _plt()
    view = _View()
    pts = [_rig_points(rig, rig.skeleton.clip(row)) for row in q]
    rig_xy = np.array([view(p) for p, _ in pts])
    src_xy = view(np.asarray(source, float))
    fig, (left, right) = plt.subplots(1, 2, figsize=(7.0, 3.8), dpi=70)
    _limits(left, src_xy)
    _limits(right, rig_xy)
    left.set_title("capture", fontsize=9)
    right.set_title(rig.name, fontsize=9)
    src = _Stick(left, source_bones, "tab:blue", "tab:blue")
    pup = _Stick(right, pts[0][1] if pts else [], "0.25", "tab:orange")
    label = fig.suptitle("", fontsize=9)

    def draw(k: int) -> None:
        src.set(src_xy[k])
        pup.set(rig_xy[k])
        label.set_text(f"{title}  t = {times[k]:.2f} s")

    out = _write_gif(fig, len(times), draw, Path(path), fps, progress)
    plt.close(fig)
    return out


def _axes_reset(ax: Any, center: np.ndarray, r: float, title: str) -> None:
    ax.set_xlim(center[0] - r, center[0] + r)
    ax.set_ylim(center[1] - r, center[1] + r)
    ax.set_zlim(center[2] - r, center[2] + r)
    ax.tick_params(labelsize=6)
    ax.set_title(title, fontsize=9)
