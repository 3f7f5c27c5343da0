"""Calibration of the ankle model (optimize/calibration.py) on synthetic data from the model itself:
known rest-length perturbations plus noise are recovered; the CLI writes personal.yaml and refuses
bad input with one error line."""
from __future__ import annotations

import json
import math

import casadi
import numpy as np
import pytest
import yaml

from optimize.calibration import (IDENTIFIABLE_REL_STD, SOLVED, CalibrationProblem, default_parameters, holding_moments,
                                  model_param_name, personal_model_yaml)

#: the perturbed test patient: 4 % longer rest lengths of four ligaments, each the main ligamentous
#: restraint of one assessed direction (PF: ATaFL, inversion: CFL, eversion: TaNL, PF + eversion: TiNL)
PERTURBED = {"ATaFL": 1.04, "CFL": 1.04, "TaNL": 1.04, "TiNL": 1.04}
DIRS = np.array([(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)], float)


def perturbed_p(model, factors=PERTURBED):
    p = model.p_nominal.copy()
    for lig, f in factors.items():
        p[model.param_index(model_param_name(f"ligaments.{lig}.rest_length_m"))] *= f
    return p


def staircase_poses(model, top_deg=28.0, step_deg=4.0, moment_limit=15.0):
    """The assessment's poses: staircases along the eight directions, each ending at the
    assessment's moment limit (for the default and the perturbed patient)."""
    U = DIRS / np.linalg.norm(DIRS, axis=1, keepdims=True)
    q = np.vstack([u * a for u in U for a in np.radians(np.arange(step_deg, top_deg + 1e-9, step_deg))])
    q = np.clip(q, model.q_lower, model.q_upper)
    M = np.maximum(np.abs(holding_moments(model, q)).max(axis=1),
                   np.abs(holding_moments(model, q, perturbed_p(model))).max(axis=1))
    return q[M < moment_limit]


@pytest.fixture(scope="module")
def synthetic(model):
    rng = np.random.default_rng(3)
    q = staircase_poses(model)
    p_true = perturbed_p(model)
    Q = holding_moments(model, q, p_true) + rng.normal(0.0, 0.05, q.shape)
    res = CalibrationProblem(model, q, Q, default_parameters(model)).solve()
    return q, p_true, res


def test_parameter_names_map_to_the_model(model):
    i = model.param_index(model_param_name("ligaments.CFL.rest_length_m"))
    assert math.isclose(model.p_nominal[i], model.param(model.param_names[i]))
    assert model.param_names[model.param_index(model_param_name("ligaments.CFL.A_N"))] != model.param_names[i]
    from anklecore.errors import AnkleRehabError
    with pytest.raises(AnkleRehabError, match="ligaments.NAME.FIELD"):
        model_param_name("CFL.rest_length_m")


def test_synthetic_perturbation_is_recovered(model, synthetic):
    q, p_true, res = synthetic
    assert res.status in SOLVED
    # the fit explains the data down to the noise (0.05 N m), the defaults do not
    assert res.rms_residual_Nm < 0.08 < 0.5 < res.rms_residual_default_Nm
    ident = dict(zip(res.names, res.identifiable))
    # the main restraints of PF and eversion are taut well below the 15 N m moment limit: identified.
    # Inversion is shared by CFL, LTaCL and ATCL, and the longer CFL is taut at fewer poses: its data
    # std is about 1 %, at the threshold (it is still fitted to ~0.5 %: checked below if identified)
    for lig in ("ATaFL", "TaNL", "TiNL"):
        assert ident[f"ligaments.{lig}.rest_length_m"], lig
    for name, d, f, s, ok in zip(res.names, res.default, res.fitted, res.std, res.identifiable):
        true = p_true[model.param_index(model_param_name(name))]
        if not ok:
            continue
        err0, err = abs(d - true), abs(f - true)
        if err0 > 0:
            assert err < 0.25 * err0, (name, err0, err)
        else:                                  # unperturbed: the fit invents no change of 1 %
            assert err < 0.01 * d, (name, err)
        assert err < 4 * s + 1e-9, (name, err, s)    # the standard error covers the actual error
    # a ligament slack over the whole range has no effect on the data: not identifiable, left at default
    slack = "ligaments.ATiTL.rest_length_m"
    k = res.names.index(slack)
    assert not res.identifiable[k] and res.data_rel_std[k] > IDENTIFIABLE_REL_STD
    assert math.isclose(res.fitted[k], res.default[k], rel_tol=5e-3)   # noise moves it a hair, far inside its prior


