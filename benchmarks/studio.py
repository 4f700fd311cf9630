"""Studio latency: how long a slider move in the browser takes to reach the bus, in frames at 50 Hz.

A real headless chromium (Playwright, the system browser) opens ``puppet studio`` on the marionette (the
in-process simulator, 50 Hz control rate) and presses an arrow key on the focused waist slider (one 0.1°
step), ``--moves`` times per round at a random phase of the frame clock. Instants per move
(``time.perf_counter`` in this process, and the wall clock shared with the browser, 1 ms resolution):

* page keydown: the browser's own keydown event (``Date.now()`` in the page) -- the user's slider move;
* key: just before Playwright presses the key (adds Playwright's round trip to the browser);
* callback: the server's slider callback sets the target (``ControlLoop.set_targets``);
* bus: the first Sync Write whose goal for the waist servo differs from the one before (the bus write call).

Printed per round: median, p95 and max of page keydown->bus (the figure), key->bus and callback->bus
[ms and frames of 20 ms]; the scene
redraw rate (present positions drawn per second) and the bus frame rate; then the range over rounds and
``uptime``'s load. Target: page keydown->bus <= 1.5 frames (30 ms).

Run: ``python benchmarks/studio.py [--moves 30] [--rounds 3]``
"""
from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "studio"))

from browser import CHROMIUM_FLAGS, slider  # noqa: E402

from puppet.rig.loader import load_rig  # noqa: E402
from puppet.runtime import connect  # noqa: E402
from puppet.studio.app import Studio  # noqa: E402

RATE = 50.0
FRAME_MS = 1000.0 / RATE


class Probe:
    """Timestamps of slider callbacks and of goal changes leaving on the bus for one servo."""

    def __init__(self, studio: Studio, dof: str) -> None:
        self.dof = dof
        self.sid = studio.rig.servos[dof].id
        self.cb: list[float] = []
        self.cb_wall: list[float] = []
        self.bus: list[float] = []
        self.bus_wall: list[float] = []
        self._last: int | None = None
        self._lock = threading.Condition()
        control = studio.control
        orig_set = control.set_targets

        def set_targets(q, *, from_slider=False):  # type: ignore[no-untyped-def]
            if from_slider and dof in q:
                with self._lock:
                    self.cb.append(time.perf_counter())
                    self.cb_wall.append(time.time())
                    self._lock.notify_all()
            return orig_set(q, from_slider=from_slider)

        control.set_targets = set_targets  # type: ignore[method-assign]
        bus = studio.live.buses[studio.rig.servos[dof].bus]
        orig_write = bus.sync_write

        def sync_write(register, values):  # type: ignore[no-untyped-def]
            if register == "goal_position" and self.sid in values:
                v = int(values[self.sid])
                if self._last is not None and v != self._last:
                    with self._lock:
                        self.bus.append(time.perf_counter())
                        self.bus_wall.append(time.time())
                        self._lock.notify_all()
                self._last = v
            return orig_write(register, values)

        bus.sync_write = sync_write  # type: ignore[method-assign]

    def first_after(self, times: list[float], t: float, timeout: float = 2.0) -> float | None:
        end = time.perf_counter() + timeout
        with self._lock:                      # woken by the hooks: no polling that competes for the GIL
            while True:
                later = [x for x in times if x >= t]
                if later:
                    return later[0]
                left = end - time.perf_counter()
                if left <= 0:
                    return None
                self._lock.wait(left)


