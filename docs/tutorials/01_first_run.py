# %% [markdown]
# # Your first run and its figures
#
# This tutorial loads the packaged paper scenario, shortens it to 3 s, runs it, prints the summary and draws
# two of the paper's figures. The first run compiles the kernel for this configuration, which takes 30–60 s.
# The kernel is then cached on disk, and the next run takes about a second.
#
# The same from the command line is `cftlab run paper --t-end 3 --figures`.

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import save, workdir

import cftlab as cft
from cftlab import plots

sc = cft.load_scenario("paper", ["simulation.t_end=3.0"])   # packaged name + overrides, validated
print(sc.description)
print(f"{sc.graph.n_robots} robots, {len(sc.graph.clusters)} clusters, d = {sc.dof} joints, "
      f"integrator {sc.simulation.integrator} at dt = {sc.simulation.dt} s")

res = cft.simulate(sc, seed=0)
summary = res.summary()
for key in ("observer_time", "tracking_time", "final_max_abs_e", "peak_abs_tau"):
    print(f"{key:>18} = {summary[key]}")

# %% [markdown]
# `res.summary()` is a plain dict. For seed 0 the observer settles at about 0.42 s, and every robot is within
# ±0.1 rad of its formation slot from about 2.2 s (`tracking_time`; `None` when a run ends before that). The
# full 15-s run is `cftlab run paper`.
#
# A result saves to NetCDF with the whole resolved scenario inside, and loads back:

# %%
out = workdir("01_first_run")
res.save(out / "result.nc")
again = cft.Result.load(out / "result.nc")
assert again.ds.attrs["seed"] == 0 and "scenario_toml" in again.ds.attrs

# %% [markdown]
# Every function of `cftlab.plots` returns a matplotlib figure. Fig. 5 is the paths in the XY plane (the two
# joint angles of each arm), and Fig. 7 is the tracking errors zoomed on ±0.1 rad:

# %%
save(plots.fig5(res), "01_fig5")
save(plots.fig7(res), "01_fig7")

# %% [markdown]
# ![Fig. 5 of a 3-s run](figures/01_fig5.png)
#
# ![Fig. 7 of a 3-s run](figures/01_fig7.png)
#
# `plots.save_figures(res, "figs")` writes all of Figs. 5–10 at once. Fig. 11 needs a second run without
# compensation; `cftlab figures` makes that run for you.
