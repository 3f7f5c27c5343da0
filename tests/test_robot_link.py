"""The robot link (robot_interface.protocol / network_robot / emulator): the protocol's datagrams, and
plans run against the emulator (``anklerehab robot serve --sim`` in its own process, 127.0.0.1) through
a proxy that injects link faults (robot_interface.link_proxy). Each fault is one test and one row of
the fault table in docs/robot_protocol.rst (ANKLEREHAB_FAULT_TABLE=FILE records the rows).

What every run must show (link_helpers.check_safety): no command outside the envelope (force and
rate limits, on the host's log and in the robot's own record of what it applied), no corrupted or
stale value used, the live log on disk. A lost link: the executor's safe stop within its stated
bound (network_robot: link_timeout + sensor_timeout + 2 periods of wall time) and the robot in its
own hold. Only stated safety bounds are asserted, never speed."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import zlib

import numpy as np
import pytest

from anklecore.errors import AnkleRehabError
from anklerehab.commands.execute import network_robot_factory, run_execute
from link_helpers import Emulator, check_safety, record_row
from robot_interface import protocol as P
from robot_interface.link_proxy import LinkFaultProxy, LinkFaults
from robot_interface.live_log import read_live_log
from robot_interface.safety import SafetyLimits

LINK_TIMEOUT = 0.5
SENSOR_TIMEOUT = SafetyLimits().sensor_timeout
PERIOD = 0.003
#: the executor's stated bound (wall) from the robot's last answer to the start of its safe stop
STOP_BOUND_S = LINK_TIMEOUT + SENSOR_TIMEOUT + 2 * PERIOD
#: the robot's (wall): WATCHDOG_PERIODS periods of at most its command timeout plus its own step
#: each (a plant step is 15-60 ms on the loaded 2-core machine; 0.25 s allowed)
ROBOT_HOLD_BOUND_S = P.WATCHDOG_PERIODS * (0.25 + 0.25)


# ---- the protocol ---------------------------------------------------------------------------------

def _messages():
    return [P.Measurement(7, 123456, P.RobotState.RUNNING, P.HoldReason.NONE, P.FLAG_SIMULATED | P.FLAG_INCLINOMETER_NEW,
                          6, 2, 850, np.array([0.41, 0.42, 0.43, 0.44]), np.array([-40.0, 12.5, 0.0, 3.25]),
                          np.array([0.01, -0.02]), tuple(np.linspace(0, 1, 20))),
            P.Command(9, 99, 7, np.array([1.0, -2.0, 3.5, 1999.0])),
            P.Heartbeat(1, 5, 7), P.Stop(2, 6, 1),
            P.SimSetup(3, 7, 0.5, 0.003, (0.001, 0.0, -0.002), (0.1, -0.05), True, "left", 400),
            P.SimReference(4, 8, 200, np.arange(40.0).reshape(10, 4)),
            P.SimAck(5, 9, 4, P.AckStatus.ERROR, 12, "capability = 2: allowed [0, 1]")]


def test_every_message_survives_encode_and_decode():
    for msg in _messages():
        back = P.decode(P.encode(msg))
        assert type(back) is type(msg)
        for name, value in vars(msg).items():
            got = getattr(back, name)
            if isinstance(value, np.ndarray) or isinstance(value, tuple):
                np.testing.assert_array_equal(np.asarray(got, float), np.asarray(value, float))
            else:
                assert got == value, name


def test_the_layout_is_little_endian_and_the_crc_is_zlibs():
    data = P.encode(P.Command(0x01020304, 5, 6, np.zeros(4)))
    assert data[:2] == b"AR" and data[2] == P.VERSION and data[3] == int(P.MsgType.COMMAND)
    assert data[4:8] == bytes([4, 3, 2, 1])
    assert int.from_bytes(data[-4:], "little") == zlib.crc32(data[:-4])
    assert len(data) == 16 + 40 + 4


def test_every_single_bit_flip_and_every_truncation_is_refused():
    data = P.encode(_messages()[1])
    for i in range(len(data) * 8):
        bad = bytearray(data)
        bad[i // 8] ^= 1 << (i % 8)
        with pytest.raises(P.ProtocolError):
            P.decode(bytes(bad))
    for n in range(len(data)):
        with pytest.raises(P.ProtocolError):
            P.decode(data[:n])


def test_a_valid_crc_over_a_wrong_layout_is_refused():
    def framed(head: bytes, payload: bytes) -> bytes:
        body = head + payload
        return body + zlib.crc32(body).to_bytes(4, "little")
    good = P.encode(_messages()[1])
    body = good[:-4]
    for bad in (framed(b"XR" + body[2:16], body[16:]),                    # magic
                framed(body[:2] + bytes([2]) + body[3:16], body[16:]),   # version
                framed(body[:3] + bytes([99]) + body[4:16], body[16:]),  # type
                framed(body[:16], body[16:] + b"\0"),                    # a longer payload
                framed(body[:16], body[16:-8])):                         # a shorter one
        with pytest.raises(P.ProtocolError):
            P.decode(bad)


@pytest.mark.parametrize("url, bad", [("tcp://127.0.0.1:5", "udp://"), ("udp://127.0.0.1", "port"),
                                      ("udp://127.0.0.1:0", "outside"), ("udp://127.0.0.1:70000", "outside"),
                                      ("udp://:5", "port"), ("udp://a b:5", "host")])
def test_robot_url_is_checked(url, bad):
    with pytest.raises(AnkleRehabError, match=bad):
        P.parse_robot_url(url)
    assert P.parse_robot_url("udp://127.0.0.1:47300") == ("127.0.0.1", 47300)


# ---- plans over the link ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def plan_path(cli_plan):
    return cli_plan("6,3", "0.6")


@pytest.fixture(scope="module")
def emulator():
    emu = Emulator()
    yield emu
    emu.close()


def _run(plan_path, emulator, out, model, faults=None, **link):
    link.setdefault("link_timeout", LINK_TIMEOUT)
    proxy = LinkFaultProxy(emulator.address, faults) if faults is not None else None
    emulator.drain()
    try:
        s = run_execute(plan_path, out, robot_factory=network_robot_factory(proxy.url if proxy else emulator.url, **link),
                        model=model, allow_unsigned=True)
    finally:
        if proxy is not None:
            proxy.close()
    hold = emulator.wait_for("hold", 120.0)        # every run ends in the robot's own hold
    return s, hold, (proxy.stats if proxy is not None else None)


def _stop_times(s: dict) -> dict:
    """Wall time from the robot's last answer to the executor's safe stop (its first event) and the
    end of the ramp: the driver's clock runs on the wall clock once the link is lost."""
    link = s["robot_link"]
    ev = s["safety_events"][0]
    lost = link["link_lost_after_s"]
    t_last = s["_t_last_valid"]
    start = lost + (ev["time"] - t_last - PERIOD)
    return {"link_lost_after_s": lost, "safe_stop_after_s": start,
            "ramp_done_after_s": start + 0.5 + 0.3, "first_event": ev["kind"]}


