# %% [markdown]
# # A sweep on a Dask cluster
#
# A sweep runs `samples` seeded initial-state draws at every point of a parameter grid. The same seeds are
# used at every point, so the comparison is paired. Samples run in fixed batches, so the numbers do not
# depend on the workers or the scheduler, and an interrupted sweep resumes where it stopped.
#
# Here the grid is the robust gain β ∈ {20, 50} of the paper's controller, 4 samples each, 3 s per run, on
# a local Dask cluster of 2 worker processes. On a real cluster, pass its scheduler's address instead
# (`cftlab sweep ... --scheduler tcp://host:8786`). Dask comes with the `dask` extra.

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import matplotlib.pyplot as plt
import pandas as pd
from _common import save, workdir
from dask.distributed import LocalCluster

import cftlab as cft
from cftlab.sweep import parse_grid, run_sweep

if __name__ == "__main__":   # Dask's worker processes import this file: run the sweep only once
    sc = cft.load_scenario("paper", ["simulation.t_end=3.0"])
    out = workdir("08_sweep_dask") / "beta"
    grid = parse_grid(["controller.beta=20,50"])
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        info = run_sweep(sc, samples=4, seed=7, out=out, grid=grid, scheduler=cluster.scheduler_address,
                         batch=2, progress=False)
    print(info)

# %% [markdown]
# The sweep folder holds one NetCDF file per sample, `metrics.csv` with one row per sample (its grid values,
# its seed and the summary metrics), and `sweep.nc` with every sample along a `sample` dimension.

# %%
if __name__ == "__main__":
    rows = pd.read_csv(out / "metrics.csv")
    pd.set_option("display.width", 120)
    print(rows[["sample", "controller.beta", "seed", "status", "final_max_abs_e", "peak_abs_tau"]])
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), constrained_layout=True)
    for ax, col, label in ((axes[0], "final_max_abs_e", "final max |e| (rad)"),
                           (axes[1], "peak_abs_tau", "peak |τ| (N m)")):
        for k, (beta, g) in enumerate(rows.groupby("controller.beta")):
            ax.scatter([k] * len(g), g[col], label=f"β = {beta:g}")
        ax.set_xticks(range(rows["controller.beta"].nunique()),
                      [f"β = {b:g}" for b in sorted(rows["controller.beta"].unique())])
        ax.set_ylabel(label)
        ax.set_xlabel("grid point (controller.beta)")
        ax.set_xlim(-0.5, rows["controller.beta"].nunique() - 0.5)
    fig.suptitle("4 paired samples per grid point, 3 s")
    save(fig, "08_sweep")

# %% [markdown]
# ![Final error and peak torque per grid point](figures/08_sweep.png)
#
# Any sample can be run again alone from its stored seed and grid point: `cftlab rerun SWEEPDIR INDEX`, or
# `cftlab.sweep.rerun(out, index)`.

# %%
if __name__ == "__main__":
    from cftlab.sweep import rerun

    again = rerun(out, 5)
    print("sample 5 again:", again.summary()["final_max_abs_e"], "| stored:",
          float(rows.loc[rows["sample"] == 5, "final_max_abs_e"].iloc[0]))
