"""``anklerehab execute PLAN.json --sim`` (or ``--robot udp://HOST:PORT``): run an exported plan on
the simulated robot in this process, or on a robot over the link protocol (robot_interface.network_robot,
docs/robot_protocol.rst: a controller that speaks it, or the emulator ``anklerehab robot serve --sim``).

Writes plots (PNG) of desired versus measured orientation, interaction moments, actuator forces and
errors, ligament tensions in the model, the log (``log.npz``) and ``summary.json``; ``--json`` prints
the summary (``rms_error_deg``, ``peak_actuator_force_N``, ``peak_ligament_tension_N``,
``safety_events``). A plan outside the envelope is refused before any motion (exit status 2).

The model (--knee, --model) is the simulated foot's and the one the ligament tensions are computed
with; it must be the model the plan was made with (the plan's ``provenance.model_data_sha256``), else
the plan is refused before any motion: its ligament costs and limits were another foot's. With
``--allow-model-mismatch`` it runs anyway, with a warning and ``model_mismatch`` in the summary.

Before anything else: the output folder must be writable, and the plan must be signed with the
station key (``anklerehab sign``; ``--allow-unsigned`` runs a plan that cannot be verified here,
with a warning; a plan changed after it was signed is always refused, naming what changed:
anklerehab.commands.signing.check_plan_signature). Then the plan's checks (plans.format) and the
executor's envelope check (robot_interface.executor): all before the robot moves.
"""
from __future__ import annotations

import io
import logging
from pathlib import Path

import click
import numpy as np

from anklecore.errors import AnkleRehabError
from anklerehab.commands.model_options import check_knee, model_from_options, model_options, model_provenance
from anklecore.io import atomic_write, check_output_dir, output_folder, save_figure_atomic, write_json_atomic
from robot_interface.executor import CONTROLLERS, MODES, ExecutionSettings, execute

log = logging.getLogger(__name__)

#: The strap of the simulated robot: a firm foot plate with heel cup and straps (assumed). With the
#: plant's default soft strap (5e4 N/m, 500 N m/rad) the platform moves several mm relative to the
#: foot under the -150 N vertical force, the 3-DOF forward kinematics leaves 1-5 mm of length residual
#: and its yaw estimate errs by degrees; the robot would then need the inclinometer and the centre-of-
#: rotation estimate (thesis 8.4.2), which the executor runs with --estimate-centre.
SIM_STRAP_STIFFNESS = (5.0e5, 5.0e5, 5.0e5, 5.0e3, 5.0e3, 5.0e3)   # N/m (x3), N m/rad (x3)
SIM_STRAP_DAMPING = (150.0, 150.0, 150.0, 1.5, 1.5, 1.5)            # N s/m, N m s/rad


def sim_strap_settings() -> dict:
    """The simulated robot's strap as the executor's strap compliance (its tension estimate): the
    mean rotational and translational stiffness of SIM_STRAP_STIFFNESS."""
    return {"strap_stiffness": float(np.mean(SIM_STRAP_STIFFNESS[3:])),
            "strap_translational_stiffness": float(np.mean(SIM_STRAP_STIFFNESS[:3]))}


#: integration step of the plant: one step per 0.75 ms inner force-loop period
SIM_PLANT_STEP_S = 0.00075


#: the execution log written as the run goes (robot_interface.live_log), next to log.npz
LIVE_LOG = "execution_log.csv"

#: the simulated patient's capability per mode when none is given (0 = relaxed foot)
DEFAULT_CAPABILITY = {"passive": 0.0, "assisted": 0.5, "active": 1.0, "resistive": 1.0}


