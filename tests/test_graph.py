import numpy as np
import pytest

from cftlab.errors import TopologyError
from cftlab.graph import Topology

L_SPEC = np.array([
    [0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    [-1, 1, 0, 0, 0, 0, 0, 0, 0, 0],
    [-1, -1, 2, 0, 0, 0, 0, 0, 0, 0],
    [-1, 1, 0, 0, 0, 0, 0, 0, 0, 0],
    [0, 0, 0, -1, 1, 0, 0, 0, 0, 0],
    [1, 0, -1, 0, -1, 1, 0, 0, 0, 0],
    [0, 0, 0, -1, 0, -1, 2, 0, 0, 0],
    [0, 0, 0, 0, -1, 0, 1, 0, 0, 0],
    [0, -1, 1, 0, 0, 0, 0, -1, 1, 0],
    [0, 0, 0, -1, 0, 1, 0, -1, -1, 2],
], dtype=float)


def test_paper_laplacian(paper):
    topo = paper.topology()
    np.testing.assert_array_equal(topo.laplacian, L_SPEC)
    np.testing.assert_allclose(topo.laplacian.sum(1), 0.0)
    np.testing.assert_array_equal(topo.pinning_matrix, np.diag([1, 0, 0, 1, 0, 0, 0, 1, 0, 0]))
    rep = topo.check()  # Assumptions 1-2 hold
    ev = np.sort(np.linalg.eigvals(topo.laplacian + topo.pinning_matrix).real)
    np.testing.assert_allclose(ev, [1] * 7 + [2] * 3, atol=1e-12)
    np.testing.assert_allclose(np.sort(rep.eigenvalues.real), ev, atol=1e-12)
    assert rep.cluster_order == [0, 1, 2]
    # Assumption 2 by hand: sum over each foreign cluster of l_ij is 0
    E = np.zeros((10, 3))
    for k, c in enumerate(topo.clusters):
        E[c, k] = 1
    np.testing.assert_allclose(topo.laplacian @ E, 0.0)


def test_to_networkx(paper):
    g = paper.topology().to_networkx()
    assert g.number_of_nodes() == 10 and g.number_of_edges() == 20
    assert g.nodes[4]["cluster"] == 2 and g.nodes[1]["pinning"] == 1.0
    assert g.edges[2, 4]["weight"] == -1.0  # a_42 = -1: robot 4 receives from robot 2


def good():
    # two clusters {0,1}, {2,3}; cluster 0 -> cluster 1 via a zero-sum pair
    return dict(n=4, edges=[(0, 1, 1.0), (2, 3, 1.0), (0, 2, 1.0), (1, 2, -1.0)],
                pinned={0: 1.0, 2: 1.0}, clusters=[[0, 1], [2, 3]])


def test_good_graph_passes():
    Topology.from_edges(**good()).check()


def test_passed_graphs_are_remembered_by_content_only():
    """check() remembers a graph that passed: the same content gives the same report (read-only) without checking
    again; a graph that differs in one weight, one pinning or one cluster is checked afresh and fails."""
    a = Topology.from_edges(**good()).check()
    assert Topology.from_edges(**good()).check() is a
    with pytest.raises(ValueError, match="read-only"):   # the shared report cannot be changed by one caller
        a.eigenvalues[0] = 0.0
    for change in (dict(edges=[(0, 1, 1.0), (2, 3, 1.0), (0, 2, 1.0), (1, 2, -0.5)]), dict(pinned={0: 1.0}),
                   dict(clusters=[[0, 1, 3], [2, 3]])):
        with pytest.raises(TopologyError):
            Topology.from_edges(**(good() | change)).check()


@pytest.mark.parametrize(("change", "pattern"), [
    (dict(clusters=[[0, 1], [2]]), r"robot 3 is in no cluster"),
    (dict(clusters=[[0, 1, 3], [2, 3]]), r"robot 3 is in more than one cluster \(0, 1\)"),
    (dict(clusters=[[0, 1], [2, 3], []]), r"cluster 2 is empty"),
    (dict(edges=[(0, 1, 1.0), (2, 3, 1.0), (0, 2, 1.0), (1, 2, -1.0), (3, 3, 1.0)]), r"self-loop at robot 3"),
    (dict(edges=[(0, 1, 1.0), (2, 3, 1.0), (0, 2, 1.0), (1, 2, -1.0), (2, 0, 1.0), (3, 0, -1.0)]),
     r"cycle through clusters 0 -> 1 -> 0"),
    (dict(edges=[(0, 1, 1.0), (0, 2, 1.0), (1, 2, -1.0)]), r"robot 3 of cluster 1 is not reachable"),
    (dict(pinned={0: 1.0}), r"no robot of cluster 1 is pinned"),
    (dict(edges=[(0, 1, 1.0), (2, 3, 1.0), (0, 2, 1.0), (1, 2, -0.5)]),
     r"robot 2 \(cluster 1\) has sum_\(j in cluster 0\) l_ij = -0.5, expected 0"),
    (dict(n=3, edges=[(0, 1, 1.0), (0, 2, 1.0), (1, 2, -1.0)], pinned={0: 1.0}, clusters=[[0, 1, 2]]),
     r"L \+ B is singular: its diagonal block of cluster 0"),
])
def test_bad_graphs_raise_with_witness(change, pattern):
    kw = good() | change
    with pytest.raises(TopologyError, match=pattern):
        Topology.from_edges(**kw).check()


def test_one_based_labels_in_messages():
    kw = good()
    kw["edges"] = [(i + 1, j + 1, w) for i, j, w in kw["edges"]] + [(4, 4, 1.0)]
    kw["pinned"] = {1: 1.0, 3: 1.0}
    kw["clusters"] = [[1, 2], [3, 4]]
    with pytest.raises(TopologyError, match="self-loop at robot 4"):
        Topology.from_edges(**kw, index_base=1).check()


@pytest.mark.parametrize(("kw", "pattern"), [
    (dict(edges=[(0, 7, 1.0)]), "target robot 7 is out of range"),
    (dict(edges=[(0, 1, float("nan"))]), "not finite"),
    (dict(edges=[(0, 1, 1.0), (0, 1, 2.0)]), "listed more than once"),
    (dict(pinned={0: -1.0}), "expected a finite b_i >= 0"),
    (dict(edges=[(0, 1)]), "expected a triple"),
])
def test_construction_errors(kw, pattern):
    with pytest.raises(TopologyError, match=pattern):
        Topology.from_edges(**(good() | kw))
