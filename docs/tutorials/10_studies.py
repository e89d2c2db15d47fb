# %% [markdown]
# # The fixed-time and learning studies
#
# Two studies test the paper's central claims beyond one run.
#
# - **The fixed-time study** asks whether the settling time is bounded independently of the initial condition
#   (Remark 8). It runs families of initial errors of growing magnitude 10^k and measures when the observer
#   settles and when every robot enters ±0.1 and ±0.01. Large magnitudes are stiff, so it integrates with the
#   linearly implicit `ros34pw2` under error control.
# - **The learning study** asks where the neural-adaptive compensation pays off. It runs a grid of the
#   learning rate α1 and the robust gain β, each with and without compensation, on the same seeds.
#
# Both are sweeps: seeded, paired and resumable. Here they are cut to a few runs of a few seconds. The full
# studies and what they show are in [The paper's claims](../claims.md).

# %%
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import save, workdir

import cftlab as cft
from cftlab.learning import learning_study, plot_learning
from cftlab.study import fixed_time_study, plot_study

sc = cft.load_scenario("paper", ["simulation.t_end=4.0"])
study = fixed_time_study(sc, ks=[-1, 0, 1], samples=1, families=["tracking"], progress=False)
for row in study["per_magnitude"]:
    print({k: row[k] for k in row if not isinstance(row[k], list | dict)})
print(study["verdicts"])
save(plot_study(study), "10_fixed_time")

# %% [markdown]
# ![Settling time against the initial magnitude](figures/10_fixed_time.png)
#
# With 4 s runs a settling time beyond the horizon shows as "never". The full study (15 s, magnitudes up to
# 10⁴) measured a settling time that grows about 2× per decade of initial error, so the claim is not
# reproduced there.
#
# ## The learning study
#
# The grid here is α1 ∈ {1, 1000} at β = 5 on `paper-learning`, one seed, 6 s. The metrics need the window
# after 5 s.

# %%
base = cft.load_scenario("paper-learning", ["simulation.t_end=6.0"])
res = learning_study(base, alpha1=[1.0, 1000.0], beta=[5.0], samples=1, out=workdir("10_studies") / "learning",
                     progress=False)
for row in res["table"]:
    print(row)
save(plot_learning(res), "10_learning")

# %% [markdown]
# ![Compensation against no compensation over the grid](figures/10_learning.png)
