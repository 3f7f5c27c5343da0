"""The robot over the network: a :class:`~robot_interface.driver.Driver` that speaks the link
protocol (robot_interface.protocol, docs/robot_protocol.rst) to a robot controller or the emulator.

Its clock is the robot's: ``now()`` is the stamp of the newest valid measurement, and
``wait_until(t)`` blocks until the measurement of time ``t`` arrives, so the executor paces on the
robot's measurements (a robot that cannot keep real time, like the emulator on a small machine,
simply runs slower). Every wait is bounded: no new valid measurement for ``link_timeout`` of wall
time and the link is *lost* for the rest of the run; from then on the clock runs on the wall clock
from the last sample, so the executor's sensor watchdog (SafetyLimits.sensor_timeout) sees the
samples age and starts its safe stop, whose commands still go out (a robot that only lost its
sending side takes them; one that is gone holds on its own). The link timeout counts from the later
of the newest measurement's arrival and our newest command (the host's own compute time is not the
robot's silence), so the executor starts its safe stop within ``link_timeout + sensor_timeout + 2 T``
of wall time after the robot last answered.

What is never used: a datagram that fails decoding (CRC32, length, magic, version), a measurement
whose seq or stamp is not newer than the newest (reordered, duplicated, stale). A repeat of the
measurement the last command answered means the robot did not get it: the command is sent again.
A measurement that reports the robot in its compliant hold or fault after the run started is a
robot fault (:meth:`fault`), which the executor turns into a safe stop.

Commands go out ``copies`` times each (same seq; the robot uses the first and drops the rest), so
a lossy link rarely starves the robot's 3-period watchdog.
"""
from __future__ import annotations

import errno
import logging
import socket
import time

import numpy as np

from anklecore.errors import AnkleRehabError
from robot_interface import protocol as P
from robot_interface.driver import Driver, Measurements

log = logging.getLogger(__name__)

LINK_TIMEOUT_S = 0.5
CONNECT_TIMEOUT_S = 5.0
SETUP_TIMEOUT_S = 600.0       # the emulator may compile its plant on a fresh machine
COMMAND_COPIES = 3


