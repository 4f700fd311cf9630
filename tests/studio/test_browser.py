"""The studio in a real headless browser (Debian's chromium via Playwright) on the marionette with the wave
script, one browser and one studio for the module. The simulator's traffic log is the ground truth of what
reached a servo. The tests run in file order and share the studio (each leaves it streaming, e-stop
released)."""
from __future__ import annotations

import io
import math
import os
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from browser import CHROMIUM_FLAGS, chromium_path, number_box, slider
from studio_helpers import RIGS, SCRIPTS, goal_writes, wait_until

from puppet.rig.loader import load_rig
from puppet.runtime import connect
from puppet.studio.app import Studio

TOKEN = "s3cret-token"
#: viser's client option: render at a fixed device-pixel ratio (software WebGL on a loaded CI machine)
VIEW = "&fixedDpr=0.6"
#: where the README's screenshot is written when asked (PUPPET_STUDIO_SCREENSHOT=docs/img/studio.png)
SCREENSHOT_ENV = "PUPPET_STUDIO_SCREENSHOT"


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    rig = load_rig(RIGS / "marionette.yaml")
    live = connect(rig, None)
    wave = SCRIPTS / "wave.yaml"
    st = Studio(live, rig, http_port=0, token=TOKEN, scripts=[wave], script=wave,
                record_dir=tmp_path_factory.mktemp("keys"))
    st.start()
    wait_until(lambda: st.control.snapshot().state == "streaming", timeout=30, what="the studio streaming")
    yield st
    st.stop()
    live.close()


@pytest.fixture(scope="module")
def browser():
    exe = chromium_path()
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=CHROMIUM_FLAGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def tab(studio, browser):
    """The first tab: it holds control."""
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(studio.url + VIEW)
    page.wait_for_selector("canvas", timeout=60000)
    page.get_by_text("you hold control").wait_for(timeout=60000)
    yield page
    if not page.is_closed():
        page.close()


def _sim(studio):
    return studio.live.simulator["main"]


def _set(page, label: str, value: float) -> None:
    box = number_box(page, label)
    box.fill(f"{value:g}")
    box.press("Enter")


def _servo(studio, dof: str) -> int:
    return studio.rig.servos[dof].id


def test_page_loads_and_the_canvas_draws_the_rig(studio, tab):
    from PIL import Image
    wait_until(lambda: studio.view_updates > 10, what="scene updates")
    canvas = tab.locator("canvas").first
    box = canvas.bounding_box()
    assert box is not None and box["width"] > 300 and box["height"] > 300
    img = np.asarray(Image.open(io.BytesIO(tab.screenshot(clip=box))).convert("RGB"))
    # the bones are drawn dark grey on a white background: a rendered rig has many dark pixels
    dark = int((img.max(axis=2) < 110).sum())
    assert dark > 200, f"only {dark} dark pixels: the 3D view did not draw the rig"
    assert tab.get_by_role("button", name="EMERGENCY STOP", exact=True).is_visible()
    assert tab.get_by_role("tab", name="Script", exact=True).is_visible()


def test_a_slider_move_reaches_the_simulated_servo(studio, tab):
    sim, sid = _sim(studio), _servo(studio, "waist")
    tick = studio.live.limits["waist"].to_ticks(math.radians(20))
    since = len(sim.log_records)
    _set(tab, "waist [°]", 20)
    wait_until(lambda: any(s == sid and v == tick for _, s, v in goal_writes(sim, since)), what="waist goal 20°")
    wait_until(lambda: abs(sim.servo(sid).position - tick) <= 3, what="the waist servo at 20°")


def test_a_second_tab_is_read_only(studio, tab, browser):
    other = browser.new_page(viewport={"width": 1000, "height": 700})
    try:
        other.goto(studio.url + VIEW)
        other.get_by_text("read-only: another tab holds control").wait_for(timeout=60000)
        assert slider(other, "waist [°]").get_attribute("aria-disabled") == "true"
        assert slider(tab, "waist [°]").get_attribute("aria-disabled") == "false"
        assert other.get_by_role("button", name="Torque off (limp)", exact=True).is_disabled()
        assert other.get_by_role("button", name="rest", exact=True).is_disabled()
        assert not other.get_by_role("button", name="EMERGENCY STOP", exact=True).is_disabled()   # anyone may stop it
        # nothing it does reaches the bus: its slider events are ignored by the server too
        before = studio.control.snapshot().targets["waist"]
        slider(other, "waist [°]").focus()
        other.keyboard.press("ArrowLeft")
        time.sleep(0.5)
        assert studio.control.snapshot().targets["waist"] == before
    finally:
        other.close()


