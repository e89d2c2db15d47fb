r"""The closed loop of one configuration, as ordinary functions that numba compiles (docs/design.md "The engine").

Every function here is real code, read by a linter and a debugger as it stands. It is never compiled as it is:
:func:`cftlab.engine.compose.compose` makes, per configuration, a copy of each function whose globals are the
configuration's — its sizes (``D``, ``NC``, ...), its flags (``EVENTS``, ``HAS_LANES``, ...) and its part laws
(``ctrl_law``, ``true_mass``, ...) — and compiles the copies. numba treats a global as a constant, so a branch
on a flag that is off is removed before anything in it is typed or compiled, and a size is a literal for the
stack arrays. The placeholders below (a law that raises, a size of 0) only give each name a definition; their
values never reach a compiled function.

State (one flat vector per sample, block-major, each block robot-contiguous): ``q`` (N, d), ``qd`` (N, d)
(plant, eq. (2)); ``xi`` (N, 3, d) = col(x_hat, v_hat, a_hat) (observer, eq. (7)); ``ctrl`` (N, n_c) = the
controller's declared blocks, robot-major. A leading batch axis carries independent samples.

The engine-level equations, written once here (docs/model.md §5-§6):

* neighbourhood errors :math:`\Phi_i=\sum_j l_{ij}\xi_j+b_i(\xi_i-\gamma_{0,k(i)})` (CSR Laplacian), :func:`obs_rows`;
* local errors :math:`\hat e_i=q_i-r_i-\hat x_i`, :math:`\dot{\hat e}_i=\dot q_i-\hat v_i`, :func:`local_stage`;
* bias forces :math:`h=C(q,\dot q)\dot q+g(q)` of the true and nominal models, :func:`true_bias_forces`;
* plant :math:`M\ddot q=\psi(\tau)-h-d(t)`, :func:`local_stage`;
* lumped uncertainty :math:`F_i=M_{i0}\ddot q_i+h_{i0}-\tau_i` (so that the nominal model plus F reproduces the
  plant) and the NN approximation error :math:`\varepsilon_i=F_i-\hat K_i^{\mathsf T}\varphi_i` (Fig. 10).

Layers (docs/design.md "Stepping the hierarchy"): the observer layer reads no robot state and a robot's local
layer reads only its own state and its own observer's estimates. One explicit step is therefore the observer
through every stage and its update (:func:`obs_steps`, stage states kept), then each block of ``LB`` robots
through every stage with its local state in a cache-resident work array (:func:`local_steps_core`). Per entry
the arithmetic is that of a whole-state stage loop, in the same order.

Entry points (compiled and cached, called from :class:`cftlab.engine.assemble.System`) are marked
:func:`~cftlab.engine.compose.entry`; the others are :func:`~cftlab.engine.compose.inline` (numba inlines them
where they are called) or :func:`~cftlab.engine.compose.stage` (the robots' laws of one stage: compiled once and
called by every loop, so the laws are compiled once per configuration). The loops that run without reference
counting (``nrt=False``) cannot allocate: their work arrays come from the caller, per-robot scratch from
:func:`~cftlab.engine.stack.stack_array` on the stack.
"""

from __future__ import annotations

import math

import numpy as np

from .compose import entry, inline, stage, unbound
from .contract import Estimates, Measured, Nominal, Output, Own
from .linalg import computed_torque
from .stack import stack_array

__all__ = ["ADAPTIVE_STATE"]

# ------------------------------------------------------------------------------------------------ the configuration
# (bound per configuration by cftlab.engine.compose; see cftlab.engine.assemble.System.namespace)
D = 0            # joints per robot
NC = 0           # controller state per robot (its own and, sampled, the hold blocks)
NW1 = 1          # the controller's work array
NSIG = 14        # recorded signals per robot and joint (SIGNALS in cftlab.engine.assemble)
LANES = 16       # robots per block of the controller's lane law
LD = 16          # LANES * D
LB = 32          # robots per block of the layered step loop
D3 = 3           # 3 D
NSB = 3          # D (D + 2): what the plant's signals need from the controller's pass, per lane
HAS_LANES = False   # the controller has a lane law (ctrl_lanes)
NLV = 0          # its values per joint (0 without one) ...
NLV1 = 1         # ... and max(NLV, 1), the rows of their scratch
NFT = 0          # features of the true model (0: none) ...
NFN = 0          # ... and of the nominal model
NFB = 1          # max(NFT, NFN, 1)
SHARE_FEATURES = False   # the nominal model uses the true model's features (same kind, same angles)
TRUE_HAS_BIAS = False    # the true model has a bias law (else coriolis and gravity)
NOM_HAS_BIAS = False
NOM_GRAVITY = False      # a nominal model with a bias law also gives g0 (the controller asks for it)
EVENTS = False   # the scenario has events (docs/model.md §12)
CTRL_SAMPLED = False   # the controller runs at the samples of controller.period (docs/model.md §13)
OBS_SAMPLED = False    # the observer layer runs at the samples of observer.period
NC0 = 0          # the controller's own state per robot (NC: with the hold blocks of a sampled controller) ...
NC01 = 1         # ... max(NC0, 1)
OHOLD = 0        # offsets in a robot's controller state: the held outputs (4, D) ...
OPEND = 0        # ... the pending ones (a computation delay) ...
OQP = 0          # ... the last sampled positions (D,)
PROJECTS = False   # the controller projects its state after every step (ctrl_project)
REC_TAB = np.zeros((0, 4), dtype=np.int64)   # per controller block: offset, size, position in the record, norm?

leaders_at = dist_law = obs_law = ctrl_law = ctrl_lanes = ctrl_project = act_law = unbound
true_mass = true_bias = true_coriolis = true_gravity = true_solve = true_features = unbound
nom_mass = nom_bias = nom_coriolis = nom_gravity = nom_features = unbound
interval_at = measure = actuate_fault = gather = remember = deliver = step_rejected = step_accepted = unbound
quantise = unbound   # the encoder's law (cftlab.model.sampling.quantise)


