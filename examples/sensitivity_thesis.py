"""Thesis Sec. 6.2 reproduced: 2000 parameter sets within +-5 %, the minimal-norm holding wrench at
(30, 20) deg and (-30, -20) deg, the exact gradient matrix and its top-3 table (Table 6.2 layout).

    MPLBACKEND=Agg .venv/bin/python examples/sensitivity_thesis.py [OUT_DIR]
"""
import sys

from optimize import sensitivity as sens
from optimize.sensitivity_report import run_report

out = sys.argv[1] if len(sys.argv) > 1 else "results/sensitivity_thesis"
problem = sens.problem_from_model()
summary = run_report(problem, out, sens.THESIS_POSES_DEG, "montecarlo", n_samples=2000, spread=0.05, seed=0)
for pose in summary["poses"]:
    print(f"({pose['ankle_deg']:g}, {pose['subtalar_deg']:g}) deg  nominal:",
          {k: round(v, 3) for k, v in pose["nominal_wrench"].items()})
print(open(f"{out}/table_6_2.md").read())