def pct(xs: list[float], p: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(p / 100 * (len(s) - 1))))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--moves", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--chromium", default=os.environ.get("PUPPET_CHROMIUM", "/usr/bin/chromium"))
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    rig = load_rig(ROOT / "configs" / "rigs" / "marionette.yaml")
    live = connect(rig, None)
    studio = Studio(live, rig, http_port=0, rate=RATE)
    studio.start()
    probe = Probe(studio, "waist")
    keys = ("page_med", "page_p95", "key_med", "key_p95", "key_max", "cb_med", "view", "bus")
    summary: dict[str, list[float]] = {k: [] for k in keys}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=args.chromium, args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(studio.url + "?fixedDpr=0.6")
            page.get_by_text("you hold control").wait_for(timeout=120000)
            slider(page, "waist [°]").focus()
            page.evaluate("() => { window.__keys = []; document.addEventListener('keydown', "
                          "() => window.__keys.push(Date.now()), true); }")
            rng = random.Random(1)
            for r in range(args.rounds):
                key_bus, cb_bus, page_bus = [], [], []
                v0, f0, t0 = studio.view_updates, studio.control.snapshot().frames, time.perf_counter()
                for k in range(args.moves):
                    time.sleep(0.25 + rng.random() * FRAME_MS / 1000)   # a random phase of the frame clock
                    tk = time.perf_counter()
                    page.keyboard.press("ArrowRight" if k % 2 else "ArrowLeft")   # one step: 0.1 degree
                    tc = probe.first_after(probe.cb, tk)
                    tb = probe.first_after(probe.bus, tc if tc is not None else tk)
                    if tc is None or tb is None:
                        print(f"  move {k}: no {'callback' if tc is None else 'goal change'} within 2 s")
                        continue
                    key_bus.append((tb - tk) * 1000)
                    cb_bus.append((tb - tc) * 1000)
                    keydown = page.evaluate("() => window.__keys[window.__keys.length - 1]")
                    with probe._lock:
                        wall = probe.bus_wall[probe.bus.index(tb)]
                    page_bus.append(wall * 1000 - keydown)     # the page's keydown -> the bus [ms]
                dt = time.perf_counter() - t0
                view = (studio.view_updates - v0) / dt
                bus_rate = (studio.control.snapshot().frames - f0) / dt
                print(f"round {r + 1}: page keydown->bus median {statistics.median(page_bus):.0f} ms "
                      f"({statistics.median(page_bus) / FRAME_MS:.2f} frames), p95 {pct(page_bus, 95):.0f} ms "
                      f"({pct(page_bus, 95) / FRAME_MS:.2f}), max {max(page_bus):.0f} ms | Playwright key->bus "
                      f"median {statistics.median(key_bus):.1f} ms "
                      f"({statistics.median(key_bus) / FRAME_MS:.2f} frames), p95 {pct(key_bus, 95):.1f} ms "
                      f"({pct(key_bus, 95) / FRAME_MS:.2f}), max {max(key_bus):.1f} ms | callback->bus median "
                      f"{statistics.median(cb_bus):.1f} ms, max {max(cb_bus):.1f} ms | view {view:.1f} Hz, "
                      f"bus {bus_rate:.1f} Hz ({len(key_bus)} moves)", flush=True)
                summary["page_med"].append(statistics.median(page_bus) / FRAME_MS)
                summary["page_p95"].append(pct(page_bus, 95) / FRAME_MS)
                summary["key_med"].append(statistics.median(key_bus) / FRAME_MS)
                summary["key_p95"].append(pct(key_bus, 95) / FRAME_MS)
                summary["key_max"].append(max(key_bus) / FRAME_MS)
                summary["cb_med"].append(statistics.median(cb_bus) / FRAME_MS)
                summary["view"].append(view)
                summary["bus"].append(bus_rate)
            browser.close()
    finally:
        studio.stop()
        live.close()

    def rng_(xs: list[float], f: str = "{:.2f}") -> str:
        return f"{f.format(min(xs))}–{f.format(max(xs))}"
    print(f"\nover {args.rounds} rounds of {args.moves} moves at {RATE:g} Hz (1 frame = {FRAME_MS:g} ms):")
    print(f"  page keydown->bus median {rng_(summary['page_med'])} frames, p95 {rng_(summary['page_p95'])}")
    print(f"  Playwright key->bus median {rng_(summary['key_med'])} frames, p95 {rng_(summary['key_p95'])}, "
          f"max {rng_(summary['key_max'])}; callback->bus median {rng_(summary['cb_med'])} frames")
    print(f"  scene redraws {rng_(summary['view'], '{:.1f}')} Hz, bus frames {rng_(summary['bus'], '{:.1f}')} Hz")
    la = os.getloadavg()
    print(f"load: {la[0]:.2f} {la[1]:.2f} {la[2]:.2f} (1/5/15 min)")


if __name__ == "__main__":
    main()