def test_the_emergency_stop_stops_the_servos(studio, tab):
    sim = _sim(studio)
    tab.get_by_role("tab", name="Script", exact=True).click()
    tab.get_by_role("button", name="Play", exact=True).click()
    wait_until(lambda: (studio.control.snapshot().script or None) and studio.control.snapshot().script.t > 1.2,
               timeout=30, what="the wave script playing")
    tab.get_by_role("button", name="EMERGENCY STOP", exact=True).click(force=True)
    wait_until(lambda: studio.live.safety.engaged, what="e-stop engaged")
    tab.get_by_text("EMERGENCY STOP engaged").wait_for(timeout=30000)
    after = len(sim.log_records)
    held = {s.id: sim.servo(s.id).position for s in studio.rig.servos.values()}
    t_script = studio.control.snapshot().script.t
    time.sleep(1.0)
    assert len({t for t, _, _ in goal_writes(sim, after)}) <= 1   # at most the hold (a frame on its way)
    assert all(abs(sim.servo(sid).position - p) <= 3 for sid, p in held.items())     # nothing moves
    assert studio.control.snapshot().script.t == t_script and not studio.control.snapshot().script.playing
    tab.get_by_role("button", name="Release e-stop", exact=True).click()
    wait_until(lambda: studio.control.snapshot().state == "streaming", what="released")
    tab.get_by_role("button", name="Stop", exact=True).click()
    tab.get_by_role("tab", name="Pose", exact=True).click()
    tab.get_by_role("button", name="rest", exact=True).click()


def test_a_script_plays_and_its_frames_reach_the_bus(studio, tab, tmp_path):
    sim = _sim(studio)
    elbow, roll = _servo(studio, "right_elbow"), _servo(studio, "right_shoulder.roll")
    rest = studio.live.pose("rest")
    wait_until(lambda: all(abs(studio.control.snapshot().goals[d] - v) < 0.01 for d, v in rest.items()),
               timeout=60, what="back at rest")
    tab.get_by_role("tab", name="Script", exact=True).click()
    since = len(sim.log_records)
    tab.get_by_role("button", name="Play", exact=True).click()
    wait_until(lambda: (studio.control.snapshot().script or None) and studio.control.snapshot().script.t > 2.4,
               timeout=60, what="the wave script at 2.4 s")
    writes = goal_writes(sim, since)
    assert len({v for _, s, v in writes if s == elbow}) > 20          # the waving elbow: many frames
    lim = studio.live.limits["right_shoulder.roll"]
    rest_tick = lim.to_ticks(rest["right_shoulder.roll"])
    sixty = abs(lim.to_ticks(rest["right_shoulder.roll"] - math.radians(60)) - rest_tick)
    assert max(abs(v - rest_tick) for _, s, v in writes if s == roll) >= sixty     # the arm went up (-80°)
    assert abs(sim.servo(roll).position - rest_tick) >= sixty
    shot = os.environ.get(SCREENSHOT_ENV)
    if shot:                                            # paused mid-wave, so the (software) view catches up
        tab.get_by_role("button", name="Pause", exact=True).click()
        tab.get_by_role("tab", name="Pose", exact=True).click()
        close = tab.locator(".mantine-Notification-root button[class*='CloseButton']")
        for k in range(close.count()):                  # the "software WebGL" notice covers the scene
            try:
                close.nth(k).click(timeout=3000)
            except Exception:  # noqa: BLE001 - cosmetic: the notice may have closed itself
                pass
        time.sleep(2.0)
        Path(shot).parent.mkdir(parents=True, exist_ok=True)
        tab.screenshot(path=shot)
    tab.screenshot(path=str(tmp_path / "studio.png"))


def test_closing_the_tab_leaves_the_rig_holding(studio, tab):
    sim = _sim(studio)
    snap = studio.control.snapshot()
    if not snap.script or not snap.script.playing:
        tab.get_by_role("tab", name="Script", exact=True).click()
        tab.get_by_role("button", name="Play", exact=True).click()
        wait_until(lambda: studio.control.snapshot().script.playing, what="playing")
    tab.close()
    wait_until(lambda: studio.holder is None, what="control released by the closed tab")
    wait_until(lambda: not studio.control.snapshot().script.playing, what="the script paused")
    time.sleep(1.0)                                     # braking to the held goals
    since = len(sim.log_records)
    time.sleep(0.6)
    writes = goal_writes(sim, since)
    assert writes, "the control loop stopped streaming (the rig must hold, torque on)"
    per_servo: dict[int, set[int]] = {}
    for _, s, v in writes:
        per_servo.setdefault(s, set()).add(v)
    assert all(len(v) == 1 for v in per_servo.values()), "goals still change after the tab closed"
    assert all(sim.servo(s.id).torque_enabled for s in studio.rig.servos.values())


def test_the_token_gate_refuses_requests_without_the_token(studio, browser):
    base = studio.url.split("?")[0]
    page = browser.new_page()
    try:
        resp = page.goto(base)
        assert resp is not None and resp.status == 403
        resp = page.goto(base + "?token=wrong")
        assert resp is not None and resp.status == 403
    finally:
        page.close()
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(base + "index.html", timeout=10)
    assert err.value.code == 403
    with urllib.request.urlopen(studio.url, timeout=10) as ok:
        assert ok.status == 200
        assert f"puppet_studio_token={TOKEN}" in ok.headers.get("Set-Cookie", "")
    assert studio.gate is not None and studio.gate.refused >= 3
