"""``anklerehab calibrate DIR/assessment.csv --out personal.yaml``: fit the ankle model to an assessment.

The quasi-static holds of the recording (robot_interface.assessment) give poses and the joint moments
the robot applied; optimize.calibration fits the chosen parameters (default: every ligament's rest
length) by Ipopt, regularised toward the defaults, and reports per parameter the default, the fitted
value, its standard error and whether the data identify it. The fitted values are written in the
model-file form ``ligaments: {NAME: {FIELD: value}}`` with a provenance header, atomically.
"""
from __future__ import annotations

from pathlib import Path

import click

from anklecore.errors import AnkleRehabError
from anklecore.io import check_output_file, write_text_atomic
from anklerehab.commands.model_options import load_overrides, model_from_options, model_options


def calibration_data(csv_path, model):
    """(q, joint moments) at the quasi-static holds of an assessment recording, and the recording's
    pose history (optimize.calibration.PoseHistory: the ligaments relax along it)."""
    from optimize.calibration import PoseHistory
    from robot_interface.assessment import joint_moments, quasi_static_points, read_assessment_csv

    data = read_assessment_csv(csv_path)
    pts = quasi_static_points(data)
    if pts["q"].shape[0] < 2:
        raise AnkleRehabError(f"{csv_path}: {pts['q'].shape[0]} quasi-static hold(s); calibration needs at least 2")
    try:
        history = PoseHistory.from_recording(data["time_s"], data["q"], data["hold"])
    except AnkleRehabError as exc:
        raise AnkleRehabError(f"{csv_path}: {exc}") from None
    return pts["q"], joint_moments(model, pts["q"], pts["wrench"]), history


def _assessment_knee(csv_path) -> float | None:
    """The knee angle recorded in the assessment's summary (``assessment.json`` beside the CSV), if any."""
    import json

    summary = Path(csv_path).with_name("assessment.json")
    try:
        knee = json.loads(summary.read_text(encoding="utf-8")).get("knee_deg")
    except (OSError, ValueError, AttributeError):
        return None
    return float(knee) if isinstance(knee, (int, float)) else None


def run_calibrate(csv_path, out_path, parameters=None, model=None, base_overrides=None, relaxation: bool = True) -> dict:
    """Fit ``model`` (default: the default model) to the assessment; ``base_overrides``: the model
    file ``model`` was built from (its values are carried into the personal file); ``relaxation``:
    model the ligaments' relaxation along the recording (False: the holds are taken as steady state)."""
    from biomech.model import build_default_model
    from optimize.calibration import calibrate, personal_model_yaml

    check_output_file(out_path, "personal model file (--out)")
    model = model or build_default_model()
    q, Q, history = calibration_data(csv_path, model)
    res = calibrate(model, q, Q, parameters, history if relaxation else None)
    write_text_atomic(out_path, personal_model_yaml(res, source=str(csv_path), base=base_overrides,
                                                    knee_deg=float(model.param("knee_deg"))))
    out = res.as_dict()
    out["relaxation_modelled"] = bool(relaxation)
    out["output"] = str(out_path)
    return out


def register(group) -> None:
    @group.command("calibrate")
    @click.argument("csv_path", metavar="ASSESSMENT.csv", type=click.Path(dir_okay=False))
    @click.option("--parameters", default=None,
                  help="Comma-separated parameters to fit, ligaments.NAME.FIELD with FIELD rest_length_m, A_N or B "
                       "(default: every ligament's rest_length_m).")
    @click.option("--out", "out_path", type=click.Path(dir_okay=False), required=True, help="personal.yaml to write.")
    @click.option("--steady-state", is_flag=True,
                  help="Take every hold as steady state (holds much longer than the ligaments' ~1 s relaxation, "
                       "or moments from elsewhere); by default the tissue's relaxation along the recording is modelled.")
    @click.option("--json", "as_json", is_flag=True, help="Print the result as one JSON object.")
    @model_options
    def calibrate_cmd(csv_path, parameters, out_path, steady_state, as_json, knee_deg, model_file):
        """Fit the ankle model's parameters to a passive range-of-motion assessment.

        The fit starts from (and is regularised toward) the model given by --knee/--model, the model
        the robot ran the assessment with; the personal file written keeps that model file's values
        and the knee angle, so it can be used on its own."""
        names = tuple(p.strip() for p in parameters.split(",") if p.strip()) if parameters else None
        check_output_file(out_path, "personal model file (--out)")
        from anklecore.io import read_text

        read_text(csv_path, "assessment CSV")   # missing, unreadable or not UTF-8: refused before the model is built
        if knee_deg is None and model_file is None:
            knee_deg = _assessment_knee(csv_path)
        model = model_from_options(knee_deg=knee_deg, model_file=model_file)
        s = run_calibrate(csv_path, out_path, names, model=model, base_overrides=load_overrides(model_file),
                          relaxation=not steady_state)
        if as_json:
            from anklerehab.output import emit_json
            emit_json(s)
            return
        click.echo(f"calibrated {s['points']} quasi-static poses: rms residual {s['rms_residual_Nm']:.3f} N m "
                   f"(defaults {s['rms_residual_default_Nm']:.3f} N m), Ipopt {s['status']}; wrote {Path(out_path)}")
        for n, p in s["parameters"].items():
            click.echo(f"  {n:34s} default {p['default']:.5g} fitted {p['fitted']:.5g} std {p['std']:.2g} "
                       f"{'identifiable' if p['identifiable'] else 'NOT identifiable'}")
