"""The robot link protocol (version 1): UDP datagrams between the plan executor (the host) and a
robot controller, or the emulator behind it (``robot_interface.emulator``). docs/robot_protocol.rst
is the specification; this module is its one implementation (encode and decode of every message).

Every datagram: a 16-byte header, a payload whose layout is fixed by the message type, and a CRC32
trailer, all **little-endian** (``struct`` format ``<``), no padding::

    header  magic "AR" (2 bytes), version u8 (=1), type u8, seq u32, stamp_us i64
    payload (per type)
    trailer crc32 u32 = zlib.crc32(header + payload)   (IEEE 802.3 polynomial)

``seq`` counts the sender's datagrams of that type from 1 (copies of one message share it);
``stamp_us`` is the sender's clock in microseconds (robot: the time of the sample, its own clock;
host: its monotonic clock). SI units: lengths in m, forces in N (compression positive), angles in
rad, times in s (or us where named). A datagram that is too short or too long for its type, has
another magic or version, an unknown type or a wrong CRC is refused by :func:`decode` with
:class:`ProtocolError` and never used.
"""
from __future__ import annotations

import enum
import math
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from anklecore.errors import AnkleRehabError

MAGIC = b"AR"
VERSION = 1
HEADER = struct.Struct("<2sBBIq")
TRAILER = struct.Struct("<I")
#: the largest datagram this protocol sends (a reference chunk); fits one UDP datagram on loopback
MAX_DATAGRAM = 8192


class MsgType(enum.IntEnum):
    MEASUREMENT = 1      # robot -> host, one per control period
    COMMAND = 2          # host -> robot, one per control period (sent in COMMAND_COPIES copies)
    HEARTBEAT = 3        # host -> robot: "I am here"; the robot answers with its newest measurement
    STOP = 4             # host -> robot: go to the compliant hold now
    SIM_SETUP = 16       # host -> emulator only: the simulated patient and start pose
    SIM_REFERENCE = 17   # host -> emulator only: a chunk of the simulated patient's target q_d(t)
    SIM_ACK = 18         # emulator -> host: a setup message received / the emulator's readiness


class RobotState(enum.IntEnum):
    READY = 1            # at rest, waiting for the first command
    RUNNING = 2          # applying the host's commands
    COMPLIANT_HOLD = 3   # its own compliant hold (watchdog, stop request); commands are ignored
    FAULT = 4            # stopped by its own protection (stroke, solver); commands are ignored


class HoldReason(enum.IntEnum):
    NONE = 0
    WATCHDOG = 1         # no valid command for WATCHDOG_PERIODS periods
    STOP_REQUEST = 2     # the host asked (a STOP message)
    PLANT_FAULT = 3      # the robot's own protection stopped it


class AckStatus(enum.IntEnum):
    RECEIVED = 0         # the setup message was received (more may follow)
    READY = 1            # set up, at rest at the start pose
    BUSY = 2             # building the simulation, ask again
    ERROR = 3            # refused; the text says why


#: measurement flags (bit field)
FLAG_INCLINOMETER_NEW = 1    # the inclinometer angles are a new sample (else NaN)
FLAG_SIMULATED = 2           # the robot is the emulator (it takes SIM_SETUP; simulation truth attached)
FLAG_PACED = 4               # the robot cannot keep real time and steps when the host answers

#: the robot's watchdog: no valid command for this many of its periods -> compliant hold
WATCHDOG_PERIODS = 3

_MEAS = struct.Struct("<BBHIIi4d4d2dH")
_CMD = struct.Struct("<II4d")
_HEARTBEAT = struct.Struct("<I")
_STOP = struct.Struct("<BBH")
_SETUP = struct.Struct("<dd3d2dBBHI")
_REF = struct.Struct("<IHH")
_ACK = struct.Struct("<IBBHI")
_REF_ROW = 4                        # q_a, q_s, qdot_a, qdot_s per reference sample
REF_CHUNK = 200                     # samples per SIM_REFERENCE datagram (6.4 kB)
ACK_TEXT_MAX = 200

#: the simulation truth a measurement of the emulator carries (never used for control), in order:
#: name in Measurements.extras and size; the ligament tensions take the rest
SIM_TRUTH = (("ee_euler_xyz", 3), ("foot_q", 2), ("interaction_wrench", 6), ("voluntary_moment", 2),
             ("strap_joint_moment", 2), ("foot_qdot", 2))
SIM_TRUTH_REST = "ligament_tension_true"


class ProtocolError(AnkleRehabError):
    """A datagram that is not a valid message of this protocol (never used)."""