def _completed(name, s, hold, stats, out):
    check_safety(s, out, hold)
    assert s["completed"] and not s["stopped"] and s["safety_events"] == [], s["safety_events"][:3]
    assert hold["detail"] == "stop_request"           # the orderly end: the host's STOP
    assert hold["max_consecutive_missed"] < P.WATCHDOG_PERIODS
    record_row(name, {"outcome": "completed, 0 safety events", "rms_error_deg": s["rms_error_deg"],
                      "robot_missed_periods": hold["missed_periods"], "robot_counters": hold["counters"],
                      "host": {k: s["robot_link"][k] for k in ("invalid_datagrams", "stale_measurements",
                                                                "resent_commands")},
                      "proxy": stats})


@pytest.mark.parametrize("loss", [0.01, 0.20])
def test_packet_loss_is_survived(plan_path, emulator, tmp_path, model, loss):
    s, hold, stats = _run(plan_path, emulator, tmp_path, model, LinkFaults(loss=loss, seed=1))
    assert stats["up"]["lost"] + stats["down"]["lost"] > 0
    _completed(f"packet loss {loss:.0%}", s, hold, stats, tmp_path)


@pytest.fixture(scope="module")
def short_plan_path(cli_plan):
    """A shorter plan for the delay runs: in lock step every period waits out the round trip."""
    return cli_plan("3,1.5", "0.3")


@pytest.mark.parametrize("delay", [0.010, 0.050])
def test_delay_within_the_bounds_is_survived(short_plan_path, emulator, tmp_path, model, delay):
    """The emulator steps in lock step (it cannot keep real time here): a delay below the robot's
    command timeout and the host's link timeout slows the loop in wall time, it does not stop it."""
    s, hold, stats = _run(short_plan_path, emulator, tmp_path, model, LinkFaults(delay=delay))
    assert hold["round_trip_ms"]["p50"] >= 2 * delay * 1e3       # the delay was there, both ways
    _completed(f"delay {delay * 1e3:.0f} ms each way", s, hold, stats, tmp_path)


