"""``anklerehab robot serve --sim``: the robot emulator behind the link protocol (docs/robot_protocol.rst).

It runs the plant ``execute --sim`` runs (the coupled Exudyn foot + platform behind the 0.75 ms inner
force loop, the simulated patient, the inclinometer: anklerehab.commands.execute.make_simulated_plant)
in this process with its own clock, and answers on UDP as a robot controller would
(robot_interface.emulator: measurements every control period, the host's commands, its own watchdog
and compliant hold). ``execute PLAN --robot udp://127.0.0.1:PORT`` runs a plan against it; it sets
the emulator up with the patient and start pose of the plan (the SIM_SETUP message). Binds
127.0.0.1 unless ``--bind`` says otherwise. Prints one line per event (``--json``: one JSON object
per line), the first ``listening on udp://HOST:PORT`` once the plant is built.
"""
from __future__ import annotations

import ipaddress
import json
import time
from pathlib import Path

import click
import numpy as np

from anklecore.errors import AnkleRehabError
from anklerehab.commands.checks import Count, Number

DEFAULT_PORT = 47300


def _describe(e: dict) -> str:
    kind = e.get("event")
    if kind == "listening":
        return f"listening on {e['url']} (robot emulator, control period {e['control_period_s'] * 1e3:g} ms)"
    if kind == "ready":
        return (f"ready: patient capability {e['capability']:g}, q0 {np.degrees(e['q0_rad']).round(2).tolist()} deg, "
                f"{e['reference_samples']} reference samples (built in {e['build_s']:.1f} s)")
    if kind in ("hold", "held", "fault"):
        rt = e.get("round_trip_ms", {})
        return (f"{kind} ({e['detail']}) at t = {e['t_s']:.3f} s: {e['ticks']} periods, {e['overruns']} overruns, "
                f"{e['missed_periods']} without a valid command, max |F| {e['max_abs_command_N']:.1f} N, "
                f"round trip p50 {rt.get('p50') or float('nan'):.2f} ms; counters {e['counters']}")
    return json.dumps(e)


def register(robot_group: click.Group) -> None:
    from anklerehab.commands.model_options import check_knee, load_overrides

    @robot_group.command("serve")
    @click.option("--sim", is_flag=True, help="Serve the simulated robot (the emulator; the only robot served here).")
    @click.option("--port", type=Count(0, 65535), default=DEFAULT_PORT, show_default=True,
                  help="UDP port (0: any free one, printed).")
    @click.option("--bind", "bind", default="127.0.0.1", show_default=True,
                  help="Address to listen on (an IPv4 address).")
    @click.option("--patient", "patient_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
                  help="Model file (YAML, as --model elsewhere) of the simulated patient (default: the default model).")
    @click.option("--knee", "knee_deg", type=float, default=None, help="The simulated patient's knee flexion (deg, 0..120).")
    @click.option("--command-timeout", type=Number(0.001, 10.0, "s"), default=None,
                  help="Wall time the emulator waits for the host's command each period before that period "
                       "counts as without one (default 0.25 s; 3 in a row: its compliant hold).")
    @click.option("--duration", type=Number(0.0, 1e6, "s", low_open=True), default=None,
                  help="Stop serving after this many seconds (default: until interrupted).")
    @click.option("--json", "as_json", is_flag=True, help="One JSON object per event line.")
    def serve_command(sim, port, bind, patient_file, knee_deg, command_timeout, duration, as_json):
        """Serve the simulated robot on UDP (docs/robot_protocol.rst) until interrupted."""
        if not sim:
            raise AnkleRehabError("robot serve: only the simulated robot can be served here; pass --sim")
        try:
            ipaddress.IPv4Address(bind)
        except ValueError:
            raise AnkleRehabError(f"--bind = {bind!r}: expected an IPv4 address such as 127.0.0.1") from None
        knee = check_knee(knee_deg)
        overrides = load_overrides(patient_file)      # a bad file is refused before anything is built

        from biomech.model import build_default_model
        from robot_interface import protocol as P
        from robot_interface.emulator import COMMAND_TIMEOUT_S, RobotEmulator, bind_udp
        from robot_interface.impedance import ImpedanceController, ImpedanceParams
        from robot_interface.platform import default_platform
        from robot_interface.platform_dynamics import PlatformDynamics
        from anklerehab.commands.execute import make_simulated_plant

        def emit(e: dict) -> None:
            click.echo(json.dumps(e) if as_json else _describe(e))

        platform = default_platform()
        dynamics = PlatformDynamics(platform, platform.data.dynamics)
        models: dict = {}

        def model_for(side: str):
            if side not in models:
                models[side] = build_default_model(side, knee_angle_deg=knee, overrides=overrides)
            return models[side]

        def plant_factory(setup, reference):
            offset = setup.ankle_offset_m if any(v != 0.0 for v in setup.ankle_offset_m) else None
            return make_simulated_plant(platform, model_for(setup.side), setup.q0, setup.control_period, setup.side,
                                        setup.capability, reference, offset, setup.inclinometer)

        def hold_law(period):
            return ImpedanceController(platform, dynamics, ImpedanceParams(outer_period=period,
                                                                            inner_period=period / round(period / 0.00075)))

        def fk(lengths):
            return platform.forward_kinematics(lengths, theta0=np.zeros(3), residual_tol=5e-3)

        sock = bind_udp(bind, port)
        try:
            default = P.SimSetup(0, 0, 0.0, 0.003, (0.0, 0.0, 0.0), (0.0, 0.0), True, "right", 0)
            emu = RobotEmulator(sock, plant_factory, hold_law, fk, platform.geometry.force_max, default, report=emit,
                                command_timeout=command_timeout or COMMAND_TIMEOUT_S)
            host, real_port = sock.getsockname()
            emit({"event": "listening", "url": f"udp://{host}:{real_port}", "control_period_s": emu.period})
            end = None if duration is None else time.monotonic() + duration
            try:
                emu.serve(until=(lambda: end is not None and time.monotonic() >= end))
            except KeyboardInterrupt:
                pass
        finally:
            sock.close()
