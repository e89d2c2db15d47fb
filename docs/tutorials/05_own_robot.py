# %% [markdown]
# # Your own robot: a pendulum and a prismatic joint
#
# A robot model gives the terms of M(q) q̈ + C(q, q̇) q̇ + g(q) = u as compiled laws, one robot at a time:
#
# | law | writes | |
# |---|---|---|
# | `mass(P, i, q, M)` | the d × d mass matrix of robot `i` | required |
# | `coriolis(P, i, q, qd, C)` or `bias(P, i, q, qd, h)` | the Coriolis matrix, or h = C q̇ + g | one of them |
# | `gravity(P, i, q, G)` | the gravity vector | required |
# | `solve(P, i, M, b, x)` | x = M⁻¹ b | optional (default: Cholesky) |
#
# The class has a `kind` (the name in `robots.model`), `dof`, a `Config` (the tables `robots.true` and
# `robots.nominal`; each key holds 1 value for all robots or one per robot), `from_config(cfg, n_robots, g)`
# and `params()`. `joint_types` says which joints are prismatic. Their errors are then in m and their forces in
# N, in the result's attributes and in the figures.
#
# The two robots here have one joint each (d = 1):
#
# - a **pendulum**: M = m l_c² + I_c, C = 0, g(q) = m g l_c sin q;
# - a **vertical slider** (prismatic): M = m, C = 0, g = m g.

# %%
import math
import sys
from pathlib import Path
from typing import Annotated, Any, ClassVar, NamedTuple

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np
from _common import save
from pydantic import Field

import cftlab as cft
from cftlab import plots
from cftlab.engine.part import Config
from cftlab.model.robots.base import Robot

PosList = list[Annotated[float, Field(gt=0, allow_inf_nan=False)]]


class PendulumConfig(Config):
    m: PosList          # kg
    lc: PosList         # m, pivot to the centre of mass
    Ic: PosList = Field(default_factory=lambda: [0.01])   # kg m^2 about the centre of mass


class PendulumParams(NamedTuple):
    m: np.ndarray
    lc: np.ndarray
    Ic: np.ndarray
    g: float


@cft.law
def pendulum_mass(P, i, q, M):
    M[0, 0] = P.m[i] * P.lc[i] ** 2 + P.Ic[i]


@cft.law
def pendulum_coriolis(P, i, q, qd, C):
    C[0, 0] = 0.0


@cft.law
def pendulum_gravity(P, i, q, G):
    G[0] = P.m[i] * P.g * P.lc[i] * math.sin(q[0])


class Pendulum(Robot):
    kind = "pendulum"
    dof = 1
    joint_types = ("revolute",)
    Config = PendulumConfig
    laws: ClassVar[dict[str, Any]] = {"mass": pendulum_mass, "coriolis": pendulum_coriolis,
                                      "gravity": pendulum_gravity}

    def __init__(self, m, lc, Ic, g: float) -> None:   # (not `inertia`: that is the Robot method M(q))
        self.m, self.lc, self.Ic = (np.ascontiguousarray(v, dtype=float) for v in (m, lc, Ic))
        self.g, self.n_robots = float(g), len(self.m)

    @classmethod
    def from_config(cls, cfg: PendulumConfig, n_robots: int, g: float) -> "Pendulum":
        col = lambda v: np.broadcast_to(np.asarray(v, float), (n_robots,))  # noqa: E731 (1 or N values)
        return cls(col(cfg.m), col(cfg.lc), col(cfg.Ic), g)

    def params(self) -> PendulumParams:
        return PendulumParams(self.m, self.lc, self.Ic, self.g)


cft.register_robot(Pendulum)

# %% [markdown]
# The registered robot's own methods evaluate the same compiled laws on numpy arrays of shape (..., N, d):

# %%
arm = Pendulum.from_config(PendulumConfig(m=[1.0], lc=[0.5]), n_robots=2, g=9.8)
q = np.array([[0.3], [math.pi / 2]])
print("M(q) =", arm.inertia(q)[:, 0, 0], " g(q) =", arm.gravity(q)[:, 0])

