"""Ch 7 Sec 7.5 on the real ankle model: the gain-scheduled MIMO force controller designed over the
workspace with the model's environment (K_e = K_ankle from the ankle stiffness table, B_e (7.66)),
then the Fig 7.16 check at every configuration of the theta_a +-40 deg / 4 deg, theta_s +-30 deg /
3 deg grid (441 nodes): nominal stability (spectral radius) and robust stability (mu with Table
7.4's weights) for the proposed and the uniform controller.

The full sweep with the 201-frequency mu grid takes tens of minutes; ``--stride`` thins the grid,
``--n-omega`` the frequency grid, ``--no-mu`` checks only the poles (seconds).

    python examples/mimo_gain_schedule.py [--stride 1] [--n-omega 201] [--no-mu] [--json]
"""
import json
import math
import time

import click
import numpy as np

from biomech.model import build_default_model
from robot_interface.actuators import load_actuator_data
from robot_interface.ankle_environment import AnkleEnvironment, design_model_gain_schedule, robust_stability_sweep


@click.command()
@click.option("--stride", default=1, show_default=True, type=click.IntRange(1, 21), help="use every n-th grid node per axis")
@click.option("--n-omega", default=201, show_default=True, type=click.IntRange(3, 2001), help="mu frequency points")
@click.option("--no-mu", is_flag=True, help="poles only")
@click.option("--json", "as_json", is_flag=True)
def main(stride, n_omega, no_mu, as_json):
    t0 = time.perf_counter()
    model = build_default_model()
    env = AnkleEnvironment.from_model(model)
    data = load_actuator_data()
    jac = env.platform_jacobian()
    prop, uni, det = design_model_gain_schedule(env, data, jac)
    A, S = np.meshgrid(env.theta_a[::stride], env.theta_s[::stride], indexing="ij")
    qs = np.column_stack([A.ravel(), S.ravel()])
    omegas = np.logspace(-3, math.log10(math.pi / data.timing.T), n_omega)
    out = {"n_configurations": int(len(qs)), "n_floored_nodes": env.n_floored,
           "alpha_k_range": [float(det["alpha_k"].min()), float(det["alpha_k"].max())],
           "alpha_b_range": [float(det["alpha_b"].min()), float(det["alpha_b"].max())],
           "sigma_min": det["sigma"].min(axis=0).tolist(), "sigma_max": det["sigma"].max(axis=0).tolist(),
           "k1": prop.k1, "k0": prop.k0,
           "k2": {"sigma": list(prop.k2.breakpoints), "gain": list(prop.k2.values)},
           "k3": {"sigma": list(prop.k3.breakpoints), "gain": list(prop.k3.values)},
           "k_uniform": det["k_uniform"]}
    for name, sched in (("proposed", prop), ("uniform", uni)):
        r = robust_stability_sweep(env, data, sched, qs, jac, omegas=omegas, mu=not no_mu)
        res = {"max_spectral_radius": float(r["spectral_radius"].max()), "all_stable": r["all_stable"]}
        if not no_mu:
            k = int(np.argmax(r["mu_peak"]))
            res.update(max_mu=float(r["mu_peak"][k]), worst_q_deg=np.degrees(qs[k]).tolist(),
                       worst_omega=float(r["mu_peak_omega"][k]), all_robust=r["all_robust"])
        out[name] = res
    out["seconds"] = time.perf_counter() - t0
    if as_json:
        click.echo(json.dumps(out))
        return
    click.echo(f"{len(qs)} configurations; K_as floored at {env.n_floored} table nodes")
    click.echo(f"model environment along the decoupled directions: alpha_k {out['alpha_k_range'][0]:.0f}.."
               f"{out['alpha_k_range'][1]:.0f} 1/s^2, alpha_b {out['alpha_b_range'][0]:.2f}..{out['alpha_b_range'][1]:.2f} 1/s")
    click.echo(f"schedule: k1 = {prop.k1:.3f}, k0 = {prop.k0:.3f}")
    for key in ("k2", "k3"):
        click.echo(f"  {key}(sigma): " + ", ".join(f"{s:.3g} kg -> {g:.2f}" for s, g in zip(out[key]["sigma"], out[key]["gain"])))
    for name in ("proposed", "uniform"):
        r = out[name]
        line = f"{name:9s}: max spectral radius {r['max_spectral_radius']:.6f} (all stable: {r['all_stable']})"
        if not no_mu:
            line += (f", max mu {r['max_mu']:.4f} at q = {np.round(r['worst_q_deg'], 1).tolist()} deg, "
                     f"{r['worst_omega']:.3g} rad/s (all mu < 1: {r['all_robust']})")
        click.echo(line)
    click.echo(f"{out['seconds']:.1f} s")


if __name__ == "__main__":
    main()