def make_simulated_plant(platform, model, q0, control_period: float, side: str = "right", capability: float = 0.0,
                         reference=None, ankle_offset_m=None, inclinometer: bool = True, involuntary=None,
                         plant_config=None):
    """The simulated robot's plant: the coupled Exudyn foot + platform plant (robot_interface.plant),
    at rest at joint angles ``q0``, behind the robot's embedded 0.75 ms MIMO force loop
    (driver.InnerForceLoopPlant) stepped every ``control_period``; the patient (robot_interface.patient)
    follows ``reference`` = (t, q, qdot) with ``capability`` (0: relaxed, no reference needed), and the
    platform carries a 40 Hz inclinometer. ``ankle_offset_m``: the true ankle centre minus the
    robot's nominal one (a misplaced foot); ``involuntary(t, q, qdot)``: a joint moment the patient
    cannot help (spasm, N m). The same plant runs in-process (--sim) and in the emulator
    (``robot serve --sim``)."""
    from robot_interface.driver import InnerForceLoopPlant
    from robot_interface.patient import PatientInTheLoop, PatientReference, VoluntaryEffort
    from robot_interface.plant import CoupledPlant, PlantConfig

    cfg = plant_config or PlantConfig(bushing_stiffness=SIM_STRAP_STIFFNESS, bushing_damping=SIM_STRAP_DAMPING,
                                      step=SIM_PLANT_STEP_S, side=side)
    if ankle_offset_m is not None:
        cfg = cfg.replace(ankle_offset_m=tuple(float(v) for v in ankle_offset_m))
    plant = CoupledPlant(cfg, model=model)
    loop = InnerForceLoopPlant(plant, platform, control_period=float(control_period), q0=np.asarray(q0, float))
    effort = VoluntaryEffort(capability=float(capability))
    ref = None if effort.relaxed or reference is None else PatientReference(*reference)
    return PatientInTheLoop(loop, plant, effort, ref, inclinometer_period=0.025 if inclinometer else None,
                            involuntary=involuntary)


def patient_reference(plan: dict, capability: float, iterations: int = 1, there_and_back: bool = False):
    """The simulated patient's target (t, q, qdot): the executed joint trajectory; None when relaxed."""
    from robot_interface.executor import executed_joint_trajectory

    return None if float(capability) == 0.0 else executed_joint_trajectory(plan, iterations, there_and_back)


def make_simulated_robot(platform, dynamics, plan: dict, model, plant_config=None, capability: float = 0.0,
                         iterations: int = 1, ankle_offset_m=None, inclinometer: bool = True,
                         there_and_back: bool = False, involuntary=None):
    """The simulated robot in-process (--sim): :func:`make_simulated_plant` started at the plan's
    first joint angles, stepped at the plan's control period by a SimulatedRobot driver."""
    from robot_interface.driver import SimulatedRobot

    period = float(plan["control_period_s"])
    patient = make_simulated_plant(platform, model, plan["trajectory"]["q_rad"][0], period, plan.get("side", "right"),
                                   capability, patient_reference(plan, capability, iterations, there_and_back),
                                   ankle_offset_m, inclinometer, involuntary, plant_config)
    return SimulatedRobot(patient, control_period=period)


def network_robot_factory(url: str, **link):
    """robot_factory for run_execute: the robot at ``url`` (udp://HOST:PORT) over the link protocol
    (robot_interface.network_robot). An emulator is set up with the same simulated patient and start
    pose --sim would use (capability, ankle offset, the plan's first joint angles and its executed
    joint trajectory as the patient's target); a real controller ignores that. ``link``: NetworkRobot
    keyword arguments (link_timeout, connect_timeout, copies)."""
    from robot_interface.network_robot import NetworkRobot
    from robot_interface.protocol import parse_robot_url

    host, port = parse_robot_url(url)

    def make(platform, dynamics, plan, model, capability=0.0, iterations=1, ankle_offset_m=None,
             there_and_back=False, inclinometer=True):
        setup = {"capability": float(capability), "ankle_offset_m": ankle_offset_m,
                 "q0": [float(v) for v in plan["trajectory"]["q_rad"][0]], "inclinometer": inclinometer,
                 "side": plan.get("side", "right"),
                 "reference": patient_reference(plan, capability, iterations, there_and_back)}
        return NetworkRobot(host, port, float(plan["control_period_s"]), sim_setup=setup, **link)
    return make