@dataclass(frozen=True)
class Measurement:
    seq: int
    stamp_us: int
    state: RobotState
    hold_reason: HoldReason
    flags: int
    cmd_seq: int                 # the command applied over the period that ended at this sample (0: none)
    overruns: int                # periods the robot released late (it could not keep real time)
    cmd_latency_us: int          # robot wall time from releasing the measurement the applied command answered to its arrival (-1: none)
    lengths: np.ndarray          # m
    forces: np.ndarray           # N, compression positive
    inclinometer: np.ndarray     # rad (pitch, roll ZXY); NaN unless FLAG_INCLINOMETER_NEW
    extras: tuple = ()           # simulation truth, SIM_TRUTH order

    @property
    def t(self) -> float:
        return self.stamp_us * 1e-6

    def truth(self) -> dict:
        """The simulation truth as Measurements.extras (empty for a real robot)."""
        out, i = {}, 0
        x = np.asarray(self.extras, float)
        if not x.size:
            return out
        for name, n in SIM_TRUTH:
            out[name] = x[i:i + n]
            i += n
        out[SIM_TRUTH_REST] = x[i:]
        return out


@dataclass(frozen=True)
class Command:
    seq: int
    stamp_us: int
    meas_seq: int                # the measurement this command was computed from
    forces: np.ndarray           # N


@dataclass(frozen=True)
class Heartbeat:
    seq: int
    stamp_us: int
    meas_seq: int                # the newest measurement the host holds


@dataclass(frozen=True)
class Stop:
    seq: int
    stamp_us: int
    reason: int = 0


@dataclass(frozen=True)
class SimSetup:
    seq: int
    stamp_us: int
    capability: float            # the simulated patient's, 0 (relaxed) .. 1
    control_period: float        # s
    ankle_offset_m: tuple        # true ankle centre minus the robot's nominal one (m)
    q0: tuple                    # start joint angles (rad)
    inclinometer: bool
    side: str                    # "right" | "left"
    n_reference: int             # samples of q_d(t) that follow in SIM_REFERENCE (t = i * control_period)


@dataclass(frozen=True)
class SimReference:
    seq: int
    stamp_us: int
    offset: int
    rows: np.ndarray             # (count, 4): q_a, q_s, qdot_a, qdot_s (rad, rad/s)


@dataclass(frozen=True)
class SimAck:
    seq: int
    stamp_us: int
    acked_seq: int
    status: AckStatus
    received: int = 0
    text: str = ""


def _frame(kind: MsgType, seq: int, stamp_us: int, payload: bytes) -> bytes:
    head = HEADER.pack(MAGIC, VERSION, int(kind), int(seq) & 0xFFFFFFFF, int(stamp_us))
    body = head + payload
    return body + TRAILER.pack(zlib.crc32(body) & 0xFFFFFFFF)


def _f4(a, name) -> tuple:
    v = np.asarray(a, float).ravel()
    if v.shape != (4,):
        raise AnkleRehabError(f"protocol: {name} needs 4 values, got shape {v.shape}")
    return tuple(float(x) for x in v)


def encode(msg) -> bytes:
    """The datagram of a message (one of the dataclasses above)."""
    if isinstance(msg, Measurement):
        inc = np.asarray(msg.inclinometer, float).ravel()
        extras = tuple(float(x) for x in np.asarray(msg.extras, float).ravel())
        payload = _MEAS.pack(int(msg.state), int(msg.hold_reason), int(msg.flags), int(msg.cmd_seq),
                             int(msg.overruns), int(msg.cmd_latency_us), *_f4(msg.lengths, "lengths"),
                             *_f4(msg.forces, "forces"), float(inc[0]), float(inc[1]), len(extras))
        payload += struct.pack(f"<{len(extras)}d", *extras)
        return _frame(MsgType.MEASUREMENT, msg.seq, msg.stamp_us, payload)
    if isinstance(msg, Command):
        return _frame(MsgType.COMMAND, msg.seq, msg.stamp_us, _CMD.pack(int(msg.meas_seq), 0, *_f4(msg.forces, "forces")))
    if isinstance(msg, Heartbeat):
        return _frame(MsgType.HEARTBEAT, msg.seq, msg.stamp_us, _HEARTBEAT.pack(int(msg.meas_seq)))
    if isinstance(msg, Stop):
        return _frame(MsgType.STOP, msg.seq, msg.stamp_us, _STOP.pack(int(msg.reason), 0, 0))
    if isinstance(msg, SimSetup):
        payload = _SETUP.pack(float(msg.capability), float(msg.control_period), *map(float, msg.ankle_offset_m),
                              *map(float, msg.q0), int(bool(msg.inclinometer)), 1 if msg.side == "left" else 0, 0,
                              int(msg.n_reference))
        return _frame(MsgType.SIM_SETUP, msg.seq, msg.stamp_us, payload)
    if isinstance(msg, SimReference):
        rows = np.asarray(msg.rows, float).reshape(-1, _REF_ROW)
        payload = _REF.pack(int(msg.offset), rows.shape[0], 0) + rows.astype("<f8").tobytes()
        return _frame(MsgType.SIM_REFERENCE, msg.seq, msg.stamp_us, payload)
    if isinstance(msg, SimAck):
        text = msg.text.encode("utf-8")[:ACK_TEXT_MAX]
        payload = _ACK.pack(int(msg.acked_seq), int(msg.status), 0, len(text), int(msg.received)) + text
        return _frame(MsgType.SIM_ACK, msg.seq, msg.stamp_us, payload)
    raise AnkleRehabError(f"protocol: cannot encode {type(msg).__name__}")