def test_synthetic_holding_moments_approach_the_patient(model, synthetic):
    _, p_true, res = synthetic
    poses = np.radians([[20.0, 0.0], [0.0, 20.0], [0.0, -15.0]])   # PF, INV, EV
    true = holding_moments(model, poses, p_true)
    before = np.abs(holding_moments(model, poses) - true).max(axis=1)
    after = np.abs(holding_moments(model, poses, res.p_fitted) - true).max(axis=1)
    assert np.all(before > 0.3) and np.all(after < 0.25 * before), (before, after)


def test_personal_yaml_is_the_model_file_form(synthetic, tmp_path):
    _, _, res = synthetic
    text = personal_model_yaml(res, source="x/assessment.csv", date="2024-01-01")
    assert text.startswith("#") and "x/assessment.csv" in text and "rms fit residual" in text
    data = yaml.safe_load(text)
    for name, f in zip(res.names, res.fitted):
        _, lig, field = name.split(".")
        assert math.isclose(data["ligaments"][lig][field], f, rel_tol=1e-7)


def _write_synthetic_csv(path, model, q, Q):
    """An assessment recording whose holds carry exactly the joint moments Q: the robot's wrench is a
    pure moment M with G(q)[0; M] = Q (minimum norm)."""
    from robot_interface.assessment import CSV_COLUMNS

    G = np.asarray(model.f_wrench_map.map(q.shape[0])(q.T)).reshape(2, q.shape[0], 6).transpose(1, 0, 2)
    rows = []
    for h, (qi, Qi, Gi) in enumerate(zip(q, Q, G)):
        M = np.linalg.pinv(Gi[:, 3:]) @ Qi
        for j in range(3):
            rows.append([0.003 * (3 * h + j), 0, 0, 0, *qi, 0, 0, 0, *M, "DF", h])
    with open(path, "w") as fh:
        fh.write(",".join(CSV_COLUMNS) + "\n")
        for r in rows:
            fh.write(",".join(str(v) for v in r) + "\n")


def test_calibrate_cli_on_a_recording(model, tmp_path, capsys):
    from anklerehab.cli import main

    rng = np.random.default_rng(5)
    q = staircase_poses(model)
    Q = holding_moments(model, q, perturbed_p(model, {"CFL": 1.04, "TaNL": 1.04})) + rng.normal(0.0, 0.03, q.shape)
    csv = tmp_path / "assessment.csv"
    _write_synthetic_csv(csv, model, q, Q)
    out = tmp_path / "personal.yaml"
    names = "ligaments.CFL.rest_length_m,ligaments.TaNL.rest_length_m,ligaments.ATiTL.rest_length_m"
    # the synthetic holds are steady-state moments by construction (6 ms long, no motion between them)
    main(["calibrate", str(csv), "--parameters", names, "--out", str(out), "--steady-state", "--json"])
    s = json.loads(capsys.readouterr().out)
    assert s["status"] in SOLVED and s["points"] == q.shape[0] and not s["relaxation_modelled"]
    P = s["parameters"]
    assert set(P) == set(names.split(","))
    for lig in ("CFL", "TaNL"):
        p = P[f"ligaments.{lig}.rest_length_m"]
        err = abs(p["fitted"] - 1.04 * p["default"])
        assert p["identifiable"] and err < 0.25 * 0.04 * p["default"] and err < 3 * p["std"], (lig, p)
    assert not P["ligaments.ATiTL.rest_length_m"]["identifiable"]
    assert yaml.safe_load(out.read_text())["ligaments"]["TaNL"]["rest_length_m"] == pytest.approx(
        P["ligaments.TaNL.rest_length_m"]["fitted"], rel=1e-7)


