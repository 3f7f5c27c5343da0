"""The same Monte Carlo sweep locally and on a Dask cluster (a LocalCluster here; pass an address such
as tcp://host:8786 to use a real one): the same seed gives the same numbers. With an output folder the
sweep resumes after an interruption.

    MPLBACKEND=Agg .venv/bin/python examples/sensitivity_dask.py [SCHEDULER]
"""
import sys

import numpy as np

from optimize import sensitivity as sens

scheduler = sys.argv[1] if len(sys.argv) > 1 else "local"
problem = sens.problem_from_model()
local = sens.monte_carlo(problem, n_samples=2000, seed=1)
remote = sens.monte_carlo(problem, n_samples=2000, seed=1, scheduler=scheduler, chunk_size=250,
                          out_dir="results/sensitivity_dask_chunks", progress=True)
print("backend:", remote.stats)
print("identical to the local run:", np.array_equal(local.outputs, remote.outputs))
print(remote.summary()[["ankle_deg", "subtalar_deg", "output", "nominal", "median", "q1", "q3"]].to_string(index=False))