# %% [markdown]
# ## A one-joint scenario
#
# Everything in a scenario that has one value per joint must now have one value: the leaders (a sinusoid of
# amplitude [0.8] and frequency [0.5] rad/s), the formation offsets, the initial range. The disturbance table
# can stay out: its default follows the number of joints (for d = 1, d(t) = −0.1 cos t). The network is
# 4 robots in one cluster, built with `with_topology`.

# %%
topo = cft.Topology.from_edges(4, edges=[(1, 2, 1.0), (2, 3, 1.0), (3, 4, 1.0), (1, 4, 1.0)],
                               pinned={1: 1.0}, clusters=[[1, 2, 3, 4]], index_base=1)


def one_joint(model: str, true: dict, nominal: dict) -> Any:
    data = cft.load_scenario("paper").with_topology(topo).to_dict()
    data.pop("disturbance")
    data.pop("uncertainty", None)   # the paper's uncertainty ranges name the two-link arm's parameters
    data["robots"] = {"model": model, "g": 9.8, "true": true, "nominal": nominal}
    data["leaders"] = [{"kind": "sinusoid", "amplitude": [0.8], "omega": [0.5]}]
    data["formation"]["offsets"] = [[0.15], [0.05], [-0.05], [-0.15]]
    data["initial"] = {"q": [-1.0, 1.0], "qd": [-0.2, 0.2]}
    data["simulation"].update(t_end=3.0)
    return cft.Scenario.from_dict(data)


sc = one_joint("pendulum", {"m": [1.0, 1.1, 1.2, 1.3], "lc": [0.5]}, {"m": [0.9], "lc": [0.5]})
print("d =", sc.dof, "| disturbance:", sc.disturbance.amplitude, sc.disturbance.phase)
res = cft.simulate(sc, seed=0)
print("pendulum:", {k: res.summary()[k] for k in ("observer_time", "tracking_time", "final_max_abs_e")})
save(plots.fig7(res), "05_pendulum_fig7")

# %% [markdown]
# ![Fig. 7 for four pendulums](figures/05_pendulum_fig7.png)
#
# ## A prismatic joint
#
# The slider differs from the pendulum only in its laws and in `joint_types = ("prismatic",)`.


# %%
class SliderConfig(Config):
    m: PosList          # kg


class SliderParams(NamedTuple):
    m: np.ndarray
    g: float


@cft.law
def slider_mass(P, i, q, M):
    M[0, 0] = P.m[i]


@cft.law
def slider_coriolis(P, i, q, qd, C):
    C[0, 0] = 0.0


@cft.law
def slider_gravity(P, i, q, G):
    G[0] = P.m[i] * P.g


class Slider(Robot):
    kind = "slider"
    dof = 1
    joint_types = ("prismatic",)
    Config = SliderConfig
    laws: ClassVar[dict[str, Any]] = {"mass": slider_mass, "coriolis": slider_coriolis, "gravity": slider_gravity}

    def __init__(self, m, g: float) -> None:
        self.m, self.g, self.n_robots = np.ascontiguousarray(m, dtype=float), float(g), len(m)

    @classmethod
    def from_config(cls, cfg: SliderConfig, n_robots: int, g: float) -> "Slider":
        return cls(np.broadcast_to(np.asarray(cfg.m, float), (n_robots,)), g)

    def params(self) -> SliderParams:
        return SliderParams(self.m, self.g)


cft.register_robot(Slider)
sc = one_joint("slider", {"m": [2.0, 2.2, 2.4, 2.6]}, {"m": [1.8]})
res = cft.simulate(sc, seed=0)
print("slider:", {k: res.summary()[k] for k in ("observer_time", "tracking_time", "final_max_abs_e")})
print("units:", res.ds.attrs["joint_units"], "| e in", res.ds["e"].attrs["units"], "| tau in",
      res.ds["tau"].attrs["units"])
save(plots.fig7(res), "05_slider_fig7")

# %% [markdown]
# ![Fig. 7 for four sliders: the errors in m](figures/05_slider_fig7.png)
#
# To use such a robot from a scenario file, put the classes in a module, call `cft.register_robot` at its
# end, and name the module in `plugins` as in the [controller tutorial](04_own_controller.md).