def _exact(payload: bytes, s: struct.Struct, kind: MsgType, extra: int = 0):
    if len(payload) != s.size + extra:
        raise ProtocolError(f"{kind.name}: payload of {len(payload)} bytes, expected {s.size + extra}")
    return s.unpack_from(payload)


def decode(data: bytes):
    """The message in a datagram; ProtocolError if it is not a valid one (module docstring)."""
    n = len(data)
    if n < HEADER.size + TRAILER.size:
        raise ProtocolError(f"datagram of {n} bytes is shorter than header + CRC ({HEADER.size + TRAILER.size})")
    if n > MAX_DATAGRAM:
        raise ProtocolError(f"datagram of {n} bytes is longer than {MAX_DATAGRAM}")
    body, (crc,) = data[:-TRAILER.size], TRAILER.unpack_from(data, n - TRAILER.size)
    if zlib.crc32(body) & 0xFFFFFFFF != crc:
        raise ProtocolError("CRC32 mismatch")
    magic, version, kind, seq, stamp = HEADER.unpack_from(body)
    if magic != MAGIC:
        raise ProtocolError(f"magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise ProtocolError(f"protocol version {version}, this side speaks {VERSION}")
    try:
        kind = MsgType(kind)
    except ValueError:
        raise ProtocolError(f"unknown message type {kind}") from None
    p = body[HEADER.size:]
    if kind is MsgType.MEASUREMENT:
        if len(p) < _MEAS.size:
            raise ProtocolError(f"MEASUREMENT: payload of {len(p)} bytes, expected at least {_MEAS.size}")
        v = _MEAS.unpack_from(p)
        n_extra = v[-1]
        _exact(p, _MEAS, kind, 8 * n_extra)
        try:
            state, reason = RobotState(v[0]), HoldReason(v[1])
        except ValueError:
            raise ProtocolError(f"MEASUREMENT: state {v[0]} / hold reason {v[1]} unknown") from None
        extras = struct.unpack_from(f"<{n_extra}d", p, _MEAS.size)
        return Measurement(seq, stamp, state, reason, v[2], v[3], v[4], v[5], np.array(v[6:10]), np.array(v[10:14]),
                           np.array(v[14:16]), extras)
    if kind is MsgType.COMMAND:
        v = _exact(p, _CMD, kind)
        return Command(seq, stamp, v[0], np.array(v[2:6]))
    if kind is MsgType.HEARTBEAT:
        return Heartbeat(seq, stamp, _exact(p, _HEARTBEAT, kind)[0])
    if kind is MsgType.STOP:
        return Stop(seq, stamp, _exact(p, _STOP, kind)[0])
    if kind is MsgType.SIM_SETUP:
        v = _exact(p, _SETUP, kind)
        return SimSetup(seq, stamp, v[0], v[1], tuple(v[2:5]), tuple(v[5:7]), bool(v[7]), "left" if v[8] else "right", v[10])
    if kind is MsgType.SIM_REFERENCE:
        if len(p) < _REF.size:
            raise ProtocolError(f"SIM_REFERENCE: payload of {len(p)} bytes, expected at least {_REF.size}")
        offset, count, _ = _REF.unpack_from(p)
        _exact(p, _REF, kind, 8 * _REF_ROW * count)
        rows = np.frombuffer(p, dtype="<f8", offset=_REF.size).reshape(count, _REF_ROW).astype(float)
        return SimReference(seq, stamp, offset, rows)
    if kind is MsgType.SIM_ACK:
        if len(p) < _ACK.size:
            raise ProtocolError(f"SIM_ACK: payload of {len(p)} bytes, expected at least {_ACK.size}")
        acked, status, _, n_text, received = _ACK.unpack_from(p)
        _exact(p, _ACK, kind, n_text)
        try:
            status = AckStatus(status)
        except ValueError:
            raise ProtocolError(f"SIM_ACK: status {status} unknown") from None
        return SimAck(seq, stamp, acked, status, received, p[_ACK.size:].decode("utf-8", "replace"))
    raise ProtocolError(f"unknown message type {kind}")  # pragma: no cover  (MsgType is exhaustive)


def stamp_us(t: float) -> int:
    """Seconds -> the protocol's microsecond stamp (rounded)."""
    return int(round(float(t) * 1e6))


def parse_robot_url(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` -> (host, port); AnkleRehabError naming what is wrong."""
    text = str(url)
    if not text.startswith("udp://"):
        raise AnkleRehabError(f"--robot = {text!r}: expected udp://HOST:PORT (the robot protocol runs over UDP)")
    rest = text[len("udp://"):]
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise AnkleRehabError(f"--robot = {text!r}: expected udp://HOST:PORT with a port number")
    p = int(port)
    if not 1 <= p <= 65535:
        raise AnkleRehabError(f"--robot = {text!r}: port {p} outside 1..65535")
    if any(c.isspace() for c in host) or "/" in host:
        raise AnkleRehabError(f"--robot = {text!r}: {host!r} is not a host name or address")
    return host, p


def finite_forces(forces) -> bool:
    return all(math.isfinite(float(v)) for v in np.asarray(forces, float).ravel())

