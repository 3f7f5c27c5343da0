"""CLI: ``anklerehab plan`` (optimal path -> exercise plan + plots) and ``anklerehab export``."""
from __future__ import annotations

import math
from pathlib import Path

import click
import numpy as np

from anklerehab.errors import AnkleRehabError, DataFileError, SolverError


def _pair(text: str, option: str) -> tuple[float, float]:
    try:
        a, s = (float(v) for v in text.split(","))
    except ValueError:
        raise AnkleRehabError(f"{option} = {text!r}: expected two angles in degrees, 'A,S'") from None
    if not (math.isfinite(a) and math.isfinite(s)):
        raise AnkleRehabError(f"{option} = {text!r}: angles must be finite")
    return math.radians(a), math.radians(s)


def _load_weights(path):
    import yaml

    from optimize.spline_problem import TABLE_6_3_WEIGHTS

    if path is None:
        return dict(TABLE_6_3_WEIGHTS)
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise DataFileError(f"{path}: cannot read weights file: {exc}") from None
    if not isinstance(data, dict) or not data:
        raise DataFileError(f"{path}: expected a mapping element name -> weight, got {type(data).__name__}")
    return {str(k): v for k, v in data.items()}


def _plots(out: Path, problem, result, start, end, weights):
    """Fig 6.12a/b and 6.13 analogues as PNG next to the plan."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from anklerehab.io import save_figure_atomic
    from optimize.spline import KeypointSpline

    model = problem.model
    paths = {"initial": result.keypoints_initial, "optimal": result.keypoints}
    files = []
    fig, ax = plt.subplots(figsize=(5, 4.5))
    for label, P in paths.items():
        pts = KeypointSpline(P).evaluate(np.linspace(0, 1, 300))
        ax.plot(np.degrees(pts[:, 0]), np.degrees(pts[:, 1]), "--" if label == "initial" else "-", label=label)
        ax.plot(np.degrees(P[:, 0]), np.degrees(P[:, 1]), "o", ms=5)
    ax.set_xlabel("θa (deg, +PF)")
    ax.set_ylabel("θs (deg, +INV)")
    ax.set_title(f"Path and key points (C0 = {result.cost_initial:.4g}, Cf = {result.cost_final:.4g})")
    ax.legend()
    ax.grid(alpha=0.3)
    files.append(out.with_name(out.stem + "_path.png"))
    save_figure_atomic(fig, files[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    wv = problem.parameters(start, end, weights)[4:4 + problem.n_w]
    fig2, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for label, P in paths.items():
        mid, c, dg = problem.profile(P, start, end, weights)
        gam = (np.arange(len(c)) + 0.5) * dg
        ax.plot(np.degrees(gam), c, "--" if label == "initial" else "-", label=label)
        t_lig, _, _, _, M_a, M_s = model.f_static.map(mid.shape[0])(mid.T, np.repeat(np.asarray(model.p_nominal)[:, None], mid.shape[0], 1))
        t_lig = np.asarray(t_lig)
        for i, name in enumerate(model.ligament_names):
            if wv[i] > 0:
                axes[0].plot(np.degrees(gam), t_lig[i], "--" if label == "initial" else "-", label=f"{name} ({label})")
        axes[1].plot(np.degrees(gam), np.linalg.norm(np.asarray(M_a), axis=0), "--" if label == "initial" else "-", label=f"|M_r,A| ({label})")
        axes[1].plot(np.degrees(gam), np.linalg.norm(np.asarray(M_s), axis=0), "--" if label == "initial" else "-", label=f"|M_r,S| ({label})")
    ax.set_xlabel("path length γ (deg)")
    ax.set_ylabel("instantaneous cost [t; μ]ᵀ W [t; μ]")
    ax.legend()
    ax.grid(alpha=0.3)
    files.append(out.with_name(out.stem + "_cost.png"))
    save_figure_atomic(fig, files[-1], dpi=110)
    plt.close(fig)
    axes[0].set_ylabel("tension (N)")
    axes[1].set_ylabel("reaction moment (Nm)")
    axes[1].set_xlabel("path length γ (deg)")
    axes[0].legend(fontsize=7, ncol=2)
    axes[1].legend(fontsize=7, ncol=2)
    for a in axes:
        a.grid(alpha=0.3)
    files.append(out.with_name(out.stem + "_loads.png"))
    save_figure_atomic(fig2, files[-1], dpi=110)
    plt.close(fig2)
    return [str(f) for f in files]


def run_plan(start, end, method="spline", segments=4, duration=None, weights=None, out=None,
             period=None, model=None, platform=None, plots=True) -> dict:
    """The ``plan`` command as a function: returns the JSON summary; writes the plan only on success."""
    from biomech.model import build_default_model
    from optimize import collocation as C
    from optimize import plan as PL
    from optimize import spline_problem as SP

    model = build_default_model() if model is None else model
    plat = PL.default_platform() if platform is None else platform
    period = PL.DEFAULT_CONTROL_PERIOD_S if period is None else period
    weights = SP.TABLE_6_3_WEIGHTS if weights is None else weights
    SP.weight_vector(model, weights)  # refuse bad weights before any work
    if method == "spline":
        free_end = (False, True) if (np.allclose(start, SP.TABLE_6_3_START) and np.allclose(end, SP.TABLE_6_3_END)) else (False, False)
        settings = SP.SplineSettings(n_segments=segments, end_free=free_end)
        problem = SP.SplinePathProblem(model, settings)
        res = problem.solve(start, end, weights)
        summary = {"status": res.status, "success": res.success, "method": "spline",
                   "cost_initial": res.cost_initial, "cost_final": res.cost_final, "ratio": res.ratio,
                   "iterations": res.iterations, "solve_time_s": res.solve_time_s,
                   "end_deg": np.degrees(res.end_rad).tolist(), "keypoints_deg": np.degrees(res.keypoints).tolist()}
        if not res.success:
            raise SolverError(f"plan: the optimisation did not converge (Ipopt: {res.status}); no plan written")
        T = duration if duration is not None else SP.min_jerk_duration(res.length_final_rad)
        t, q, qd, t_key = SP.timed_path(res.keypoints, T, period)
        impedance = PL.impedance_schedule(t_key)
        limits = {"end_tolerance_rad": list(settings.end_tolerance_rad), "proximity_rad": settings.proximity_rad}
        stats = dict(res.stats, cost_initial=res.cost_initial, cost_final=res.cost_final,
                     keypoints_rad=res.keypoints.tolist())
    elif method == "collocation":
        T = duration if duration is not None else 4.0
        ex = C.point_to_point(start, end, T)
        problem = C.CollocationProblem(model, plat_obj(plat), ex, C.CollocationSettings(n_intervals=max(8 * segments, 30)))
        res = problem.solve(ex, weights={k: v for k, v in weights.items()})
        # the cost of the straight-line minimum-jerk guess is the reference
        summary = {"status": res.status, "success": res.success, "method": "collocation",
                   "cost_initial": res.cost_initial, "cost_final": res.cost, "iterations": res.iterations,
                   "solve_time_s": res.solve_time_s, "end_deg": np.degrees(res.q[-1]).tolist(),
                   "exact_law": res.stats["exact_law"]}  # the optimum re-evaluated with the exact ligament law
        if not res.success:
            raise SolverError(f"plan: the optimisation did not converge (Ipopt: {res.status}); no plan written")
        t, q, qd = PL.resample(res.t, res.q, res.qdot, period)
        impedance = PL.impedance_schedule([0.0, t[-1]])
        limits = C.Limits().as_dict()
        stats = dict(res.stats, cost=res.cost, cost_initial=res.cost_initial)
    else:
        raise AnkleRehabError(f"--method = {method!r}: allowed spline, collocation")
    plan = PL.build_plan(t, q, qd, model=model, platform=plat,
                         exercise={"type": "point_to_point", "method": method, "start_rad": list(start), "end_rad": list(end)},
                         limits=limits, weights=weights, solver=stats, control_period_s=period, impedance=impedance)
    if out is not None:
        PL.save_plan(plan, out)
        summary["plan"] = str(out)
        if plots and method == "spline":
            summary["plots"] = _plots(Path(out), problem, res, start, end, weights)
    summary["duration_s"] = float(t[-1])
    return summary


def plat_obj(plat):
    """Collocation needs the symbolic platform (robot_interface.platform.Platform)."""
    from robot_interface.platform import default_platform

    return default_platform()[1]


def register(group) -> None:
    @group.command("plan")
    @click.option("--from", "from_", default="0,0", show_default=True, help="start pose A,S in degrees")
    @click.option("--to", "to", default="40,25", show_default=True, help="target pose A,S in degrees")
    @click.option("--method", type=click.Choice(["spline", "collocation"]), default="spline", show_default=True)
    @click.option("--segments", type=int, default=4, show_default=True, help="key-point segments")
    @click.option("--duration", type=float, default=None, help="duration in s (default from a 20 deg/s peak speed)")
    @click.option("--weights", type=click.Path(dir_okay=False), default=None, help="YAML/JSON: element -> weight")
    @click.option("--out", type=click.Path(dir_okay=False), required=True, help="plan JSON to write")
    @click.option("--json", "as_json", is_flag=True, help="print a JSON summary")
    def plan_cmd(from_, to, method, segments, duration, weights, out, as_json):
        """Optimal path (thesis 6.3 key-point spline, or direct collocation) -> exercise plan."""
        start, end = _pair(from_, "--from"), _pair(to, "--to")
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise AnkleRehabError(f"--duration = {duration}: must be positive")
        if segments < 2:
            raise AnkleRehabError(f"--segments = {segments}: must be at least 2")
        summary = run_plan(start, end, method, segments, duration, _load_weights(weights), out)
        if as_json:
            from anklerehab.cli import emit_json
            emit_json(summary)
        else:
            click.echo(f"{summary['status']}: cost {summary['cost_initial']} -> {summary['cost_final']}, "
                       f"{summary['iterations']} iterations, {summary['solve_time_s']:.3f} s; plan {out}")

    @group.command("export")
    @click.argument("plan_file", type=click.Path(dir_okay=False))
    @click.option("--format", "fmt", type=click.Choice(["mot", "sto", "ros2", "csv"]), required=True)
    @click.option("--out", type=click.Path(dir_okay=False), required=True)
    @click.option("--json", "as_json", is_flag=True)
    def export_cmd(plan_file, fmt, out, as_json):
        """Export a checked exercise plan to OpenSim .mot/.sto, ROS 2 JointTrajectory YAML or CSV."""
        from optimize.export import export_plan
        from optimize.plan import load_plan

        plan = load_plan(plan_file)
        export_plan(plan, fmt, out)
        if as_json:
            from anklerehab.cli import emit_json
            emit_json({"status": "ok", "format": fmt, "out": str(out), "samples": len(plan["trajectory"]["time_s"])})
        else:
            click.echo(f"wrote {out}")

