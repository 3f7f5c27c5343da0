"""``anklerehab assess --sim --out DIR``: the passive range-of-motion assessment on the simulated robot.

The relaxed simulated patient (capability 0) on the coupled Exudyn plant, with sensor noise on the
potentiometers and load cells; the robot's model is the default one. Writes ``DIR/assessment.csv``
(robot_interface.assessment.CSV_COLUMNS) and ``DIR/assessment.json`` (per direction: where it stopped,
why, the moment reached). ``--patient FILE`` (testing: a real robot has the real patient): the simulated
patient's model file; ``--patient-rest-length NAME=FACTOR`` scales one ligament's rest length on top
(the controller keeps the default model).
"""
from __future__ import annotations

import math
from pathlib import Path

import click

from anklecore.errors import AnkleRehabError
from anklecore.io import check_output_dir, output_folder, write_json_atomic
from anklerehab.commands.checks import Number
from anklerehab.commands.model_options import model_from_options, model_options

#: Newton tolerance of the assessment's plant: 1e-5 moves the angles by < 2e-4 deg over 1 s
#: (tests/test_plant_speed.py) and saves iterations over a long quasi-static run
ASSESS_NEWTON_TOLERANCE = 1e-5


def patient_model(factors: dict | None = None, side: str = "right", model_file=None, knee_deg: float | None = None):
    """The simulated patient's model: the default one, or a model file's (``--patient FILE``), with
    ligament rest lengths scaled by ``{NAME: FACTOR}`` on top (a model-file override each), at the
    knee angle ``knee_deg`` (None: the file's, else the default's)."""
    from biomech.model import build_default_model, load_model_file
    from biomech.parameters import ModelOverrides

    base_overrides = load_model_file(model_file) if model_file is not None else ModelOverrides()
    base = build_default_model(side=side, knee_angle_deg=knee_deg, overrides=base_overrides or None)
    if not factors:
        return base
    items = {name: (value, src) for name, value, src in base_overrides.items}
    for name, f in factors.items():
        if name not in base.ligament_names:
            raise AnkleRehabError(f"--patient-rest-length {name}: unknown ligament; known {list(base.ligament_names)}")
        if not (math.isfinite(f) and 0.8 <= f <= 1.2):
            raise AnkleRehabError(f"--patient-rest-length {name}={f}: factor allowed [0.8, 1.2]")
        key = f"ligaments.{name}.rest_length_m"
        items[key] = (f * base.param(key), f"test patient: {f:g} x the rest length")
    overrides = ModelOverrides(tuple((k, v, src) for k, (v, src) in items.items()), path=str(model_file or ""),
                               subject=base_overrides.subject)
    return build_default_model(side=side, knee_angle_deg=knee_deg, overrides=overrides)


def assessment_robot(platform, dynamics, plan, patient, sensor_noise: float = 1.0, seed: int = 0):
    """The simulated robot of ``execute --sim`` (the coupled plant behind the inner force loop, a
    relaxed patient) with the patient's model ``patient`` and Gaussian sensor noise of
    ``sensor_noise`` x (10 um, 1 N) (robot_interface.driver.FaultSpec)."""
    from anklerehab.commands.execute import SIM_PLANT_STEP_S, SIM_STRAP_DAMPING, SIM_STRAP_STIFFNESS, make_simulated_robot
    from robot_interface.driver import FaultInjectingDriver, FaultSpec
    from robot_interface.plant import PlantConfig

    cfg = PlantConfig(bushing_stiffness=SIM_STRAP_STIFFNESS, bushing_damping=SIM_STRAP_DAMPING, step=SIM_PLANT_STEP_S,
                      newton_tolerance=ASSESS_NEWTON_TOLERANCE, side=plan.get("side", "right"))
    robot = make_simulated_robot(platform, dynamics, plan, patient, plant_config=cfg, capability=0.0)
    return FaultInjectingDriver(robot, FaultSpec(noise_scale=float(sensor_noise), seed=seed)) if sensor_noise > 0 else robot


def run_assess(out_dir, patient=None, settings=None, sensor_noise: float = 1.0, seed: int = 0, model=None) -> dict:
    """Run the assessment; ``patient``: the simulated patient's AnkleModel (None: the robot's)."""
    from biomech.model import build_default_model
    from robot_interface.assessment import AssessmentSettings, assessment_path, assessment_plan, run_assessment, write_assessment_csv
    from robot_interface.platform import default_platform
    from robot_interface.platform_dynamics import PlatformDynamics

    import dataclasses

    from anklerehab.commands.execute import sim_strap_settings

    check_output_dir(out_dir)
    settings = settings or AssessmentSettings()
    if settings.strap_stiffness is None:     # the simulated robot's foot plate (assumed, execute.py)
        settings = dataclasses.replace(settings, **sim_strap_settings())
    model = model or build_default_model()
    plat = default_platform()
    dyn = PlatformDynamics(plat, plat.data.dynamics)
    period = 0.003
    path = assessment_path(model, settings, period, plat)
    plan = assessment_plan(path, model, plat, settings, period)
    driver = assessment_robot(plat, dyn, plan, patient if patient is not None else model, sensor_noise, seed)
    res = run_assessment(driver, plat, dyn, model, settings, period, plan=plan, path=path)
    with output_folder(out_dir) as out:
        out.mkdir(parents=True, exist_ok=True)
        write_assessment_csv(out / "assessment.csv", res)
        return _write_summary(res, out, settings, sensor_noise, model)


