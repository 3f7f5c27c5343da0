"""A robot controller behind the link protocol (robot_interface.protocol): the emulator that
``anklerehab robot serve --sim`` runs, in its own process with its own clock.

It answers as the robot's embedded controller would: one MEASUREMENT per control period (actuator
lengths, load-cell forces, inclinometer, its state), the host's COMMAND applied over the next
period (zero-order hold), its own watchdog (no valid command for ``WATCHDOG_PERIODS`` periods ->
its compliant hold), a STOP request -> the compliant hold, its own protection (stroke, solver) ->
FAULT. The plant is any object with ``reset() -> measurements``, ``step(forces) -> measurements``
(one control period) and ``stopped`` (the CLI gives the coupled Exudyn foot + platform behind the
0.75 ms inner force loop, with the simulated patient: anklerehab.commands.execute).

Its clock. The plant needs 5-15 ms of CPU per 3 ms period on the project's 2-core machine (measured:
docs/robot_protocol.rst), so it cannot keep real time there. The emulator therefore steps in lock
step with the host: it releases the measurement of period k, waits for the command computed from
that measurement (``meas_seq`` = its seq), steps the plant one period with it and releases the next
measurement no earlier than ``W0 + (k + 1) T`` of its monotonic wall clock (real time when the plant
and the host are fast enough; a late release is an *overrun*, counted in every measurement and
flagged FLAG_PACED). A period "without a valid command" is one whose command did not arrive within
``command_timeout`` of wall time (or was invalid: stale, duplicate, non-finite, over the force
limit); the plant then steps with the last command; ``WATCHDOG_PERIODS`` of them in a row -> the
compliant hold. While it waits, the measurement is sent again every ``retransmit`` (15 ms, or 1.5 x
the last round trip when that is longer, at most a third of the command timeout): a lost
measurement or a lost command costs one retransmit interval, not the watchdog.

The compliant hold: from the last applied force, a cosine blend over ``HOLD_RAMP_S`` to the
robot's own impedance law about the pose where the hold began (the thesis gains K = 10 N m/rad,
B = 2 N m s/rad, gravity compensation, -150 N vertical force: ImpedanceParams defaults), stepped
for ``hold_time`` of plant time, then the plant is frozen (the robot at rest in its hold).
"""
from __future__ import annotations

import math
import select
import socket
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from anklecore.errors import AnkleRehabError, SolverError
from robot_interface import protocol as P

HOLD_RAMP_S = 0.2
HOLD_TIME_S = 0.3
COMMAND_TIMEOUT_S = 0.25
RETRANSMIT_S = 0.015
HOST_TIMEOUT_S = 2.0


@dataclass
class RunStats:
    """What one run did, from the robot's side (reported when it ends)."""

    ticks: int = 0
    overruns: int = 0
    commands_applied: int = 0
    missed_periods: int = 0
    max_consecutive_missed: int = 0
    max_abs_command_N: float = 0.0
    max_command_step_N: float = 0.0
    latency_us: list = field(default_factory=list)
    tick_wall_s: list = field(default_factory=list)

    def as_dict(self) -> dict:
        lat = np.asarray(self.latency_us, float) * 1e-3
        wall = np.asarray(self.tick_wall_s, float) * 1e3
        pct = (lambda a, q: float(np.percentile(a, q)) if a.size else None)   # noqa: E731
        return {"ticks": self.ticks, "overruns": self.overruns, "commands_applied": self.commands_applied,
                "missed_periods": self.missed_periods, "max_consecutive_missed": self.max_consecutive_missed,
                "max_abs_command_N": self.max_abs_command_N, "max_command_step_N": self.max_command_step_N,
                "round_trip_ms": {"p50": pct(lat, 50), "p99": pct(lat, 99), "max": pct(lat, 100)},
                "period_wall_ms": {"p50": pct(wall, 50), "p99": pct(wall, 99), "max": pct(wall, 100)}}


