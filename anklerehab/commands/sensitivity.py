"""``anklerehab sensitivity``: the thesis's sensitivity analysis (Sec. 6.2) and its extensions.

Degrees on the command line; see :mod:`optimize.sensitivity_report` for the files written.
"""
from __future__ import annotations

import logging

import click

from anklecore.errors import AnkleRehabError
from anklerehab.commands.checks import ANGLE_DEG, Count, Number
from anklerehab.commands.model_options import check_knee, model_from_options, model_options
from optimize import sensitivity as sens
from optimize import sensitivity_report as report
from optimize import sensitivity_sweep as sweep

_log = logging.getLogger(__name__)


def load_problem(parameters, knee_deg=None, model_file=None):
    """The ankle model's static response, the model built from --knee/--model (a seam the tests
    replace with a small function)."""
    return sens.problem_from_model(model_from_options("right", knee_deg, model_file), parameters=parameters or None)


#: the largest --samples (the sample matrix and the sweep's results are held in memory)
MAX_SAMPLES = 100_000
#: the longest --connect-timeout (s)
MAX_CONNECT_TIMEOUT_S = 600.0


def probe_scheduler(address: str, timeout_s: float) -> None:
    """Before any work: ``optimize.sensitivity_sweep.probe_scheduler`` (the one bounded probe) in the
    command line's words (``--scheduler``)."""
    sweep.probe_scheduler(address, timeout_s, what="--scheduler", hint=" (--connect-timeout)")


def _poses(ankle, subtalar):
    if not ankle and not subtalar:
        return sens.THESIS_POSES_DEG
    if len(ankle) != len(subtalar):
        raise AnkleRehabError(f"poses: give --ankle and --subtalar in pairs (got {len(ankle)} --ankle and "
                              f"{len(subtalar)} --subtalar)")
    return tuple(zip(ankle, subtalar))


@click.command("sensitivity")
@click.option("--ankle", "ankle", type=ANGLE_DEG, multiple=True, help="theta_a of a pose (deg, + = plantarflexion); repeat with --subtalar.")
@click.option("--subtalar", "subtalar", type=ANGLE_DEG, multiple=True, help="theta_s of a pose (deg, + = inversion).")
@click.option("--samples", type=int, default=sens.DEFAULT_SAMPLES, show_default=True,
              help="Monte Carlo parameter sets (sobol: SALib base samples, rounded up to a power of two).")
@click.option("--spread", type=float, default=sens.DEFAULT_SPREAD, show_default=True,
              help="Relative half-width of the uniform parameter range, in (0, 1).")
@click.option("--seed", type=Count(0, 2**32 - 1), default=0, show_default=True)
@click.option("--method", type=click.Choice(report.METHODS), default="montecarlo", show_default=True)
@click.option("--parameter", "parameters", multiple=True, help="Analyse only these parameters (names as in 'model info --json', e.g. 'muscles.SOL.tendon_slack_length_m').")
@click.option("--output", "outputs", multiple=True, help="Sobol outputs (default the six wrench elements; e.g. 'ligaments.CFL.tension_N').")
@click.option("--grid-points", type=Count(1, 101), default=9, show_default=True, help="Pose grid size per joint (method map).")
@click.option("--scheduler", default=None, help="Dask scheduler address (tcp://host:8786) or 'local' for a LocalCluster.")
@click.option("--connect-timeout", type=Number(0.0, MAX_CONNECT_TIMEOUT_S, "s", low_open=True), default=sweep.DEFAULT_CONNECT_TIMEOUT_S, show_default=True,
              help="Seconds to wait for the Dask scheduler before giving up.")
@click.option("--workers", type=Count(1, 256), default=None, help="Local processes (default: a pool only for large sweeps).")
@click.option("--chunk-size", type=Count(1, 10**7), default=sweep.DEFAULT_CHUNK_SIZE, show_default=True)
@click.option("--fresh", is_flag=True, help="Discard finished chunks of an earlier run in --out instead of resuming.")
@click.option("--no-plots", is_flag=True, help="Skip the PNG figures.")
@click.option("--no-progress", is_flag=True, help="No progress bar on stderr (nor with anklerehab -q).")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False), help="Output folder.")
@model_options
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
def sensitivity_command(ankle, subtalar, samples, spread, seed, method, parameters, outputs, grid_points,
                        scheduler, connect_timeout, workers, chunk_size, fresh, no_plots, no_progress, out_dir,
                        knee_deg, model_file, as_json):
    """Sensitivity of the minimal-norm holding wrench to the static model parameters."""
    poses = _poses(ankle, subtalar)
    # Cheap checks first, so bad input fails before the model is built.
    sens.check_spread(spread)
    sens.check_samples(samples)
    if samples > MAX_SAMPLES:
        raise AnkleRehabError(f"samples = {samples} is outside the allowed range [1, {MAX_SAMPLES}]")
    check_knee(knee_deg)
    if grid_points < 1:
        raise AnkleRehabError(f"grid-points = {grid_points} is outside the allowed range [1, inf)")
    from anklecore.io import check_output_dir, output_folder

    check_output_dir(out_dir)
    if scheduler is not None and scheduler != "local":
        probe_scheduler(scheduler, connect_timeout)
    problem = load_problem(list(parameters), knee_deg, model_file)
    with output_folder(out_dir):   # a folder this run made is removed again if the run fails
        summary = report.run_report(problem, out_dir, poses, method, samples, spread, seed, scheduler=scheduler,
                                    workers=workers, chunk_size=chunk_size, connect_timeout_s=connect_timeout,
                                    sobol_outputs=list(outputs) or sens.WRENCH_NAMES, grid_points=grid_points,
                                    resume=not fresh, progress=not no_progress and _log.isEnabledFor(logging.INFO),
                                    plots=not no_plots)
    if as_json:
        from anklerehab.output import emit_json

        emit_json(summary)
        return
    click.echo(f"wrote {len(summary['files'])} files to {out_dir}")
    for pose in summary["poses"]:
        w = pose["nominal_wrench"]
        click.echo(f"pose ({pose['ankle_deg']:g}, {pose['subtalar_deg']:g}) deg: nominal "
                   + ", ".join(f"{k}={v:.4g}" for k, v in w.items()))
    click.echo(summary["rest_length_dominance"]["statement"])


def register(group) -> None:
    group.add_command(sensitivity_command)