# ------------------------------------------------------------------------------------------------ the models' terms
@inline
def true_bias_forces(P, i, q, qd, h, C, f):
    """h = C(q, qd) qd + g(q) of the true model: its bias law, or composed from its coriolis and gravity laws."""
    if TRUE_HAS_BIAS:
        true_bias(P, i, q, qd, h, f)
    else:
        true_coriolis(P, i, q, qd, C, f)
        true_gravity(P, i, q, h, f)
        computed_torque(C, h, qd, h)   # h = g + C qd


@inline
def nom_terms(P, i, q, qd, h, C, g, f):
    """The nominal model's C0(q, qd), g0(q) and h0 = C0 qd + g0 (:class:`cftlab.engine.contract.Nominal`): from
    its coriolis and gravity laws; a model with a bias law gives h0, g0 when asked (NOM_GRAVITY), and NaN for
    what it does not give."""
    if NOM_HAS_BIAS:
        nom_bias(P, i, q, qd, h, f)
        for k in range(D):
            for j in range(D):
                C[k, j] = math.nan
        if NOM_GRAVITY:
            nom_gravity(P, i, q, g, f)
        else:
            for k in range(D):
                g[k] = math.nan
    else:
        nom_coriolis(P, i, q, qd, C, f)
        nom_gravity(P, i, q, g, f)
        for k in range(D):
            h[k] = g[k]
        computed_torque(C, h, qd, h)   # h = g + C qd


# ------------------------------------------------------------------------------------------------ state arithmetic
@inline
def combine_seg(x, xo, KS, Y, yo, m, st, hA):
    """Stage state Y[yo + j] = x[xo + j] + sum_p hA[st, p] KS[p, yo + j] for j < m (docs/model.md, Integration):
    one contiguous, vectorisable pass per non-zero term; per entry the terms are added in the order p = 0, 1, ..."""
    for j in range(m):
        Y[yo + j] = x[xo + j]
    for p in range(st):
        a = hA[st, p]
        if a != 0.0:
            Kp = KS[p]
            for j in range(m):
                Y[yo + j] += a * Kp[yo + j]


@inline
def update_seg(x, xo, KS, yo, m, hB):
    """x[xo + j] += sum_s hB[s] KS[s, yo + j] for j < m (per entry in the order s = 0, 1, ...); returns a sum
    that is non-zero or NaN if any entry is not finite."""
    for p in range(hB.shape[0]):
        bp = hB[p]
        Kp = KS[p]
        for j in range(m):
            x[xo + j] += bp * Kp[yo + j]
    bad = 0.0
    for j in range(m):
        bad += x[xo + j] * 0.0
    return bad


@entry(nrt=False)
def combine_range(lo, hi, x, KS, Yb, st, hA):
    """combine_seg on entries lo..hi-1 of full-length arrays."""
    combine_seg(x, lo, KS, Yb, lo, hi - lo, st, hA)


@entry(nrt=False)
def update_range(lo, hi, x, KS, hB):
    """update_seg on entries lo..hi-1 of full-length arrays."""
    return update_seg(x, lo, KS, lo, hi - lo, hB)


# ------------------------------------------------------------------------------------------------ the observer layer
@inline
def obs_rows(b, lo, hi, ts, Y, DY, G, N, oxi, indptr, indices, ldata, bpin, cl, PO, PE):
    """The observer layer's rows of robots lo..hi-1 (eq. (7)) from the stage state Y into DY, the leaders at ts
    in G. With events: the interval's Laplacian and pinning, and the neighbour states as received (delay, packet
    loss: :func:`cftlab.model.events.gather`)."""
    PHI = stack_array(D3, 0)
    LD_ = ldata
    BP = bpin
    net = False
    if EVENTS:
        iv = interval_at(PE, ts)
        LD_ = PE.ldata[iv]
        BP = PE.bpin[iv]
        net = PE.ploss[iv] > 0.0 or PE.tau[iv] > 0.0
        if net:
            gather(PE, b, iv, ts, Y, oxi, indptr, indices, N, 3 * D)
    for i in range(lo, hi):
        bx = oxi + i * 3 * D
        ci = cl[i]
        for c in range(3 * D):
            PHI[c] = 0.0
        if EVENTS and net:
            for p_ in range(indptr[i], indptr[i + 1]):
                jb = oxi + indices[p_] * 3 * D
                own = indices[p_] == i
                for c in range(3 * D):
                    PHI[c] += LD_[p_] * (Y[jb + c] if own else PE.nb[b, p_, c])
        else:
            for p_ in range(indptr[i], indptr[i + 1]):
                jb = oxi + indices[p_] * 3 * D
                for c in range(3 * D):
                    PHI[c] += LD_[p_] * Y[jb + c]
        for r_ in range(3):
            for k in range(D):
                acc = PHI[r_ * D + k] + BP[i] * (Y[bx + r_ * D + k] - G[ci, r_, k])
                nxt = Y[bx + (r_ + 1) * D + k] if r_ < 2 else 0.0
                DY[bx + r_ * D + k] = obs_law(PO, r_, nxt, acc)


