"""A UDP proxy that injects link faults between the host and a robot (tests, the link bench).

``LinkFaultProxy(("127.0.0.1", robot_port), LinkFaults(...))`` listens on 127.0.0.1 (``.address``);
the host talks to it as if it were the robot. Each datagram, per direction, may be lost, delayed,
held back and released after the next one (reordered), sent twice (duplicated) or have a byte
flipped (corrupted); ``robot_silent_after``: from that many robot datagrams on, nothing the robot
sends reaches the host (a robot that went silent); ``host_silent_after``: the same for the host's
datagrams (the commands stop reaching the robot). Random choices come from a seeded generator.
Loopback only; the thread stops with :meth:`close` or after ``max_lifetime`` s.
"""
from __future__ import annotations

import heapq
import itertools
import select
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LinkFaults:
    loss: float = 0.0                 # probability a datagram is dropped (each direction)
    delay: float = 0.0                # s added to every datagram (each direction)
    reorder: float = 0.0              # probability a datagram is held until the next one passed it
    duplicate: float = 0.0            # probability a datagram is sent twice
    corrupt: float = 0.0              # probability one byte of a datagram is flipped
    robot_silent_after: int | None = None
    host_silent_after: int | None = None      # from that many host datagrams on, none reaches the robot
    seed: int = 0


class LinkFaultProxy:
    def __init__(self, robot: tuple[str, int], faults: LinkFaults, max_lifetime: float = 600.0):
        if robot[0] not in ("127.0.0.1", "localhost"):
            raise ValueError("LinkFaultProxy: loopback only")
        self.faults, self.robot = faults, robot
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.back.connect(robot)
        self.address = self.front.getsockname()
        self.host = None
        self._rng = np.random.default_rng(faults.seed)
        self._queue: list = []
        self._tie = itertools.count()
        self._held = {"up": None, "down": None}
        self.robot_datagrams = 0
        self.host_datagrams = 0
        self.stats = {d: {"in": 0, "lost": 0, "corrupted": 0, "duplicated": 0, "reordered": 0, "silenced": 0}
                      for d in ("up", "down")}
        self._stop = threading.Event()
        self._end = time.monotonic() + max_lifetime
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"udp://{self.address[0]}:{self.address[1]}"

    def _out(self, direction: str, data: bytes) -> None:
        try:
            if direction == "up":
                self.back.send(data)
            elif self.host is not None:
                self.front.sendto(data, self.host)
        except OSError:
            pass

    def _schedule(self, direction: str, data: bytes) -> None:
        heapq.heappush(self._queue, (time.monotonic() + self.faults.delay, next(self._tie), direction, data))

    def _pass(self, direction: str, data: bytes) -> None:
        f, st, rng = self.faults, self.stats[direction], self._rng
        st["in"] += 1
        if direction == "down":
            self.robot_datagrams += 1
            if f.robot_silent_after is not None and self.robot_datagrams > f.robot_silent_after:
                st["silenced"] += 1
                return
        else:
            self.host_datagrams += 1
            if f.host_silent_after is not None and self.host_datagrams > f.host_silent_after:
                st["silenced"] += 1
                return
        if rng.random() < f.loss:
            st["lost"] += 1
            return
        if rng.random() < f.corrupt:
            b = bytearray(data)
            i = int(rng.integers(len(b)))
            b[i] ^= 1 << int(rng.integers(8))
            data = bytes(b)
            st["corrupted"] += 1
        copies = 2 if rng.random() < f.duplicate else 1
        st["duplicated"] += copies - 1
        held = self._held[direction]
        if held is None and rng.random() < f.reorder:
            self._held[direction] = data          # released after the next datagram
            st["reordered"] += 1
            return
        for _ in range(copies):
            self._schedule(direction, data)
        if held is not None:
            self._held[direction] = None
            self._schedule(direction, held)

    def _run(self) -> None:
        while not self._stop.is_set() and time.monotonic() < self._end:
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, direction, data = heapq.heappop(self._queue)
                self._out(direction, data)
            timeout = 0.05 if not self._queue else max(0.0, min(0.05, self._queue[0][0] - now))
            ready, _, _ = select.select([self.front, self.back], [], [], timeout)
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self.front:
                    self.host = addr
                    self._pass("up", data)
                else:
                    self._pass("down", data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.front.close()
        self.back.close()