def _plots(out: Path, log: dict, ligament_names) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = log["t"]
    files = []
    stop = np.flatnonzero(log["stopping"])
    true = log.get("theta_true")

    def mark(ax):
        ax.grid(alpha=0.3)
        if stop.size:
            ax.axvline(t[stop[0]], color="r", ls=":", label="safe stop")

    def save(fig, name):
        fig.tight_layout()
        files.append(name)
        save_figure_atomic(fig, out / name, dpi=110)
        plt.close(fig)

    names = ("x (plantarflexion +)", "y (inversion +)", "z (abduction +)")
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 7.5))
    for i, ax in enumerate(axes):
        ax.plot(t, np.degrees(log["theta_d"][:, i]), "k--", lw=1.2, label="desired (plan)")
        ax.plot(t, np.degrees(log["theta"][:, i]), "C0", label="measured (robot FK of lengths)")
        if true is not None:
            ax.plot(t, np.degrees(true[:, i]), "C1", lw=1, alpha=0.8, label="true platform (simulation)")
        ax.set_ylabel(f"{names[i]}\n(deg)"); mark(ax)
    axes[0].legend(fontsize=8, loc="best"); axes[-1].set_xlabel("time (s)")
    fig.suptitle("Platform orientation, XYZ Euler angles")
    save(fig, "orientation.png")

    wrench = log.get("interaction_wrench_true")
    fig, axes = plt.subplots(2 if wrench is not None else 1, 1, sharex=True, figsize=(9, 6 if wrench is not None else 3.8),
                             squeeze=False)
    ax = axes[0, 0]
    for i in range(3):
        ax.plot(t, log["tau_int"][:, i], label="xyz"[i])
    mark(ax); ax.set_ylabel("N m"); ax.legend(fontsize=8, ncol=3)
    ax.set_title("Interaction moment from the load cells, J^T F - G (robot estimate, about the Euler axes)", fontsize=10)
    if wrench is not None:
        ax = axes[1, 0]
        for i in range(3):
            ax.plot(t, wrench[:, 3 + i], label=f"M{'xyz'[i]}")
        mark(ax); ax.set_ylabel("N m"); ax.legend(fontsize=8, ncol=3)
        ax.set_title("Strap moment on the foot about the interaction point, frame G (simulation)", fontsize=10)
    axes[-1, 0].set_xlabel("time (s)")
    save(fig, "interaction_moments.png")

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6.5))
    for i in range(log["F_cmd"].shape[1]):
        axes[0].plot(t, log["F_meas"][:, i], f"C{i}", label=f"actuator {i + 1}")
        axes[0].plot(t, log["F_cmd"][:, i], f"C{i}", ls=":", lw=1)
        axes[1].plot(t, log["F_meas"][:, i] - log["F_cmd"][:, i], f"C{i}", label=f"actuator {i + 1}")
    axes[0].plot(t, log["f_vert"], "k--", label="vertical total v_z^T F")
    axes[0].set_ylabel("load-cell force (N)\n(dotted: command)"); axes[0].legend(fontsize=7, ncol=3)
    axes[1].set_ylabel("measured - command (N)"); axes[1].legend(fontsize=7, ncol=4)
    for ax in axes:
        mark(ax)
    axes[1].set_xlabel("time (s)"); fig.suptitle("Actuator forces (compression +) and force-loop errors")
    save(fig, "actuator_forces.png")

    fig, ax = plt.subplots(figsize=(9, 4.5))
    lig, lig_true = log.get("ligament_tension"), log.get("ligament_tension_true")
    if lig is not None:
        ref = np.nan_to_num(lig) if lig_true is None else np.maximum(np.nan_to_num(lig), np.nan_to_num(lig_true))
        shown = [j for j in range(len(ligament_names)) if np.max(ref[:, j]) > 0.5]  # slack ones only clutter
        colors = plt.get_cmap("tab10")
        for c, j in enumerate(shown):
            ax.plot(t, lig[:, j], color=colors(c % 10), label=ligament_names[j])
            if lig_true is not None and lig_true.shape[1] == len(ligament_names):
                ax.plot(t, lig_true[:, j], color=colors(c % 10), ls="--", lw=1)
        slack = len(ligament_names) - len(shown)
        title = "Ligament tensions: the robot's estimate (model at the estimated foot pose)"
        if lig_true is not None:
            title += "\n(dashed: the simulated Exudyn foot)"
        ax.set_title(title + (f"; {slack} slack ligament(s) not shown" if slack else ""), fontsize=10)
        if shown:
            ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    mark(ax); ax.set_xlabel("time (s)"); ax.set_ylabel("tension (N)")
    save(fig, "ligament_tensions.png")
    return files


def model_mismatch(plan: dict, model, model_file=None) -> dict | None:
    """None if ``model`` is the one the plan was made with (equal data hashes), else what differs."""
    prov = plan.get("provenance", {})
    planned = prov.get("model_data_sha256")
    if planned == model.data_hash:
        return None
    return {"plan": {"model_data_sha256": planned, **(prov.get("model") or {})},
            "execute": {"model_data_sha256": model.data_hash, **model_provenance(model, model_file)}}


def _describe(side: dict) -> str:
    knee = side.get("knee_deg")
    return (f"model data {str(side.get('model_data_sha256'))[:12]}, knee {'?' if knee is None else f'{knee:g}'} deg, "
            f"model file {side.get('file') or 'none'}")


