"""CLI: ``anklerehab plan`` (optimal path -> exercise plan + plots) and ``anklerehab export``."""
from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
from pathlib import Path

import click
import numpy as np

from anklecore.errors import AnkleRehabError, SolverError
from anklerehab.commands.checks import Count, Number
from anklerehab.commands.model_options import check_knee, model_from_options, model_options, model_provenance

log = logging.getLogger(__name__)


def _pair(text: str, option: str) -> tuple[float, float]:
    try:
        a, s = (float(v) for v in text.split(","))
    except ValueError:
        raise AnkleRehabError(f"{option} = {text!r}: expected two angles in degrees, 'A,S'") from None
    if not (math.isfinite(a) and math.isfinite(s)):
        raise AnkleRehabError(f"{option} = {text!r}: angles must be finite")
    return math.radians(a), math.radians(s)


def _points(text: str, option: str) -> list[tuple[float, float]]:
    """'A,S;A,S;...' in degrees -> [(θa, θs) rad, ...]."""
    parts = [t for t in text.split(";") if t.strip()]
    if not parts:
        raise AnkleRehabError(f"{option} = {text!r}: expected one or more poses 'A,S;A,S' in degrees")
    return [_pair(t, option) for t in parts]


from plans.format import PLAN_DURATION_MAX_S  # noqa: E402  (a plan's longest duration)

#: the key-point spline's and the collocation's largest sizes the CLI accepts (larger ones take
#: minutes to hours and far more memory than a plan of PLAN_DURATION_MAX_S needs)
MAX_SEGMENTS = 20
MAX_INTERVALS = 2000

EXERCISES = ("point_to_point", "waypoints", "dorsi_plantar", "inversion_eversion", "circumduction", "hold")
DEFAULT_PEAK_SPEED_DEG_S = 20.0  # the default duration's peak path speed (also the spline method's)


def build_exercise(kind: str, start, end, duration=None, via=None, amplitude=None, hold_s=None, periodic=False):
    """The collocation exercise a ``plan`` command asks for (angles in rad, times in s). Without a
    duration, the move takes a minimum-jerk time law's duration at a 20 deg/s peak path speed over
    the waypoint polygon (at least 1 s); for ``hold`` that is the move and ``hold_s`` is added.
    Cycles start and end at rest at ``start`` unless ``periodic`` (periodic q, q̇: continuous
    repetitions, but the plan starts in motion)."""
    from optimize import collocation as C
    from optimize.spline_problem import min_jerk_duration

    if kind not in EXERCISES:
        raise AnkleRehabError(f"--exercise = {kind!r}: allowed {', '.join(EXERCISES)}")
    if via and kind != "waypoints":
        raise AnkleRehabError(f"--via is for --exercise waypoints, not {kind}")
    if amplitude is not None and kind not in C.CYCLE_KINDS:
        raise AnkleRehabError(f"--amplitude is for the cyclic exercises ({', '.join(C.CYCLE_KINDS)}), not {kind}")
    if hold_s is not None and kind != "hold":
        raise AnkleRehabError(f"--hold is for --exercise hold, not {kind}")
    if periodic and kind not in C.CYCLE_KINDS:
        raise AnkleRehabError(f"--periodic is for the cyclic exercises, not {kind}")

    def timed(points):
        if duration is not None:
            return float(duration)
        length = float(np.sum(np.linalg.norm(np.diff(np.asarray(points, float), axis=0), axis=1)))
        return max(1.0, min_jerk_duration(length, math.radians(DEFAULT_PEAK_SPEED_DEG_S)))

    if kind == "point_to_point":
        return C.point_to_point(start, end, timed([start, end]))
    if kind == "waypoints":
        if not via:
            raise AnkleRehabError("--exercise waypoints needs --via 'A,S;A,S' (the poses between --from and --to)")
        pts = [start, *via, end]
        return C.through_waypoints(pts, timed(pts))
    if kind == "hold":
        if hold_s is None or not (math.isfinite(hold_s) and hold_s > 0):
            raise AnkleRehabError(f"--exercise hold needs --hold T, the hold time in s (> 0), got {hold_s!r}")
        return C.hold_at_end_range(start, end, timed([start, end]), hold_s)
    # cyclic, about --from
    if amplitude is None:
        raise AnkleRehabError(f"--exercise {kind} needs --amplitude A,S in degrees")
    used = C.CYCLE_KINDS[kind]
    if any(not amplitude[i] > 0 for i in used):
        raise AnkleRehabError(f"--amplitude = {np.degrees(amplitude).round(3).tolist()} deg: "
                              f"{kind} needs a positive {' and '.join(('A', 'S')[i] for i in used)}")
    cycle = (C.cyclic if periodic else C.cycle_from_rest)(kind, amplitude, 1.0, centre=start)
    return dataclasses.replace(cycle, duration_s=timed(cycle.points))