@entry(nrt=False)
def obs_steps(b, ka, kb, h, x, KS, YS, GS, DS, hA, hB, Cc, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl,
              off, K, PL, PD, PO, PC, PA, PT, PN, PE, PS):
    """The observer layer of steps ka..kb-1 of sample b, each through every stage and its update: the stage
    states of step kk into YS[kk - ka] (stage 0: a copy of x's), the leaders and disturbances of its stages into
    GS[kk - ka] and DS[kk - ka]; KS is its stage derivatives' work array. Returns a sum that is non-zero or NaN if
    an updated entry is not finite."""
    S = hA.shape[0]
    bad = 0.0
    for kk in range(ka, kb):
        t0 = kk * h
        m_ = kk - ka
        if EVENTS:   # the delay line and the packets at the step's start (no-ops without delay or loss)
            if kk == 0:
                remember(PE, b, 0, x, oxi, N * 3 * D)
            deliver(PE, b, kk, t0, x, oxi, indptr, indices, N)
        for j in range(oxi, oxi + 3 * N * D):
            YS[m_, 0, j] = x[j]
        for st in range(S):
            ts = t0 + Cc[st] * h
            G = GS[m_, st]
            dist = DS[m_, st]
            if st > 0 and Cc[st] == Cc[st - 1]:   # a stage at the previous one's time (RK4's second and third)
                for kq in range(K):
                    for rr in range(3):
                        for k in range(D):
                            G[kq, rr, k] = GS[m_, st - 1, kq, rr, k]
            else:
                leaders_at(PL, ts, G)
            dist_law(PD, ts, dist)
            if OBS_SAMPLED:   # the estimates hold still through the step's stages
                if st > 0:
                    for j in range(oxi, oxi + 3 * N * D):
                        YS[m_, st, j] = x[j]
            else:
                if st > 0:
                    combine_range(oxi, oxi + 3 * N * D, x, KS, YS[m_, st], st, hA)
                obs_rows(b, 0, N, ts, YS[m_, st], KS[st], G, N, oxi, indptr, indices, ldata, bpin, cl, PO, PE)
        if OBS_SAMPLED:
            if kk % PS.ko == 0:   # a sample of the observer layer: one forward-Euler step of its period
                obs_rows(b, 0, N, t0, YS[m_, 0], KS[0], GS[m_, 0], N, oxi, indptr, indices, ldata, bpin, cl, PO, PE)
                for j in range(oxi, oxi + 3 * N * D):
                    x[j] += PS.obs_period * KS[0, j]
                    bad += x[j] * 0.0
        else:
            bad += update_range(oxi, oxi + 3 * N * D, x, KS, hB)
        if EVENTS:
            remember(PE, b, kk + 1, x, oxi, N * 3 * D)
    return bad


@entry(nrt=False)
def obs_rhs_core(b, ts, Y, DY, G, dist, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl, off, K, PL, PD, PO,
                 PC, PA, PT, PN, PE, PS):
    """The observer layer's rows of dX/dt at (ts, Y) for sample b on preallocated work arrays."""
    leaders_at(PL, ts, G)
    dist_law(PD, ts, dist)
    obs_rows(b, 0, N, ts, Y, DY, G, N, oxi, indptr, indices, ldata, bpin, cl, PO, PE)


@entry()
def obs_rhs(ts, X, DX, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl, off, K, PL, PD, PO, PC, PA, PT, PN,
            PE, PS):
    """The observer layer's rows (entries oxi..oc-1) of dX/dt at time ts for every sample: for the stability
    check's Arnoldi iteration on that block (it reads no robot state)."""
    G = np.zeros((K, 3, D))
    dist = np.zeros(D)
    for b in range(X.shape[0]):
        obs_rhs_core(b, ts, X[b], DX[b], G, dist, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl, off, K,
                     PL, PD, PO, PC, PA, PT, PN, PE, PS)


# ------------------------------------------------------------------------------------------------ the local layer
@inline
def sampled_measurement(qm, qdm, q_prev, res, PS):
    """One joint's measurement at a controller sample (docs/model.md §13): the position quantised to the
    encoder's resolution ``res`` (0: exact) and, with ``sensors.velocity = "difference"``, the velocity as the
    backward difference of the quantised positions over the period (``q_prev``: the last sample's)."""
    qm = quantise(qm, res)
    if PS.diff:
        qdm = (qm - q_prev) / PS.period
    return qm, qdm


