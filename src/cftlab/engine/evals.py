"""The parts' laws on numpy arrays, from the same compiled laws the closed loop uses (composed per model by
:func:`cftlab.engine.compose.compose`): a robot model's terms M(q), C(q, qd) or h(q, qd), and g(q)
(:meth:`cftlab.model.robots.base.Robot.inertia` and the others), and the leaders' states at many times
(:meth:`cftlab.model.leaders.LeaderSet.gamma_many`)."""

from __future__ import annotations

from .compose import entry, unbound
from .linalg import computed_torque

HAS_BIAS = False   # the model has a bias law (X = h), else a coriolis law (X = C)
NF = 0             # rows of its features (0: none)
mass = bias = coriolis = gravity = features = leaders_at = unbound


@entry()
def eval_terms(P, Q, QD, M, X, G, F):
    """M[r, i] = M(q), X[r, i] = h(q, qd) or C(q, qd), G[r, i] = g(q) of robot i at the rows r of Q, QD (N, d);
    F: the features' work array (NF, N)."""
    for r in range(Q.shape[0]):
        if NF > 0:
            features(Q[r].reshape(-1), 0, Q.shape[1], F)
        for i in range(Q.shape[1]):
            f = F[:, i]
            mass(P, i, Q[r, i], M[r, i], f)
            if HAS_BIAS:
                bias(P, i, Q[r, i], QD[r, i], X[r, i], f)
            else:
                coriolis(P, i, Q[r, i], QD[r, i], X[r, i], f)
            gravity(P, i, Q[r, i], G[r, i], f)


@entry()
def mass_bias(P, Q, QD, M, H, C, F):
    """M[r] = M(q) and H[r] = h(q, qd) = C(q, qd) qd + g(q) of robot 0 at the rows r of Q, QD (S, d), as the loop
    forms them (C: work for a model with a coriolis law; F: the features' work array (NF, 1))."""
    for r in range(Q.shape[0]):
        if NF > 0:
            features(Q[r], 0, 1, F)
        f = F[:, 0]
        mass(P, 0, Q[r], M[r], f)
        if HAS_BIAS:
            bias(P, 0, Q[r], QD[r], H[r], f)
        else:
            coriolis(P, 0, Q[r], QD[r], C[r], f)
            gravity(P, 0, Q[r], H[r], f)
            computed_torque(C[r], H[r], QD[r], H[r])   # h = g + C qd


@entry()
def leaders_many(PL, ts, G):
    """G[n] = col(x0, v0, a0) of every leader at time ts[n] (``leaders_at``: the leaders' laws in sequence)."""
    for n in range(ts.shape[0]):
        leaders_at(PL, ts[n], G[n])
