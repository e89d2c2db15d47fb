# %% [markdown]
# # Reading results with xarray
#
# A `Result` wraps an `xarray.Dataset` (`res.ds`). Its dimensions are `time`, `robot`, `axis` (joint),
# `leader` and, for the RBF network, `neuron`. This tutorial plots one robot's tracking error and computes a
# few numbers straight from the Dataset.

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import matplotlib.pyplot as plt
import numpy as np
from _common import save

import cftlab as cft

res = cft.simulate(cft.load_scenario("paper", ["simulation.t_end=3.0"]), seed=0)
ds = res.ds
e = ds["e"]   # tracking error e = q - r - x0
print(e.dims, e.shape, e.dtype, e.attrs)
print(sorted(ds.data_vars))

# %% [markdown]
# **Robot labels follow the scenario.** `paper.toml` counts robots from 1 (`graph.index_base = 1`), so the
# `robot` coordinate is 1…10. Select by label with `.sel(robot=3)`, or by position with `.isel(robot=2)`;
# both give robot 3 here:

# %%
print("robots:", ds["robot"].values, "joints:", ds["axis"].values)
e3 = ds["e"].sel(robot=3)
assert np.array_equal(e3.values, ds["e"].isel(robot=2).values)

fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True, constrained_layout=True)
for k, ax in zip(ds["axis"].values, axes, strict=True):
    e3.sel(axis=k).plot(ax=ax)                  # xarray labels the axes from the coordinates
    ax.axhspan(-0.1, 0.1, color="0.9", zorder=0)
    ax.set_ylabel(f"$e_{{3,{k}}}$ ({ds['e'].attrs['units']})")
    ax.set_xlabel("")
    ax.set_title(f"robot 3, joint {k} (grey: the ±0.1 rad band)")
axes[-1].set_xlabel("time t (s)")
save(fig, "02_robot3_error")

# %% [markdown]
# ![Robot 3's tracking error](figures/02_robot3_error.png)
#
# Reductions are one line each. The worst error over robots and joints at every time, when it first stays
# inside ±0.1, and the RMS torque per robot after 1 s:

# %%
worst = np.abs(ds["e"]).max(dim=("robot", "axis"))
inside = worst < 0.1
print("worst |e| at the end:", float(worst[-1]))
print("first time all |e| < 0.1:", float(ds["time"][inside.argmax()]) if bool(inside.any()) else None)
rms_tau = np.sqrt((ds["tau"].sel(time=slice(1.0, None)) ** 2).mean(dim=("time", "axis")))
print(rms_tau.to_series().round(2))

# %% [markdown]
# The same Dataset converts to pandas (`ds["e"].to_dataframe()`), and the saved `result.nc` opens with
# `xarray.open_dataset`, in MATLAB or with `ncdump`.