@stage
def local_stage(b, i0, nb, iq0, ts, YL, lq, lqd, lc, DL, Y, G, dist, wsig, SG, oxi, cl, off, PC, PA, PT, PN, PE, PS,
                sample):
    """Robots i0..i0+nb-1 of sample b at one stage, time ts: their local layer and plant.

    A robot i's own state (q, qd, controller) is read from ``YL`` at offsets ``lq``, ``lqd``, ``lc`` as robot
    ``i - iq0`` (the whole state and 0 in a whole-network evaluation; a block's work vector and i0 in the layered
    loop), its observer's estimates from the stage state ``Y``; its derivatives go to ``DL`` at the same offsets.
    Per block of LANES robots: e_hat of the block and the controller's lane law (when it has one), the true
    model's features; per robot the nominal model, the controller law; the actuator's lane law on the block's
    torques; per robot the true model, the faults, qdd. With ``wsig`` the signals into ``SG[i]``.

    A sampled controller (CTRL_SAMPLED, docs/model.md §13) is evaluated only at its samples (``sample``: the
    law on the sampled measurements, its state advanced by one forward-Euler step of the period in ``YL``, its
    outputs into the hold block; no plant); between them the plant integrates under the held outputs and the
    controller's state does not move."""
    q = stack_array(D, 0)
    qd = stack_array(D, 0)
    qn = stack_array(D, 0)
    qdn = stack_array(D, 0)
    xh = stack_array(D, 0)
    vh = stack_array(D, 0)
    ah = stack_array(D, 0)
    e = stack_array(D, 0)
    ed = stack_array(D, 0)
    hn = stack_array(D, 0)
    gn = stack_array(D, 0)
    ht = stack_array(D, 0)
    tau1 = stack_array(D, 0)
    tau2 = stack_array(D, 0)
    s = stack_array(D, 0)
    nn = stack_array(D, 0)
    psi = stack_array(D, 0)
    rh = stack_array(D, 0)
    qdd = stack_array(D, 0)
    M0 = stack_array(D, D)
    C0 = stack_array(D, D)
    M = stack_array(D, D)
    C = stack_array(D, D)
    cst = stack_array(NC01, 0)
    dcs = stack_array(NC01, 0)
    work = stack_array(NW1, 0)
    TB = stack_array(LD, 0)
    PSB = stack_array(LD, 0)
    SB = stack_array(LANES, NSB)
    EB = stack_array(LD, 0)
    EDB = stack_array(LD, 0)
    PB = stack_array(NLV1, LD)
    FB = stack_array(NFB, LANES)
    ft = stack_array(NFB, 0)
    FBN = stack_array(NFB, 1)
    fn = stack_array(NFB, 0)
    iv = 0
    act = False
    noisy = False
    held = False      # between the samples of a sampled controller: its outputs from the hold block
    plant = True      # at a sample: the controller only
    if CTRL_SAMPLED:
        held = not sample
        plant = not sample
    if EVENTS:
        iv = interval_at(PE, ts)
        act = PE.act_on[iv]
        noisy = PE.noise_on[iv]
        if noisy:
            measure(PE, b, iv, ts, YL, lq, lqd, i0, i0 + nb, iq0, D)
    for j0 in range(0, nb, LANES):
        nl = min(LANES, nb - j0)
        if HAS_LANES and not held:   # e_hat of the block (docs/model.md §5), then the controller's lane law
            for l_ in range(nl):
                ii = i0 + j0 + l_
                jq = ii - iq0
                for k in range(D):
                    qmk = YL[lq + jq * D + k]
                    qdmk = YL[lqd + jq * D + k]
                    if EVENTS and noisy:
                        qmk = PE.qm[b, ii, k]
                        qdmk = PE.qm[b, ii, D + k]
                    if CTRL_SAMPLED:
                        if sample:
                            qmk, qdmk = sampled_measurement(qmk, qdmk, YL[lc + jq * NC + OQP + k], PS.res[k], PS)
                    EB[l_ * D + k] = qmk - off[ii, k] - Y[oxi + ii * 3 * D + k]
                    EDB[l_ * D + k] = qdmk - Y[oxi + ii * 3 * D + D + k]
            ctrl_lanes(PC, EB, EDB, PB, nl * D)
        if NFT > 0 and plant:
            true_features(YL, lq + (i0 + j0 - iq0) * D, nl, FB)
        for l_ in range(nl):   # the local layer of robot i
            i = i0 + j0 + l_
            iQ = i - iq0
            ci = cl[i]
            bx = oxi + i * 3 * D
            cb = lc + iQ * NC
            for k in range(D):
                q[k] = YL[lq + iQ * D + k]
                qd[k] = YL[lqd + iQ * D + k]
            qm = q
            qdm = qd
            if EVENTS and noisy:   # the measured q, qd
                for k in range(D):
                    qn[k] = PE.qm[b, i, k]
                    qdn[k] = PE.qm[b, i, D + k]
                qm = qn
                qdm = qdn
            if CTRL_SAMPLED:
                if sample:
                    for k in range(D):
                        qn[k], qdn[k] = sampled_measurement(qm[k], qdm[k], YL[cb + OQP + k], PS.res[k], PS)
                    qm = qn
                    qdm = qdn
            for k in range(D):
                xh[k] = Y[bx + k]
                vh[k] = Y[bx + D + k]
                ah[k] = Y[bx + 2 * D + k]
                if HAS_LANES and not held:
                    e[k] = EB[l_ * D + k]
                    ed[k] = EDB[l_ * D + k]
                else:
                    e[k] = qm[k] - off[i, k] - xh[k]
                    ed[k] = qdm[k] - vh[k]
            if NFT > 0 and plant:
                for f_ in range(NFT):
                    ft[f_] = FB[f_, l_]
            if not held or wsig:
                fnv = fn
                if NFN > 0:
                    if SHARE_FEATURES and plant:
                        fnv = ft
                    else:
                        nom_features(qm, 0, 1, FBN)
                        for f_ in range(NFN):
                            fn[f_] = FBN[f_, 0]
                nom_mass(PN, i, qm, M0, fnv)
                nom_terms(PN, i, qm, qdm, hn, C0, gn, fnv)
            if held:   # the outputs of the last sample; the controller's state holds still
                hb = cb + OHOLD
                for k in range(D):
                    tau1[k] = YL[hb + k]
                    tau2[k] = YL[hb + D + k]
                    s[k] = YL[hb + 2 * D + k]
                    nn[k] = YL[hb + 3 * D + k]
                for j in range(NC):
                    DL[cb + j] = 0.0
            else:
                for j in range(NC0):
                    cst[j] = YL[cb + j]
                # the named arguments of the law (cftlab.engine.contract; its lane values: no rows without a lane
                # law)
                ctrl_law(PC, i, ts, Measured(qm, qdm, e, ed), Estimates(xh, vh, ah), Nominal(M0, C0, gn, hn),
                         Own(cst, dcs, work, PB[:NLV, l_ * D:l_ * D + D]), Output(tau1, tau2, s, nn))
                if CTRL_SAMPLED:   # one forward-Euler step of the period; the outputs into the hold block
                    hold_outputs(YL, cb, dcs, qm, tau1, tau2, s, nn, PS)
                else:
                    for j in range(NC):
                        DL[cb + j] = dcs[j]
            if not plant:
                continue
            for k in range(D):
                TB[l_ * D + k] = tau1[k] + tau2[k]
            if wsig:
                for k in range(D):
                    tau = tau1[k] + tau2[k]
                    SB[l_, k] = hn[k] - tau
                    SB[l_, D + k] = nn[k]
                    for j in range(D):
                        SB[l_, 2 * D + k * D + j] = M0[k, j]
                    SG[i, 0, k] = s[k]
                    SG[i, 1, k] = e[k]
                    SG[i, 2, k] = ed[k]
                    SG[i, 3, k] = tau
                    SG[i, 4, k] = tau1[k]
                    SG[i, 5, k] = tau2[k]
                    SG[i, 9, k] = q[k] - off[i, k] - G[ci, 0, k]
                    SG[i, 10, k] = qd[k] - G[ci, 1, k]
                    SG[i, 11, k] = xh[k] - G[ci, 0, k]
                    SG[i, 12, k] = vh[k] - G[ci, 1, k]
                    SG[i, 13, k] = ah[k] - G[ci, 2, k]
        if not plant:
            continue
        act_law(PA, TB, PSB, nl * D)
        for l_ in range(nl):   # the plant of robot i
            i = i0 + j0 + l_
            iQ = i - iq0
            for k in range(D):
                q[k] = YL[lq + iQ * D + k]
                qd[k] = YL[lqd + iQ * D + k]
            if NFT > 0:
                for f_ in range(NFT):
                    ft[f_] = FB[f_, l_]
            true_mass(PT, i, q, M, ft)
            true_bias_forces(PT, i, q, qd, ht, C, ft)
            for k in range(D):
                psi[k] = PSB[l_ * D + k]
                if EVENTS and act:
                    psi[k] = actuate_fault(PE.eff, PE.bias, PE.stuck, PE.stuck_val, iv, i, k, psi[k])
                rh[k] = psi[k] - ht[k] - dist[k]
            true_solve(PT, i, M, rh, qdd)
            for k in range(D):
                DL[lq + iQ * D + k] = qd[k]
                DL[lqd + iQ * D + k] = qdd[k]
            if wsig:
                for k in range(D):
                    F = SB[l_, k]
                    for j in range(D):
                        F += SB[l_, 2 * D + k * D + j] * qdd[j]
                    SG[i, 6, k] = psi[k]
                    SG[i, 7, k] = F
                    SG[i, 8, k] = F - SB[l_, D + k]


