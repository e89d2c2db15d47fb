# %% [markdown]
# # Your own controller, end to end
#
# A controller is one Python file with four things:
#
# 1. a pydantic `Config`, whose fields and rules become the keys of `[controller]` when the kind is chosen (or
#    of its table `[controller.<table>]`);
# 2. a `NamedTuple` of parameters, which the compiled law reads by name (`P.lam`);
# 3. the per-robot state blocks it declares (`blocks`), integrated with the robots by the same step;
# 4. its law, a `@cft.law` function in the subset of Python that numba compiles.
#
# Then `cft.register_controller` makes the kind known, and a scenario names it. This one is a sliding-mode
# controller in the style of Slotine and Li, on the observer's local errors ê and ė̂:
#
# - sliding variable s = ė̂ + Λê;
# - torque τ = M₀(â − Λė̂) + h₀ − K s − k tanh(s/φ) − k_I z, on the nominal model M₀, h₀ = C₀q̇ + g₀;
# - state block z, with ż = s (an integral action on the sliding variable).
#
# ## The law's arguments
#
# `control(P, i, t, y, est, nom, own, out)` is called for robot `i` (0-based) at time `t` with named
# arguments (NamedTuples of arrays, `cftlab.engine.contract`), read by field:
#
# | argument | fields | shape | meaning |
# |---|---|---|---|
# | `P` | yours | NamedTuple | the part's `params()` |
# | `y` | `q`, `qd` | (d,) | the robot's measured joint positions and velocities |
# | | `e`, `ed` | (d,) | local errors ê = q − r − x̂ and ė̂ = q̇ − v̂, on the observer's estimates |
# | `est` | `x`, `v`, `a` | (d,) | the observer's estimates x̂, v̂, â of the cluster leader's state |
# | `nom` | `M`, `C`, `g`, `h` | (d, d), (d, d), (d,), (d,) | the nominal model at the measured state: M₀, C₀, g₀ and h₀ = C₀q̇ + g₀ |
# | `own` | `x`, `dx` | (n_c,) | the controller's own state (its blocks, flattened) and its derivative, to write |
# | | `work` | (work_size,) | scratch space: a law must not allocate arrays |
# | | `lane` | (lane_values, d) | the robot's values from the controller's lane law (no rows without one) |
# | `out` | `tau1`, `tau2` | (d,) | outputs: τ = τ₁ + τ₂ (recorded separately) |
# | | `s` | (d,) | output: the sliding variable (recorded as `s`) |
# | | `net` | (d,) | output: a learned model's part of τ (0 for a controller without one; ε = F − net is recorded) |
#
# `nom.C` and `nom.g` are those of the robot model when it has `coriolis` and `gravity` laws (the two- and
# three-link arms); a controller that needs them from a URDF arm (which gives only h₀) declares
# `nominal_terms = ("M", "C", "g")`: g₀ is then computed too, and C₀ is refused in one line.
#
# The law writes into the arrays it is given. The kernel loops run without numba's reference counting, so
# `np.zeros(...)` inside a law is a compile error; the error names the law's file and line.

# %%
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import matplotlib.pyplot as plt
import tomli_w
from _common import save, workdir

import cftlab as cft
from cftlab import plots

CONTROLLER = '''"""Slotine-Li style sliding-mode controller with an integral of the sliding variable."""
import math
from typing import Annotated, Any, ClassVar, NamedTuple

from pydantic import Field

import cftlab as cft
from cftlab.engine.linalg import computed_torque
from cftlab.engine.part import Config, Part

Pos = Annotated[float, Field(gt=0, allow_inf_nan=False)]


class SMCConfig(Config):            # the table [controller.smc]; unknown keys and k <= 0 are one-line errors
    lam: Pos = 5.0                  # Lambda: slope of the sliding surface (1/s)
    K: Pos = 20.0                   # linear gain on s
    k: Pos = 5.0                    # switching gain
    phi: Pos = 0.05                 # boundary layer of tanh(s / phi)
    ki: Annotated[float, Field(ge=0)] = 2.0   # integral gain on z = int s dt


class SMCParams(NamedTuple):
    lam: float
    K: float
    k: float
    phi: float
    ki: float


@cft.law
def smc_law(P, i, t, y, est, nom, own, out):
    d = y.q.shape[0]
    s, z, v = out.s, own.x, own.work
    for j in range(d):
        s[j] = y.ed[j] + P.lam * y.e[j]
        own.dx[j] = s[j]                                # z' = s: the state block
        v[j] = est.a[j] - P.lam * y.ed[j]               # reference acceleration
        out.tau1[j] = -P.K * s[j] - P.k * math.tanh(s[j] / P.phi) - P.ki * z[j]
        out.net[j] = 0.0
    computed_torque(nom.M, nom.h, v, out.tau2)          # tau2 = h0 + M0 @ v


class SMCController(Part):
    Config = SMCConfig
    laws: ClassVar[dict[str, Any]] = {"control": smc_law}

    def __init__(self, cfg: SMCConfig, *, n_robots: int, dof: int) -> None:
        self.cfg = cfg
        self.blocks = (("z", (dof,)),)                  # one state block z of d values per robot
        self.work_size = dof

    def params(self) -> SMCParams:
        c = self.cfg
        return SMCParams(c.lam, c.K, c.k, c.phi, c.ki)


cft.register_controller("my-smc", SMCController, table="smc")
'''