class RobotEmulator:
    """The robot side of the link on a bound UDP socket (module docstring).

    ``plant_factory(setup: protocol.SimSetup, reference: (t, q, qdot) | None)`` -> plant;
    ``hold_law_factory(period)`` -> an ImpedanceController-like object with ``reset(theta)`` and
    ``step(lengths, theta_d, max_fk_residual=...) -> .force`` (the compliant hold), and
    ``forward_kinematics(lengths) -> theta``; ``report(dict)`` receives events (setup, run, hold)."""

    def __init__(self, sock: socket.socket, plant_factory: Callable, hold_law_factory: Callable,
                 forward_kinematics: Callable, force_max: float, default_setup: P.SimSetup,
                 report: Callable[[dict], None] = lambda e: None, command_timeout: float = COMMAND_TIMEOUT_S,
                 retransmit: float = RETRANSMIT_S, hold_time: float = HOLD_TIME_S, clock=time.monotonic):
        self.sock = sock
        self.sock.setblocking(False)
        self.plant_factory, self.hold_law_factory, self.fk = plant_factory, hold_law_factory, forward_kinematics
        self.force_max = float(force_max)
        self.report = report
        self.command_timeout, self.retransmit, self.hold_time = float(command_timeout), float(retransmit), float(hold_time)
        self.clock = clock
        self.counters = {"crc_or_malformed": 0, "stale_commands": 0, "duplicate_commands": 0, "rejected_commands": 0,
                         "ignored_commands": 0, "foreign_packets": 0}
        self.host = None
        self._host_seen = -math.inf
        self._seq = 0
        self._ack_seq = 0
        self._setup_done: P.SimSetup | None = None
        self._pending: P.SimSetup | None = None
        self._ref = None
        self._ref_have = None
        self.plant = None
        self.stats = RunStats()
        self._install(default_setup, None)

    # ---- sending ---------------------------------------------------------------------------------
    def _send(self, data: bytes) -> None:
        if self.host is None:
            return
        try:
            self.sock.sendto(data, self.host)
        except OSError:
            pass            # the host is gone: its watchdog and ours handle it

    def _release(self) -> None:
        self._send(self._meas_bytes)
        self._released_at = self.clock()
        self._last_sent = self._released_at

    def _measurement(self, out) -> None:
        m = dict(out)
        self._seq += 1
        inc = m.get("inclinometer")
        flags = P.FLAG_SIMULATED | (P.FLAG_PACED if self._late else 0)
        if inc is not None:
            flags |= P.FLAG_INCLINOMETER_NEW
        truth = []
        for name, n in P.SIM_TRUTH:
            v = np.asarray(m.get(name, np.full(n, np.nan)), float).ravel()
            truth.extend(v if v.size == n else np.full(n, np.nan))
        truth.extend(np.asarray(m.get(P.SIM_TRUTH_REST, ()), float).ravel())
        lat = -1 if self._latency_us is None else int(self._latency_us)
        self.meas = P.Measurement(self._seq, P.stamp_us(self.k * self.period), self.state, self.hold_reason, flags,
                                  self._applied_seq, self.stats.overruns, lat,
                                  np.asarray(m["lengths"], float), np.asarray(m["load_cell_forces"], float),
                                  np.full(2, np.nan) if inc is None else np.asarray(inc, float), tuple(truth))
        self._meas_bytes = P.encode(self.meas)

    # ---- set-up ------------------------------------------------------------------------------------
    def _install(self, setup: P.SimSetup, reference) -> None:
        t0 = time.perf_counter()
        plant = self.plant_factory(setup, reference)
        first = plant.reset()
        self.plant, self.period = plant, float(setup.control_period)
        self.state, self.hold_reason = P.RobotState.READY, P.HoldReason.NONE
        self.k, self._late, self._latency_us = 0, False, None
        self._applied_seq, self._last_cmd_seq, self._cmd = 0, 0, np.asarray(first["load_cell_forces"], float).copy()
        self._missed, self._hold = 0, None
        self._frozen = False
        self._last_valid_wall = None
        self._W0 = None
        self.stats = RunStats()
        self._measurement(first)
        self._released_at = self._last_sent = self.clock()
        self.report({"event": "ready", "capability": setup.capability, "control_period_s": self.period,
                     "q0_rad": list(setup.q0), "ankle_offset_m": list(setup.ankle_offset_m), "side": setup.side,
                     "reference_samples": setup.n_reference, "build_s": time.perf_counter() - t0})

    def _ack(self, acked: int, status: P.AckStatus, received: int = 0, text: str = "") -> None:
        self._ack_seq += 1
        self._send(P.encode(P.SimAck(self._ack_seq, P.stamp_us(self.clock()), acked, status, received, text)))

    def _on_setup(self, msg: P.SimSetup) -> None:
        if self._setup_done is not None and msg.seq == self._setup_done.seq and msg.stamp_us == self._setup_done.stamp_us:
            self._ack(msg.seq, P.AckStatus.READY, msg.n_reference)       # a repeat of the one in use
            return
        problem = _setup_problem(msg)
        if problem:
            self._ack(msg.seq, P.AckStatus.ERROR, 0, problem)
            return
        if self.state == P.RobotState.RUNNING:
            self._enter_hold(P.HoldReason.STOP_REQUEST)      # a new set-up ends a run in its hold
        self._pending = msg
        self._ref = np.full((msg.n_reference, 4), np.nan)
        self._ref_have = np.zeros(msg.n_reference, bool)
        self._ack(msg.seq, P.AckStatus.RECEIVED, 0)
        if msg.n_reference == 0:
            self._finish_setup(msg.seq)

    def _on_reference(self, msg: P.SimReference) -> None:
        s = self._pending
        if s is None:
            if self._setup_done is not None:
                self._ack(msg.seq, P.AckStatus.READY, self._setup_done.n_reference)
            return
        n = msg.rows.shape[0]
        if msg.offset + n > s.n_reference or not np.all(np.isfinite(msg.rows)):
            self._ack(msg.seq, P.AckStatus.ERROR, int(self._ref_have.sum()),
                      f"reference chunk at {msg.offset} (+{n}) outside 0..{s.n_reference} or not finite")
            return
        self._ref[msg.offset:msg.offset + n] = msg.rows
        self._ref_have[msg.offset:msg.offset + n] = True
        have = int(self._ref_have.sum())
        if have < s.n_reference:
            self._ack(msg.seq, P.AckStatus.RECEIVED, have)
        else:
            self._finish_setup(msg.seq)

    def _finish_setup(self, acked: int) -> None:
        s, self._pending = self._pending, None
        self._ack(acked, P.AckStatus.BUSY, s.n_reference, "building the simulation")
        ref = None
        if s.n_reference:
            t = np.arange(s.n_reference) * s.control_period
            ref = (t, self._ref[:, :2].copy(), self._ref[:, 2:].copy())
        try:
            self._install(s, ref)
        except AnkleRehabError as exc:
            self._ack(acked, P.AckStatus.ERROR, 0, str(exc))
            return
        self._setup_done = s
        self._ack(acked, P.AckStatus.READY, s.n_reference)
        self._release()

    # ---- receiving -------------------------------------------------------------------------------
    def _on_packet(self, data: bytes, addr) -> None:
        try:
            msg = P.decode(data)
        except P.ProtocolError:
            self.counters["crc_or_malformed"] += 1
            return
        if isinstance(msg, (P.Measurement, P.SimAck)):
            self.counters["foreign_packets"] += 1
            return
        now = self.clock()
        if addr != self.host:
            if self.host is not None and now - self._host_seen < HOST_TIMEOUT_S:
                self.counters["foreign_packets"] += 1      # one host at a time
                return
            self.host = addr
            self._last_cmd_seq = 0
        self._host_seen = now
        if isinstance(msg, P.Heartbeat):
            self._send(self._meas_bytes)
        elif isinstance(msg, P.Command):
            self._on_command(msg, now)
        elif isinstance(msg, P.Stop):
            if self.state in (P.RobotState.READY, P.RobotState.RUNNING):
                self._enter_hold(P.HoldReason.STOP_REQUEST)
            self._send(self._meas_bytes)
        elif isinstance(msg, P.SimSetup):
            self._on_setup(msg)
        elif isinstance(msg, P.SimReference):
            self._on_reference(msg)

    def _on_command(self, msg: P.Command, now: float) -> None:
        if self.state not in (P.RobotState.READY, P.RobotState.RUNNING) or self._pending is not None:
            self.counters["ignored_commands"] += 1
            return
        if msg.seq <= self._last_cmd_seq:
            self.counters["duplicate_commands"] += 1
            return
        if msg.meas_seq != self.meas.seq:
            self.counters["stale_commands"] += 1      # computed from another measurement than the newest
            return
        F = np.asarray(msg.forces, float)
        if not P.finite_forces(F) or np.max(np.abs(F)) > self.force_max:
            self.counters["rejected_commands"] += 1
            return
        self._last_cmd_seq = msg.seq
        self._last_valid_wall = now
        if self.state == P.RobotState.READY:
            self.state = P.RobotState.RUNNING
            self._W0 = now
        self._latency_us = (now - self._released_at) * 1e6
        self.stats.latency_us.append(self._latency_us)
        st = self.stats
        st.max_abs_command_N = max(st.max_abs_command_N, float(np.max(np.abs(F))))
        if st.commands_applied:
            st.max_command_step_N = max(st.max_command_step_N, float(np.max(np.abs(F - self._cmd))))
        st.commands_applied += 1
        self._applied_seq = msg.seq
        self._missed = 0
        self._advance(F)

    # ---- stepping ----------------------------------------------------------------------------------
    def _advance(self, F) -> None:
        self._cmd = np.asarray(F, float).copy()
        t_start = self.clock()
        out = self.plant.step(self._cmd.copy())
        self.k += 1
        self.stats.ticks += 1
        if getattr(self.plant, "stopped", False) or (isinstance(out, dict) and out.get("stopped")):
            if self.state != P.RobotState.FAULT:
                self.state, self.hold_reason = P.RobotState.FAULT, P.HoldReason.PLANT_FAULT
                self._frozen = True
                self._report_run("fault", getattr(self.plant, "plant_events", []))
        # pace: no earlier than real time; later is an overrun (the schedule restarts from there)
        target = (self._W0 if self._W0 is not None else t_start) + self.k * self.period
        now = self.clock()
        if now < target:
            time.sleep(target - now)
            self._late = False
        else:
            self._late = now - target > 0.5 * self.period
            if self._late:
                self.stats.overruns += 1
                self._W0 = now - self.k * self.period
        self.stats.tick_wall_s.append(self.clock() - t_start)
        self._measurement(out)
        self._release()

    def _enter_hold(self, reason: P.HoldReason) -> None:
        self.state, self.hold_reason = P.RobotState.COMPLIANT_HOLD, reason
        law = self.hold_law_factory(self.period)
        L = np.asarray(self.meas.lengths, float)
        law.reset(self.fk(L))
        self._hold = {"law": law, "F0": self._cmd.copy(), "k0": self.k, "theta": law.theta.copy()}
        self._report_run("hold", reason.name.lower())
        self._measurement_refresh()

    def _measurement_refresh(self) -> None:
        # the state changed: the measurement in hand says so (same sample, same seq)
        m = self.meas
        self.meas = P.Measurement(m.seq, m.stamp_us, self.state, self.hold_reason, m.flags, m.cmd_seq, m.overruns,
                                  m.cmd_latency_us, m.lengths, m.forces, m.inclinometer, m.extras)
        self._meas_bytes = P.encode(self.meas)

    def _hold_step(self) -> None:
        h = self._hold
        t_hold = (self.k - h["k0"]) * self.period
        if t_hold >= self.hold_time:
            self._frozen = True
            self._report_run("held", self.hold_reason.name.lower())
            return
        s = 0.5 - 0.5 * math.cos(math.pi * min(t_hold / HOLD_RAMP_S, 1.0))
        try:
            F_law = np.asarray(h["law"].step(np.asarray(self.meas.lengths, float), h["theta"],
                                             max_fk_residual=5e-3).force, float)
        except (SolverError, AnkleRehabError):
            F_law = self._cmd
        F = np.clip((1.0 - s) * h["F0"] + s * F_law, -self.force_max, self.force_max)
        if self._W0 is None:
            self._W0 = self.clock() - self.k * self.period
        self._advance(F)

    def _report_run(self, event: str, detail) -> None:
        since = None if self._last_valid_wall is None else self.clock() - self._last_valid_wall
        self.report({"event": event, "detail": detail, "t_s": self.k * self.period, "state": self.state.name.lower(),
                     "since_last_valid_command_s": since,
                     "counters": dict(self.counters), **self.stats.as_dict()})

    def _retransmit_interval(self) -> float:
        """``retransmit``, or 1.5 x the last round trip when that is longer (a slow link is not
        flooded), at most a third of the command timeout (a lost datagram is repaired in time)."""
        rt = 0.0 if self._latency_us is None else 1.5e-6 * self._latency_us
        return min(max(self.retransmit, rt), self.command_timeout / 3.0)

    # ---- the loop --------------------------------------------------------------------------------------
    def serve(self, until: Callable[[], bool] = lambda: False, poll: float = 0.1) -> None:
        """Serve until ``until()`` is true (checked at least every ``poll`` s)."""
        while not until():
            now = self.clock()
            running = self.state == P.RobotState.RUNNING
            waits = [poll]
            if self.host is not None and now - self._host_seen < HOST_TIMEOUT_S and not self._frozen:
                waits.append(self._last_sent + self._retransmit_interval() - now)
            if running:
                waits.append(self._released_at + self.command_timeout - now)
            holding = self.state == P.RobotState.COMPLIANT_HOLD and not self._frozen
            timeout = 0.0 if holding else max(0.0, min(waits))
            ready, _, _ = select.select([self.sock], [], [], timeout)
            if ready:
                for _ in range(64):          # drain what is there
                    try:
                        data, addr = self.sock.recvfrom(P.MAX_DATAGRAM + 1)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break                 # e.g. ICMP port unreachable from a vanished host
                    self._on_packet(data, addr)
            now = self.clock()
            if self.state == P.RobotState.RUNNING and now - self._released_at >= self.command_timeout:
                self._missed += 1
                self.stats.missed_periods += 1
                self.stats.max_consecutive_missed = max(self.stats.max_consecutive_missed, self._missed)
                if self._missed >= P.WATCHDOG_PERIODS:
                    self._enter_hold(P.HoldReason.WATCHDOG)
                else:
                    self._advance(self._cmd)      # zero-order hold of the last command
                continue
            if self.state == P.RobotState.COMPLIANT_HOLD and not self._frozen:
                self._hold_step()
                continue
            if (self.host is not None and now - self._host_seen < HOST_TIMEOUT_S and not self._frozen
                    and now - self._last_sent >= self._retransmit_interval()):
                self._send(self._meas_bytes)
                self._last_sent = now


def _setup_problem(s: P.SimSetup) -> str:
    if not (math.isfinite(s.capability) and 0.0 <= s.capability <= 1.0):
        return f"capability = {s.capability}: allowed [0, 1]"
    if not (math.isfinite(s.control_period) and 1e-4 <= s.control_period <= 0.1):
        return f"control period = {s.control_period} s: allowed [1e-4, 0.1] s"
    if not all(math.isfinite(v) and abs(v) <= 0.05 for v in s.ankle_offset_m):
        return f"ankle offset = {list(s.ankle_offset_m)} m: each within +-0.05 m"
    if not all(math.isfinite(v) and abs(v) <= 1.5 for v in s.q0):
        return f"q0 = {list(s.q0)} rad: each within +-1.5 rad"
    if s.n_reference > 200_000:
        return f"reference of {s.n_reference} samples: at most 200000"
    return ""


def bind_udp(host: str = "127.0.0.1", port: int = 0) -> socket.socket:
    """A UDP socket bound to (host, port); port 0 picks a free one."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, int(port)))
    except OSError as exc:
        sock.close()
        raise AnkleRehabError(f"robot serve: cannot bind udp://{host}:{port} ({exc.strerror or exc})") from None
    return sock
