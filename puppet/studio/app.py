"""The studio server: viser (3D scene + GUI widgets in the browser), the control loop, who holds control.

Every browser tab gets its own panel. One tab holds control at a time (the first to connect, or the one
that pressed "Take control" while nobody held it); the others see everything and can press the emergency
stop, but their other widgets are disabled and the server ignores their events. When the holding tab closes
or releases, the rig holds where it is. A publisher thread redraws the scene from the present positions at
``view_rate`` and refreshes the panels.
"""
from __future__ import annotations

import html
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import PuppetError
from puppet.motion.runner import start_q
from puppet.rig.model import Rig
from puppet.studio.control import SPEED_RANGE, ControlLoop, Snapshot
from puppet.studio.gate import TokenGate
from puppet.studio.scene import RigScene

#: scene redraws per second (present positions arrive at the control rate)
VIEW_RATE = 32.0          # [Hz] a margin over the 30 Hz a live view needs
#: panel refreshes per second (status table, script time, slider echo)
PANEL_RATE = 5.0
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


def host_warning(host: str) -> str | None:
    """The warning printed when the studio listens beyond this machine (None for a loopback address)."""
    if host in LOCAL_HOSTS:
        return None
    return (f"warning: the studio listens on {host}: anyone who can reach this machine on that network can "
            "move the puppet (use --token, or keep the default --host 127.0.0.1)")


@dataclass
class _Panel:
    """The widgets of one tab."""

    client: Any
    status_line: Any = None
    estop: Any = None
    release: Any = None
    torque_on: Any = None
    torque_off: Any = None
    take: Any = None
    give: Any = None
    sliders: dict[str, Any] = field(default_factory=dict)
    poses: list[Any] = field(default_factory=list)
    arcs_all: Any = None
    script_pick: Any = None
    script_path: Any = None
    load: Any = None
    play: Any = None
    pause: Any = None
    stop: Any = None
    time: Any = None
    loop_on: Any = None
    loop: Any = None
    speed: Any = None
    keyframe: Any = None
    script_info: Any = None
    status: Any = None
    seen_version: int = -1
    controls: list[Any] = field(default_factory=list)


