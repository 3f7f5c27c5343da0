"""``anklerehab execute PLAN.json --sim``: run an exported plan on the simulated robot.

Writes plots (PNG) of desired versus measured orientation, interaction moments, actuator forces and
errors, ligament tensions in the model, the log (``log.npz``) and ``summary.json``; ``--json`` prints
the summary (``rms_error_deg``, ``peak_actuator_force_N``, ``peak_ligament_tension_N``,
``safety_events``). A plan outside the envelope is refused before any motion (exit status 2).
"""
from __future__ import annotations

import io
from pathlib import Path

import click
import numpy as np

from anklerehab.errors import AnkleRehabError
from anklerehab.io import atomic_write, save_figure_atomic, write_json_atomic
from robot_interface.executor import CONTROLLERS, MODES, ExecutionSettings, execute


#: The strap of the simulated robot: a firm foot plate with heel cup and straps (assumed). With the
#: plant's default soft strap (5e4 N/m, 500 N m/rad) the platform moves several mm relative to the
#: foot under the -150 N vertical force, the 3-DOF forward kinematics leaves 1-5 mm of length residual
#: and its yaw estimate errs by degrees; the robot would then need the inclinometer and the centre-of-
#: rotation estimate (thesis 8.4.2), which the executor does not run yet.
SIM_STRAP_STIFFNESS = (5.0e5, 5.0e5, 5.0e5, 5.0e3, 5.0e3, 5.0e3)   # N/m (x3), N m/rad (x3)
SIM_STRAP_DAMPING = (150.0, 150.0, 150.0, 1.5, 1.5, 1.5)            # N s/m, N m s/rad
#: integration step of the plant: one step per 0.75 ms inner force-loop period
SIM_PLANT_STEP_S = 0.00075


def make_simulated_robot(platform, dynamics, plan: dict, model, plant_config=None):
    """The simulated robot: the coupled Exudyn foot + platform plant (robot_interface.plant), started
    at rest at the plan's first joint angles, behind the robot's embedded 0.75 ms MIMO force loop
    (driver.InnerForceLoopPlant), stepped at the plan's control period."""
    from robot_interface.driver import InnerForceLoopPlant, SimulatedRobot
    from robot_interface.plant import CoupledPlant, PlantConfig

    period = float(plan["control_period_s"])
    q0 = np.asarray(plan["trajectory"]["q_rad"][0], float)
    cfg = plant_config or PlantConfig(bushing_stiffness=SIM_STRAP_STIFFNESS, bushing_damping=SIM_STRAP_DAMPING,
                                      step=SIM_PLANT_STEP_S, side=plan.get("side", "right"))
    plant = CoupledPlant(cfg, model=model)
    loop = InnerForceLoopPlant(plant, platform, control_period=period, q0=q0)
    return SimulatedRobot(loop, control_period=period)


