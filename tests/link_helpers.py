"""The robot emulator as a subprocess for the link tests (``anklerehab robot serve --sim`` on 127.0.0.1),
its event lines read with bounded waits, and the checks every link-fault run must pass."""
from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

#: a fresh machine compiles the plant's native code (minutes at most); later starts take seconds
START_TIMEOUT_S = 900.0


class Emulator:
    def __init__(self, *extra: str):
        self.proc = subprocess.Popen([sys.executable, "-m", "anklerehab", "robot", "serve", "--sim", "--port", "0",
                                      "--json", "--duration", "1500", *extra],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env={**os.environ, "MPLBACKEND": "Agg"})
        self.events: queue.Queue = queue.Queue()
        self.all: list = []
        threading.Thread(target=self._read, daemon=True).start()
        e = self.wait_for("listening", START_TIMEOUT_S)
        host, port = e["url"][len("udp://"):].rsplit(":", 1)
        self.address = (host, int(port))
        self.url = e["url"]

    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                e = json.loads(line)
            except ValueError:
                continue
            self.all.append(e)
            self.events.put(e)

    def wait_for(self, kind: str, timeout: float) -> dict:
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0 or self.proc.poll() is not None and self.events.empty():
                err = self.proc.stderr.read() if self.proc.poll() is not None else ""
                raise AssertionError(f"emulator: no {kind!r} event within {timeout:g} s; {err[-2000:]}")
            try:
                e = self.events.get(timeout=min(left, 1.0))
            except queue.Empty:
                continue
            if e.get("event") == kind:
                return e

    def drain(self) -> None:
        while not self.events.empty():
            self.events.get_nowait()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=30)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


def check_safety(summary: dict, out: Path, robot_event: dict | None = None) -> dict:
    """What must hold on every run, faults or not: every command inside the envelope (force limit,
    rate limit), no corrupted value used (finite commands, measurements in time order), the log on
    disk; the robot's own record of what it applied agrees."""
    from robot_interface.platform import default_platform
    from robot_interface.safety import SafetyLimits

    g = default_platform().geometry
    lim = SafetyLimits.from_platform(g)
    log = dict(np.load(out / "log.npz"))
    F = log["F_cmd"]
    assert np.all(np.isfinite(F))
    assert np.max(np.abs(F)) <= lim.force_max + 1e-9
    assert np.max(np.abs(np.diff(F, axis=0))) <= lim.force_rate_max * 0.003 + 1e-6
    assert np.all(np.diff(log["t_meas"]) >= 0.0), "a measurement older than one already used was used"
    assert np.all(np.isfinite(log["lengths"])) and np.all(np.isfinite(log["F_meas"]))
    assert (out / "execution_log.csv").stat().st_size > 0
    if robot_event is not None:
        assert robot_event["max_abs_command_N"] <= lim.force_max
        assert robot_event["max_command_step_N"] <= lim.force_rate_max * 0.003 + 1e-6
    return log


def record_row(name: str, data: dict) -> None:
    """Append a row of the fault table (docs/robot_protocol.rst) when ANKLEREHAB_FAULT_TABLE names a file."""
    path = os.environ.get("ANKLEREHAB_FAULT_TABLE")
    if path:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps({"fault": name, **data}) + "\n")


def _ms(x) -> str:
    return "-" if x is None else f"{1e3 * float(x):.0f} ms"


def fault_table(rows: list[dict]) -> str:
    """The fault table of docs/robot_protocol.rst (rst list-table) from recorded rows."""
    out = [".. list-table::", "   :header-rows: 1", "", "   * - fault (test)", "     - outcome",
           "     - measured (wall time from the robot's last answer; robot: from its last valid command)"]
    for r in rows:
        bits = []
        if "safe_stop_after_s" in r:
            bits.append(f"link lost after {_ms(r['link_lost_after_s'])}, safe stop ({r['first_event']}) after "
                        f"{_ms(r['safe_stop_after_s'])}, ramp done after {_ms(r['ramp_done_after_s'])}")
        if r.get("robot_hold_after_s") is not None:
            bits.append(f"robot in its hold after {_ms(r['robot_hold_after_s'])}")
        if "refused_after_s" in r:
            bits.append(f"refused after {r['refused_after_s']:.1f} s (connect timeout 2 s)")
        if "log_missing_robot_time_s" in r:
            bits.append(f"{r['log_rows']} log rows on disk, {_ms(r['log_missing_robot_time_s'])} of robot time missing")
        if "robot_missed_periods" in r:
            c, h = r["robot_counters"], r["host"]
            bits.append(f"robot: {r['robot_missed_periods']} period(s) without a valid command, "
                        f"{c['crc_or_malformed']} invalid / {c['stale_commands']} stale / {c['duplicate_commands']} "
                        f"duplicate datagrams dropped; host: {h['invalid_datagrams']} invalid / "
                        f"{h['stale_measurements']} stale dropped, {h['resent_commands']} commands re-sent")
        if "sim_rms_error_deg" in r:
            a, b = r["rms_error_deg"], r["sim_rms_error_deg"]
            bits.append("RMS error link / --sim: " + ", ".join(f"{k} {a[k]:.3f} / {b[k]:.3f} deg" for k in "xyz")
                        + f"; {r['robot_overruns']} of {r['ticks']} periods released late")
        p = r.get("proxy")
        if p:
            n = {k: p["up"][k] + p["down"][k] for k in ("lost", "corrupted", "duplicated", "reordered", "silenced")}
            shown = ", ".join(f"{v} {k}" for k, v in n.items() if v)
            if shown:
                bits.append(f"proxy: {shown}")
        out += [f"   * - {r['fault']}", f"     - {r['outcome']}", f"     - {'; '.join(bits) or '-'}"]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    rows = [json.loads(line) for line in Path(sys.argv[1]).read_text().splitlines() if line.strip()]
    print(fault_table(rows))
