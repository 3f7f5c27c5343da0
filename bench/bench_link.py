"""The robot link's timing: a plan run through the loopback link (``robot serve --sim`` in its own
process + ``NetworkRobot``) next to the in-process ``--sim`` path, and the link alone (an emulator
process with a plant that costs nothing, a host that answers at once) at the 3 ms period.

Reported per path: the command period (wall time between commands: p50 / p99 / max), the periods
that missed their deadline per 10 000 (a command period over 1.5 T: the robot ran a period on the
previous command), the host's measurement-to-command latency (arrival of a measurement to its
command leaving) and, over the link, the robot's round trip (release of a measurement to the
arrival of its command). Run: ``python -m bench link`` (or ``python bench/bench_link.py``).
"""
from __future__ import annotations

import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PERIOD = 0.003
LINK_ONLY_PERIODS = 10_000


def _stats(a_ms) -> str:
    a = np.asarray(a_ms, float)
    if not a.size:
        return "n/a"
    return f"p50 {np.percentile(a, 50):7.3f}  p99 {np.percentile(a, 99):7.3f}  max {np.max(a):7.3f} ms"


def _report(name: str, sent, arrival, robot_rt_us=None) -> dict:
    sent, arrival = np.asarray(sent, float), np.asarray(arrival, float)
    period = np.diff(sent) * 1e3
    n = min(sent.size, arrival.size)
    latency = (sent[:n] - arrival[:n]) * 1e3
    missed = float(np.sum(period > 1.5 * PERIOD * 1e3)) / max(period.size, 1) * 1e4
    print(f"{name}: {sent.size} commands")
    print(f"  command period          {_stats(period)}")
    print(f"  missed deadlines        {missed:.0f} per 10 000 periods (period > {1.5 * PERIOD * 1e3:g} ms)")
    print(f"  measurement -> command  {_stats(latency)}  (host)")
    if robot_rt_us is not None:
        print(f"  robot round trip        {_stats(np.asarray(robot_rt_us, float) * 1e-3)}  (measurement out -> command in)")
    return {"period_ms": period, "latency_ms": latency, "missed_per_10000": missed}


class _Timed:
    """Wraps a driver: when each measurement was taken up and each command sent (wall)."""

    def __init__(self, inner):
        self.inner, self.sent, self.arrival = inner, [], []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def wait_until(self, t):
        self.inner.wait_until(t)
        self.arrival.append(time.monotonic())

    def write_actuator_forces(self, F):
        self.inner.write_actuator_forces(F)
        self.sent.append(time.monotonic())


def _null_emulator(conn) -> None:
    """An emulator process whose plant costs nothing (the link and the pacing alone)."""
    from robot_interface import protocol as P
    from robot_interface.emulator import RobotEmulator, bind_udp

    class Still:
        stopped = False

        def reset(self):
            return {"lengths": np.full(4, 0.41), "load_cell_forces": np.zeros(4)}

        def step(self, F):
            return {"lengths": np.full(4, 0.41), "load_cell_forces": np.asarray(F, float)}

    class Hold:
        theta = np.zeros(3)

        def reset(self, theta):
            pass

        def step(self, lengths, theta, max_fk_residual=0.0):
            return type("C", (), {"force": np.zeros(4)})()

    sock = bind_udp("127.0.0.1", 0)
    setup = P.SimSetup(0, 0, 0.0, PERIOD, (0.0, 0.0, 0.0), (0.0, 0.0), False, "right", 0)
    emu = RobotEmulator(sock, lambda s, r: Still(), lambda p: Hold(), lambda L: np.zeros(3), 2000.0, setup,
                        hold_time=0.01)
    conn.send(sock.getsockname()[1])
    end = time.monotonic() + 120.0
    emu.serve(until=lambda: time.monotonic() > end or conn.poll())


def link_only(periods: int = LINK_ONLY_PERIODS) -> dict:
    from robot_interface.network_robot import NetworkRobot

    parent, child = multiprocessing.Pipe()
    proc = multiprocessing.get_context("fork").Process(target=_null_emulator, args=(child,), daemon=True)
    proc.start()
    try:
        port = parent.recv() if parent.poll(30) else None
        if port is None:
            raise RuntimeError("the null emulator did not start within 30 s")
        robot = NetworkRobot("127.0.0.1", port, PERIOD)
        timed = _Timed(robot)
        t0 = robot.now()
        for k in range(periods):
            timed.wait_until(t0 + k * PERIOD)
            timed.write_actuator_forces(np.zeros(4))
        robot.close()
        return _report(f"link only (null plant, {periods} periods)", timed.sent, timed.arrival,
                       robot.timing["robot_latency_us"])
    finally:
        parent.send("stop")
        proc.join(timeout=10)
        if proc.is_alive():
            proc.kill()


def plan_paths(plan: Path, out: Path) -> dict:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from anklerehab.commands.execute import make_simulated_robot, network_robot_factory, run_execute
    from link_helpers import Emulator

    res = {}
    holder = {}

    def sim_factory(*a, **kw):
        holder["d"] = _Timed(make_simulated_robot(*a, **kw))
        return holder["d"]

    s = run_execute(plan, out / "sim", robot_factory=sim_factory, allow_unsigned=True)
    d = holder["d"]
    res["sim"] = _report("in-process --sim (coupled plant)", d.sent, d.arrival)
    print(f"  rms error (deg) {s['rms_error_deg']}")
    emu = Emulator()
    try:
        net_factory = network_robot_factory(emu.url)

        def timed_net(*a, **kw):
            holder["n"] = _Timed(net_factory(*a, **kw))
            return holder["n"]

        s = run_execute(plan, out / "net", robot_factory=timed_net, allow_unsigned=True)
        hold = emu.wait_for("hold", 120.0)
    finally:
        emu.close()
    n = holder["n"]
    res["net"] = _report("loopback link + emulator (coupled plant)", n.sent, n.arrival,
                         n.inner.timing["robot_latency_us"])
    print(f"  rms error (deg) {s['rms_error_deg']}; robot: {hold['ticks']} periods, {hold['overruns']} overruns "
          f"(released later than real time), emulator period {hold['period_wall_ms']}")
    return res


def main(seconds: float = 1.5) -> dict:
    from anklerehab.cli import main as cli

    print(f"load average (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; control period {PERIOD * 1e3:g} ms")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        plan = out / "plan.json"
        cli(["plan", "--from", "0,0", "--to", "12,6", "--duration", f"{seconds:g}", "--out", str(plan)])
        res = plan_paths(plan, out)
    res["link"] = link_only()
    sim, net = res["sim"], res["net"]
    print(f"ratio link / in-process: command period p50 {np.median(net['period_ms']) / np.median(sim['period_ms']):.2f}x, "
          f"p99 {np.percentile(net['period_ms'], 99) / np.percentile(sim['period_ms'], 99):.2f}x")
    return res


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:2]))