@inline
def hold_outputs(YL, cb, dcs, qm, tau1, tau2, s, nn, PS):
    """At a sample of a sampled controller (robot's controller state at ``YL[cb:]``): its state advanced by
    period × its derivative, its outputs (tau1, tau2, s, net) into the hold block, through the pending block with
    a computation delay (applied from the next sample on), and the quantised positions for the next difference."""
    for j in range(NC0):
        YL[cb + j] += PS.period * dcs[j]
    hb = cb + OHOLD
    if PS.delay:
        pb = cb + OPEND
        for j in range(4 * D):
            YL[hb + j] = YL[pb + j]
        hb = pb
    for k in range(D):
        YL[hb + k] = tau1[k]
        YL[hb + D + k] = tau2[k]
        YL[hb + 2 * D + k] = s[k]
        YL[hb + 3 * D + k] = nn[k]
    for k in range(D):
        YL[cb + OQP + k] = qm[k]


@stage
def evaluate(b, lo, hi, ts, Y, DY, SG, wsig, G, dist, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl, off,
             PL, PD, PO, PC, PA, PT, PN, PE, PS):
    """Robots lo..hi-1 of one sample at (ts, Y) (the events' tables of sample b): the leaders into G, the
    disturbance into dist, DY, and the signals SG when wsig, on preallocated work arrays."""
    leaders_at(PL, ts, G)
    dist_law(PD, ts, dist)
    obs_rows(b, lo, hi, ts, Y, DY, G, N, oxi, indptr, indices, ldata, bpin, cl, PO, PE)
    local_stage(b, lo, hi - lo, np.int64(0), ts, Y, oq, oqd, oc, DY, Y, G, dist, wsig, SG, oxi, cl, off, PC, PA, PT,
                PN, PE, PS, np.bool_(False))


@entry(nrt=False)
def eval_robots(lo, hi, ts, Y, DY, SG, wsig, G, dist, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl, off,
                K, PL, PD, PO, PC, PA, PT, PN, PE, PS):
    """:func:`evaluate` of one sample (the events' tables of sample 0), called from Python."""
    evaluate(np.int64(0), lo, hi, ts, Y, DY, SG, wsig, G, dist, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin,
             cl, off, PL, PD, PO, PC, PA, PT, PN, PE, PS)


@entry()
def rhs_eval(ts, X, DX, SIG, want, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl, off, K,
             PL, PD, PO, PC, PA, PT, PN, PE, PS):
    """dX/dt at time ts for every sample (and the signals when want; the events' tables of sample 0 serve as
    scratch: the rows of X are not the run's samples)."""
    G = np.zeros((K, 3, D))
    dist = np.zeros(D)
    for b in range(X.shape[0]):
        evaluate(np.int64(0), np.int64(0), N, ts, X[b], DX[b], SIG[b], want, G, dist, N, oq, oqd, oxi, oc, indptr,
                 indices, ldata, bpin, cl, off, PL, PD, PO, PC, PA, PT, PN, PE, PS)


@entry(nrt=False)
def external_inputs(t, x, DZ, SG, G, dist, PSI, TB, PSB, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl, off,
                    K, PL, PD, PO, PC, PA, PT, PN, PE, PS):
    """A sample of the sampled controller at t for every robot of one sample (state x, whose q, qd are an
    external plant's, :mod:`cftlab.plants`): the outputs into the hold blocks, then what the plant applies until
    the next sample into PSI (N, D): the actuator's psi of the held torque minus the disturbance at t."""
    leaders_at(PL, t, G)
    dist_law(PD, t, dist)
    local_stage(np.int64(0), np.int64(0), N, np.int64(0), t, x, oq, oqd, oc, DZ, x, G, dist, np.bool_(False), SG, oxi,
                cl, off, PC, PA, PT, PN, PE, PS, np.bool_(True))
    for i in range(N):
        hb = oc + i * NC + OHOLD
        for k in range(D):
            TB[i * D + k] = x[hb + k] + x[hb + D + k]
    act_law(PA, TB, PSB, N * D)
    for i in range(N):
        for k in range(D):
            PSI[i, k] = PSB[i * D + k] - dist[k]


