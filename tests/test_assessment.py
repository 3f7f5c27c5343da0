"""The passive range-of-motion assessment (robot_interface.assessment, ``anklerehab assess``) on the
coupled Exudyn plant, and the issue's must-show: a simulated patient with 4 % longer rest lengths of
four ligaments, assessed with sensor noise, is calibrated back (optimize.calibration).

One assessment (four directions, the test's short staircase) is shared by the plant tests."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from optimize.calibration import SOLVED, holding_moments, model_param_name
from robot_interface.assessment import (CSV_COLUMNS, DIRECTIONS, SHORT_ASSESSMENT, AssessmentSettings, assessment_path,
                                        quasi_static_points, read_assessment_csv)

#: four ligaments 4 % longer, each the main ligamentous restraint of an assessed direction
PERTURBED = {"ATaFL": 1.04, "CFL": 1.04, "TaNL": 1.04, "TiNL": 1.04}
#: shorter than the default assessment (fewer, larger steps, shorter holds) to keep the suite fast
TEST_SETTINGS = SHORT_ASSESSMENT


def test_path_is_a_staircase_out_and_a_ramp_back(model):
    st = AssessmentSettings()
    p = assessment_path(model, st)
    assert p.names == tuple(DIRECTIONS) and np.allclose(p.q[0], 0) and np.allclose(p.q[-1], 0)
    for d, name in enumerate(p.names):
        u = np.asarray(DIRECTIONS[name])
        sel = p.direction == d
        s = p.s[sel & p.outward]
        assert np.all(np.diff(s) >= -1e-12) and math.isclose(s[-1], p.s_max[d])   # monotone out to the range end
        back = p.s[p.return_start[d]:p.return_end[d]]
        assert np.all(np.diff(back) < 0) and back[-1] < 1e-9                       # monotone back to neutral
        assert np.allclose(p.q[sel], p.s[sel, None] * u[None, :])
        assert np.all(p.q[sel] >= model.q_lower + st.range_margin - 1e-9)
        assert np.all(p.q[sel] <= model.q_upper - st.range_margin + 1e-9)
        holds = np.unique(p.hold[sel & (p.hold >= 0)])
        assert holds.size == math.ceil(p.s_max[d] / st.step - 1e-9)               # one hold per step
        for h in holds:                                                           # at rest during a hold
            assert np.ptp(p.q[p.hold == h], axis=0).max() < 1e-12
    assert np.max(np.abs(p.qdot)) < 1.0


@pytest.fixture(scope="module")
def assessed(tmp_path_factory):
    from anklerehab.commands.assess import patient_model, run_assess

    out = tmp_path_factory.mktemp("assess")
    patient = patient_model(PERTURBED)
    summary = run_assess(out, patient, TEST_SETTINGS, sensor_noise=1.0)
    return out, summary, patient


def test_assessment_stops_on_its_own_limits_within_the_safety_envelope(assessed, model):
    out, s, patient = assessed
    assert s["safety_events"] == [] and not s["stopped_by_safety"] and s["completed"]
    assert json.loads((out / "assessment.json").read_text())["directions"] == s["directions"]
    for name, d in s["directions"].items():
        assert d["stopped_by"] in ("moment", "tension", "range"), (name, d)
        m = d["moment_reached_Nm"]
        if d["stopped_by"] == "moment":
            assert 15.0 <= max(abs(m["ankle"]), abs(m["subtalar"])) < 20.0
        assert d["quasi_static_holds"] >= 3
    # dorsiflexion ends on the moment limit before the range end (-37 deg)
    assert s["directions"]["DF"]["stopped_by"] == "moment" and -30 < s["directions"]["DF"]["stop_pose_deg"]["theta_a"] < -15
    data = read_assessment_csv(out / "assessment.csv")
    assert (out / "assessment.csv").read_text().splitlines()[0] == ",".join(CSV_COLUMNS)
    pts = quasi_static_points(data)
    assert pts["q"].shape[0] == s["quasi_static_holds"]
    # quasi-static: the measured joint moments at the holds are the patient's holding moments there
    from robot_interface.assessment import joint_moments
    Q = joint_moments(model, pts["q"], pts["wrench"])
    true = holding_moments(patient, pts["q"])
    assert np.sqrt(np.mean((Q - true) ** 2)) < 0.1 * np.sqrt(np.mean(true ** 2)) + 0.1


def _calibrate(assessed, capsys):
    from anklerehab.cli import main

    out, s, patient = assessed
    main(["calibrate", str(out / "assessment.csv"), "--out", str(out / "personal.yaml"), "--json"])
    return json.loads(capsys.readouterr().out)


def _errors(r, patient):
    """{name: (identifiable, default's relative error, fitted's relative error)}"""
    out = {}
    for name, p in r["parameters"].items():
        true = patient.p_nominal[patient.param_index(model_param_name(name))]
        out[name] = (p["identifiable"], abs(p["default"] - true) / p["default"], abs(p["fitted"] - true) / p["default"])
    return out


def test_calibration_recovers_the_perturbed_patient(assessed, model, capsys):
    import yaml

    out, s, patient = assessed
    r = _calibrate(assessed, capsys)
    assert r["status"] in SOLVED and r["rms_residual_Nm"] < 0.5 * r["rms_residual_default_Nm"]
    P, report = r["parameters"], _errors(r, patient)
    # the main restraints of plantarflexion (with eversion) and eversion are identified and their
    # 4 % perturbation is at least halved
    for lig in ("TaNL", "TiNL"):
        ident, err0, err = report[f"ligaments.{lig}.rest_length_m"]
        assert ident and err <= 0.5 * err0, (lig, report)
    for name, (ident, err0, err) in report.items():
        if ident and err0 == 0:
            # unperturbed: the measurement chain's bias leaks into ligaments correlated with the
            # perturbed ones, but no change as large as the perturbation is invented
            assert err < 0.04, (name, report[name])
    # a ligament slack over the whole assessed range is not identifiable and stays at its default
    p = P["ligaments.ATiTL.rest_length_m"]
    assert not p["identifiable"] and abs(p["fitted"] / p["default"] - 1) < 1e-3, p
    # the holding moments at a pose of each loaded direction: errors at least halved
    personal = yaml.safe_load((out / "personal.yaml").read_text())["ligaments"]
    p_fit = model.p_nominal.copy()
    for lig, fields in personal.items():
        p_fit[model.param_index(model_param_name(f"ligaments.{lig}.rest_length_m"))] = fields["rest_length_m"]
    poses = np.radians([[20.0, 0.0], [0.0, 20.0], [0.0, -15.0]])     # PF, INV, EV
    true = holding_moments(patient, poses)
    before = np.abs(holding_moments(model, poses) - true).max(axis=1)
    after = np.abs(holding_moments(model, poses, p_fit) - true).max(axis=1)
    assert np.all(after <= 0.5 * before), (before, after)


def test_every_identifiable_perturbation_is_halved(assessed, capsys):
    """The must-show. It failed for the CFL (4 % -> 2.1 %) while the foot-pose estimate modelled the
    foot's translation as a shift of the platform's centre of rotation, which at theta = 0 moves
    nothing (0.1 deg short at 20 deg inversion, 0.7 N of CFL tension)."""
    out, s, patient = assessed
    report = _errors(_calibrate(assessed, capsys), patient)
    for name, (ident, err0, err) in report.items():
        if ident and err0 > 0:
            assert err <= 0.5 * err0, (name, report[name])


@pytest.mark.parametrize("args, words", [
    (["--out", "X"], "--sim"),
    (["--sim", "--out", "X", "--patient-rest-length", "CFL"], "NAME=FACTOR"),
    (["--sim", "--out", "X", "--patient-rest-length", "NOPE=1.04"], "unknown ligament"),
    (["--sim", "--out", "X", "--directions", "UP"], "--directions"),
])
def test_assess_cli_refuses_bad_input(tmp_path, capsys, args, words):
    from anklerehab.cli import main

    args = [str(tmp_path / a) if a == "X" else a for a in args]
    with pytest.raises(SystemExit) as e:
        main(["assess", *args])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and words in err