def run_execute(plan_path, out_dir, controller="impedance", mode="passive", iterations=1, model=None,
                robot_factory=None, capability=None, ilic_law="link", estimate_centre=False,
                ankle_offset_m=None, there_and_back=False, knee_deg=None, model_file=None,
                allow_model_mismatch=False, key_file=None, allow_unsigned=False, robot_url=None) -> dict:
    """``capability``: the simulated patient's (None: DEFAULT_CAPABILITY of the mode). ``model``
    (default: built from ``knee_deg`` and ``model_file`` for the plan's side) must be the plan's
    (see the module docstring) unless ``allow_model_mismatch``. ``key_file``: the station key
    (default: plans.signing.default_key_path); ``allow_unsigned``: run a plan that cannot be
    verified with it (see the module docstring). ``robot_url``: udp://HOST:PORT of a robot that speaks
    the link protocol (docs/robot_protocol.rst; None: the in-process simulated robot)."""
    from anklerehab.commands.signing import check_plan_signature
    from robot_interface.live_log import LiveLog
    from plans.format import read_plan_document, validate_plan
    from robot_interface.platform import default_platform
    from robot_interface.platform_dynamics import PlatformDynamics

    check_output_dir(out_dir)   # an impossible --out is found now, not after the motion
    plat = default_platform()
    document = read_plan_document(plan_path)
    signature = check_plan_signature(plan_path, document, key_file, allow_unsigned)
    plan = validate_plan(document, str(plan_path), platform=plat)
    dyn = PlatformDynamics(plat, plat.data.dynamics)
    if model is None:
        model = model_from_options(plan.get("side", "right"), knee_deg, model_file)
    mismatch = model_mismatch(plan, model, model_file)
    if mismatch is not None:
        text = (f"the plan {plan_path} was made with another model ({_describe(mismatch['plan'])}) than the one "
                f"given ({_describe(mismatch['execute'])})")
        if not allow_model_mismatch:
            raise AnkleRehabError(f"{text}: its ligament costs and limits are that model's. Pass the --knee/--model "
                                  "the plan was made with, re-plan, or --allow-model-mismatch")
        log.warning("%s; running anyway (--allow-model-mismatch)", text)
    settings = ExecutionSettings(controller=controller, mode=mode, iterations=iterations, ilic_law=ilic_law,
                                 estimate_centre=estimate_centre, there_and_back=there_and_back,
                                 **sim_strap_settings())
    cap = DEFAULT_CAPABILITY[mode] if capability is None else capability
    if robot_factory is None:
        robot_factory = make_simulated_robot if robot_url is None else network_robot_factory(robot_url)
    driver = robot_factory(plat, dyn, plan, model, capability=cap, iterations=iterations,
                           ankle_offset_m=ankle_offset_m, there_and_back=there_and_back)
    live = LiveLog(Path(out_dir) / LIVE_LOG)    # on disk as the run goes (a killed executor keeps it)
    try:
        res = execute(plan, driver, plat, dyn, settings, model=model, recorder=live)   # refuses before motion if outside
    finally:
        live.close()
        if hasattr(driver, "close"):
            driver.close()     # a network robot gets its STOP: the orderly end is its compliant hold
    with output_folder(out_dir) as out:   # removed again if writing the results fails
        return _write_results(res, out, plan_path, signature, cap, model, model_file, mismatch,
                              link=driver.link_report() if hasattr(driver, "link_report") else None,
                              live_log=LIVE_LOG if live.rows else None)