# ------------------------------------------------------------------------------------------------ records
@inline
def record_robot(r, b, i, Y, YX, SG, REC, RSIG, oq, oqd, oxi, oc):
    """The record of robot i of sample b as point r from the state Y (its observer's entries from YX) and the
    signals SG: q, qd, xi, then each controller block (full, or its Frobenius norm: REC_TAB), then the signals."""
    for k in range(D):
        REC[r, b, i, k] = Y[oq + i * D + k]
        REC[r, b, i, D + k] = Y[oqd + i * D + k]
    for k in range(3 * D):
        REC[r, b, i, 2 * D + k] = YX[oxi + i * 3 * D + k]
    for bi in range(REC_TAB.shape[0]):
        base = oc + i * NC + REC_TAB[bi, 0]
        pos = REC_TAB[bi, 2]
        if REC_TAB[bi, 3] == 0:
            for j in range(REC_TAB[bi, 1]):
                REC[r, b, i, pos + j] = Y[base + j]
        else:
            acc = 0.0
            for j in range(REC_TAB[bi, 1]):
                v = Y[base + j]
                acc += v * v
            REC[r, b, i, pos] = math.sqrt(acc)
    for g in range(NSIG):
        for k in range(D):
            RSIG[r, b, i, g, k] = SG[i, g, k]


@inline
def record_leaders(r, G, RLEAD, K):
    """The leaders' states G as point r (sample 0 only: they are the same for every sample)."""
    for kq in range(K):
        for rr in range(3):
            for k in range(D):
                RLEAD[r, kq, rr, k] = G[kq, rr, k]


@inline
def record_rows(r, b, Y, SG, G, REC, RSIG, RLEAD, N, oq, oqd, oxi, oc, K):
    """Record the state Y, the signals SG and the leaders G of sample b as point r."""
    for i in range(N):
        record_robot(r, b, i, Y, Y, SG, REC, RSIG, oq, oqd, oxi, oc)
    if b == 0:
        record_leaders(r, G, RLEAD, K)


@entry(nrt=False)
def record_one(r, b, Y, SG, G, REC, RSIG, RLEAD, N, oq, oqd, oxi, oc, K):
    """:func:`record_rows`, called from Python."""
    record_rows(r, b, Y, SG, G, REC, RSIG, RLEAD, N, oq, oqd, oxi, oc, K)


@entry(nrt=False)
def project_range(lo, hi, x, oc, PC):
    """The controller's post-step projection of the state x for robots lo..hi-1 (a no-op without one)."""
    if PROJECTS:
        for i in range(lo, hi):
            ctrl_project(PC, i, x, oc + i * NC)


# ------------------------------------------------------------------------------------------------ fixed steps
@entry(nrt=False)
def local_steps_core(b, lo, hi, ka, kb, h, stride, r0, keep, x, BK, YS, GS, DS, hA, hB, Cc, SG, REC, RSIG, N, oq, oqd,
                     oxi, oc, indptr, indices, ldata, bpin, cl, off, K, PL, PD, PO, PC, PA, PT, PN, PE, PS, KB):
    """Robots lo..hi-1 of sample b through steps ka..kb-1 (after :func:`obs_steps` filled YS, GS, DS for those
    steps), LB at a time, each block through every step before the next, on the work array KB (S + 2, NLB).

    A block's local state is copied into XB (q, qd (nb, D), then the controller's (nb, NC): one contiguous
    vector; with ``keep``, also into the backup BK, same layout as x), its stage states YB = XB + sum_p hA[st, p]
    KB[p] and its derivatives KB[st] stay in cache; per step its record (at t0, before the update, from x: the
    block is written back to x first), its update and its projection; after the steps, or at the first step whose
    update is not finite when there are several, the copy back into x. Records go to row kk // stride - r0 of REC
    and RSIG. Returns a sum that is non-zero or NaN if an entry is not finite."""
    S = hB.shape[0]
    bad = 0.0
    YB = KB[S]
    XB = KB[S + 1]
    lq = np.int64(0)
    for i0 in range(lo, hi, LB):
        nb = min(LB, hi - i0)
        lqd = nb * D
        lc = 2 * nb * D
        ml = lc + nb * NC
        for j in range(nb * D):
            XB[j] = x[oq + i0 * D + j]
            XB[lqd + j] = x[oqd + i0 * D + j]
        for j in range(nb * NC):
            XB[lc + j] = x[oc + i0 * NC + j]
        if keep:
            for j in range(nb * D):
                BK[oq + i0 * D + j] = XB[j]
                BK[oqd + i0 * D + j] = XB[lqd + j]
            for j in range(nb * NC):
                BK[oc + i0 * NC + j] = XB[lc + j]
        for kl in range(ka, kb):
            t0 = kl * h
            ml_ = kl - ka
            want = (kl % stride) == 0
            r = kl // stride - r0
            if CTRL_SAMPLED:
                if kl % PS.kc == 0:   # a sample of the controller at t0: its outputs held until the next one
                    local_stage(b, i0, nb, i0, t0, XB, lq, lqd, lc, KB[0], YS[ml_, 0], GS[ml_, 0], DS[ml_, 0],
                                np.bool_(False), SG, oxi, cl, off, PC, PA, PT, PN, PE, PS, np.bool_(True))
            for st in range(S):
                ts = t0 + Cc[st] * h
                if st > 0:
                    combine_seg(XB, 0, KB, YB, 0, ml, st, hA)
                YL = XB if st == 0 else YB
                local_stage(b, i0, nb, i0, ts, YL, lq, lqd, lc, KB[st], YS[ml_, st], GS[ml_, st], DS[ml_, st],
                            want and st == 0, SG, oxi, cl, off, PC, PA, PT, PN, PE, PS, np.bool_(False))
            if want:
                if kb > ka + 1:
                    block_to_x(x, XB, i0, nb, lqd, lc, oq, oqd, oc)
                YX = YS[ml_, 0]
                for i in range(i0, i0 + nb):
                    record_robot(r, b, i, x, YX, SG, REC, RSIG, oq, oqd, oxi, oc)
            bb = update_seg(XB, 0, KB, 0, ml, hB)
            bad += bb
            if bb == 0.0:
                if PROJECTS:
                    for iQ in range(nb):
                        ctrl_project(PC, i0 + iQ, XB, lc + iQ * NC)
            elif kb > ka + 1:
                break
        block_to_x(x, XB, i0, nb, lqd, lc, oq, oqd, oc)
    return bad


