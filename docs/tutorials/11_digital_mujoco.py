# %% [markdown]
# # A digital controller, and MuJoCo as the plant
#
# A real controller runs at a fixed rate and holds its torque between samples. `controller.period` makes
# cftlab's controller do the same (a zero-order hold; docs: [A digital controller](../howto/sampled.md)), and
# `robots.true.model = "mujoco"` replaces the true plant with MuJoCo's simulation of the same URDF
# ([MuJoCo as the true plant](../howto/mujoco.md); it needs the `mujoco` extra).
#
# First the paper's system, 3 s, continuous and at two periods. The periods are whole multiples of the
# scenario's step (5e-4 s).

# %%
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import matplotlib.pyplot as plt
from _common import save

import cftlab as cft

paper = cft.load_scenario("paper", ["simulation.t_end=3.0"])
runs = {"continuous": cft.simulate(paper, progress=False)}
for T in (5e-4, 1e-3):
    runs[f"T = {T * 1e3:g} ms"] = cft.simulate(paper.with_overrides({"controller.period": T}), progress=False)
for name, r in runs.items():
    s = r.summary()
    print(f"{name:12s} final max|e| = {s['final_max_abs_e']:.4f} rad, control: {s['control']}")

# %% [markdown]
# A hold of 0.5 ms stays close to the continuous loop (over the full 15 s the period study finds the same final
# error); at 1 ms the boundary layer (tanh(s/0.05) through the deadzone's slope) chatters, and the error stays
# several times larger. The period study (`cftlab study sampling`) maps this over 0.1–10 ms.
#
# Now six Pandas at 1 kHz with their effort limits: the packaged `panda-mujoco`. Its true plant is MuJoCo's, with
# joint damping and rotor inertia (armature) that cftlab's rigid-body model does not have. Beside it, the same
# digital controller on cftlab's own plant of the same arms (`robots.true.model` unset), 2 s each:

# %%
mj = cft.load_scenario("panda-mujoco", ["simulation.t_end=2.0"])
arms = {"MuJoCo plant": cft.simulate(mj, progress=False),
        "cftlab's plant": cft.simulate(mj.with_overrides({"robots.true.model": None, "robots.true.mujoco": None}),
                                       progress=False)}
for name, r in arms.items():
    s = r.summary()
    print(f"{name:15s} final max|e| = {s['final_max_abs_e']:.4f} rad, plant: {s['plant']}")

# %% [markdown]
# The rotor inertia slows the wrist's fastest modes, so the 1 kHz hold keeps tracking on MuJoCo's Panda; on the
# armature-free model the same controller chatters (the howto's table gives both over 10 s and three seeds).

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
for name, r in runs.items():
    axes[0].semilogy(r.ds.time, np.abs(r.ds["e"].values).max(axis=(1, 2)), label=name)
for name, r in arms.items():
    axes[1].semilogy(r.ds.time, np.abs(r.ds["e"].values).max(axis=(1, 2)), label=name)
axes[0].set_title("paper: continuous and sampled control")
axes[1].set_title("panda-mujoco: 1 kHz control, two plants")
for ax in axes:
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(r"$\max_i |e_i|$ (rad)")
    ax.grid(alpha=0.3)
    ax.legend()
fig.tight_layout()
save(fig, "11_digital")

# %% [markdown]
# ![Tracking error under a digital controller](figures/11_digital.png)
