# %% [markdown]
# # Faults and the robustness study
#
# Events change the system during a run: links that fail or change weight, robots that go silent, actuator
# faults, sensor noise, communication delay and packet loss. Each is an `[[events]]` table with a kind, its
# values and a time `t` (on to the end) or an `interval = [t0, t1]`. The kinds and their rules are in
# [Faults and events](../howto/faults.md).
#
# This run is the paper's system for 5 s with three events, the first two after the robots have converged:
#
# - E1: the link 2 → 3 fails over [3, 4) s;
# - E2: robot 5's joint 1 works at 50 % from 3.5 s;
# - E3: sensor noise of 1 mrad and 10 mrad/s from the start.

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import save, workdir

import cftlab as cft
from cftlab import plots
from cftlab.robustness import plot_robustness, robustness_study

events = [
    {"kind": "edge_drop", "edge": [2, 3], "interval": [3.0, 4.0]},
    {"kind": "actuator", "robots": [5], "joints": [1], "effectiveness": 0.5, "t": 3.5},
    {"kind": "sensor_noise", "sigma_q": 1e-3, "sigma_qd": 1e-2, "t": 0.0},
]
data = cft.load_scenario("paper", ["simulation.t_end=5.0", 'simulation.integrator="rkc8"',
                                   "simulation.damping=4.0", "simulation.dt=2e-4"]).to_dict()
data["events"] = events
sc = cft.Scenario.from_dict(data)
res = cft.simulate(sc, seed=0)
for row in res.summary()["intervals"]:
    print({k: row[k] for k in ("t0", "t1", "changes", "max_abs_e_end", "resettle_time")})
save(plots.events(res), "07_events")

# %% [markdown]
# The integrator is the one `paper-faults` uses (rkc8 with damping 4 at 2e-4 s; [Numerics](../numerics.md)
# says why). The summary has one row per interval between event times. Each row holds the worst error at its
# end, the time to get back inside ±0.1 and ±0.01, and the clusters whose observer did not converge.
#
# ![The run against its events](figures/07_events.png)
#
# A bad event is a one-line error that names it:

# %%
bad = dict(data, events=[{"kind": "edge_drop", "edge": [2, 7], "t": 1.0}])
try:
    cft.Scenario.from_dict(bad)
except cft.errors.ScenarioError as exc:
    print("refused:", exc)

# %% [markdown]
# ## The robustness study
#
# `robustness_study` (or `cftlab study robustness`) varies one factor at a time, from t = 0, on every robot and
# link: delay, noise and packet loss. Every point is a seeded, paired, resumable sweep. Here the sweep is small:
# the paper's controller, delays of 5 and 20 ms, 30 % packet loss, one seed, 6 s per run (the metrics use the
# window after 5 s).

# %%
study = robustness_study("paper", controllers=["hfna"], delay_ms=[5.0, 20.0], noise=[], loss=[0.3], samples=1,
                         out=workdir("07_faults_robustness") / "robustness", t_end=6.0, progress=False)
for row in study["table"]:
    print({k: row[k] for k in ("controller", "factor", "value", "final_max_abs_e", "rms_error_after", "chattering")})
save(plot_robustness(study), "07_robustness")

# %% [markdown]
# ![The robustness study, one factor at a time](figures/07_robustness.png)
#
# The full study of the paper scenario (10 s, 3 seeds, four controllers) and what it shows is in
# [Faults and events](../howto/faults.md).
