"""Moco's side of the race (bench/bench_moco.py), run as a child process: opensim's wheel bundles a
casadi that cannot share a process with ours, so this file imports only opensim.

    python moco_child.py REQUEST.json      prints one JSON object (the solution, times, iterations)

The problem (docs/opensim.rst "Moco race"): the exported model plus one CoordinateActuator per
coordinate (optimal force 1 N m, so the control is the torque), MocoControlGoal (∫ Σ u² dt), rest to rest between the two poses in
the given time, the coordinate and speed bounds given, the muscles removed (OpenSim's Millard
curves differ from ours, so both sides leave them out), MocoCasADiSolver with the trapezoidal
transcription on N mesh intervals, the same convergence tolerance as ours and the same initial
guess (the straight line at constant speed, zero torque).
"""
from __future__ import annotations

import json
import sys
import time


def _values(v) -> list[float]:
    """A SimTK Vector or VectorView as a list."""
    return [float(x) for x in v.to_numpy()]


def solve(req: dict) -> dict:
    import opensim as osim

    osim.Logger.setLevelString("warn")
    model = osim.Model(req["osim"])
    # the muscles are left out on both sides (their Millard curves are not ours: see docs/opensim.rst)
    fs = model.updForceSet()
    for m in req["muscles"]:
        fs.remove(fs.getIndex(m))
    coords = req["coordinates"]  # component paths of the two coordinates
    for path in coords:
        name = path.rsplit("/", 1)[-1]
        act = osim.CoordinateActuator(name)
        act.setName(f"tau_{name}")
        act.setOptimalForce(1.0)
        act.setMinControl(-req["tau_max"])
        act.setMaxControl(req["tau_max"])
        model.addForce(act)
    model.finalizeConnections()
    study = osim.MocoStudy()
    problem = study.updProblem()
    problem.setModel(model)
    T = float(req["duration_s"])
    problem.setTimeBounds(0.0, T)
    for path, lo, hi, q0, q1 in zip(coords, req["q_lower"], req["q_upper"], req["start"], req["target"]):
        problem.setStateInfo(f"{path}/value", [lo, hi], q0, q1)
        problem.setStateInfo(f"{path}/speed", [-req["v_max"], req["v_max"]], 0.0, 0.0)
    for path in coords:
        problem.setControlInfo(f"/forceset/tau_{path.rsplit('/', 1)[-1]}", [-req["tau_max"], req["tau_max"]])
    goal = osim.MocoControlGoal("effort")
    problem.addGoal(goal)
    solver = study.initCasADiSolver()
    solver.set_num_mesh_intervals(int(req["n_intervals"]))
    solver.set_transcription_scheme("trapezoidal")
    solver.set_optim_convergence_tolerance(float(req["tol"]))
    solver.set_optim_constraint_tolerance(float(req["tol"]))
    solver.set_optim_max_iterations(int(req["max_iter"]))
    solver.set_optim_hessian_approximation(req["hessian"])
    if req.get("parallel") is not None:
        solver.set_parallel(int(req["parallel"]))
    guess = solver.createGuess("bounds")
    n = guess.getNumTimes()
    times = _values(guess.getTime())
    for path, q0, q1 in zip(coords, req["start"], req["target"]):
        guess.setState(f"{path}/value", osim.Vector([q0 + (q1 - q0) * t / T for t in times]))
        guess.setState(f"{path}/speed", osim.Vector([(q1 - q0) / T] * n))
    for name in guess.getControlNames():
        guess.setControl(name, osim.Vector([0.0] * n))
    solver.setGuess(guess)
    t0 = time.perf_counter()
    sol = study.solve()
    wall = time.perf_counter() - t0
    if sol.isSealed():
        sol.unseal()
    ctrl = {name: _values(sol.getControl(name)) for name in sol.getControlNames() if "tau_" in name}
    states = {name: _values(sol.getState(name)) for name in sol.getStateNames()}
    return {"opensim_version": osim.GetVersion(), "success": bool(sol.success()), "status": sol.getStatus(),
            "iterations": int(sol.getNumIterations()), "objective": float(sol.getObjective()),
            "solver_duration_s": float(sol.getSolverDuration()), "solve_wall_s": wall,
            "time": _values(sol.getTime()), "controls": ctrl, "states": states}


def main(argv) -> int:
    try:
        import opensim  # noqa: F401
    except ImportError as exc:
        print(f"opensim not importable: {exc}", file=sys.stderr)
        return 1
    with open(argv[1], encoding="utf-8") as f:
        req = json.load(f)
    try:
        result = solve(req)
    except Exception as exc:  # noqa: BLE001 - reported to the parent
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
