"""The ILIC paper's Section 4 experiment in simulation (robot_interface.ilic).

q_d = 0.26 sin(pi t), the paper's impedance (Md, Cd, Kd = 1, 15.4, 6) and gains, t_f = 50 s per
iteration, 30 iterations; a subject "holds" the link in iteration 3 (t = 14-20 s) and 30
(t = 5-14 s) as in Fig. 6. The plant is the documented stand-in robot_interface.ilic.paper_robot.
Prints the per-iteration RMS impedance error; takes about 2-3 minutes.

    python examples/ilic_experiment.py [--iterations 30] [--t-final 50] [--json]
"""
import json

import click

from robot_interface.ilic import HoldInteraction, PAPER_GAINS, check_conditions, paper_robot, run_experiment


@click.command()
@click.option("--iterations", default=30, show_default=True, type=click.IntRange(1, 1000))
@click.option("--t-final", default=50.0, show_default=True, type=click.FloatRange(1.0, 500.0), help="iteration length, s")
@click.option("--no-hold", is_flag=True, help="no interaction in iterations 3 and 30")
@click.option("--no-learning", is_flag=True, help="control experiment: beta_m = beta_n = 0")
@click.option("--json", "as_json", is_flag=True)
def main(iterations, t_final, no_hold, no_learning, as_json):
    robot = paper_robot()
    hold = {} if no_hold else {3: HoldInteraction(14.0, min(20.0, t_final)), 30: HoldInteraction(5.0, min(14.0, t_final))}
    report = check_conditions(PAPER_GAINS, robot.K, B_r=0.01, B_a=0.02)
    progress = None if as_json else (lambda k, r: click.echo(
        f"k={k:3d}  rms z={r.rms_z:.3e} rad/s  max|z|={r.max_z:.3e}  rms dq={r.rms_dq:.3e} rad  "
        f"m/theta_d={r.ratio_m:.4f}  n/tau={r.ratio_n:.4f}"))
    if not as_json:
        click.echo(f"conditions C1-C5: {report.holds} margins {report.margins}")
    res = run_experiment(n_iterations=iterations, t_f=t_final, interaction=hold,
                         learning=not no_learning, progress=progress)
    if as_json:
        click.echo(json.dumps({"conditions": report.holds, "margins": report.margins,
                               "iterations": res.table()}, indent=2))


if __name__ == "__main__":
    main()