def _write_summary(res, out: Path, settings, sensor_noise, model) -> dict:
    summary = res.summary()
    summary.update({"csv": "assessment.csv", "sensor_noise_scale": float(sensor_noise),
                    "knee_deg": float(model.param("knee_deg")), "model_data_sha256": model.data_hash,
                    "limits": {"moment_Nm": settings.moment_limit_Nm, "tension_N": settings.tension_limit_N,
                               "range_margin_deg": math.degrees(settings.range_margin)}})
    write_json_atomic(out / "assessment.json", summary)
    return summary


def _factors(items) -> dict:
    out = {}
    for it in items:
        name, sep, val = it.partition("=")
        try:
            out[name.strip()] = float(val) if sep else None
        except ValueError:
            out[name.strip()] = None
        if out[name.strip()] is None:
            raise AnkleRehabError(f"--patient-rest-length {it!r}: expected NAME=FACTOR, e.g. CFL=1.04")
        f = out[name.strip()]
        if not (math.isfinite(f) and 0.8 <= f <= 1.2):
            raise AnkleRehabError(f"--patient-rest-length {it!r}: factor allowed [0.8, 1.2]")
    return out


def register(group) -> None:
    @group.command("assess")
    @click.option("--sim", is_flag=True, help="Run on the simulated robot (the only driver available here).")
    @click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True, help="Output folder.")
    @click.option("--directions", default=None,
                  help="Comma-separated subset of PF,DF,INV,EV,PF_INV,PF_EV,DF_INV,DF_EV (default: all).")
    @click.option("--moment-limit", type=Number(0.5, 35.0, "N m"), default=None, help="Joint moment (N m) that ends a direction [15].")
    @click.option("--patient", "patient_file", type=click.Path(dir_okay=False), default=None,
                  help="Testing: a model file (YAML, `model info` keys) for the simulated patient; the robot keeps the default model.")
    @click.option("--patient-rest-length", "rest", multiple=True,
                  help="Testing: the simulated patient's ligament NAME has FACTOR x its default rest length (NAME=FACTOR).")
    @click.option("--sensor-noise", type=float, default=1.0, show_default=True,
                  help="Sensor noise scale (1: 10 um on the lengths, 1 N on the load cells).")
    @click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
    @model_options
    def assess_cmd(sim, out_dir, directions, moment_limit, patient_file, rest, sensor_noise, as_json, knee_deg,
                   model_file):
        """Passive range-of-motion assessment of the relaxed ankle (data for `anklerehab calibrate`).

        --knee/--model: the robot's model (its safety limits and the moments it reports); the
        simulated patient sits at the same knee angle."""
        from robot_interface.assessment import DIRECTIONS, AssessmentSettings

        if not sim:
            raise AnkleRehabError("assess: only the simulated robot is available; pass --sim")
        if not (math.isfinite(sensor_noise) and 0.0 <= sensor_noise <= 100.0):
            raise AnkleRehabError(f"--sensor-noise = {sensor_noise}: allowed [0, 100]")
        kw = {}
        if directions:
            names = tuple(d.strip().upper() for d in directions.split(",") if d.strip())
            bad = [d for d in names if d not in DIRECTIONS]
            if bad or not names:
                raise AnkleRehabError(f"--directions {directions!r}: allowed {','.join(DIRECTIONS)}")
            kw["directions"] = names
        if moment_limit is not None:
            kw["moment_limit_Nm"] = moment_limit
        settings = AssessmentSettings(**kw)
        factors = _factors(rest)
        check_output_dir(out_dir)
        model = model_from_options(knee_deg=knee_deg, model_file=model_file)
        knee = float(model.param("knee_deg"))
        patient = patient_model(factors, model_file=patient_file, knee_deg=knee) if (rest or patient_file) else None
        s = run_assess(out_dir, patient, settings, sensor_noise, model=model)
        if as_json:
            from anklerehab.output import emit_json
            emit_json(s)
            return
        click.echo(f"assessment: {s['quasi_static_holds']} quasi-static holds, {len(s['safety_events'])} safety "
                   f"event(s); data in {Path(out_dir) / 'assessment.csv'}")
        for name, d in s["directions"].items():
            pose, mom = d["stop_pose_deg"], d["moment_reached_Nm"]
            click.echo(f"  {name:7s} stopped by {d['stopped_by'] or '-':8s} at theta_a {pose['theta_a']:+6.1f}, theta_s "
                       f"{pose['theta_s']:+6.1f} deg; moment ankle {mom['ankle']:+6.2f}, subtalar {mom['subtalar']:+6.2f} N m")