@pytest.mark.parametrize("args, words", [
    (["--parameters", "ligaments.NOPE.rest_length_m"], "NOPE"),
    (["--parameters", "CFL"], "ligaments.NAME.FIELD"),
])
def test_calibrate_cli_refuses_bad_input(model, tmp_path, capsys, args, words):
    from anklerehab.cli import main

    q = staircase_poses(model)[:4]
    csv = tmp_path / "assessment.csv"
    _write_synthetic_csv(csv, model, q, holding_moments(model, q))
    with pytest.raises(SystemExit) as e:
        main(["calibrate", str(csv), "--out", str(tmp_path / "p.yaml"), *args])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and words in err and "Traceback" not in err
    assert not (tmp_path / "p.yaml").exists()


def test_calibrate_cli_refuses_a_bad_csv(tmp_path, capsys):
    from anklerehab.cli import main

    bad = tmp_path / "a.csv"
    bad.write_text("time_s,x\n0,1\n")
    with pytest.raises(SystemExit) as e:
        main(["calibrate", str(bad), "--out", str(tmp_path / "p.yaml")])
    assert e.value.code == 2 and "header must be" in capsys.readouterr().err


def test_patient_model_file_and_rest_length_factors(tmp_path, model):
    """``assess --patient FILE``: the simulated patient is the model file's model, and a
    ``--patient-rest-length`` factor acts on top of it; a bad file is refused before any motion."""
    from anklerehab.cli import main
    from anklerehab.commands.assess import patient_model

    f = tmp_path / "patient.yaml"
    cfl = model.param("ligaments.CFL.rest_length_m")
    f.write_text(f"ligaments: {{CFL: {{rest_length_m: {1.03 * cfl}}}}}\n")
    p = patient_model({"TaNL": 1.02}, model_file=f)
    assert p.param("ligaments.CFL.rest_length_m") == pytest.approx(1.03 * cfl)
    assert p.param("ligaments.TaNL.rest_length_m") == pytest.approx(1.02 * model.param("ligaments.TaNL.rest_length_m"))
    assert p.param("ligaments.ATaFL.rest_length_m") == model.param("ligaments.ATaFL.rest_length_m")
    bad = tmp_path / "bad.yaml"
    bad.write_text("ligaments: {CFLX: {rest_length_m: 0.02}}\n")
    with pytest.raises(SystemExit) as exc:
        main(["assess", "--sim", "--out", str(tmp_path / "out"), "--patient", str(bad)])
    assert exc.value.code == 2 and not (tmp_path / "out").exists()


