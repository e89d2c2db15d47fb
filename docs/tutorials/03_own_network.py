# %% [markdown]
# # Your own network from an edge list
#
# The network lives in the scenario's `[graph]` table: robots, clusters, edges `[j, i, a_ij]` (robot i
# receives from robot j, with a signed weight) and pinning `[i, b_i]` (robot i hears its cluster's leader).
# You can write that table in TOML, or build a `cft.Topology` in Python and put it into a scenario with
# `Scenario.with_topology`.
#
# Here: 6 robots in 2 clusters, a ring inside each cluster, one pinned robot per cluster, and a zero-sum pair
# of links from cluster 1 into cluster 2. That pair is what Assumption 2 of the paper allows between clusters.

# %%
import sys
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import save, workdir

import cftlab as cft
from cftlab import plots

edges = [(1, 2, 1.0), (2, 3, 1.0), (3, 1, 1.0),          # cluster 1: a ring
         (4, 5, 1.0), (5, 6, 1.0), (6, 4, 1.0),          # cluster 2: a ring
         (1, 5, 0.5), (2, 5, -0.5)]                       # inter-cluster, weights summing to 0
topo = cft.Topology.from_edges(6, edges=edges, pinned={1: 1.0, 4: 1.0}, clusters=[[1, 2, 3], [4, 5, 6]],
                               index_base=1)
report = topo.check()          # Assumptions 1-2; raises a one-line TopologyError naming the witness otherwise
print(report)

# %% [markdown]
# `with_topology` keeps everything else of the scenario. The paper has 10 robots and 3 leaders, and this network
# has 6 robots and 2 clusters. So the scenario keeps the first 6 formation offsets and robot parameter rows, and
# the first 2 leaders. Pass `offsets=` or `leaders=` to choose others. A network larger than the scenario
# needs them, and the error names the key.

# %%
base = cft.load_scenario("paper", ["simulation.t_end=4.0"])
sc = base.with_topology(topo, offsets=[[0.0, 0.2], [-0.17, -0.1], [0.17, -0.1],
                                       [0.0, -0.2], [0.17, 0.1], [-0.17, 0.1]])
print(sc.graph)
res = cft.simulate(sc, seed=1)
print("final max |e|:", res.summary()["final_max_abs_e"])
save(plots.fig5(res), "03_fig5")

# %% [markdown]
# ![Fig. 5 on the 6-robot network](figures/03_fig5.png)
#
# The scenario as a file: `sc.to_toml()` gives its full text, with the new `[graph]` table, and
# `cft.load_scenario(path)` reads it back. `cftlab check my.toml` checks the graph's assumptions from the
# command line.

# %%
path = workdir("03_own_network") / "six.toml"
path.write_text(sc.to_toml())
again = cft.load_scenario(path)
assert again.graph.edges == sc.graph.edges
print(tomllib.loads(path.read_text())["graph"])