def test_reordered_duplicated_and_corrupted_datagrams_are_never_used(plan_path, emulator, tmp_path, model):
    s, hold, stats = _run(plan_path, emulator, tmp_path, model,
                          LinkFaults(reorder=0.1, duplicate=0.1, corrupt=0.05, seed=3))
    for d in ("up", "down"):
        assert stats[d]["reordered"] > 0 and stats[d]["duplicated"] > 0 and stats[d]["corrupted"] > 0
    assert hold["counters"]["crc_or_malformed"] > 0 and s["robot_link"]["invalid_datagrams"] > 0
    assert hold["counters"]["duplicate_commands"] > 0
    _completed("reordering 10 %, duplicates 10 %, corruption 5 %", s, hold, stats, tmp_path)


def _stopped_on_a_lost_link(name, s, hold, stats, out):
    check_safety(s, out, hold)
    assert s["stopped"] and not s["completed"]
    assert s["safety_events"][0]["kind"] in ("timeout", "robot")
    times = _stop_times(s) if s["robot_link"]["link_lost_after_s"] is not None else {}
    if times:
        assert times["link_lost_after_s"] <= LINK_TIMEOUT + 0.05
        assert times["safe_stop_after_s"] <= STOP_BOUND_S + 0.05
    assert hold["detail"] in ("watchdog", "stop_request")
    if hold["detail"] == "watchdog":
        assert hold["since_last_valid_command_s"] <= ROBOT_HOLD_BOUND_S
    record_row(name, {"outcome": f"safe stop ({s['safety_events'][0]['kind']}), robot hold ({hold['detail']})",
                      **times, "robot_hold_after_s": hold["since_last_valid_command_s"],
                      "robot_hold_at_t_s": hold["t_s"], "proxy": stats})
    return times


def _with_last_valid(s, out):
    log = dict(np.load(out / "log.npz"))
    s["_t_last_valid"] = float(np.max(log["t_meas"]))
    return s


def test_delay_beyond_the_bounds_stops_safely_and_the_robot_holds(plan_path, emulator, tmp_path, model):
    s, hold, stats = _run(plan_path, emulator, tmp_path, model, LinkFaults(delay=0.4))
    _with_last_valid(s, tmp_path)
    assert hold["detail"] == "watchdog"           # the robot's own: no valid command for 3 periods
    _stopped_on_a_lost_link("delay 400 ms each way (beyond both timeouts)", s, hold, stats, tmp_path)


def test_a_robot_that_goes_silent_mid_plan(plan_path, emulator, tmp_path, model):
    s, hold, stats = _run(plan_path, emulator, tmp_path, model, LinkFaults(robot_silent_after=150))
    _with_last_valid(s, tmp_path)
    assert s["robot_link"]["link_lost_after_s"] is not None
    assert hold["detail"] == "watchdog"           # the host's ramp answers old samples: stale for the robot
    _stopped_on_a_lost_link("robot silent mid-plan", s, hold, stats, tmp_path)


def test_commands_that_stop_reaching_the_robot(plan_path, emulator, tmp_path, model):
    """The robot's watchdog holds on its own; its measurements say so and the executor stops (event
    kind ``robot``) while the link from the robot is still up (it goes quiet later, when the robot
    rests in its hold)."""
    s, hold, stats = _run(plan_path, emulator, tmp_path, model, LinkFaults(host_silent_after=400))
    check_safety(s, tmp_path, hold)
    assert hold["detail"] == "watchdog" and hold["since_last_valid_command_s"] <= ROBOT_HOLD_BOUND_S
    assert s["stopped"] and s["safety_events"][0]["kind"] == "robot"
    assert "compliant_hold (watchdog)" in s["safety_events"][0]["reason"]
    record_row("commands stop reaching the robot mid-plan", {
        "outcome": "robot hold (watchdog), reported: safe stop (robot)",
        "robot_hold_after_s": hold["since_last_valid_command_s"], "proxy": stats})


def test_a_silent_robot_is_refused_before_any_motion(plan_path, emulator, tmp_path, model):
    proxy = LinkFaultProxy(emulator.address, LinkFaults(robot_silent_after=0))
    t0 = time.monotonic()
    try:
        with pytest.raises(AnkleRehabError, match="no valid measurement within 2 s"):
            run_execute(plan_path, tmp_path / "ex", robot_factory=network_robot_factory(proxy.url, connect_timeout=2.0),
                        model=model, allow_unsigned=True)
    finally:
        proxy.close()
    assert proxy.stats["up"]["in"] > 0 and not (tmp_path / "ex").exists()
    record_row("silent robot (from the start)", {"outcome": "refused before any motion",
                                                  "refused_after_s": time.monotonic() - t0})


