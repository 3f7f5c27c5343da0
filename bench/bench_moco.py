"""Same-problem race against OpenSim Moco (issue 12 part 4): ``python -m bench moco``.

The problem (optimize.torque_collocation; docs/opensim.rst "Moco race"): the default model exported
to OpenSim (biomech.opensim_export), driven by one ideal torque per coordinate, rest to rest from
(0, 0) to (20, 10) deg (θa, θs) in 1 s, N = 20 trapezoidal mesh intervals (``python -m
bench.bench_moco N`` for another N; Moco needs minutes already at 20), |q̇| ≤ 10 rad/s,
|τ| ≤ 100 N m, the model's range, minimise ∫ |τ|² dt. The muscles are left out on both sides:
the exported Millard curves are not ours (compare-osim: the relaxed generalised forces differ by up
to ~130 %), while ligaments, gravity and inertia agree to 1e-12. Moco: MocoCasADiSolver (its
defaults: limited-memory Hessian, finite-difference derivatives of the OpenSim model, its own
threads), in a child process (opensim's casadi cannot share ours). Ours: the same transcription in
CasADi + Ipopt, exact Hessian by AD of the model's own expressions, the exact ligament law (if
Ipopt fails at its kink: smoothed by a strain width of 3e-3 inside the NLP, as optimize.collocation
does; the printout says which). Both can start from the same guess
(straight line at constant speed, zero torque) with the same tolerance (1e-6), and both solutions
are scored by the same law: J = trapz(|τ|², t) on the mesh. Times: Moco's solver duration (its
own clock, inside the child) and ours (solve; the NLP build printed apart).

Measured (2 cores, N = 20, 2026-12-22): Moco 13.8 s, 363 iterations; ours from the straight line
0.71 s, 15 iterations. From the same straight-line guess the two reach different local optima (the
foot on its ligaments is a lightly damped oscillator and the least-effort motion swings with it):
J Moco 0.0039964, ours 0.0041359 (+3.5 %). So ours starts from its own solution on an N = 8 mesh
(``COARSE_INTERVALS``; its build and solve are in our times): 0.76 s, 21 iterations (build 1.22 s),
J 0.0040148, +0.46 % from Moco's, the optimum ours also reaches when started from Moco's solution;
18x on the solve, 7x with our builds. At N = 8 (tests/test_moco_race.py) both reach the
same optimum from the straight line (J within 2 %, paths within 0.2 deg)."""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = Path(__file__).with_name("moco_child.py")
START_DEG, TARGET_DEG, DURATION_S, V_MAX, TAU_MAX, TOL = (0.0, 0.0), (20.0, 10.0), 1.0, 10.0, 100.0, 1e-6


def muscles_off(model) -> np.ndarray:
    """The model's parameters with every muscle's F_max at 1e-9 N (no muscle force; see the docstring)."""
    return model.with_params({f"muscles.{n}.F_max_N": 1e-9 for n in model.muscle_names})


def moco_solve(model, osim_path, n_intervals: int, hessian: str = "limited-memory", parallel=None,
               timeout_s: float = 3600.0) -> dict:
    """Moco's solution of the race problem (states and controls mapped to our θa, θs and τ)."""
    from biomech.opensim_export import coordinate_paths, to_opensim_coordinates

    paths = coordinate_paths(model.side)
    lo_o = to_opensim_coordinates(model.q_upper) * np.array([1.0, 0.0]) + np.array([0.0, model.q_lower[1]])
    hi_o = to_opensim_coordinates(model.q_lower) * np.array([1.0, 0.0]) + np.array([0.0, model.q_upper[1]])
    req = {"osim": str(osim_path), "coordinates": [paths["ankle"], paths["subtalar"]], "tau_max": TAU_MAX,
           "duration_s": DURATION_S, "q_lower": lo_o.tolist(), "q_upper": hi_o.tolist(),
           "start": to_opensim_coordinates(np.deg2rad(START_DEG)).tolist(),
           "target": to_opensim_coordinates(np.deg2rad(TARGET_DEG)).tolist(), "v_max": V_MAX,
           "muscles": list(model.muscle_names), "n_intervals": int(n_intervals), "tol": TOL, "max_iter": 3000,
           "hessian": hessian, "parallel": parallel}
    with tempfile.TemporaryDirectory() as tmp:
        rp = Path(tmp) / "request.json"
        rp.write_text(json.dumps(req), encoding="utf-8")
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, str(CHILD), str(rp)], capture_output=True, text=True, timeout=timeout_s)
        wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f"Moco child failed ({res.returncode}): {res.stderr.strip()[-500:]}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    sign = np.array([-1.0, 1.0])  # ankle_angle = -θa
    S, C = out["states"], out["controls"]
    names = [p.rsplit("/", 1)[-1] for p in (paths["ankle"], paths["subtalar"])]
    out["q"] = np.c_[[S[f"{p}/value"] for p in (paths["ankle"], paths["subtalar"])]].T * sign
    out["qdot"] = np.c_[[S[f"{p}/speed"] for p in (paths["ankle"], paths["subtalar"])]].T * sign
    out["tau"] = np.c_[[C[f"/forceset/tau_{n}"] for n in names]].T * sign
    out["t"] = np.asarray(out["time"])
    out["process_wall_s"] = wall
    return out