def _load_limits(path, model):
    from optimize.collocation import load_limits_file

    return load_limits_file(path, model)


def _load_weights(path):
    from optimize.spline_problem import TABLE_6_3_WEIGHTS, load_weights_file

    return dict(TABLE_6_3_WEIGHTS) if path is None else load_weights_file(path)


def _plot_data(out: Path, problem, result, start, end, weights):
    """The numbers of the Fig 6.12a/b and 6.13 analogues (anklerehab.plan_plots) of a spline result."""
    from anklerehab.plan_plots import PathCurves, PlotData
    from optimize.spline import KeypointSpline

    model = problem.model
    wv = problem.parameters(start, end, weights)[4:4 + problem.n_w]
    paths = {}
    for label, P in {"initial": result.keypoints_initial, "optimal": result.keypoints}.items():
        mid, c, dg = problem.profile(P, start, end, weights)
        n = mid.shape[0]
        t_lig, _, _, _, M_a, M_s = model.f_static.map(n)(mid.T, np.repeat(np.asarray(model.p_nominal)[:, None], n, 1))
        t_lig = np.asarray(t_lig)
        paths[label] = PathCurves(
            spline_rad=KeypointSpline(P).evaluate(np.linspace(0, 1, 300)), keypoints_rad=np.asarray(P, float),
            gamma_rad=(np.arange(len(c)) + 0.5) * dg, cost=c,
            tensions_N={name: t_lig[i] for i, name in enumerate(model.ligament_names) if wv[i] > 0},
            moment_ankle_Nm=np.linalg.norm(np.asarray(M_a), axis=0),
            moment_subtalar_Nm=np.linalg.norm(np.asarray(M_s), axis=0))
    files = tuple(out.with_name(out.stem + suffix) for suffix in ("_path.png", "_cost.png", "_loads.png"))
    return PlotData(result.cost_initial, result.cost_final, paths, files)


def _plots(out: Path, problem, result, start, end, weights, worker=None):
    """Fig 6.12a/b and 6.13 analogues as PNG next to the plan (written once the plan is saved):
    rendered by ``worker`` (a plan_plots.PlotWorker sent the data earlier), or here when there is
    none or it failed."""
    from anklerehab import plan_plots

    if worker is not None and worker.sent:
        try:
            return plan_plots.write(worker.images())
        except (OSError, RuntimeError) as exc:
            log.debug("plot helper: %s; drawing in this process", exc)
    return plan_plots.write(plan_plots.render(_plot_data(out, problem, result, start, end, weights)))


@contextlib.contextmanager
def _plot_worker(wanted: bool):
    """A started plan_plots.PlotWorker when ``wanted`` (None if it cannot start: the figures are
    then drawn in this process), stopped on the way out whatever happened."""
    worker = None
    if wanted:
        from anklerehab.plan_plots import PlotWorker

        try:
            worker = PlotWorker()
        except OSError as exc:
            log.debug("plot helper not started (%s): drawing in this process", exc)
    try:
        yield worker
    finally:
        if worker is not None:
            worker.close()


def _log_iteration(iteration: int, objective: float, violation: float) -> None:
    log.info("collocation: iteration %d, objective %.6g, constraint violation %.1e", iteration, objective, violation)