@inline
def block_to_x(x, XB, i0, nb, lqd, lc, oq, oqd, oc):
    """A block's local state from its vector XB back into x."""
    for j in range(nb * D):
        x[oq + i0 * D + j] = XB[j]
        x[oqd + i0 * D + j] = XB[lqd + j]
    for j in range(nb * NC):
        x[oc + i0 * NC + j] = XB[lc + j]


@entry(nrt=False)
def run_serial_core(X, k0, k1, h, stride, final, hA, hB, Cc, REC, RSIG, RLEAD, FAIL, N, oq, oqd, oxi, oc,
                    indptr, indices, ldata, bpin, cl, off, K, PL, PD, PO, PC, PA, PT, PN, PE, PS, KS, YS, SG, GS, DS,
                    KB, BK, G, dist):
    """Advance every sample of X from step k0 to k1 (samples one after the other), layer by layer, in chunks of
    YS.shape[0] steps: the observer layer of the chunk's steps, each through every stage and its update
    (:func:`obs_steps`), then every robot through those steps (:func:`local_steps_core`). At a non-finite entry
    the chunk is restored (robots from the backup BK, the observer from its stage state at the chunk's first step)
    and run again step by step, so that the failure is reported at its step (FAIL[b] = step + 1). With ``final``,
    the record at k1 when it is a record step (signals from one :func:`evaluate`, into BK's room). The work arrays
    come from the caller (System._run_serial), so the loop runs without reference counting."""
    r0 = (k0 + stride - 1) // stride
    for b in range(X.shape[0]):
        x = X[b]
        FAIL[b] = -1
        m = YS.shape[0]
        ka = k0
        while ka < k1:
            kb = min(ka + m, k1)
            bad = obs_steps(b, ka, kb, h, x, KS, YS, GS, DS, hA, hB, Cc, N, oq, oqd, oxi, oc, indptr, indices,
                            ldata, bpin, cl, off, K, PL, PD, PO, PC, PA, PT, PN, PE, PS)
            bad += local_steps_core(b, np.int64(0), N, ka, kb, h, stride, r0, kb > ka + 1, x, BK, YS, GS, DS, hA,
                                    hB, Cc, SG, REC, RSIG, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl,
                                    off, K, PL, PD, PO, PC, PA, PT, PN, PE, PS, KB)
            if bad != 0.0 or not math.isfinite(bad):
                if kb > ka + 1:   # back to the chunk's start, then step by step
                    for j in range(oxi):
                        x[j] = BK[j]
                    for j in range(oxi, oc):
                        x[j] = YS[0, 0, j]
                    for j in range(oc, x.shape[0]):
                        x[j] = BK[j]
                    for kk in range(ka, kb):   # and the records the first pass made after the failure
                        if (kk % stride) == 0:
                            REC[kk // stride - r0, b] = 0.0
                            RSIG[kk // stride - r0, b] = 0.0
                    m = 1
                    continue
                FAIL[b] = ka + 1
                break
            if b == 0:
                for kk in range(ka, kb):
                    if (kk % stride) == 0:
                        record_leaders(kk // stride - r0, GS[kk - ka, 0], RLEAD, K)
            ka = kb
        if final and k1 % stride == 0 and FAIL[b] < 0:
            r = k1 // stride - r0
            evaluate(b, np.int64(0), N, k1 * h, x, BK, SG, np.bool_(True), G, dist, N, oq, oqd, oxi, oc, indptr,
                     indices, ldata, bpin, cl, off, PL, PD, PO, PC, PA, PT, PN, PE, PS)
            for i in range(N):
                record_robot(r, b, i, x, x, SG, REC, RSIG, oq, oqd, oxi, oc)
            if b == 0:
                record_leaders(r, G, RLEAD, K)


# ------------------------------------------------------------------------------------------------ embedded pairs
# Integration state of a sample between calls of run_adaptive (columns of ST)
ADAPTIVE_STATE = ("t", "h", "err_old", "accepted", "rejected", "h_min", "h_max", "stiff_run", "nonstiff_run",
                  "stiff_since", "stiff_stretches", "evaluations", "next_record", "stiff_time")


@inline
def first_stage(b, t, x, KS, ST, SG, G, dist, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl, off, K, PL, PD,
                PO, PC, PA, PT, PN, PE, PS):
    """The first stage k_0 = f(t, x) of an adaptive step (at a call's start, and after a projection moved x)."""
    evaluate(np.int64(0), np.int64(0), N, t, x, KS[0], SG, np.bool_(False), G, dist, N, oq, oqd, oxi, oc, indptr,
             indices, ldata, bpin, cl, off, PL, PD, PO, PC, PA, PT, PN, PE, PS)
    ST[b, 11] += 1


@entry(nrt=False)
def run_adaptive_core(X, ST, RT, rbase, rlim, tstop, rtol, ATOL, hmax, hmin, TA, TE, TC, TP, kexp, istf, stab, REC,
                      RSIG, RLEAD, FAIL, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl, off, K,
                      PL, PD, PO, PC, PA, PT, PN, PE, PS, KS, Yb, Yn, Ys, DZ, W, SG, G, dist, hTA):
    """Advance every sample of X with an embedded pair under error control (docs/model.md, Integration).

    ST[b] carries the sample's integration state across calls (columns ADAPTIVE_STATE). Records RT[r] (dense
    output) for rbase <= r < rlim go to row r - rbase of REC/RSIG/RLEAD. A call ends before a step that would
    need a record beyond rlim, so results do not depend on how a run is split. The work arrays KS, Yb, Yn, Ys, DZ,
    W, SG, G, dist come from the caller (System.run_adaptive), so the loop runs without reference counting; hTA
    holds h TA of the trial step, for combine_range."""
    n = X.shape[1]
    S = TA.shape[0] - 1
    nrt = RT.shape[0]
    for b in range(X.shape[0]):
        x = X[b]
        t = ST[b, 0]
        h = ST[b, 1]
        errold = ST[b, 2]
        r = int(ST[b, 12])
        FAIL[b] = -1.0
        if r < rlim:
            first_stage(b, t, x, KS, ST, SG, G, dist, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl, off,
                        K, PL, PD, PO, PC, PA, PT, PN, PE, PS)
            while r < rlim and r < nrt and RT[r] <= t:
                # the record of point r (time RT[r]) from x: signals, then row r - rbase (written out: numba
                # cannot inline a call of more than 30 arguments, which Python passes as *args)
                evaluate(np.int64(0), np.int64(0), N, RT[r], x, DZ, SG, np.bool_(True), G, dist, N, oq, oqd, oxi, oc,
                         indptr, indices, ldata, bpin, cl, off, PL, PD, PO, PC, PA, PT, PN, PE, PS)
                record_rows(r - rbase, b, x, SG, G, REC, RSIG, RLEAD, N, oq, oqd, oxi, oc, K)
                r += 1
        rejected = False
        while r < rlim and r < nrt:
            if h > hmax:
                h = hmax
            tn = t + h
            if t + 1.0001 * h >= tstop:
                h = tstop - t
                tn = tstop
            if not (h >= hmin) or tn <= t:  # NaN, below the floor, or too small to move t: stop with a report
                FAIL[b] = t
                break
            for st in range(1, S + 1):
                for p in range(st):
                    hTA[st, p] = h * TA[st, p]
                combine_range(np.int64(0), n, x, KS, Yb, st, hTA)
                if st == istf:
                    for j in range(n):
                        Ys[j] = Yb[j]
                ts = t + TC[st] * h if st < S else tn
                evaluate(np.int64(0), np.int64(0), N, ts, Yb, KS[st], SG, np.bool_(False), G, dist, N, oq, oqd, oxi,
                         oc, indptr, indices, ldata, bpin, cl, off, PL, PD, PO, PC, PA, PT, PN, PE, PS)
            ST[b, 11] += S
            acc = 0.0
            for j in range(n):
                ee = 0.0
                for p in range(S + 1):
                    ee += TE[p] * KS[p, j]
                sc = ATOL[j] + rtol * max(abs(x[j]), abs(Yb[j]))
                qv = h * ee / sc
                acc += qv * qv
            err = math.sqrt(acc / n)
            if not (err <= 1.0):
                ST[b, 4] += 1
                h *= step_rejected(err, kexp)
                rejected = True
                if h < hmin:
                    FAIL[b] = t
                    if not math.isfinite(err):
                        for j in range(n):
                            x[j] = Yb[j]
                    break
                continue
            nxt = r
            while nxt < nrt and RT[nxt] <= tn:
                nxt += 1
            if nxt > rlim:
                break
            while r < nxt:   # dense output at the records of this step
                th = (RT[r] - t) / h
                if th >= 1.0:
                    for j in range(n):
                        Yn[j] = Yb[j]
                else:
                    for p in range(S + 1):
                        wp = 0.0
                        thp = th
                        for m_ in range(TP.shape[1]):
                            wp += TP[p, m_] * thp
                            thp *= th
                        W[p] = h * wp
                    for j in range(n):
                        v = x[j]
                        for p in range(S + 1):
                            v += W[p] * KS[p, j]
                        Yn[j] = v
                # the record of point r (time RT[r]) from Yn: signals, then row r - rbase (written out: numba
                # cannot inline a call of more than 30 arguments, which Python passes as *args)
                evaluate(np.int64(0), np.int64(0), N, RT[r], Yn, DZ, SG, np.bool_(True), G, dist, N, oq, oqd, oxi, oc,
                         indptr, indices, ldata, bpin, cl, off, PL, PD, PO, PC, PA, PT, PN, PE, PS)
                record_rows(r - rbase, b, Yn, SG, G, REC, RSIG, RLEAD, N, oq, oqd, oxi, oc, K)
                r += 1
            if istf >= 0:   # stiffness detection (Hairer & Wanner's test on the last two stages)
                num = 0.0
                den = 0.0
                for j in range(n):
                    u = KS[S, j] - KS[istf, j]
                    w_ = Yb[j] - Ys[j]
                    num += u * u
                    den += w_ * w_
                if den > 0.0 and h * math.sqrt(num / den) > 0.98 * stab:
                    ST[b, 8] = 0.0
                    ST[b, 7] += 1
                    if ST[b, 7] == 15:
                        ST[b, 10] += 1
                        if ST[b, 10] == 1:
                            ST[b, 13] = t
                else:
                    ST[b, 8] += 1
                    if ST[b, 8] >= 6:
                        ST[b, 7] = 0.0
            for j in range(n):
                x[j] = Yb[j]
                KS[0, j] = KS[S, j]
            t = tn
            moved = False
            if PROJECTS:
                for i in range(N):
                    if ctrl_project(PC, i, x, oc + i * NC):
                        moved = True
            if moved:  # the projection changed x: the first stage of the next step is evaluated again
                first_stage(b, t, x, KS, ST, SG, G, dist, N, oq, oqd, oxi, oc, indptr, indices, ldata, bpin, cl,
                            off, K, PL, PD, PO, PC, PA, PT, PN, PE, PS)
            ST[b, 3] += 1
            if h < ST[b, 5]:
                ST[b, 5] = h
            if h > ST[b, 6]:
                ST[b, 6] = h
            fac = step_accepted(err, errold, kexp, rejected)
            errold = max(err, 1e-4)
            rejected = False
            if t >= tstop:
                break
            h *= fac
        ST[b, 0] = t
        ST[b, 1] = h
        ST[b, 2] = errold
        ST[b, 12] = r


