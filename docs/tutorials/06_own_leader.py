# %% [markdown]
# # Your own leader
#
# Each cluster follows a virtual leader: x₀(t), v₀(t) = ẋ₀ and a₀(t) = ẍ₀, with d values each. The packaged
# kinds are `circle`, `sinusoid`, `polynomial`, and `python`. There are two ways to add your own:
#
# 1. **A `python` leader:** a plain Python function `f(t) -> (x, v, a)`, tabulated at the integrator's stage
#    times before the run. Nothing to compile, and any Python works. It needs a fixed-step integrator.
# 2. **A registered leader kind:** a compiled law, like the packaged kinds. It works with every integrator.
#
# Both are shown with the same trajectory, a figure eight (a lemniscate of Gerono):
# x = (A sin ωt, A sin ωt cos ωt).

# %%
import math
import sys
import textwrap
from pathlib import Path
from typing import Annotated, Any, Literal, NamedTuple

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np
import tomli_w
from _common import save, workdir
from pydantic import Field

import cftlab as cft
from cftlab import plots
from cftlab.engine.part import Config
from cftlab.model.leaders import LeaderKind

# %% [markdown]
# ## 1. A python leader
#
# Write the function in a module next to the scenario file and name it as `module:function`. The module is
# found in the scenario's folder first. The scenario here is the paper's, with cluster 1's leader replaced.

# %%
folder = workdir("06_own_leader")
(folder / "eight.py").write_text(textwrap.dedent('''
    import math

    A, W = 1.5, 0.5

    def eight(t):
        """Figure eight: x, v, a of d = 2 values each."""
        s, c = math.sin(W * t), math.cos(W * t)
        s2, c2 = math.sin(2 * W * t), math.cos(2 * W * t)
        return ([A * s, 0.5 * A * s2],
                [A * W * c, A * W * c2],
                [-A * W * W * s, -2 * A * W * W * s2])
'''))
data = cft.load_scenario("paper", ["simulation.t_end=4.0"]).to_dict()
data["leaders"][0] = {"kind": "python", "target": "eight:eight"}     # [[leaders]] kind = "python", target = ...
(folder / "eight.toml").write_text(tomli_w.dumps(data))
sc = cft.load_scenario(folder / "eight.toml", allow_python=True)   # it runs your code: an explicit opt-in
print(sc.leaders[0])
res_py = cft.simulate(sc, seed=0)
print("python leader:", {k: res_py.summary()[k] for k in ("observer_time", "tracking_time", "final_max_abs_e")})

# %% [markdown]
# ## 2. A registered leader kind
#
# A leader kind is a `Config` with a `kind` literal, a `NamedTuple` of parameters stacked over the scenario's
# leaders of this kind (`idx` says which cluster each one leads), and a law `law(P, t, G)`. The law writes
# leader k's x₀, v₀ and a₀ into `G[k, 0]`, `G[k, 1]` and `G[k, 2]`. `check` refuses a configuration that does
# not fit d, with a message naming the key. `accel_bound` gives sup |a₀| for the settling-time bounds (it is
# sampled when absent).

# %%
PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class EightCfg(Config):
    kind: Literal["eight"]
    amplitude: PosFloat
    omega: PosFloat


class EightParams(NamedTuple):
    idx: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray


@cft.law
def eight_law(P, t, G):
    for j in range(P.idx.shape[0]):
        k, A, w = P.idx[j], P.amplitude[j], P.omega[j]
        s, c = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        G[k, 0, 0] = A * s
        G[k, 0, 1] = 0.5 * A * s2
        G[k, 1, 0] = A * w * c
        G[k, 1, 1] = A * w * c2
        G[k, 2, 0] = -A * w * w * s
        G[k, 2, 1] = -2 * A * w * w * s2


class EightLeader(LeaderKind):
    kind = "eight"
    Config = EightCfg
    law = eight_law

    @classmethod
    def check(cls, key: str, cfg: Any, dof: int) -> None:
        if dof != 2:
            raise cft.errors.RuleError(f"{key}.kind", f"= 'eight': needs d = 2 joints, the robots have {dof}")

    @classmethod
    def params(cls, idx, cfgs, dof) -> EightParams:
        return EightParams(idx, np.array([c.amplitude for c in cfgs]), np.array([c.omega for c in cfgs]))

    @classmethod
    def accel_bound(cls, cfg: Any, dof: int) -> float:
        return cfg.amplitude * cfg.omega**2 * math.sqrt(5.0)   # |a| <= A w^2 sqrt(1 + 4)


cft.register_leader(EightLeader)
sc = cft.load_scenario("paper", ["simulation.t_end=4.0",
                                 'leaders.0={kind = "eight", amplitude = 1.5, omega = 0.5}'])
res = cft.simulate(sc, seed=0)
print("eight leader:", {k: res.summary()[k] for k in ("observer_time", "tracking_time", "final_max_abs_e")})
lead_py, lead = res_py.ds["x0"].sel(leader=1).values, res.ds["x0"].sel(leader=1).values
print("the two leaders agree to", float(np.abs(lead_py - lead).max()))
save(plots.fig5(res, times=[1.0, 2.5, 4.0]), "06_fig5")

# %% [markdown]
# ![Fig. 5 with cluster 1 following a figure eight](figures/06_fig5.png)
#
# The two leaders give the same trajectory to the last bit, since the python leader is tabulated at the
# integrator's exact stage times. The observer settles later than with the circle (3.5 s against 0.42 s for
# seed 0, by the 1e-2 tolerance on x̃, ṽ and ã). The eight's second harmonic has four times the circle's jerk;
# that this is the cause is a guess, not a measurement.
#
# To use the kind from a scenario file, put these classes in a module that calls `cft.register_leader` and
# name it in `plugins`, as in the [controller tutorial](04_own_controller.md).