# %% [markdown]
# ## A scenario that uses it
#
# Put the file next to your scenario and name it in `plugins`. A path relative to the scenario file works,
# and so does a module name found in the scenario's folder. Then set `controller.kind` and the controller's
# keys: the keys of `[controller]` are the chosen kind's own (here in its table `[controller.smc]`; at the top
# level of `[controller]` works too). Here the scenario is the paper's system, written out as a file with those
# three changes (the paper's HFNA gains are HFNA's keys, so they go):

# %%
folder = workdir("04_own_controller")
(folder / "my_smc.py").write_text(CONTROLLER)
data = cft.load_scenario("paper", ["simulation.t_end=3.0"]).to_dict()
data["plugins"] = ["./my_smc.py"]
data["controller"] = {"kind": "my-smc", "smc": {"lam": 5.0, "K": 20.0, "k": 5.0, "phi": 0.05, "ki": 2.0}}
(folder / "smc.toml").write_text(tomli_w.dumps(data))

# %% [markdown]
# A scenario that names Python code runs only with an explicit opt-in: `allow_python=True` here,
# `cftlab --allow-python run` on the command line. Opening someone else's scenario must not run their code.

# %%
sc = cft.load_scenario(folder / "smc.toml", allow_python=True)
print(sc.controller.kind, sc.controller.smc)
res = cft.simulate(sc, seed=0)
print({k: res.summary()[k] for k in ("tracking_time", "final_max_abs_e", "peak_abs_tau")})
print("state block z:", res.ds["z"].dims, "| sliding variable s:", res.ds["s"].dims)
save(plots.fig7(res), "04_fig7")

# %% [markdown]
# ![Fig. 7 with the sliding-mode controller](figures/04_fig7.png)
#
# The state block `z` is in the result, next to the packaged variables. Here it is robot 1's integral of its
# sliding variable:

# %%
fig, ax = plt.subplots(figsize=(7, 3), constrained_layout=True)
for j in res.ds["axis"].values:
    res.ds["z"].sel(robot=1, axis=j).plot(ax=ax, label=f"z, joint {j}")
ax.set_title("robot 1: the controller's state block z = ∫ s dt")
ax.set_xlabel("time t (s)")
ax.set_ylabel("z (rad)")          # s is in rad/s, so its integral is in rad
ax.legend()
save(fig, "04_state_block")

# %% [markdown]
# ![The state block z of robot 1](figures/04_state_block.png)
#
# ## From the command line
#
# The same scenario runs with `cftlab`. The opt-in flag comes before the command:

# %%
out = folder / "run"
cmd = [str(Path(sys.executable).parent / "cftlab"), "--allow-python", "run", str(folder / "smc.toml"), "--t-end", "1",
       "--out", str(out), "--force", "--no-progress"]
proc = subprocess.run(cmd, capture_output=True, text=True)
print(proc.stdout[-600:])
assert proc.returncode == 0, proc.stderr
assert (out / "result.nc").is_file()

# %% [markdown]
# ## Comparing it with the packaged controllers
#
# `cftlab compare` and `cftlab.compare.compare` take any registered kind, yours too. A scenario option that
# is wrong gives one line naming the key, the value and the rule:

# %%
try:
    sc.with_overrides(["controller.smc.K=-1"])
except cft.errors.ScenarioError as exc:
    print("refused:", exc)
