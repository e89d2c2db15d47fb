"""Packaged scenarios (``*.toml`` in this folder) and the generator of larger networks."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["generate", "generate_dict", "parse_generate"]


def generate_dict(n_clusters: int, robots_per_cluster: int, seed: int = 0, *, t_end: float = 10.0,
                  pairs_per_cluster: int | None = None, spread: float = 0.25, dt: float = 2e-4) -> dict[str, Any]:
    """A raw scenario mapping with the structure of the paper scenario, for ``n_clusters * robots_per_cluster``
    robots (see :func:`generate`)."""
    from ..errors import ConfigError

    K, n = int(n_clusters), int(robots_per_cluster)
    if K < 1 or n < 1 or K != n_clusters or n != robots_per_cluster:
        raise ConfigError(f"generate: n_clusters = {n_clusters}, robots_per_cluster = {robots_per_cluster}; "
                          "expected positive integers")
    if not 0 <= spread < 1:
        raise ConfigError(f"generate: spread = {spread}, expected 0 <= spread < 1")
    rng = np.random.default_rng(seed)
    N = K * n
    clusters = [list(range(k * n + 1, (k + 1) * n + 1)) for k in range(K)]  # 1-based, as the paper
    edges: list[list[float]] = []
    for k in range(K):
        base = k * n
        for j in range(1, n):  # binary tree from the cluster's pinned root, plus a chain edge
            parent = (j - 1) // 2
            edges.append([base + parent + 1, base + j + 1, 1.0])
            if j - 1 != parent:
                edges.append([base + j, base + j + 1, 1.0])
    used: set[tuple[int, int]] = {(int(e[0]), int(e[1])) for e in edges}
    n_pairs = max(1, n // 4) if pairs_per_cluster is None else int(pairs_per_cluster)
    for k in range(1, K):  # zero-sum pairs from earlier clusters only: the cluster graph stays acyclic
        receivers = rng.choice(n, size=min(n_pairs, n), replace=False)
        for r in receivers:
            i = k * n + int(r) + 1
            m = int(rng.integers(0, k))
            if n >= 2:
                j1, j2 = rng.choice(n, size=2, replace=False)
            else:
                continue
            w = float(np.round(rng.uniform(0.5, 1.5), 3))
            for j, sign in ((m * n + int(j1) + 1, 1.0), (m * n + int(j2) + 1, -1.0)):
                if (j, i) not in used:
                    edges.append([j, i, sign * w])
                    used.add((j, i))
    pinning = [[k * n + 1, 1.0] for k in range(K)]
    leaders = [{"kind": "circle", "radius": 1.5, "omega": 0.5, "phase": 2 * math.pi * k / K,
                "center": [0.0, 0.0]} for k in range(K)]
    rad = 0.15 + 0.05 * math.log2(max(n, 1))
    offsets = [[rad * math.cos(2 * math.pi * j / n + math.pi / 2), rad * math.sin(2 * math.pi * j / n + math.pi / 2)]
               if n > 1 else [0.0, 0.0] for _ in range(K) for j in range(n)]

    def vary(v: float) -> list[float]:
        return [float(x) for x in np.round(v * (1 + spread * rng.uniform(-1, 1, N)), 6)]

    m1, m2, l1, l2 = vary(1.2), vary(0.96), vary(0.68), vary(0.58)
    true = {"m1": m1, "m2": m2, "l1": l1, "l2": l2, "chi1": [x / 2 for x in l1], "chi2": [x / 2 for x in l2]}
    nominal = {"m1": [0.8 * x for x in m1], "m2": [0.8 * x for x in m2], "l1": l1, "l2": l2,
               "chi1": [0.9 * x / 2 for x in l1], "chi2": [0.9 * x / 2 for x in l2]}
    return {
        "name": f"generated-{K}x{n}-seed{seed}",
        "description": f"generated network: {K} clusters of {n} robots (seed {seed}), paper structure and gains",
        "simulation": {"t_end": float(t_end), "dt": float(dt), "integrator": "rk4",
                       "record_every": _record_every(float(t_end), float(dt)), "seed": 0},
        "graph": {"index_base": 1, "n_robots": N, "clusters": clusters, "edges": edges, "pinning": pinning},
        "leaders": leaders,
        "formation": {"offsets": offsets},
        "robots": {"model": "two_link", "g": 9.8, "true": true, "nominal": nominal},
    }


def _record_every(t_end: float, dt: float, target: float = 0.01) -> float:
    """0.01 s, or where that does not divide ``t_end`` the longest multiple of ``dt`` up to 0.01 s that does
    (``simulation.record_every`` must divide ``t_end``: the last record is then at ``t_end``)."""
    n = round(t_end / dt)
    r = t_end / target
    if abs(r - round(r)) <= 1e-9 * max(1.0, r) or abs(n * dt - t_end) > 1e-9 * t_end or n < 1:
        return target
    stride = max(k for k in range(1, max(1, int(target / dt + 1e-9)) + 1) if n % k == 0)
    return float(f"{stride * dt:.12g}")


def generate(n_clusters: int, robots_per_cluster: int, seed: int = 0, **kwargs: Any):
    """A larger network with the structure of the paper scenario, valid under ``Topology.check()``.

    Clusters are ordered acyclically (cluster k hears only clusters < k), every inter-cluster influence
    is a zero-sum pair (Assumption 2), each cluster's first robot is pinned to its own circular leader
    (phases 2πk/K) and the others hang on a binary tree plus a chain edge (so eig(L + B) ⊂ {1, 2}),
    offsets lie on a regular polygon per cluster, and the arm parameters vary per robot by ±``spread``
    around the paper's mid-table values (nominal = 0.8 m, 0.9 χ as in Table 2). Gains, disturbance,
    deadzone and initial distribution are the paper's.

    Parameters
    ----------
    n_clusters, robots_per_cluster : int
    seed : int
        Seed of the random choices (pairs, weights, parameters).
    t_end : float, optional
        Horizon (default 10 s).
    """
    from ..config import Scenario

    return Scenario.from_dict(generate_dict(n_clusters, robots_per_cluster, seed, **kwargs),
                              source=f"generate({n_clusters}, {robots_per_cluster}, seed={seed})")


def parse_generate(text: str) -> dict[str, Any]:
    """``"n_clusters=10,robots_per_cluster=100,seed=3"`` -> keyword arguments of :func:`generate`."""
    from ..errors import ConfigError

    out: dict[str, Any] = {}
    allowed = {"n_clusters": int, "robots_per_cluster": int, "seed": int, "t_end": float, "spread": float,
               "pairs_per_cluster": int}
    for part in text.split(","):
        if not part.strip():
            continue
        k, _, v = part.partition("=")
        k = k.strip()
        if k not in allowed:
            raise ConfigError(f"--generate: unknown key {k!r} (expected {', '.join(allowed)})")
        try:
            out[k] = allowed[k](v)
        except ValueError:
            raise ConfigError(f"--generate: {k} = {v!r} is not a valid {allowed[k].__name__}") from None
    for req in ("n_clusters", "robots_per_cluster"):
        if req not in out:
            raise ConfigError(f"--generate: {req} is required (e.g. n_clusters=10,robots_per_cluster=100)")
    return out