def run_plan(start, end, method="spline", segments=4, duration=None, weights=None, out=None,
             period=None, model=None, platform=None, plots=True, exercise="point_to_point", via=None,
             amplitude=None, hold_s=None, limits=None, scheme="trapezoidal", intervals=None,
             free_time=False, periodic=False, model_file=None, progress=False, compiled=True,
             build_compiled=False, plot_worker=None) -> dict:
    """The ``plan`` command as a function: returns the JSON summary; writes the plan only on success.
    ``exercise`` other than point_to_point, ``limits`` (a collocation.Limits), ``scheme``,
    ``intervals`` and ``free_time`` are for the collocation method. ``model_file``: the model file
    ``model`` was built from (recorded in the plan's provenance, ``provenance.model``). ``progress``:
    log the collocation's Ipopt iterations (iteration, objective, constraint violation) as notices.
    ``compiled``: collocation through the generated C code of optimize.collocation_compiled, and
    the spline's integrand through generated C code, where this model's is on disk (the same NLPs;
    False: the symbolic ones);
    ``build_compiled``: compile the collocation's model library or the spline's integrand if this
    model has none yet (minutes, once per model; the default, as the CLI without ``--compile``: solve
    symbolically this time). ``plot_worker``: a started anklerehab.plan_plots.PlotWorker to render
    the spline's figures (the CLI starts it before it loads the model); by default one is started
    here when there are figures to draw."""
    from biomech.model import build_default_model
    from optimize import collocation as C
    from plans import format as PL
    from optimize import spline_problem as SP

    model = build_default_model() if model is None else model
    if platform is None:
        from robot_interface.platform import default_platform
        platform = default_platform()
    plat = platform
    period = PL.DEFAULT_CONTROL_PERIOD_S if period is None else period
    weights = SP.TABLE_6_3_WEIGHTS if weights is None else weights
    SP.weight_vector(model, weights)  # refuse bad weights before any work
    if method not in ("spline", "collocation"):
        raise AnkleRehabError(f"--method = {method!r}: allowed spline, collocation")
    if method == "spline":
        for given, option in ((exercise != "point_to_point", "--exercise " + str(exercise)), (limits is not None, "--limits"),
                              (scheme != "trapezoidal", "--scheme"), (intervals is not None, "--intervals"),
                              (free_time, "--free-time"), (periodic, "--periodic")):
            if given:
                raise AnkleRehabError(f"{option} needs --method collocation (the key-point spline of thesis 6.3 is "
                                      "a point-to-point path with its own constraints)")
    exercise_info = {"type": exercise, "method": method, "start_rad": list(start), "end_rad": list(end)}
    # the figures' helper process imports matplotlib while this one builds and solves
    with _plot_worker(plot_worker is None and plots and out is not None and method == "spline") as own:
        worker = own if plot_worker is None else plot_worker
        # every pose asked for must be in the model's range and the robot's reach, before any work
        asked = [("--from", start), ("--to", end)] + [(f"--via {k + 1}", v) for k, v in enumerate(via or [])]
        for option, pose in asked:
            model.check_pose(pose, option)
            problem_text = PL.outside_stroke([pose], model=model, platform=plat, what=option)
            if problem_text:
                raise AnkleRehabError(f"the robot cannot reach {problem_text}")
        if method == "spline":
            free_end = (False, True) if (np.allclose(start, SP.TABLE_6_3_START) and np.allclose(end, SP.TABLE_6_3_END)) else (False, False)
            settings = SP.SplineSettings(n_segments=segments, end_free=free_end)
            # the integrand as generated C code when this model's is on disk (or --compile builds it);
            # else the casadi integrand (the same cost and optimum, SplinePathProblem)
            problem = SP.SplinePathProblem(model, settings, compiled=compiled, build_missing=build_compiled)
            res = problem.solve(start, end, weights)
            summary = {"status": res.status, "success": res.success, "method": "spline",
                       "cost_initial": res.cost_initial, "cost_final": res.cost_final, "ratio": res.ratio,
                       "iterations": res.iterations, "solve_time_s": res.solve_time_s,
                       "end_deg": np.degrees(res.end_rad).tolist(), "keypoints_deg": np.degrees(res.keypoints).tolist()}
            if not res.success:
                raise SolverError(f"plan: the optimisation did not converge (Ipopt: {res.status}); no plan written")
            if worker is not None and plots and out is not None:  # drawn while the path is timed and the plan written
                worker.send(_plot_data(Path(out), problem, res, start, end, weights))
            T = duration if duration is not None else SP.min_jerk_duration(res.length_final_rad)
            t, q, qd, t_key = SP.timed_path(res.keypoints, T, period)
            motion = PL.actuator_motion(q, qd, model=model, platform=plat)  # also the plan's, below
            problem_text = PL.outside_stroke(q, model=model, platform=plat, what="the optimal path passes", motion=motion)
            if problem_text:  # the key-point NLP (thesis 6.3) knows the ankle, not the robot
                raise SolverError(f"plan: {problem_text}; no plan written. Collocation keeps the stroke: "
                                  "--method collocation")
            # the actuators' top speed: the default duration is lengthened to respect it (speeds scale
            # with 1/T along the same path); a duration asked for that needs more is refused
            speed = float(np.max(np.abs(motion[3])))
            if plat.speed_max is not None and speed > plat.speed_max:
                T_min = T * speed / plat.speed_max
                if duration is not None:
                    raise AnkleRehabError(f"--duration = {duration:g} s: the path needs an actuator speed of {speed:.4f} m/s, "
                                          f"above the actuators' top speed {plat.speed_max:g} m/s; allowed >= {T_min:.2f} s")
                log.info("duration %.2f s -> %.2f s: the path needs %.4f m/s of the actuators at %.2f s, above their "
                         "top speed %g m/s", T, 1.01 * T_min, speed, T, plat.speed_max)
                T = 1.01 * T_min
                t, q, qd, t_key = SP.timed_path(res.keypoints, T, period)
                motion = PL.actuator_motion(q, qd, model=model, platform=plat)
            impedance = PL.impedance_schedule(t_key)
            limits = {"end_tolerance_rad": list(settings.end_tolerance_rad), "proximity_rad": settings.proximity_rad}
            stats = dict(res.stats, cost_initial=res.cost_initial, cost_final=res.cost_final,
                         keypoints_rad=res.keypoints.tolist(), keypoints_initial_rad=res.keypoints_initial.tolist())
        else:
            motion = None
            ex = build_exercise(exercise, start, end, duration, via, amplitude, hold_s, periodic)
            limits = C.Limits() if limits is None else limits
            n_intervals = intervals if intervals is not None else max(8 * segments, 30, 10 * (len(ex.waypoints) - 1))
            settings = C.CollocationSettings(n_intervals=n_intervals, scheme=scheme, free_time=free_time)
            C.check_reachable(ex, limits, free_time, settings.duration_bounds_s)   # before any build or compile
            report = _log_iteration if progress else None
            if compiled:
                from optimize.collocation_compiled import compiled_problem
                problem = compiled_problem(model, plat, ex, settings, progress=report, build_missing=build_compiled)
            else:
                problem = C.CollocationProblem(model, plat, ex, settings)
                problem.progress = report
            res = problem.solve(ex, limits=limits, weights={k: v for k, v in weights.items()})
            # the cost of the straight-line minimum-jerk guess is the reference
            summary = {"status": res.status, "success": res.success, "method": "collocation", "exercise": exercise,
                       "scheme": scheme, "n_intervals": n_intervals, "free_time": bool(free_time),
                       "cost_initial": res.cost_initial, "cost_final": res.cost, "iterations": res.iterations,
                       "solve_time_s": res.solve_time_s, "end_deg": np.degrees(res.q[-1]).tolist(),
                       "waypoints_deg": np.degrees(ex.points).tolist(),
                       "exact_law": res.stats["exact_law"]}  # the optimum re-evaluated with the exact ligament law
            if not res.success:
                raise SolverError(f"plan: the optimisation did not converge (Ipopt: {res.status}); no plan written")
            t, q, qd = PL.resample(res.t, res.q, res.qdot, period)
            impedance = PL.impedance_schedule([0.0, t[-1]])
            limits = dict(limits.as_dict(), actuator_speed_max_m_s=res.stats["actuator_speed_max_m_s"])
            stats = dict(res.stats, cost=res.cost, cost_initial=res.cost_initial)
            exercise_info.update(waypoints_rad=ex.points.tolist(), cyclic=ex.cyclic,
                                 hold_s=ex.hold_fraction * res.duration_s, scheme=scheme, free_time=bool(free_time))
        plan = PL.build_plan(t, q, qd, model=model, platform=plat,
                             exercise=exercise_info,
                             limits=limits, weights=weights, solver=stats, control_period_s=period, impedance=impedance,
                             motion=motion, extra_provenance={"model": model_provenance(model, model_file)})
        if out is not None:
            PL.save_plan(plan, out)
            summary["plan"] = str(out)
            if plots and method == "spline":
                summary["plots"] = _plots(Path(out), problem, res, start, end, weights, worker)
        summary["duration_s"] = float(t[-1])
        summary["actuator_speed_peak_m_s"] = float(np.max(np.abs(plan["trajectory"]["actuator_velocities_m_s"])))
        summary["actuator_speed_max_m_s"] = plan["limits"].get("actuator_speed_max_m_s")
        return summary