def test_the_emulator_killed_mid_plan(plan_path, tmp_path, model):
    emu = Emulator()
    killed = {}

    def killer():
        end = time.monotonic() + 300.0
        live = tmp_path / "execution_log.csv"
        while time.monotonic() < end:
            if live.exists() and live.read_text().count("\n") > 60:
                emu.kill()
                killed["at"] = time.monotonic()
                return
            time.sleep(0.02)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    try:
        s = run_execute(plan_path, tmp_path, robot_factory=network_robot_factory(emu.url, link_timeout=LINK_TIMEOUT),
                        model=model, allow_unsigned=True)
    finally:
        th.join(timeout=10)
        emu.close()
    assert "at" in killed
    _with_last_valid(s, tmp_path)
    check_safety(s, tmp_path)
    assert s["stopped"] and s["safety_events"][0]["kind"] == "timeout"
    times = _stop_times(s)
    assert times["safe_stop_after_s"] <= STOP_BOUND_S + 0.05
    record_row("emulator killed mid-plan", {"outcome": "safe stop (timeout); the robot process is gone", **times})


def test_the_executor_killed_mid_plan_leaves_its_log_and_the_robot_holds(plan_path, emulator, tmp_path):
    out = tmp_path / "ex"
    emulator.drain()
    proc = subprocess.Popen([sys.executable, "-m", "anklerehab", "execute", str(plan_path), "--robot", emulator.url,
                             "--allow-unsigned", "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env={**os.environ, "MPLBACKEND": "Agg"})
    live = out / "execution_log.csv"
    end = time.monotonic() + 600.0
    try:
        while time.monotonic() < end and proc.poll() is None:
            if live.exists() and live.read_text().count("\n") > 100:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the executor ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        killed_at = time.monotonic()
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    hold = emulator.wait_for("hold", 120.0)
    assert hold["detail"] == "watchdog"                       # the robot held on its own
    assert hold["since_last_valid_command_s"] <= ROBOT_HOLD_BOUND_S
    assert hold["max_abs_command_N"] <= SafetyLimits.from_platform(
        __import__("robot_interface.platform", fromlist=["x"]).default_platform().geometry).force_max
    rows = read_live_log(live)
    assert rows and rows["t"].size >= 100                     # what was on disk when it was killed
    # the robot's last applied command answered the sample 3 watchdog periods before its hold
    t_robot_last = hold["t_s"] - P.WATCHDOG_PERIODS * PERIOD
    lost_robot_time = t_robot_last - float(rows["t_meas"][-1])
    assert lost_robot_time <= 1.0                              # at most the last second is missing
    assert np.all(np.isfinite(rows["F_cmd_0"])) and np.all(np.diff(rows["t"]) > 0)
    assert not (out / "summary.json").exists()                # it never finished
    record_row("executor killed mid-plan", {"outcome": "robot hold (watchdog); live log kept",
                                            "robot_hold_after_s": hold["since_last_valid_command_s"],
                                            "log_rows": int(rows["t"].size),
                                            "log_missing_robot_time_s": lost_robot_time,
                                            "hold_seen_after_kill_s": time.monotonic() - killed_at})


def test_the_make_run_plan_over_the_link_tracks_like_the_in_process_robot(emulator, tmp_path, model):
    """The must-show: ``robot serve --sim`` + ``execute --robot`` on the plan `make run` executes
    (neutral -> (20, 10) deg, spline, 4 segments, impedance, passive) gives the tracking figures of
    ``execute --sim`` within 20 % and no safety event."""
    from anklerehab.cli import main
    from anklerehab.commands.run import EXERCISE_TARGET_DEG

    plan = tmp_path / "plan.json"
    main(["plan", "--from", "0,0", "--to", ",".join(f"{v:g}" for v in EXERCISE_TARGET_DEG), "--out", str(plan)])
    sim = run_execute(plan, tmp_path / "sim", "impedance", "passive", model=model, allow_unsigned=True)
    emulator.drain()
    net = run_execute(plan, tmp_path / "net", "impedance", "passive", model=model, allow_unsigned=True,
                      robot_url=emulator.url)
    hold = emulator.wait_for("hold", 120.0)
    check_safety(net, tmp_path / "net", hold)
    assert net["completed"] and net["safety_events"] == [] and sim["safety_events"] == []
    assert net["samples"] == sim["samples"]
    for key in ("rms_error_deg", "rms_error_true_deg"):
        for ax in "xyz":
            assert abs(net[key][ax] - sim[key][ax]) <= 0.2 * sim[key][ax], (key, ax, net[key], sim[key])
    assert abs(net["peak_actuator_force_N"] - sim["peak_actuator_force_N"]) <= 0.2 * sim["peak_actuator_force_N"]
    record_row("none (the make run plan)", {"outcome": "completed, 0 safety events",
                                            "rms_error_deg": net["rms_error_deg"], "sim_rms_error_deg": sim["rms_error_deg"],
                                            "robot_overruns": hold["overruns"], "ticks": hold["ticks"]})