def ours_solve(model, n_intervals: int, smoothing: float = 3e-3, guess=None, coarse_intervals: int = 0):
    """Ours on N intervals: from ``guess`` or the straight line, or (``coarse_intervals`` > 0) from its
    own solution on that coarser mesh (optimize.torque_collocation.solve_by_mesh_continuation)."""
    from optimize.torque_collocation import TorquePointToPoint, solve_by_mesh_continuation

    args = (np.deg2rad(START_DEG), np.deg2rad(TARGET_DEG), DURATION_S)
    bounds = dict(v_max=V_MAX, tau_max=TAU_MAX, p=muscles_off(model))
    if coarse_intervals:
        return solve_by_mesh_continuation(model, n_intervals, *args, coarse_intervals=coarse_intervals,
                                          ligament_smoothing=smoothing, tol=TOL, compiled=False, **bounds)
    pr = TorquePointToPoint(model, n_intervals, ligament_smoothing=smoothing, tol=TOL, compiled=False)
    return pr.solve(*args, guess=guess, **bounds)


#: ours starts from its own solution on this mesh (a smarter guess for the same NLP; Moco has none)
COARSE_INTERVALS = 8


def race(n_intervals: int = 20, osim_dir=None) -> dict:
    from biomech.model import build_default_model
    from biomech.opensim_export import export_osim
    from optimize.torque_collocation import effort

    model = build_default_model()
    with tempfile.TemporaryDirectory() as tmp:
        osim_path = Path(osim_dir or tmp) / "ankle.osim"
        export_osim(model, osim_path)
        moco = moco_solve(model, osim_path, n_intervals)
    coarse = COARSE_INTERVALS if n_intervals > COARSE_INTERVALS else 0
    ours = ours_solve(model, n_intervals, smoothing=0.0, coarse_intervals=coarse)  # the exact law, as Moco's
    if not ours.success:  # the kink of the exact law at zero strain: the smoothed law inside the NLP
        ours = ours_solve(model, n_intervals, smoothing=3e-3, coarse_intervals=coarse)
    # ours from the straight line, as Moco starts (reported beside it)
    direct = ours_solve(model, n_intervals, smoothing=ours.ligament_smoothing) if coarse else ours
    # the same problem? ours started from Moco's solution: a local optimum of both stays where it is
    from_moco = ours_solve(model, n_intervals, smoothing=ours.ligament_smoothing,
                           guess=(moco["q"], moco["qdot"], moco["tau"]))
    return {"N": n_intervals, "ours": ours, "moco": moco, "ours_from_moco": from_moco, "ours_direct": direct,
            "J_ours": effort(ours.t, ours.tau), "J_moco": effort(moco["t"], moco["tau"])}


def main(n_intervals: int = 20) -> None:
    r = race(n_intervals)
    ours, moco = r["ours"], r["moco"]
    print(f"Moco race: (0, 0) -> (20, 10) deg in {DURATION_S:g} s, N = {r['N']} trapezoidal intervals, "
          "min integral |tau|^2 (muscles off on both sides)")
    print(f"  Moco {moco['opensim_version']} (MocoCasADiSolver): {moco['status']}, {moco['iterations']} iterations, "
          f"solve {moco['solver_duration_s']:.2f} s (child process {moco['process_wall_s']:.1f} s)")
    start = (f"from its N = {ours.coarse_intervals} solution ({ours.coarse_iterations} of the iterations, its build "
             "and solve included)" if ours.coarse_intervals else "from the straight line")
    print(f"  ours (optimize.torque_collocation):   {ours.status}, {ours.iterations} iterations, "
          f"solve {ours.solve_time_s:.2f} s (NLP build {ours.build_time_s:.2f} s; ligament smoothing "
          f"{ours.ligament_smoothing:g}); {start}")
    print(f"  ratio Moco / ours (solve): {moco['solver_duration_s'] / ours.solve_time_s:.1f}x; "
          f"with our build: {moco['solver_duration_s'] / (ours.solve_time_s + ours.build_time_s):.1f}x")
    print(f"  cost J = trapz(|tau|^2): Moco {r['J_moco']:.6g} (its own objective {moco['objective']:.6g}), "
          f"ours {r['J_ours']:.6g}, difference {100 * (r['J_moco'] - r['J_ours']) / r['J_ours']:+.2f} %")
    print(f"  largest difference of the paths: {np.rad2deg(np.abs(moco['q'] - ours.q).max()):.3f} deg")
    d = r["ours_direct"]
    if d is not ours:
        print(f"  ours from the straight line (Moco's guess): {d.status}, {d.iterations} iterations, solve "
              f"{d.solve_time_s:.2f} s, J {d.cost:.6g} ({100 * (r['J_moco'] - d.cost) / d.cost:+.2f} % Moco vs it)")
    fm = r["ours_from_moco"]
    print(f"  ours started from Moco's solution: {fm.status}, {fm.iterations} iterations, J {fm.cost:.6g} "
          f"({100 * (fm.cost - r['J_moco']) / r['J_moco']:+.3f} % from Moco's), path moved "
          f"{np.rad2deg(np.abs(fm.q - moco['q']).max()):.4f} deg")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
