# %% [markdown]
# # A URDF arm
#
# Any arm described by a URDF file can be the robot: `robots.model = "urdf"`. cftlab parses the file with
# yourdfpy (revolute, continuous and prismatic joints; fixed and locked joints merged into their parents) and
# compiles its own tree algorithms for M(q) and the bias forces. They are checked against Pinocchio in the
# tests. The packaged `panda` and `ur5` scenarios use the models of the `example-robot-data` package, which
# comes with the `arms` extra (`pip install "cftlab[arms]"`).
#
# This tutorial runs the packaged `panda` scenario (6 Franka Panda arms, d = 7, 2 clusters) for 1.5 s and
# draws the arms. Its kernel compiles in about a minute the first time.

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np
from _common import save

import cftlab as cft
from cftlab import plots

panda = cft.robots.from_urdf("example-robot-data:panda_description/urdf/panda.urdf",
                             joints=[f"panda_joint{k}" for k in range(1, 8)],
                             locked={"panda_finger_joint1": 0.02})
print(panda.joint_names)
lo, hi, vel = panda.joint_limits()
print("position limits (rad):", np.round(lo, 2), np.round(hi, 2))
q = np.zeros((1, 7))
print("diag M(0):", np.round(np.diag(panda.inertia(q)[0]), 3), "| g(0):", np.round(panda.gravity(q)[0], 2))

# %% [markdown]
# `cft.robots.from_urdf` gives the same laws outside a scenario: `inertia`, `bias`, `gravity`, `coriolis`
# and `forward_kinematics` on arrays of shape (..., N, d).
#
# The scenario keeps the paper's controller structure. Three gains differ, each chosen by a measurement, and
# the RBF inputs are normalised to each joint's range ([URDF arms](../howto/urdf.md) says why):

# %%
sc = cft.load_scenario("panda", ["simulation.t_end=1.5"])
print(sc.robots.model, sc.dof, "joints |", sc.simulation.integrator, "at", sc.simulation.dt, "s | beta =",
      sc.controller.beta, "| alpha1 =", sc.controller.alpha1)
res = cft.simulate(sc, seed=0)
print({k: res.summary()[k] for k in ("observer_time", "tracking_time", "final_max_abs_e", "peak_abs_tau")})
save(plots.fig7(res), "09_fig7")
save(plots.arms(res, times=[0.0, 0.75, 1.5]), "09_arms")

# %% [markdown]
# ![Tracking errors of the seven joints](figures/09_fig7.png)
#
# ![The six arms at three times](figures/09_arms.png)
#
# With your own file, set `robots.true.urdf = "path/to/arm.urdf"` (and `robots.nominal`), `joints` for the
# actuated joints in order, and `locked` for the others. `cftlab check` checks the URDF's rules and the
# references against the joint limits before anything runs.
