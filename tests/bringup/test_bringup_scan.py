"""``puppet scan``: progress per (framing, baud) pass, every protocol found, one ping per ID for the three
one-byte framings together, a reply budget from the wire time (speed figures: benchmarks/scan.py)."""
from __future__ import annotations

import json

import pytest

from puppet.bus.ops import ping_timeout, scan_port
from puppet.cli import main


# Each case is one full default scan (14 passes, ~15 s: dynamixel_sdk's fixed broadcast-ping window and one
# ping per ID for each baud), so the Feetech cases share one line: STS3215 and SCS0009 at 1 Mbit/s and an
# STS3215 at 500 kbit/s (a bus may hold servos at several bauds; each answers only at its own). Every servo
# must come back exactly once, with its own baud, protocol and model, and nothing else may be found.
# (servo entries, expected (id, baud, protocol, model) rows)
SCAN_CASES = {
    "feetech": ([("STS3215", 3), ("SCS0009", 2), ("STS3215", 7), ("STS3215", 12, {"baud_rate": 1})],
                [(2, 1000000, "scs", "SCS0009"), (3, 1000000, "sts", "STS3215"), (7, 1000000, "sts", "STS3215"),
                 (12, 500000, "sts", "STS3215")]),
    "dxl1": ([("AX-12A", 5)], [(5, 1000000, 1, "AX-12A")]),
    "dxl2-57600": ([("XL430-W250", 4), ("XM430-W350", 9)],
                   [(4, 57600, 2, "XL430-W250"), (9, 57600, 2, "XM430-W350")]),
}


@pytest.mark.parametrize("case", list(SCAN_CASES))
def test_scan_finds_each_protocol(make_sim, capsys, case):
    servos, expected = SCAN_CASES[case]
    sim = make_sim(servos, baud=expected[0][1])
    assert main(["scan", "--port", sim.url, "--json"]) == 0
    cap = capsys.readouterr()
    found = json.loads(cap.out)
    assert sorted((r["id"], r["baud"], r["protocol"], r["model"]) for r in found) == expected
    lines = [ln for ln in cap.err.splitlines() if ln.startswith("[")]
    assert len(lines) == 14 and lines[0].startswith("[1/14] dxl2") and "bit/s:" in lines[0]


def test_one_ping_per_id_for_all_one_byte_framings(make_sim):
    sim = make_sim([("STS3215", 3)], baud=1000000)
    found = scan_port(sim.url, [1, "sts", "scs"], [1000000])
    assert [(r.id, r.model) for r in found] == [(3, "STS3215")]
    pings = [r["ids"][0] for r in sim.log_records if r["instruction"] == "ping"]
    assert sorted(pings) == list(range(0, 254))       # each ID once, not once per protocol


def test_dynamixel2_is_one_broadcast_ping_per_baud(make_sim):
    sim = make_sim([("XL330-M288", 1)], baud=1000000)
    steps = []
    found = scan_port(sim.url, [2], [1000000, 57600], progress=steps.append)
    assert [(r.id, r.model, r.baud) for r in found] == [(1, "XL330-M288", 1000000)]
    assert [r["ids"] for r in sim.log_records if r["instruction"] == "ping"] == [[254], [254]]   # one per baud
    assert [(s.label, s.baud, s.found, s.index, s.total) for s in steps] == [("dxl2", 1000000, 1, 1, 2),
                                                                            ("dxl2", 57600, 0, 2, 2)]


def test_ping_budget_is_wire_time_plus_return_delay():
    # 6-byte Protocol 1 ping at 1 Mbit/s: 60 us on the wire + 508 us longest return delay + 3 ms guard
    assert ping_timeout(1, 1_000_000) == pytest.approx(60e-6 + 508e-6 + 0.003)
    assert ping_timeout(2, 57600) == pytest.approx(100 / 57600 + 508e-6 + 0.003)


def test_scan_nothing_found_and_protocol_choice(make_sim, capsys):
    sim = make_sim([("STS3215", 3)], baud=1000000)
    assert main(["scan", "--port", sim.url, "--protocol", "dxl2", "--baud", "1000000", "--quiet"]) == 1
    cap = capsys.readouterr()
    assert "no servos found" in cap.out and cap.err == ""
    assert main(["scan", "--port", sim.url, "--protocol", "sts", "--baud", "1000000", "--ids", "1-5"]) == 0
    out = capsys.readouterr().out
    assert "STS3215" in out and "777" in out


def test_scan_bad_arguments(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["scan", "--port", "x", "--protocol", "dxl3"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        main(["scan", "--port", "x", "--ids", "1-300"])
    assert "IDs must be in 0..253" in capsys.readouterr().err