def _plots(out: Path, log: dict, ligament_names) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = log["t"]
    files = []
    stop = np.flatnonzero(log["stopping"])

    def mark(ax):
        if stop.size:
            ax.axvline(t[stop[0]], color="r", ls=":", label="safe stop")

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    for i, ax in enumerate(axes):
        ax.plot(t, np.degrees(log["theta_d"][:, i]), "--", label="desired")
        ax.plot(t, np.degrees(log["theta"][:, i]), label="measured")
        ax.set_ylabel(f"{'xyz'[i]} (deg)"); mark(ax)
    axes[0].legend(); axes[-1].set_xlabel("time (s)"); fig.suptitle("Orientation (XYZ Euler)")
    files.append("orientation.png"); save_figure_atomic(fig, out / files[-1], dpi=100); plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    for i in range(3):
        ax.plot(t, log["tau_int"][:, i], label=f"{'xyz'[i]}")
    mark(ax); ax.set_xlabel("time (s)"); ax.set_ylabel("N m"); ax.legend(); ax.set_title("Interaction moments (generalised)")
    files.append("interaction_moments.png"); save_figure_atomic(fig, out / files[-1], dpi=100); plt.close(fig)

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for i in range(log["F_cmd"].shape[1]):
        axes[0].plot(t, log["F_meas"][:, i], label=f"actuator {i + 1}")
        axes[1].plot(t, log["F_meas"][:, i] - log["F_cmd"][:, i])
    axes[0].plot(t, log["f_vert"], "k--", label="vertical total")
    axes[0].set_ylabel("force (N)"); axes[1].set_ylabel("measured - command (N)"); axes[0].legend(fontsize=7)
    for ax in axes:
        mark(ax)
    axes[1].set_xlabel("time (s)"); fig.suptitle("Actuator forces and errors")
    files.append("actuator_forces.png"); save_figure_atomic(fig, out / files[-1], dpi=100); plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    lig = log.get("ligament_tension")
    if lig is not None:
        for j, name in enumerate(ligament_names):
            ax.plot(t, lig[:, j], label=name)
        ax.legend(fontsize=6, ncol=3)
    mark(ax); ax.set_xlabel("time (s)"); ax.set_ylabel("N"); ax.set_title("Ligament tensions in the model")
    files.append("ligament_tensions.png"); save_figure_atomic(fig, out / files[-1], dpi=100); plt.close(fig)
    return files


def run_execute(plan_path, out_dir, controller="impedance", mode="passive", iterations=1, model=None,
                robot_factory=None) -> dict:
    from optimize.plan import default_platform as plan_platform, load_plan
    from robot_interface.platform import default_platform
    from robot_interface.platform_dynamics import PlatformDynamics

    plan = load_plan(plan_path, platform=plan_platform())
    data, plat = default_platform()
    dyn = PlatformDynamics(plat, data.dynamics)
    if model is None:
        from biomech.model import build_default_model
        model = build_default_model(side=plan.get("side", "right"))
    settings = ExecutionSettings(controller=controller, mode=mode, iterations=iterations)
    driver = (robot_factory or make_simulated_robot)(plat, dyn, plan, model)
    res = execute(plan, driver, plat, dyn, settings, model=model)   # refuses before motion if outside
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = res.summary()
    summary["plan"] = str(plan_path)
    summary["plots"] = _plots(out, res.log, model.ligament_names)
    buf = io.BytesIO()
    np.savez_compressed(buf, **res.log)
    with atomic_write(out / "log.npz", "wb") as fh:
        fh.write(buf.getvalue())
    summary["log"] = "log.npz"
    write_json_atomic(out / "summary.json", summary)
    return summary


def register(group) -> None:
    @group.command("execute")
    @click.argument("plan", type=click.Path(dir_okay=False))
    @click.option("--sim", is_flag=True, help="Run on the simulated robot (the only driver available here).")
    @click.option("--controller", type=click.Choice(CONTROLLERS), default="impedance", show_default=True)
    @click.option("--mode", type=click.Choice(MODES), default="passive", show_default=True)
    @click.option("--iterations", type=int, default=1, show_default=True, help="Repetitions (ilic learns between them).")
    @click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True, help="Output folder.")
    @click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
    def execute_cmd(plan, sim, controller, mode, iterations, out_dir, as_json):
        """Execute an exported exercise plan (PLAN.json) on the robot."""
        if not sim:
            raise AnkleRehabError("execute: only the simulated robot is available; pass --sim")
        summary = run_execute(plan, out_dir, controller, mode, iterations)
        if as_json:
            from anklerehab.cli import emit_json
            emit_json(summary)
        else:
            rms = summary["rms_error_deg"]
            click.echo(f"executed {plan}: RMS error x {rms['x']:.2f}, y {rms['y']:.2f}, z {rms['z']:.2f} deg; "
                       f"peak actuator force {summary['peak_actuator_force_N']:.1f} N; "
                       f"{len(summary['safety_events'])} safety event(s); outputs in {out_dir}")