class Studio:
    """Serve the studio for a connected rig.

    Args:
        live: a connected ``LiveRig`` (its owner closes it after ``stop``: the exit sequence).
        rig: its rig.
        host, http_port: where the page is served (``http_port`` 0: a free port).
        token: when set, every request must carry it (``TokenGate``).
        rate: control rate [Hz]; scripts: script files offered in the script panel; script: one to load.
        record_dir: where keyframe scripts are written.
    """

    def __init__(self, live: Any, rig: Rig, *, host: str = "127.0.0.1", http_port: int = 8080,
                 token: str | None = None, rate: float = 50.0, scripts: list[Path] | None = None,
                 script: Path | None = None, record_dir: str | Path = ".", view_rate: float = VIEW_RATE) -> None:
        self.live, self.rig = live, rig
        self.host, self.http_port, self.token = host, int(http_port), token
        self.view_rate = float(view_rate)
        self.control = ControlLoop(live, rig, rate, record_dir)
        self.scripts = [Path(p) for p in (scripts or [])]
        self.initial_script = script
        self.dofs = self.control.dofs
        self._units = {d.name: (180.0 / math.pi, "°") if d.kind == "rotation" else (1.0, "m")
                       for d in rig.skeleton.dofs}
        self._lock = threading.RLock()
        self._panels: dict[int, _Panel] = {}
        self.holder: int | None = None
        self._arc_dof: str | None = None
        self._stop = threading.Event()
        self._publisher: threading.Thread | None = None
        self.server: Any = None
        self.scene: RigScene | None = None
        self.gate: TokenGate | None = None
        self.view_updates = 0
        self._drawn_version = -1
        self.messages: list[str] = []

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Start viser (behind the token gate when there is a token), the control loop and the publisher."""
        import contextlib
        import io

        import viser

        with contextlib.redirect_stdout(io.StringIO()):      # viser prints its own (inner) address: ours is `url`
            if self.token:
                self.server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
                self.gate = TokenGate(self.host, self.http_port, self.server.get_port(), self.token)
                self.gate.start()
            else:
                self.server = viser.ViserServer(host=self.host, port=self.http_port or _free_port(), verbose=False)
        # no public share tunnel: the page would let anyone on the internet move the puppet
        self.server.request_share_url = lambda *a, **k: None
        self.server.gui.configure_theme(control_width="large", show_logo=False, show_share_button=False)
        self.scene = RigScene(self.server, self.rig)
        for e, h in self.scene.handles.items():
            h.on_update(self._drag_cb(e))
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self.control.start()
        if self.initial_script is not None:
            self._load(str(self.initial_script))
        self._publisher = threading.Thread(target=self._publish, name="puppet-studio-view", daemon=True)
        self._publisher.start()

    @property
    def port(self) -> int:
        """The port the page is served on."""
        if self.gate is not None:
            return self.gate.port
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        """The page's URL (with the token when there is one)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")

    def stop(self) -> None:
        """Stop the publisher, the control loop (after its frame) and the web server. The rig is left holding;
        its owner's ``close`` then runs the exit sequence."""
        self._stop.set()
        if self._publisher is not None:
            self._publisher.join(5.0)
        try:
            self.control.stop_loop()
        finally:
            if self.gate is not None:
                self.gate.stop()
            if self.server is not None:
                self.server.stop()

    # ------------------------------------------------------------------ control ownership
    def _connect(self, client: Any) -> None:
        with self._lock:
            if self.holder is None:
                self.holder = client.client_id
            panel = self._build_panel(client)
            self._panels[client.client_id] = panel
        self._refresh_access()

    def _disconnect(self, client: Any) -> None:
        with self._lock:
            self._panels.pop(client.client_id, None)
            was_holder = self.holder == client.client_id
            if was_holder:
                self.holder = None
        if was_holder:
            self.control.hold()                 # the tab that steered is gone: hold where it is
        self._refresh_access()

    def take_control(self, client_id: int) -> bool:
        """Give control to ``client_id`` if nobody holds it. Returns whether it holds it now."""
        with self._lock:
            if self.holder is None:
                self.holder = client_id
            ok = self.holder == client_id
        self._refresh_access()
        return ok

    def release_control(self, client_id: int) -> None:
        """The holding tab gives control up; the rig holds where it is."""
        with self._lock:
            if self.holder != client_id:
                return
            self.holder = None
        self.control.hold()
        self._refresh_access()

    def _holds(self, event: Any) -> bool:
        """Whether a GUI event comes from the tab that holds control (server-side echoes have no client)."""
        return event.client_id is not None and event.client_id == self.holder

    def _refresh_access(self) -> None:
        with self._lock:
            panels = list(self._panels.values())
            holder = self.holder
        for p in panels:
            mine = p.client.client_id == holder
            for w in p.controls:
                w.disabled = not mine
            p.take.disabled = holder is not None
            p.take.visible = not mine
            p.give.visible = mine

    # ------------------------------------------------------------------ the panel of one tab
    def _build_panel(self, client: Any) -> _Panel:
        gui = client.gui
        p = _Panel(client)
        p.status_line = gui.add_markdown("connecting…")
        p.estop = gui.add_button("EMERGENCY STOP", color="red", hint="every tab can stop the puppet")
        p.estop.on_click(lambda e: self._safe(e, self.control.estop, any_tab=True))
        p.release = gui.add_button("Release e-stop", color="gray")
        p.release.on_click(lambda e: self._safe(e, self.control.release))
        p.torque_on = gui.add_button("Torque on", color="green")
        p.torque_on.on_click(lambda e: self._safe(e, lambda: self.control.set_torque(True)))
        p.torque_off = gui.add_button("Torque off (limp)", color="yellow")
        p.torque_off.on_click(lambda e: self._safe(e, lambda: self.control.set_torque(False)))
        p.take = gui.add_button("Take control", color="blue")
        p.take.on_click(self._take_cb)
        p.give = gui.add_button("Release control", color="gray")
        p.give.on_click(self._give_cb)
        p.controls += [p.release, p.torque_on, p.torque_off]
        tabs = gui.add_tab_group()
        with tabs.add_tab("Pose"):
            with gui.add_folder("Named poses"):
                for name in self.rig.poses:
                    b = gui.add_button(name)
                    b.on_click(lambda e, n=name: self._safe(e, lambda: self.control.go_pose(n)))
                    p.poses.append(b)
            with gui.add_folder("Joints"):
                for d in self.dofs:
                    lim = self.live.limits[d]
                    k, unit = self._units[d]
                    step = 0.1 if unit == "°" else 0.0005
                    q = self.control.snapshot().targets.get(d, lim.clamp(0.0))
                    s = gui.add_slider(f"{d} [{unit}]", min=round(k * lim.lower, 4), max=round(k * lim.upper, 4),
                                       step=step, initial_value=round(k * q, 4))
                    s.on_update(self._slider_cb(d))
                    p.sliders[d] = s
            p.arcs_all = gui.add_checkbox("Show every limit arc", False,
                                          hint="otherwise: the arc of the joint last moved by a slider")
        with tabs.add_tab("Script"):
            options = [str(s) for s in self.scripts] or ["(none found)"]
            p.script_pick = gui.add_dropdown("Script", options, initial_value=options[0])
            p.script_path = gui.add_text("or a path", "")
            p.load = gui.add_button("Load")
            p.load.on_click(lambda e: self._safe(e, lambda: self._load(p.script_path.value.strip()
                                                                       or p.script_pick.value)))
            p.play = gui.add_button("Play", color="green")
            p.play.on_click(lambda e: self._safe(e, self.control.play))
            p.pause = gui.add_button("Pause")
            p.pause.on_click(lambda e: self._safe(e, self.control.pause))
            p.stop = gui.add_button("Stop")
            p.stop.on_click(lambda e: self._safe(e, self.control.stop))
            p.time = gui.add_slider("Time [s]", min=0.0, max=1.0, step=0.01, initial_value=0.0)
            p.time.on_update(lambda e: self._safe(e, lambda: self.control.seek(p.time.value)))
            p.loop_on = gui.add_checkbox("Loop section", False)
            p.loop = gui.add_multi_slider("Section [s]", min=0.0, max=1.0, step=0.01, initial_value=(0.0, 1.0),
                                          min_range=0.05)
            p.loop_on.on_update(lambda e: self._safe(e, lambda: self._set_loop(p)))
            p.loop.on_update(lambda e: self._safe(e, lambda: self._set_loop(p)))
            lo, hi = SPEED_RANGE
            p.speed = gui.add_slider("Speed [×]", min=lo, max=hi, step=0.05, initial_value=1.0)
            p.speed.on_update(lambda e: self._safe(e, lambda: self.control.set_speed(p.speed.value)))
            p.keyframe = gui.add_button("Record keyframe", hint="the present pose, appended to a new script file")
            p.keyframe.on_click(lambda e: self._safe(e, self._keyframe))
            p.script_info = gui.add_markdown("no script loaded")
        with tabs.add_tab("Status"):
            p.status = gui.add_html("")
        p.controls += [*p.poses, *p.sliders.values(), p.script_pick, p.script_path, p.load, p.play, p.pause,
                       p.stop, p.time, p.loop_on, p.loop, p.speed, p.keyframe]
        return p

    def _safe(self, event: Any, fn: Any, any_tab: bool = False) -> None:
        """Run a page action for the holding tab (or any tab: the e-stop); a refusal is shown, not raised."""
        if not any_tab and not self._holds(event):
            return
        try:
            fn()
        except PuppetError as exc:
            self.messages.append(str(exc))
            if event.client is not None:
                event.client.add_notification("puppet", str(exc), color="red", auto_close_seconds=8.0)

    def _slider_cb(self, dof: str) -> Any:
        def cb(event: Any) -> None:
            if not self._holds(event):
                return
            k, _ = self._units[dof]
            self._arc_dof = dof
            self._safe(event, lambda: self.control.set_targets({dof: event.target.value / k}, from_slider=True))
        return cb

    def _drag_cb(self, effector: str) -> Any:
        def cb(event: Any) -> None:
            assert self.scene is not None
            if event.phase == "start":
                self.scene.dragging.add(effector)
            elif event.phase == "end":
                self.scene.dragging.discard(effector)
            if not self._holds(event):
                return
            self._safe(event, lambda: self.control.drag_effector(effector, np.asarray(event.target.position)))
        return cb

    def _load(self, path: str) -> None:
        from puppet.motion import load_timeline
        timeline, _ = load_timeline(path, self.rig)
        self.control.load_script(timeline, path)
        with self._lock:
            panels = list(self._panels.values())
        for p in panels:
            self._script_limits(p, timeline.duration)

    @staticmethod
    def _script_limits(p: _Panel, duration: float) -> None:
        d = max(round(duration, 2), 0.01)
        p.time.max = d
        p.loop.max = d
        p.loop.value = (0.0, d)

    def _set_loop(self, p: _Panel) -> None:
        a, b = p.loop.value
        self.control.set_loop((float(a), float(b)) if p.loop_on.value else None)

    def _take_cb(self, event: Any) -> None:
        if event.client_id is not None:
            self.take_control(event.client_id)

    def _give_cb(self, event: Any) -> None:
        if event.client_id is not None:
            self.release_control(event.client_id)

    def _keyframe(self) -> None:
        path = self.control.add_keyframe()
        self.messages.append(f"keyframe written to {path}")

    # ------------------------------------------------------------------ publishing
    def _publish(self) -> None:
        period = 1.0 / self.view_rate
        next_panel = 0.0
        due = time.monotonic()
        while not self._stop.is_set():
            t0 = time.monotonic()
            # absolute deadlines, so the view keeps view_rate on average; after a stall it restarts from now
            due = due + period if t0 - due < period else t0 + period
            snap = self.control.snapshot()
            try:
                self._draw(snap)
                if t0 >= next_panel:
                    next_panel = t0 + 1.0 / PANEL_RATE
                    self._refresh_panels(snap)
            except Exception as exc:  # noqa: BLE001 - a dropped tab must not stop the view of the others
                self.messages.append(f"view: {exc}")
            self._stop.wait(max(0.0, due - time.monotonic()))

    def _draw(self, snap: Snapshot) -> None:
        if self.scene is None or not snap.present:
            return
        present = start_q(self.rig, snap.present)
        goals = start_q(self.rig, {**snap.present, **snap.goals}) if snap.goals else None
        any_all = any(p.arcs_all.value for p in list(self._panels.values()) if p.arcs_all is not None)
        arcs = list(self.dofs) if any_all else ([self._arc_dof] if self._arc_dof else [])
        target = None
        if snap.targets_version != self._drawn_version or self.scene.dragging:
            target = start_q(self.rig, {**snap.present, **snap.targets})   # the drag handles follow the targets
            self._drawn_version = snap.targets_version
        self.scene.draw(present, goals, arcs, target)
        self.view_updates += 1

    def _refresh_panels(self, snap: Snapshot) -> None:
        with self._lock:
            panels = list(self._panels.values())
            holder = self.holder
        status_html = self._status_html(snap)
        for p in panels:
            mine = p.client.client_id == holder
            who = "you hold control" if mine else ("read-only: another tab holds control" if holder is not None
                                                    else "read-only: nobody holds control (press Take control)")
            state = {"streaming": "running", "estop": "**EMERGENCY STOP engaged**", "limp": "torque off (limp)",
                     "error": f"error: {snap.error}", "stopped": "stopped",
                     "unknown": "**rig state unknown** (nothing sent)"}.get(snap.state, snap.state)
            link = f" — {snap.link}" if snap.link else ""
            p.status_line.content = (f"**{self.rig.name}** — {state} — {who}{link}  \n"
                                     f"bus {snap.rate:.1f} Hz (target {snap.rate_target:g}), "
                                     f"{snap.late_frames} late frames, {snap.deadline_misses} deadline misses")
            if snap.targets_version != p.seen_version:
                p.seen_version = snap.targets_version
                for d, s in p.sliders.items():
                    if d in snap.targets:
                        k, _ = self._units[d]
                        s.value = float(np.clip(round(k * snap.targets[d], 4), s.min, s.max))
            sc = snap.script
            if sc is not None:
                if abs(p.time.max - max(round(sc.duration, 2), 0.01)) > 1e-9:
                    self._script_limits(p, sc.duration)
                p.time.value = float(min(round(sc.t, 2), p.time.max))
                mode = "lead-in" if sc.leading_in else ("playing" if sc.playing else "paused")
                loop = f", loop {sc.loop[0]:.2f}–{sc.loop[1]:.2f} s" if sc.loop else ""
                p.script_info.content = (f"**{html.escape(sc.name)}** ({html.escape(sc.path)}): {mode}, "
                                         f"{sc.t:.2f} / {sc.duration:.2f} s at {sc.speed:g}×{loop}  \n"
                                         f"keyframes recorded: {snap.keyframes}"
                                         + (f" → `{snap.record_path}`" if snap.keyframes else ""))
            elif snap.keyframes:
                p.script_info.content = f"keyframes recorded: {snap.keyframes} → `{snap.record_path}`"
            p.status.content = status_html

    def _status_html(self, snap: Snapshot) -> str:
        rows = []
        for d in self.dofs:
            st = snap.status.get(d, {})
            alarm = snap.alarms.get(d, "") or st.get("error", "")
            k, unit = self._units[d]
            pos = snap.present.get(d)
            torque = st.get("torque")
            cells = [d, "—" if pos is None else f"{k * pos:.1f}{unit}",
                     _fmt(st.get("temperature"), "{:.0f}°C"), _fmt(st.get("load"), "{}"),
                     _fmt(st.get("voltage"), "{:.1f} V"), "?" if torque is None else ("on" if torque else "off"),
                     alarm or "ok"]
            style = ' style="background:#ffd0d0;font-weight:bold"' if alarm else ""
            rows.append(f"<tr{style}>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>")
        head = "".join(f"<th>{h}</th>" for h in ("DoF", "pos", "temp", "load", "volt", "torque", "alarm"))
        return ('<table style="font-size:11px;border-collapse:collapse" class="puppet-status">'
                f"<tr>{head}</tr>{''.join(rows)}</table>"
                f"<p style='font-size:11px'>bus: {snap.rate:.1f} Hz measured, {snap.frames} frames, "
                f"{snap.late_frames} late (&gt; 1.5 periods), {snap.deadline_misses} deadline misses</p>")


def _fmt(v: Any, pattern: str) -> str:
    return "—" if v is None else pattern.format(v)


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