def register(group) -> None:
    @group.command("plan")
    @click.option("--from", "from_", default="0,0", show_default=True,
                  help="start pose A,S in degrees (the centre of a cyclic exercise)")
    @click.option("--to", "to", default=None, help="target pose A,S in degrees  [default: 20,10; not for cyclic exercises]")
    @click.option("--method", type=click.Choice(["spline", "collocation"]), default="spline", show_default=True)
    @click.option("--exercise", type=click.Choice(EXERCISES), default="point_to_point", show_default=True,
                  help="collocation: the exercise type")
    @click.option("--via", default=None, help="waypoints: the poses between --from and --to, 'A,S;A,S' in degrees")
    @click.option("--amplitude", default=None, help="cyclic exercises: amplitudes A,S in degrees about --from")
    @click.option("--hold", "hold_s", type=Number(0.0, PLAN_DURATION_MAX_S, "s", low_open=True), default=None, help="hold: time in s held at --to after the move")
    @click.option("--periodic", is_flag=True,
                  help="cycles: periodic in angle and velocity (continuous repetitions; the plan starts in motion) "
                       "instead of rest to rest at --from")
    @click.option("--segments", type=Count(2, MAX_SEGMENTS), default=4, show_default=True, help="key-point segments")
    @click.option("--duration", type=Number(0.0, PLAN_DURATION_MAX_S, "s", low_open=True), default=None,
                  help="duration in s (of the move, for hold; default from a 20 deg/s peak speed)")
    @click.option("--weights", type=click.Path(dir_okay=False), default=None, help="YAML/JSON: element -> weight")
    @click.option("--limits", "limits_file", type=click.Path(dir_okay=False), default=None,
                  help="collocation: YAML limits (velocity_max_deg_s, acceleration_max_deg_s2, jerk_max_deg_s3, "
                       "actuator_force_max_N, ligament_force_max_N: {NAME: N}, range_deg: {ankle: [lo, hi], subtalar: [lo, hi]})")
    @click.option("--scheme", type=click.Choice(["trapezoidal", "hermite-simpson"]), default="trapezoidal",
                  show_default=True, help="collocation scheme")
    @click.option("--intervals", type=Count(4, MAX_INTERVALS), default=None, help="collocation intervals (default from the exercise)")
    @click.option("--free-time", is_flag=True, help="collocation: optimise the duration too (--duration is the first guess)")
    @click.option("--symbolic", is_flag=True,
                  help="solve the NLP through CasADi's symbolic functions instead of the generated, cached C code "
                       "(the same problem and optimum)")
    @click.option("--compile", "compile_", is_flag=True,
                  help="compile this model's planner code now if it has none (collocation: about 7 minutes and 3 GB of "
                       "memory, once per model; later plans with the model then solve in under a second; spline: its "
                       "path-cost integrand, a few minutes). Without it a model not compiled yet is solved "
                       "symbolically (the same optimum); once compiled, every plan uses the compiled code")
    @click.option("--out", type=click.Path(dir_okay=False), required=True, help="plan JSON to write")
    @model_options
    @click.option("--json", "as_json", is_flag=True, help="print a JSON summary")
    def plan_cmd(from_, to, method, exercise, via, amplitude, hold_s, periodic, segments, duration, weights,
                 limits_file, scheme, intervals, free_time, symbolic, compile_, out, knee_deg, model_file, as_json):
        """Optimal path (thesis 6.3 key-point spline, or direct collocation) -> exercise plan.

        The ligament costs and limits are those of the model (--knee, --model); the plan records
        the model's data hash, knee angle and model file, and ``execute`` checks them."""
        # the spline's figures are rendered by a helper process; started first, its matplotlib import
        # overlaps the model's loading and the solve
        with _plot_worker(method == "spline") as worker:
            from optimize.collocation import CYCLE_KINDS

            from anklecore.io import check_output_file

            check_knee(knee_deg)
            if duration is not None and hold_s is not None and duration + hold_s > PLAN_DURATION_MAX_S:
                raise AnkleRehabError(f"--duration + --hold = {duration + hold_s:g} s: a plan lasts at most "
                                      f"{PLAN_DURATION_MAX_S:g} s (plans.format.PLAN_DURATION_MAX_S)")
            check_output_file(out, "plan file (--out)")

            cyclic = exercise in CYCLE_KINDS
            if cyclic and to is not None:
                raise AnkleRehabError(f"--to is not used by the cyclic exercise {exercise} (it runs about --from)")
            start = _pair(from_, "--from")
            # default: inside the robot's workspace (the thesis's Table 6.3 target, 40,25, is not: foot X 47.8 deg)
            end = start if cyclic else _pair("20,10" if to is None else to, "--to")
            if duration is not None and not (math.isfinite(duration) and duration > 0):
                raise AnkleRehabError(f"--duration = {duration}: must be positive")
            if segments < 2:
                raise AnkleRehabError(f"--segments = {segments}: must be at least 2")
            if intervals is not None and intervals < 4:
                raise AnkleRehabError(f"--intervals = {intervals}: must be at least 4")
            via_points = _points(via, "--via") if via is not None else None
            amplitude_rad = _pair(amplitude, "--amplitude") if amplitude is not None else None
            weight_map = _load_weights(weights)
            model = model_from_options("right", knee_deg, model_file)
            limits = _load_limits(limits_file, model) if limits_file is not None else None
            summary = run_plan(start, end, method, segments, duration, weight_map, out, model=model,
                               exercise=exercise, via=via_points, amplitude=amplitude_rad,
                               hold_s=hold_s, limits=limits, scheme=scheme, intervals=intervals, free_time=free_time,
                               periodic=periodic, model_file=model_file, progress=not as_json,
                               compiled=not symbolic, build_compiled=compile_, plot_worker=worker)
        if as_json:
            from anklerehab.output import emit_json
            emit_json(summary)
        else:
            click.echo(f"{summary['status']}: cost {summary['cost_initial']} -> {summary['cost_final']}, "
                       f"{summary['iterations']} iterations, {summary['solve_time_s']:.3f} s; plan {out}")

    @group.command("export")
    @click.argument("plan_file", type=click.Path(dir_okay=False))
    @click.option("--format", "fmt", type=click.Choice(["mot", "sto", "ros2", "csv"]), required=True)
    @click.option("--out", type=click.Path(dir_okay=False), required=True)
    @click.option("--joints", type=click.Choice(["actuators", "ankle"]), default=None,
                  help="ros2: the robot's prismatic joints (default) or the ankle coordinates "
                       "(ankle_angle_r = -theta_a, subtalar_angle_r = theta_s, rad).")
    @click.option("--joint-names", default=None,
                  help="ros2: comma-separated names for the joints, as the controller knows them "
                       "(4 actuators or 2 ankle coordinates; default the plan's actuator names, as in `robot urdf`).")
    @click.option("--positions", type=click.Choice(["stroke", "length"]), default=None,
                  help="ros2 actuators: stroke from the retracted length (default; the URDF's zero) or absolute length (m).")
    @click.option("--json", "as_json", is_flag=True)
    def export_cmd(plan_file, fmt, out, joints, joint_names, positions, as_json):
        """Export a checked exercise plan to OpenSim .mot/.sto, ROS 2 JointTrajectory YAML or CSV.

        The ROS 2 file is a trajectory_msgs/JointTrajectory under a comment header that states the
        joints, units and the zero of the positions (docs/ros2.rst); `anklerehab robot urdf` writes
        the robot description with the same joint names and limits.
        """
        from anklecore.io import check_output_file
        from optimize.export import export_plan
        from plans.format import load_plan
        from plans.ros2 import parse_joint_names

        given = [opt for opt, v in (("--joints", joints), ("--joint-names", joint_names), ("--positions", positions))
                 if v is not None]
        if given and fmt != "ros2":
            raise AnkleRehabError(f"{', '.join(given)}: only for --format ros2, not --format {fmt}")
        if positions is not None and joints == "ankle":
            raise AnkleRehabError("--positions: applies to --joints actuators only (the ankle coordinates are angles in rad)")
        names = None
        if joint_names is not None:
            names = parse_joint_names(joint_names, "--joint-names", count=2 if joints == "ankle" else None)
        check_output_file(out, "export file (--out)")
        plan = load_plan(plan_file)
        options = {}
        if fmt == "ros2":
            options = {"joints": joints or "actuators", "positions": positions or "stroke"}
            if names is not None:
                expected = 2 if options["joints"] == "ankle" else len(plan["actuator_names"])
                if len(names) != expected:
                    raise AnkleRehabError(f"--joint-names: {len(names)} names given ({', '.join(names)}), expected "
                                          f"{expected} ({options['joints']} of {plan_file})")
                options["joint_names"] = names
        export_plan(plan, fmt, out, **options)
        if as_json:
            from anklerehab.output import emit_json
            emit_json({"status": "ok", "format": fmt, "out": str(out), "samples": len(plan["trajectory"]["time_s"]),
                       **({k: (list(v) if isinstance(v, tuple) else v) for k, v in options.items()})})
        else:
            click.echo(f"wrote {out}")