class NetworkRobot(Driver):
    """``NetworkRobot(host, port, control_period, sim_setup=...)``; ``sim_setup``: for the emulator,
    a dict with ``capability``, ``ankle_offset_m``, ``q0``, ``inclinometer``, ``side`` and
    ``reference`` (t, q, qdot) or None (a real robot ignores it: it has no such message)."""

    def __init__(self, host: str, port: int, control_period: float, sim_setup: dict | None = None,
                 link_timeout: float = LINK_TIMEOUT_S, connect_timeout: float = CONNECT_TIMEOUT_S,
                 setup_timeout: float = SETUP_TIMEOUT_S, copies: int = COMMAND_COPIES, clock=time.monotonic):
        self.url = f"udp://{host}:{port}"
        self.period = float(control_period)
        self.link_timeout, self.copies, self.clock = float(link_timeout), int(copies), clock
        self.connect_timeout = float(connect_timeout)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.connect((host, int(port)))      # connected: datagrams from other addresses are not received
        except OSError as exc:
            self.sock.close()
            raise AnkleRehabError(f"robot {self.url}: cannot reach it ({exc.strerror or exc})") from None
        self._seq = {"cmd": 0, "hb": 0, "stop": 0, "setup": 0}
        self.stats = {"measurements": 0, "invalid_datagrams": 0, "stale_measurements": 0, "resent_commands": 0,
                      "commands": 0, "link_lost_at_wall": None, "link_lost_after_s": None}
        self.timing = {"arrival": [], "sent": [], "robot_latency_us": []}
        self._newest: P.Measurement | None = None
        self._arrival = None
        self._last_sent = -float("inf")
        self._seq_floor = 0
        self._answered = None           # (meas seq, command bytes) of the last command sent
        self._lost = None               # (t of the last sample, wall when declared lost)
        self._started = False
        self._fault = None
        self.held = False
        self._closed = False
        self.simulated = False
        try:
            self._connect(connect_timeout)
            if sim_setup is not None and self.simulated:
                self._setup(sim_setup, setup_timeout)
            elif sim_setup is not None:
                log.warning("robot %s is not the emulator: the simulated patient's options (capability, ankle "
                            "offset) are not used; the run starts from where the robot is", self.url)
            if self._newest.state != P.RobotState.READY:
                raise AnkleRehabError(f"robot {self.url}: is {self._newest.state.name.lower()} "
                                      f"({self._newest.hold_reason.name.lower()}), not ready; nothing was sent")
        except BaseException:
            self.sock.close()
            raise
        self._meas = self._to_measurements(self._newest)

    # ---- the link ------------------------------------------------------------------------------------
    def _next(self, kind: str) -> int:
        self._seq[kind] += 1
        return self._seq[kind]

    def _stamp(self) -> int:
        return P.stamp_us(self.clock())

    def _send(self, data: bytes, copies: int = 1) -> None:
        for _ in range(copies):
            try:
                self.sock.send(data)
            except OSError:
                pass       # refused (ICMP) or buffer full: the watchdogs handle a dead link

    def _recv(self, timeout: float):
        """One decoded message or None within ``timeout`` (s); invalid datagrams are counted, never returned."""
        self.sock.settimeout(max(timeout, 1e-4))
        try:
            data = self.sock.recv(P.MAX_DATAGRAM + 1)
        except socket.timeout:
            return None
        except OSError as exc:
            if exc.errno == errno.ECONNREFUSED:       # nothing listens there (yet)
                time.sleep(min(timeout, 0.01))
                return None
            raise
        try:
            return P.decode(data)
        except P.ProtocolError:
            self.stats["invalid_datagrams"] += 1
            return None

    def _take(self, msg) -> bool:
        """Process a message; True if it was a new valid measurement."""
        if not isinstance(msg, P.Measurement):
            return False
        new = self._newest
        if msg.seq <= self._seq_floor and new is None:
            self.stats["stale_measurements"] += 1
            return False
        if new is not None and (msg.seq <= new.seq or msg.stamp_us < new.stamp_us):
            if self._answered is not None and msg.seq == self._answered[0] and msg.seq == new.seq:
                self._send(self._answered[1], self.copies)     # the robot did not get our answer
                self.stats["resent_commands"] += 1
            else:
                self.stats["stale_measurements"] += 1
            return False
        self._newest, self._arrival = msg, self.clock()
        self.stats["measurements"] += 1
        self.simulated = bool(msg.flags & P.FLAG_SIMULATED)
        if self._started and msg.state != P.RobotState.RUNNING and self._fault is None and not self.held:
            self._fault = (f"robot {self.url} reports {msg.state.name.lower()} ({msg.hold_reason.name.lower()}) "
                           f"at t = {msg.t:.3f} s")
        if msg.cmd_latency_us >= 0:
            self.timing["robot_latency_us"].append(msg.cmd_latency_us)
        return True

    def _connect(self, timeout: float) -> None:
        end = self.clock() + timeout
        while self.clock() < end:
            self._send(P.encode(P.Heartbeat(self._next("hb"), self._stamp(), 0)))
            stop = min(end, self.clock() + 0.1)
            while self.clock() < stop:
                if self._take(self._recv(stop - self.clock())):
                    return
        raise AnkleRehabError(f"robot {self.url}: no valid measurement within {timeout:g} s (is a robot controller "
                              f"or `anklerehab robot serve --sim` listening there?); nothing was sent")

    def _request(self, data: bytes, seq: int, until_ready: bool, timeout: float) -> P.SimAck:
        """Send a set-up message until the emulator acknowledges it (READY if ``until_ready``)."""
        end = self.clock() + timeout
        while self.clock() < end:
            self._send(data)
            stop = min(end, self.clock() + 0.2)
            while self.clock() < stop:
                msg = self._recv(stop - self.clock())
                if isinstance(msg, P.SimAck) and msg.acked_seq == seq:
                    if msg.status == P.AckStatus.ERROR:
                        raise AnkleRehabError(f"robot {self.url} refused the simulation set-up: {msg.text}")
                    if msg.status == P.AckStatus.READY or (not until_ready and msg.status == P.AckStatus.RECEIVED):
                        return msg
                    if msg.status == P.AckStatus.BUSY:
                        stop = min(end, self.clock() + 1.0)     # building: ask again less often
                elif isinstance(msg, P.Measurement):
                    self._take(msg)
        raise AnkleRehabError(f"robot {self.url}: the simulation set-up was not acknowledged within {timeout:g} s")

    def _setup(self, s: dict, timeout: float) -> None:
        ref = s.get("reference")
        rows = np.zeros((0, 4)) if ref is None else np.column_stack([np.asarray(ref[1], float), np.asarray(ref[2], float)])
        setup = P.SimSetup(self._next("setup"), self._stamp(), float(s.get("capability", 0.0)), self.period,
                           tuple(s.get("ankle_offset_m") or (0.0, 0.0, 0.0)), tuple(s["q0"]),
                           bool(s.get("inclinometer", True)), s.get("side", "right"), rows.shape[0])
        end = self.clock() + timeout
        # the set-up starts a new run on the robot's clock (stamps from 0 again): only measurements
        # with a higher seq than any before it count
        before = self._newest.seq if self._newest is not None else 0
        self._seq_floor, self._newest = before, None
        self._request(P.encode(setup), setup.seq, rows.shape[0] == 0, max(1.0, end - self.clock()))
        for i in range(0, rows.shape[0], P.REF_CHUNK):
            seq = self._next("setup")
            last = i + P.REF_CHUNK >= rows.shape[0]
            chunk = P.SimReference(seq, self._stamp(), i, rows[i:i + P.REF_CHUNK])
            self._request(P.encode(chunk), seq, last, max(1.0, end - self.clock()))
        # the set-up's first measurement (a new seq, READY): the emulator sends it right after READY
        end = self.clock() + self.connect_timeout
        while self.clock() < end and (self._newest is None or self._newest.seq <= before
                                      or self._newest.state != P.RobotState.READY):
            self._send(P.encode(P.Heartbeat(self._next("hb"), self._stamp(), before)))
            stop = min(end, self.clock() + 0.1)
            while self.clock() < stop and not self._take(self._recv(stop - self.clock())):
                pass
        if self._newest is None or self._newest.seq <= before:
            raise AnkleRehabError(f"robot {self.url}: no measurement after the simulation set-up within "
                                  f"{self.connect_timeout:g} s")

    # ---- Driver ---------------------------------------------------------------------------------------
    def _to_measurements(self, m: P.Measurement) -> Measurements:
        inc = m.inclinometer if m.flags & P.FLAG_INCLINOMETER_NEW else None
        return Measurements(m.t, m.lengths, m.forces, inc, m.truth())

    def read_sensors(self) -> Measurements:
        return self._meas

    def now(self) -> float:
        if self._lost is not None:
            return self._lost[0] + self.period + (self.clock() - self._lost[1])
        return self._newest.t

    def wait_until(self, t: float) -> None:
        if self._lost is not None:
            while True:
                dt = t - self.now()
                if dt <= 0:
                    return
                msg = self._recv(min(dt, 0.01))      # drain; a lost link is not resumed
                if isinstance(msg, P.Measurement):
                    self.stats["stale_measurements"] += 1
        while self._newest.t < t - 0.5 * self.period:
            # the robot has link_timeout to answer our newest message (our own compute time is not its delay)
            left = self.link_timeout - (self.clock() - max(self._arrival, self._last_sent))
            if left <= 0:
                self._lost = (self._newest.t, self.clock())
                self.stats["link_lost_at_wall"] = self.clock()
                self.stats["link_lost_after_s"] = self.clock() - max(self._arrival, self._last_sent)
                return
            if self._take(self._recv(left)):
                self._meas = self._to_measurements(self._newest)
                self.timing["arrival"].append(self._arrival)

    def write_actuator_forces(self, forces) -> None:
        F = np.asarray(forces, float).ravel()
        if F.shape != (self.n_actuators,) or not np.all(np.isfinite(F)):
            raise AnkleRehabError(f"write_actuator_forces: expected {self.n_actuators} finite forces (N), got {F.tolist()}")
        if self.held or self._closed:
            return
        cmd = P.Command(self._next("cmd"), self._stamp(), self._newest.seq, F)
        data = P.encode(cmd)
        self._send(data, self.copies)
        self._last_sent = self.clock()
        self._answered = (self._newest.seq, data)
        self._started = True
        self.stats["commands"] += 1
        self.timing["sent"].append(self.clock())

    def fault(self) -> str | None:
        return self._fault

    def _stop(self, reason: int) -> None:
        self._send(P.encode(P.Stop(self._next("stop"), self._stamp(), reason)), self.copies)

    def safe_hold(self) -> None:
        if not self.held and not self._closed:
            self._stop(1)
        self.held = True

    def close(self) -> None:
        """End the session: a STOP (the robot goes to its compliant hold), then the socket is closed."""
        if self._closed:
            return
        if self._started and not self.held:
            self._stop(0)
            self.held = True
        self._closed = True
        self.sock.close()

    def link_report(self) -> dict:
        """What the link did (counts, the robot's stats from its last measurement)."""
        m = self._newest
        out = dict(self.stats)
        out.pop("link_lost_at_wall", None)
        out.update({"url": self.url, "simulated": self.simulated, "robot_overruns": None if m is None else m.overruns,
                    "robot_state": None if m is None else m.state.name.lower()})
        return out