def _write_results(res, out: Path, plan_path, signature, cap, model, model_file, mismatch, link=None,
                   live_log=None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    summary = res.summary()
    summary["live_log"] = live_log
    if link is not None:
        summary["robot_link"] = link
    summary["plan"] = str(plan_path)
    summary["signature"] = signature
    summary["patient_capability"] = float(cap)
    summary["model"] = {"model_data_sha256": model.data_hash, **model_provenance(model, model_file)}
    if mismatch is not None:
        summary["model_mismatch"] = mismatch
    summary["plots"] = _plots(out, res.log, model.ligament_names)
    buf = io.BytesIO()
    np.savez_compressed(buf, **res.log)
    with atomic_write(out / "log.npz", "wb") as fh:
        fh.write(buf.getvalue())
    summary["log"] = "log.npz"
    write_json_atomic(out / "summary.json", summary)
    return summary


def register(group) -> None:
    from anklerehab.commands.signing import key_option

    @group.command("execute")
    @click.argument("plan", type=click.Path(dir_okay=False))
    @click.option("--sim", is_flag=True, help="Run on the simulated robot in this process.")
    @click.option("--robot", "robot_url", default=None, metavar="udp://HOST:PORT",
                  help="Run on the robot at this address over the link protocol (docs/robot_protocol.rst): a "
                       "controller that speaks it, or `anklerehab robot serve --sim`.")
    @click.option("--controller", type=click.Choice(CONTROLLERS), default="impedance", show_default=True)
    @click.option("--mode", type=click.Choice(MODES), default="passive", show_default=True)
    @click.option("--iterations", type=int, default=1, show_default=True,
                  help="Repetitions of the exercise (there and back if the plan does not end where it starts; "
                       "ilic learns between them).")
    @click.option("--capability", type=float, default=None,
                  help="Simulated patient's capability 0 (relaxed) .. 1 (healthy); default by mode: passive 0, "
                       "assisted 0.5, active 1, resistive 1.")
    @click.option("--ilic-law", type=click.Choice(("link", "actuator", "both")), default="link", show_default=True,
                  help="ILIC learning law: (13) link side, (18) actuator side, or both.")
    @click.option("--there-and-back", is_flag=True, help="Run the plan and then back to its start (a closed repetition).")
    @click.option("--estimate-centre", is_flag=True,
                  help="Estimate the ankle's centre of rotation online (inclinometer + lengths, thesis 8.4.2).")
    @click.option("--ankle-offset-mm", default=None,
                  help="Simulation: the true ankle centre minus the robot's nominal one, x,y,z in mm.")
    @click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True, help="Output folder.")
    @model_options
    @click.option("--allow-model-mismatch", is_flag=True,
                  help="Run a plan made with another model than --knee/--model give (default: refused).")
    @key_option
    @click.option("--allow-unsigned", is_flag=True,
                  help="Run a plan that cannot be verified with the station key (unsigned, another station's "
                       "key, no key), with a warning. A plan changed after it was signed is refused regardless.")
    @click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
    def execute_cmd(plan, sim, robot_url, controller, mode, iterations, capability, ilic_law, there_and_back, estimate_centre,
                    ankle_offset_mm, out_dir, knee_deg, model_file, allow_model_mismatch, key_file, allow_unsigned,
                    as_json):
        """Execute an exported exercise plan (PLAN.json) on the robot.

        The plan must be signed with the station key (`anklerehab sign`), unless --allow-unsigned,
        and inside the robot's envelope; the output folder writable: all checked before any motion.
        The model (--knee, --model: the simulated foot, the ligament tensions) must be the one the
        plan was made with, unless --allow-model-mismatch."""
        if sim == (robot_url is not None):
            raise AnkleRehabError("execute: pass either --sim (the simulated robot in this process) or "
                                  "--robot udp://HOST:PORT (a robot over the link protocol)"
                                  + (", not both" if sim else ""))
        if robot_url is not None:
            from robot_interface.protocol import parse_robot_url
            parse_robot_url(robot_url)
        check_knee(knee_deg)
        if capability is not None and not (np.isfinite(capability) and 0.0 <= capability <= 1.0):
            raise AnkleRehabError(f"--capability = {capability}: allowed [0, 1]")
        if not 1 <= iterations <= 50:
            raise AnkleRehabError(f"--iterations = {iterations}: allowed 1..50")
        offset = None
        if ankle_offset_mm is not None:
            try:
                offset = [float(v) * 1e-3 for v in ankle_offset_mm.split(",")]
            except ValueError:
                offset = []
            if len(offset) != 3 or not all(np.isfinite(offset)) or max(abs(v) for v in offset) > 0.05:
                raise AnkleRehabError(f"--ankle-offset-mm = {ankle_offset_mm!r}: need x,y,z in mm, each within +-50")
        summary = run_execute(plan, out_dir, controller, mode, iterations, capability=capability, ilic_law=ilic_law,
                              estimate_centre=estimate_centre, ankle_offset_m=offset, there_and_back=there_and_back,
                              knee_deg=knee_deg, model_file=model_file, allow_model_mismatch=allow_model_mismatch,
                              key_file=key_file, allow_unsigned=allow_unsigned, robot_url=robot_url)
        if as_json:
            from anklerehab.output import emit_json
            emit_json(summary)
        else:
            rms = summary["rms_error_deg"]
            sig = summary["signature"]
            signed = f"signed by {sig['signer']}, verified" if sig["verified"] else "signature NOT verified"
            click.echo(f"executed {plan}: RMS error x {rms['x']:.2f}, y {rms['y']:.2f}, z {rms['z']:.2f} deg; "
                       f"peak actuator force {summary['peak_actuator_force_N']:.1f} N; "
                       f"{len(summary['safety_events'])} safety event(s); plan {signed}; outputs in {out_dir}")
