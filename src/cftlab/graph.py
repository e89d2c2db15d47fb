"""Directed, signed, clustered communication graph (docs/model.md §2).

Convention (written into every saved result): ``a_ij`` is the weight of the information flow
``j -> i`` ("robot i receives from robot j"); the Laplacian is ``l_ij = -a_ij`` (i != j) and
``l_ii = sum_j a_ij`` over *all* in-neighbours, inter-cluster ones included (docs/model.md §2).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .errors import TopologyError

__all__ = ["GRAPH_CONVENTION", "Topology", "TopologyReport"]

GRAPH_CONVENTION = (
    "a_ij = weight of the edge j->i (robot i receives from robot j); "
    "l_ii = sum_j a_ij over all in-neighbours; l_ij = -a_ij"
)

_ZERO_TOL = 1e-12
_PASSED: dict[bytes, TopologyReport] = {}   # reports of graphs that passed Topology.check, by content


@dataclass(frozen=True)
class TopologyReport:
    """What :meth:`Topology.check` verified, for display.

    Attributes
    ----------
    n_robots, n_clusters, n_edges : int
    cluster_order : list of int
        A topological order of the cluster DAG (Assumption 1).
    eig_min_real : float
        Smallest real part of the eigenvalues of L + B (docs/model.md §2).
    eigenvalues : ndarray or None
        All eigenvalues of L + B for graphs with at most 2,000 robots, else None (read-only: a graph that
        passed is not checked again, and every later check returns this report).
    """

    n_robots: int
    n_clusters: int
    n_edges: int
    n_inter_cluster_edges: int
    cluster_order: list[int]
    eig_min_real: float
    eigenvalues: NDArray[np.complex128] | None


class Topology:
    """Signed directed graph with a cluster partition and leader pinning (docs/model.md §2).

    Build with :meth:`from_edges`. Robot indices are 0-based in Python; ``index_base`` only
    changes how robots and clusters are *named* in messages and drawings (the paper counts from 1).

    Parameters
    ----------
    n : int
        Number of robots N.
    src, dst, weight : array_like
        Edge list: robot ``dst[e]`` receives from robot ``src[e]`` with weight ``weight[e]``
        (``a_{dst,src}``), signed weights allowed.
    pinning : array_like, shape (n,)
        ``b_i >= 0``; ``b_i > 0`` iff robot i hears its own cluster's virtual leader.
    clusters : sequence of sequences of int
        The partition ``V_1, ..., V_K``.
    index_base : int
        0 or 1, used in messages and labels only.
    """

    def __init__(self, n: int, src: NDArray[np.int64], dst: NDArray[np.int64],
                 weight: NDArray[np.float64], pinning: NDArray[np.float64],
                 clusters: Sequence[Sequence[int]], index_base: int = 0) -> None:
        if int(n) != n or n < 1:
            raise TopologyError(f"n = {n!r}: the number of robots must be a positive integer")
        if index_base not in (0, 1):
            raise TopologyError(f"index_base = {index_base!r}: expected 0 or 1")
        self.n = int(n)
        self.index_base = index_base
        self.src = np.asarray(src, dtype=np.int64).reshape(-1)
        self.dst = np.asarray(dst, dtype=np.int64).reshape(-1)
        self.weight = np.asarray(weight, dtype=float).reshape(-1)
        if not (len(self.src) == len(self.dst) == len(self.weight)):
            raise TopologyError("edges: src, dst and weight must have the same length")
        for name, arr in (("source", self.src), ("target", self.dst)):
            bad = np.flatnonzero((arr < 0) | (arr >= self.n))
            if bad.size:
                e = bad[0]
                raise TopologyError(
                    f"edge {self._edge_label(e)}: {name} robot {arr[e] + index_base} is out of range "
                    f"(expected {index_base}..{self.n - 1 + index_base})")
        bad = np.flatnonzero(~np.isfinite(self.weight))
        if bad.size:
            raise TopologyError(f"edge {self._edge_label(bad[0])}: weight {self.weight[bad[0]]} is not finite")
        keys = self.dst * self.n + self.src
        uniq, counts = np.unique(keys, return_counts=True)
        if np.any(counts > 1):
            k = uniq[np.argmax(counts > 1)]
            raise TopologyError(
                f"edge {self.label(k % self.n)}->{self.label(k // self.n)} is listed more than once "
                "(give each ordered pair once)")
        b = np.asarray(pinning, dtype=float).reshape(-1)
        if b.shape != (self.n,):
            raise TopologyError(f"pinning: expected {self.n} entries, got {b.size}")
        bad = np.flatnonzero(~np.isfinite(b) | (b < 0))
        if bad.size:
            raise TopologyError(
                f"pinning of robot {self.label(bad[0])} = {b[bad[0]]}: expected a finite b_i >= 0")
        self.pinning = b
        self.clusters = [sorted(int(i) for i in c) for c in clusters]
        if not self.clusters:
            raise TopologyError("clusters: at least one cluster is required")
        cluster_of = np.full(self.n, -1, dtype=np.int64)
        for k, members in enumerate(self.clusters):
            for i in members:
                if not 0 <= i < self.n:
                    raise TopologyError(
                        f"cluster {k + index_base}: robot {i + index_base} is out of range "
                        f"(expected {index_base}..{self.n - 1 + index_base})")
                if cluster_of[i] < 0:
                    cluster_of[i] = k
        self.cluster_of = cluster_of

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_edges(cls, n: int, edges: Iterable[Sequence[float]], pinned: Mapping[int, float],
                   clusters: Sequence[Sequence[int]], index_base: int = 0) -> Topology:
        """Build from ``(j, i, weight)`` triples meaning "robot i receives from robot j".

        Indices in ``edges``, ``pinned`` and ``clusters`` are counted from ``index_base``.
        """
        e = [tuple(x) for x in edges]
        for t in e:
            if len(t) != 3:
                raise TopologyError(f"edge {t!r}: expected a triple (j, i, weight)")
            for v in t[:2]:
                if float(v) != int(v):
                    raise TopologyError(f"edge {t!r}: robot index {v!r} is not an integer")
        src = np.array([int(t[0]) - index_base for t in e], dtype=np.int64)
        dst = np.array([int(t[1]) - index_base for t in e], dtype=np.int64)
        w = np.array([float(t[2]) for t in e], dtype=float)
        b = np.zeros(int(n))
        for i, bi in pinned.items():
            ii = int(i) - index_base
            if not 0 <= ii < n:
                raise TopologyError(f"pinning: robot {i} is out of range "
                                    f"(expected {index_base}..{n - 1 + index_base})")
            b[ii] = float(bi)
        cl = [[int(i) - index_base for i in c] for c in clusters]
        return cls(n, src, dst, w, b, cl, index_base=index_base)

    # ------------------------------------------------------------------ labels
    def label(self, i: int) -> str:
        """Name of robot ``i`` (0-based) as the user numbers it."""
        return str(int(i) + self.index_base)

    def cluster_label(self, k: int) -> str:
        return str(int(k) + self.index_base)

    def _edge_label(self, e: int) -> str:
        return f"#{e + self.index_base} ({self.src[e] + self.index_base}->{self.dst[e] + self.index_base})"

    # ------------------------------------------------------------------ matrices
    @property
    def n_clusters(self) -> int:
        return len(self.clusters)

    @property
    def n_edges(self) -> int:
        return int(self.src.size)

    def adjacency_sparse(self) -> sp.csr_matrix:
        """Sparse adjacency ``A = [a_ij]`` (row i = receiver)."""
        return sp.csr_matrix((self.weight, (self.dst, self.src)), shape=(self.n, self.n))

    def in_degree(self) -> NDArray[np.float64]:
        """``l_ii = sum_j a_ij`` (signed, all in-neighbours)."""
        return np.bincount(self.dst, weights=self.weight, minlength=self.n).astype(float)

    def laplacian_sparse(self) -> sp.csr_matrix:
        """Sparse Laplacian of docs/model.md §2 (CSR, no dense N x N anywhere)."""
        return (sp.diags(self.in_degree()) - self.adjacency_sparse()).tocsr()

    @property
    def laplacian(self) -> NDArray[np.float64]:
        """Dense Laplacian ``L`` of docs/model.md §2 (for inspection; the simulator uses the sparse one)."""
        return self.laplacian_sparse().toarray()

    @property
    def pinning_matrix(self) -> NDArray[np.float64]:
        """Dense ``B = diag(b_i)``."""
        return np.diag(self.pinning)

    # ------------------------------------------------------------------ checks
    def check(self) -> TopologyReport:
        """Verify the structural conditions of docs/model.md §2 and raise :class:`TopologyError` on the first failure.

        A graph that passed is remembered by its content (the last 16), so building the same network again (every
        ``cft.simulate`` of a scenario, after ``cftlab run``'s own check) does not repeat the checks.

        In order: every robot in exactly one cluster, no empty cluster, no self-loop, the cluster
        graph is acyclic (Assumption 1, the clusters on a cycle are named), every robot reachable
        from its cluster's leader through intra-cluster edges (Assumption 1, the robot is named),
        zero inter-cluster row sums (Assumption 2, robot, cluster and sum are named), and L + B
        non-singular (the cluster whose diagonal block is singular is named).
        """
        h = hashlib.blake2b(np.int64(self.n).tobytes(), digest_size=20)
        for a in (self.src, self.dst, self.weight, self.pinning):   # and the clusters (cluster_of follows)
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(np.asarray([len(m) for m in self.clusters], dtype=np.int64).tobytes())
        h.update(np.asarray([i for m in self.clusters for i in m], dtype=np.int64).tobytes())
        key = h.digest()
        report = _PASSED.get(key)
        if report is None:
            report = self._check()
            _PASSED[key] = report
            while len(_PASSED) > 16:
                _PASSED.pop(next(iter(_PASSED)))
        return report

    def _check(self) -> TopologyReport:
        """The checks of :meth:`check`, in its order."""
        lab, clab = self.label, self.cluster_label
        # membership
        count = np.zeros(self.n, dtype=np.int64)
        for k, members in enumerate(self.clusters):
            if not members:
                raise TopologyError(f"cluster {clab(k)} is empty: every cluster needs at least one robot")
            if len(set(members)) != len(members):
                raise TopologyError(f"cluster {clab(k)} lists a robot twice")
            np.add.at(count, np.asarray(members), 1)
        if np.any(count == 0):
            raise TopologyError(f"robot {lab(np.argmax(count == 0))} is in no cluster")
        if np.any(count > 1):
            i = int(np.argmax(count > 1))
            ks = [clab(k) for k, m in enumerate(self.clusters) if i in m]
            raise TopologyError(f"robot {lab(i)} is in more than one cluster ({', '.join(ks)})")
        # self-loops
        loops = np.flatnonzero(self.src == self.dst)
        if loops.size:
            raise TopologyError(f"self-loop at robot {lab(self.src[loops[0]])}: a_ii must be 0")
        cof = self.cluster_of
        nz = self.weight != 0
        cs, cd = cof[self.src], cof[self.dst]
        inter = nz & (cs != cd)
        # Assumption 1a: acyclic cluster graph
        K = self.n_clusters
        succ: list[set[int]] = [set() for _ in range(K)]
        for m, k in zip(cs[inter], cd[inter], strict=True):
            succ[int(m)].add(int(k))
        order = _topological_order(succ)
        if order is None:
            cyc = _find_cycle(succ)
            names = " -> ".join(clab(k) for k in [*cyc, cyc[0]])
            raise TopologyError(f"Assumption 1 violated: the cluster graph has a cycle through clusters {names}")
        # Assumption 1b: every robot reachable from its leader inside its cluster
        intra = nz & (cs == cd)
        A_in = sp.csr_matrix((np.ones(int(intra.sum())), (self.src[intra], self.dst[intra])),
                             shape=(self.n, self.n))  # row j -> columns i (out-neighbours)
        # one breadth-first search from every pinned robot at once: intra-cluster edges never leave a cluster, so
        # it finds what the per-cluster searches would, in a few sparse products for the whole graph
        pinned = self.pinning > 0
        seen = pinned.copy()
        frontier = np.flatnonzero(pinned)
        while frontier.size:
            nxt = A_in[frontier].indices
            nxt = np.unique(nxt[~seen[nxt]])
            seen[nxt] = True
            frontier = nxt
        n_roots = np.bincount(cof[pinned], minlength=K)
        n_missing = np.bincount(cof[~seen], minlength=K)
        bad_k = np.flatnonzero((n_roots == 0) | (n_missing > 0))
        if bad_k.size:   # the first cluster (in order) that fails, with the message of its first failure
            k = int(bad_k[0])
            members = self.clusters[k]
            roots = [i for i in members if self.pinning[i] > 0]
            if not roots:
                raise TopologyError(
                    f"Assumption 1 violated: no robot of cluster {clab(k)} is pinned to its leader (all b_i = 0)")
            missing = [i for i in members if not seen[i]]
            raise TopologyError(
                f"Assumption 1 violated: robot {lab(missing[0])} of cluster {clab(k)} is not reachable "
                f"from the cluster's leader (pinned robots: {', '.join(lab(r) for r in roots)})")
        # Assumption 2: zero row sums towards every foreign cluster
        if inter.any():
            key = self.dst[inter] * K + cs[inter]
            uk, inv = np.unique(key, return_inverse=True)
            sums = -np.bincount(inv, weights=self.weight[inter])  # sum_{j in V_m} l_ij
            bad = np.flatnonzero(np.abs(sums) > _ZERO_TOL * np.maximum(1.0, np.abs(self.weight).max()))
            if bad.size:
                i, m = divmod(int(uk[bad[0]]), K)
                raise TopologyError(
                    f"Assumption 2 violated: robot {lab(i)} (cluster {clab(cof[i])}) has "
                    f"sum_(j in cluster {clab(m)}) l_ij = {sums[bad[0]]:.6g}, expected 0")
        # L + B non-singular, block by block (block-triangular in the cluster order, docs/model.md §2). The rows and
        # columns are permuted into cluster order once, so every diagonal block is a contiguous slice.
        M = (self.laplacian_sparse() + sp.diags(self.pinning)).tocsr()
        perm = np.concatenate([np.asarray(m, dtype=np.int64) for m in self.clusters])
        Mp = M[perm][:, perm].tocsr()
        starts = np.concatenate([[0], np.cumsum([len(m) for m in self.clusters])])
        small = self.n <= 2000
        eig_min = np.inf
        all_eigs: list[NDArray[np.complex128]] = []
        todo = range(K)
        if not small:
            # a cluster without negative intra-cluster weights: with every robot reachable from a pinned one
            # (checked above), L_k + B_k is a non-singular M-matrix, and no factorisation is needed; its smallest
            # diagonal entry is the estimate (all such clusters at once)
            signed = np.zeros(K, dtype=bool)
            signed[cs[intra & (self.weight < 0)]] = True
            plain = ~signed[cof]
            if plain.any():
                eig_min = float(M.diagonal()[plain].min())
            todo = np.flatnonzero(signed).tolist()
        for k in todo:
            members = self.clusters[k]
            idx = np.asarray(members)
            blk = Mp[starts[k]:starts[k + 1], starts[k]:starts[k + 1]]
            off = blk - sp.diags(blk.diagonal())
            if not small and (off.data <= 0).all():
                eig_min = min(eig_min, float(blk.diagonal().min()))
                continue
            if idx.size <= 2000:
                dense = blk.toarray()
                smin = np.linalg.svd(dense, compute_uv=False).min()
                scale = max(1.0, np.abs(dense).max())
                if smin <= 1e-10 * scale:
                    raise TopologyError(
                        f"L + B is singular: its diagonal block of cluster {clab(k)} has smallest "
                        f"singular value {smin:.3g}")
                ev = np.linalg.eigvals(dense)
                all_eigs.append(ev)
                eig_min = min(eig_min, float(ev.real.min()))
            else:
                import scipy.sparse.linalg as spla

                try:
                    spla.splu(blk.tocsc())
                except RuntimeError as exc:
                    raise TopologyError(
                        f"L + B is singular: its diagonal block of cluster {clab(k)} cannot be factorised"
                    ) from exc
                diag = blk.diagonal()  # triangular-ish blocks: diagonal as an estimate
                eig_min = min(eig_min, float(diag.min()))
        eigs = np.concatenate(all_eigs) if len(all_eigs) == K and self.n <= 2000 else None
        if eigs is not None:
            eigs.setflags(write=False)   # check() hands the same report to every caller of a graph that passed
        return TopologyReport(self.n, K, self.n_edges, int(inter.sum()), order, eig_min, eigs)

    def to_networkx(self):  # -> networkx.DiGraph
        """A ``networkx.DiGraph`` with node attributes ``cluster``, ``pinning`` and edge ``weight``.

        Node names are the user's labels (``index_base``); edges point along the information flow.
        """
        import networkx as nx

        g = nx.DiGraph(convention=GRAPH_CONVENTION)
        for i in range(self.n):
            g.add_node(int(i) + self.index_base, cluster=int(self.cluster_of[i]) + self.index_base,
                       pinning=float(self.pinning[i]))
        for j, i, w in zip(self.src, self.dst, self.weight, strict=True):
            g.add_edge(int(j) + self.index_base, int(i) + self.index_base, weight=float(w))
        return g

    def __repr__(self) -> str:
        return f"Topology(n={self.n}, edges={self.n_edges}, clusters={[len(c) for c in self.clusters]})"


def _topological_order(succ: list[set[int]]) -> list[int] | None:
    K = len(succ)
    indeg = [0] * K
    for s in succ:
        for k in s:
            indeg[k] += 1
    ready = [k for k in range(K) if indeg[k] == 0]
    order: list[int] = []
    while ready:
        m = ready.pop(0)
        order.append(m)
        for k in sorted(succ[m]):
            indeg[k] -= 1
            if indeg[k] == 0:
                ready.append(k)
    return order if len(order) == K else None


def _find_cycle(succ: list[set[int]]) -> list[int]:
    color = [0] * len(succ)
    stack: list[int] = []

    def dfs(u: int) -> list[int] | None:
        color[u] = 1
        stack.append(u)
        for v in sorted(succ[u]):
            if color[v] == 1:
                return stack[stack.index(v):]
            if color[v] == 0:
                c = dfs(v)
                if c:
                    return c
        stack.pop()
        color[u] = 2
        return None

    for u in range(len(succ)):
        if color[u] == 0:
            c = dfs(u)
            if c:
                return list(c)
    return []