def test_calibrate_with_a_model_file_and_knee_keeps_both(tmp_path, capsys):
    """``calibrate --model BASE --knee K``: the fit starts from BASE's model at knee K, and the
    personal file carries BASE's values and the knee, so it alone rebuilds that model plus the fit."""
    from anklerehab.cli import main
    from biomech.model import build_default_model, build_model_from_file, load_model_file

    base = tmp_path / "base.yaml"
    base.write_text("ligaments: {CFL: {A_N: 9.0}}\nmuscles: {SOL: {F_max_N: 3000}}\n")
    model = build_default_model(knee_angle_deg=30.0, overrides=load_model_file(base))
    q = staircase_poses(model)
    Q = holding_moments(model, q, perturbed_p(model, {"TaNL": 1.04}))
    csv = tmp_path / "assessment.csv"
    _write_synthetic_csv(csv, model, q, Q)
    out = tmp_path / "personal.yaml"
    main(["calibrate", str(csv), "--parameters", "ligaments.TaNL.rest_length_m", "--out", str(out),
          "--model", str(base), "--knee", "30", "--steady-state", "--json"])
    s = json.loads(capsys.readouterr().out)
    assert s["parameters"]["ligaments.TaNL.rest_length_m"]["default"] == pytest.approx(
        model.param("ligaments.TaNL.rest_length_m"))
    personal = build_model_from_file(out)
    assert personal.param("knee_deg") == pytest.approx(30.0)
    assert personal.param("ligaments.CFL.A_N") == pytest.approx(9.0)
    assert personal.param("muscles.SOL.F_max_N") == pytest.approx(3000.0)
    assert personal.param("ligaments.TaNL.rest_length_m") == pytest.approx(
        1.04 * model.param("ligaments.TaNL.rest_length_m"), rel=2e-3)


def test_relaxation_during_short_holds_is_modelled(model):
    """Synthetic recording: 5 deg steps (0.25 s ramps, 1.2 s holds) in inversion and in plantarflexion,
    the 'measured' moments the perturbed patient's tissue carries at the end of each hold (its
    viscoelastic state along the recording, biomech.relaxation). With the recording the rest lengths
    come back; with the steady state alone the short holds read as stiffer tissue, a bias."""
    from biomech.relaxation import state_history
    from optimize.calibration import PoseHistory

    period, ramp, hold = 0.003, 0.25, 1.2
    t, q, hold_id, k = [0.0], [np.zeros(2)], [-1], 0
    for u in ((0.0, 1.0), (1.0, 0.0)):
        for a in np.radians([5.0, 10.0, 15.0, 20.0]):
            start = q[-1]
            end = a * np.asarray(u)
            for s in np.linspace(0.0, 1.0, round(ramp / period) + 1)[1:]:
                t.append(t[-1] + period); q.append(start + (end - start) * (0.5 - 0.5 * math.cos(math.pi * s)))
                hold_id.append(-1)
            n_hold = round(hold / period)
            for j in range(n_hold):
                t.append(t[-1] + period); q.append(end); hold_id.append(k if j >= 0.7 * n_hold else -1)
            k += 1
        for s in np.linspace(0.0, 1.0, round(0.5 / period) + 1)[1:]:      # back to neutral
            t.append(t[-1] + period); q.append(q[-1] * (1 - s) + 0 * s); hold_id.append(-1)
    t, q, hold_id = np.array(t), np.array(q), np.array(hold_id)
    p_true = perturbed_p(model, {"CFL": 1.04, "TiNL": 1.04})
    _, _, Q_int = state_history(model, t, q, casadi.DM(p_true))
    Q_int = np.asarray(Q_int).T
    ids = np.unique(hold_id[hold_id >= 0])
    q_pts = np.array([q[hold_id == i].mean(axis=0) for i in ids])
    Q_meas = np.array([-Q_int[hold_id == i].mean(axis=0) for i in ids])
    names = ("ligaments.CFL.rest_length_m", "ligaments.TiNL.rest_length_m")
    truth = np.array([p_true[model.param_index(n)] for n in names])
    history = PoseHistory.from_recording(t, q, hold_id)
    with_history = CalibrationProblem(model, q_pts, Q_meas, names, history).solve()
    steady_only = CalibrationProblem(model, q_pts, Q_meas, names).solve()
    err_history = np.abs(with_history.fitted / truth - 1)
    err_steady = np.abs(steady_only.fitted / truth - 1)
    assert np.all(err_history < 0.002), err_history            # 4 % perturbations, recovered to 0.2 %
    assert err_steady.max() > 2 * err_history.max() and err_steady.max() > 0.003, (err_steady, err_history)
    assert np.all(steady_only.fitted < with_history.fitted)     # the bias: shorter, i.e. stiffer tissue
