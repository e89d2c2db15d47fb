"""Module-level numba kernels of :mod:`cftlab.fast` (module level so that ``cache=True`` works across processes).

Imported only when the fast path is used; numba is an optional dependency (``cftlab[fast]``).
"""

import math

import numba as nb
import numpy as np

jit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
# inlined helpers: no call or reference-counting overhead per robot
ijit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy", inline="always")
pjit = nb.njit(cache=True, fastmath=False, parallel=True, nogil=True, error_model="numpy")

@ijit
def sgnpow(x, p):
    if x > 0.0:
        return x**p
    if x < 0.0:
        return -((-x) ** p)
    return 0.0

@ijit
def smooth(x, mode, width):
    if mode == 0:
        return math.tanh(x / width)
    if mode == 1:
        v = x / width
        return 1.0 if v > 1.0 else (-1.0 if v < -1.0 else v)
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)

@ijit
def deadzone(tau, dz):
    # dz = [kind, dh, dl, r0, rs, rc, l0, ls, lc, sat]
    if dz[0] == 0.0:
        out = tau
    else:
        up = tau - dz[1]
        lo = tau - dz[2]
        if up >= 0.0:
            sl = dz[3]
            if dz[4] != 0.0:
                sl = sl + dz[4] * math.sin(tau)
            if dz[5] != 0.0:
                sl = sl + dz[5] * math.cos(tau)
            out = sl * up
        elif lo <= 0.0:
            sl = dz[6]
            if dz[7] != 0.0:
                sl = sl + dz[7] * math.sin(tau)
            if dz[8] != 0.0:
                sl = sl + dz[8] * math.cos(tau)
            out = sl * lo
        else:
            out = 0.0
    if out > dz[9]:
        out = dz[9]
    elif out < -dz[9]:
        out = -dz[9]
    return out

@ijit
def arm_terms(lam, i, g, c1, c2, s2, c12, qd1, qd2):
    """Two-link arm of spec §9.1 in the lambda parameters of robot i: (H11, H12, H22, (C qd)_1, (C qd)_2, G1, G2)."""
    h11 = lam[i, 0] + 2.0 * lam[i, 1] * c2
    h12 = lam[i, 2] + lam[i, 1] * c2
    h22 = lam[i, 2]
    hs = lam[i, 1] * s2
    cq1 = -hs * qd2 * (2.0 * qd1 + qd2)
    cq2 = hs * qd1 * qd1
    g2 = g * lam[i, 4] * c12
    g1 = g * lam[i, 3] * c1 + g2
    return h11, h12, h22, cq1, cq2, g1, g2


@jit
def robot(x, dx, sig, want, i, N, m, indptr, indices, data, b, cl, off, lt, ln, g, gam, dist,
          obs, cp, centers, inv, beta, dz):
    # --- layout offsets
    iq = 2 * i
    iqd = 2 * N + 2 * i
    ixi = 4 * N + 6 * i
    iK = 10 * N + 2 * m * i
    iw = 10 * N + 2 * m * N + i
    q1 = x[iq]
    q2 = x[iq + 1]
    qd1 = x[iqd]
    qd2 = x[iqd + 1]
    k = cl[i]
    # --- observer, eq. (7): Phi = (L xi)_i + b_i (xi_i - gamma_k)
    for r in range(6):
        acc = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            acc += data[e] * x[4 * N + 6 * indices[e] + r]
        acc += b[i] * (x[ixi + r] - gam[k, r // 2, r % 2])
        lev = r // 2
        if obs[7] == 1.0:  # sig(.)^2 and sig(.)^(1/2), the paper's exponents
            sq = math.sqrt(abs(acc))
            law = obs[lev] * acc * abs(acc) + obs[3 + lev] * (sq if acc > 0.0 else -sq)
        else:
            law = obs[lev] * sgnpow(acc, obs[6]) + obs[3 + lev] * sgnpow(acc, obs[8])
        if lev < 2:
            dx[ixi + r] = x[ixi + r + 2] - law
        else:
            sg = 1.0 if acc > 0.0 else (-1.0 if acc < 0.0 else 0.0)
            dx[ixi + r] = -law - obs[9] * sg
    xh1 = x[ixi]
    xh2 = x[ixi + 1]
    vh1 = x[ixi + 2]
    vh2 = x[ixi + 3]
    ah1 = x[ixi + 4]
    ah2 = x[ixi + 5]
    # --- nominal model terms
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    c1 = math.cos(q1)
    c12 = math.cos(q1 + q2)
    n11, n12, n22, C0q1, C0q2, G01, G02 = arm_terms(ln, i, g, c1, c2, s2, c12, qd1, qd2)
    # --- local errors
    e1 = q1 - off[i, 0] - xh1
    e2 = q2 - off[i, 1] - xh2
    ed1 = qd1 - vh1
    ed2 = qd2 - vh2
    kind = cp[0]
    nn1 = 0.0
    nn2 = 0.0
    bi = beta[i]
    if kind == 0.0:
        # HFNA, spec §6.2-6.4; cp = [0, s0, e0, s4, e4, a, pa1, pw, pN, peq, phi, plo, m4/n4, a1, a2, leak,
        #                            mode, width, comp]
        # one pow per power pair: |e|^(a-1) = |e|^a / |e|; with t = |w|^((n4-m4)/m4):
        # w^(n4/m4) = w t and w^((2m4-n4)/m4) = w / t (exponents 1 + r and 1 - r)
        s0 = cp[1]
        ea1 = abs(e1) ** cp[5]
        ea2 = abs(e2) ** cp[5]
        D1 = cp[2] + s0 * ea1
        D2 = cp[2] + s0 * ea2
        w1 = ed1 / D1
        w2 = ed2 / D2
        tw1 = abs(w1) ** cp[8]
        tw2 = abs(w2) ** cp[8]
        s1 = e1 + w1 * tw1
        s2_ = e2 + w2 * tw2
        G1 = -s0 * cp[5] * (ea1 / e1 if e1 != 0.0 else 0.0)
        G2 = -s0 * cp[5] * (ea2 / e2 if e2 != 0.0 else 0.0)
        d1 = cp[3] * sgnpow(s1, cp[10]) + cp[4] * sgnpow(s1, cp[11])
        d2 = cp[3] * sgnpow(s2_, cp[10]) + cp[4] * sgnpow(s2_, cp[11])
        in1 = ah1 - G1 * ed1 * ed1 / D1 - cp[12] * D1 * D1 * (w1 / tw1 if w1 != 0.0 else 0.0) - d1
        in2 = ah2 - G2 * ed2 * ed2 / D2 - cp[12] * D2 * D2 * (w2 / tw2 if w2 != 0.0 else 0.0) - d2
        t21 = C0q1 + G01 + n11 * in1 + n12 * in2
        t22 = C0q2 + G02 + n12 * in1 + n22 * in2
        # RBF features, z = col(q, qd)
        sg1 = smooth(s1, int(cp[16]), cp[17])
        sg2 = smooth(s2_, int(cp[16]), cp[17])
        vp = x[iw]
        if cp[18] == 1.0:
            z2 = q1 * q1 + q2 * q2 + qd1 * qd1 + qd2 * qd2
            for j in range(m):
                d2z = z2 - 2.0 * (q1 * centers[j, 0] + q2 * centers[j, 1] + qd1 * centers[j, 2]
                                  + qd2 * centers[j, 3]) + (centers[j, 0] ** 2 + centers[j, 1] ** 2
                                                            + centers[j, 2] ** 2 + centers[j, 3] ** 2)
                if d2z < 0.0:
                    d2z = 0.0
                ph = math.exp(-d2z * inv[j])
                K1 = x[iK + 2 * j]
                K2 = x[iK + 2 * j + 1]
                nn1 += K1 * ph
                nn2 += K2 * ph
                dx[iK + 2 * j] = cp[13] * ph * s1 - cp[15] * K1
                dx[iK + 2 * j + 1] = cp[13] * ph * s2_ - cp[15] * K2
            dx[iw] = cp[14] * (abs(s1) + abs(s2_)) - cp[15] * vp
            t11 = -nn1 - (bi + vp) * sg1
            t12 = -nn2 - (bi + vp) * sg2
        else:
            for j in range(2 * m):
                dx[iK + j] = 0.0
            dx[iw] = 0.0
            t11 = -bi * sg1
            t12 = -bi * sg2
    elif kind == 1.0:
        # PD consensus; cp = [1, kp, kd]
        s1 = ed1 + (cp[1] / cp[2]) * e1
        s2_ = ed2 + (cp[1] / cp[2]) * e2
        t21 = C0q1 + G01 + n11 * ah1 + n12 * ah2
        t22 = C0q2 + G02 + n12 * ah1 + n22 * ah2
        t11 = -cp[1] * e1 - cp[2] * ed1
        t12 = -cp[1] * e2 - cp[2] * ed2
        for j in range(2 * m):
            dx[iK + j] = 0.0
        dx[iw] = 0.0
    else:
        # NTSM (Feng, Yu & Man 2002); cp = [2, gamma, p/q, 2-p/q, q/p, k, mode, width]
        s1 = e1 + sgnpow(ed1, cp[2]) / cp[1]
        s2_ = e2 + sgnpow(ed2, cp[2]) / cp[1]
        i1 = ah1 - cp[1] * cp[4] * sgnpow(ed1, cp[3])
        i2 = ah2 - cp[1] * cp[4] * sgnpow(ed2, cp[3])
        t21 = C0q1 + G01 + n11 * i1 + n12 * i2
        t22 = C0q2 + G02 + n12 * i1 + n22 * i2
        t11 = -(cp[5] + bi) * smooth(s1, int(cp[6]), cp[7])
        t12 = -(cp[5] + bi) * smooth(s2_, int(cp[6]), cp[7])
        for j in range(2 * m):
            dx[iK + j] = 0.0
        dx[iw] = 0.0
    tau1 = t11 + t21
    tau2 = t12 + t22
    psi1 = deadzone(tau1, dz)
    psi2 = deadzone(tau2, dz)
    # --- true plant, eq. (2)
    h11, h12, h22, Cq1, Cq2, Gt1, Gt2 = arm_terms(lt, i, g, c1, c2, s2, c12, qd1, qd2)
    r1 = psi1 - Cq1 - Gt1 - dist[0]
    r2 = psi2 - Cq2 - Gt2 - dist[1]
    inv_det = 1.0 / (h11 * h22 - h12 * h12)
    qdd1 = (h22 * r1 - h12 * r2) * inv_det
    qdd2 = (h11 * r2 - h12 * r1) * inv_det
    dx[iq] = qd1
    dx[iq + 1] = qd2
    dx[iqd] = qdd1
    dx[iqd + 1] = qdd2
    if want:
        # sig[i] = [s1 s2 ehat1 ehat2 edhat1 edhat2 tau1 tau2 t1_1 t1_2 t2_1 t2_2 psi1 psi2 qdd1 qdd2
        #           F1 F2 eps1 eps2]
        F1 = (n11 * qdd1 + n12 * qdd2) - (h11 * qdd1 + h12 * qdd2) + (C0q1 - Cq1) + (G01 - Gt1) - dist[0] \
            - (tau1 - psi1)
        F2 = (n12 * qdd1 + n22 * qdd2) - (h12 * qdd1 + h22 * qdd2) + (C0q2 - Cq2) + (G02 - Gt2) - dist[1] \
            - (tau2 - psi2)
        vals = (s1, s2_, e1, e2, ed1, ed2, tau1, tau2, t11, t12, t21, t22, psi1, psi2, qdd1, qdd2,
                F1, F2, F1 - nn1, F2 - nn2)
        for c in range(20):
            sig[i, c] = vals[c]

@pjit
def rhs_par(X, DX, SIG, want, N, m, indptr, indices, data, b, cl, off, lt, ln, g, gam, dist, obs, cp,
            centers, inv, beta, dz):
    B = X.shape[0]
    for it in nb.prange(B * N):
        s = it // N
        i = it - s * N
        robot(X[s], DX[s], SIG[s], want, i, N, m, indptr, indices, data, b, cl, off, lt, ln, g, gam, dist,
              obs, cp, centers, inv, beta, dz)

@jit
def rhs_ser(X, DX, SIG, want, N, m, indptr, indices, data, b, cl, off, lt, ln, g, gam, dist, obs, cp,
            centers, inv, beta, dz):
    B = X.shape[0]
    for s in range(B):
        xs, dxs, sgs = X[s], DX[s], SIG[s]
        for i in range(N):
            robot(xs, dxs, sgs, want, i, N, m, indptr, indices, data, b, cl, off, lt, ln, g, gam,
                  dist, obs, cp, centers, inv, beta, dz)

@jit
def rhs_all(X, DX, SIG, want, N, m, indptr, indices, data, b, cl, off, lt, ln, g, gam, dist, obs, cp,
            centers, inv, beta, dz):
    # threads pay off only for enough (sample, robot) pairs; a parallel region costs tens of microseconds
    if X.shape[0] * N >= 512:
        rhs_par(X, DX, SIG, want, N, m, indptr, indices, data, b, cl, off, lt, ln, g, gam, dist, obs, cp,
                centers, inv, beta, dz)
    else:
        rhs_ser(X, DX, SIG, want, N, m, indptr, indices, data, b, cl, off, lt, ln, g, gam, dist, obs, cp,
                centers, inv, beta, dz)

@jit
def run(X, k0, nsteps, stride, method, dt, REC, N, m, indptr, indices, data, b, cl, off, lt, ln, g,
        GAM, DIST, obs, cp, centers, inv, beta, dz):
    """Advance X (B, n) from step k0 by nsteps; X after every stride-th step goes to REC[r].
    Returns -1, or the step index at which the state stopped being finite."""
    B, n = X.shape
    k1 = np.empty_like(X)
    k2 = np.empty_like(X)
    k3 = np.empty_like(X)
    k4 = np.empty_like(X)
    tmp = np.empty_like(X)
    sig = np.empty((B, 1, 20))
    # flat views: the stage updates are plain (vectorisable) loops over B*n numbers
    Xf = X.reshape(-1)
    k1f = k1.reshape(-1)
    k2f = k2.reshape(-1)
    k3f = k3.reshape(-1)
    k4f = k4.reshape(-1)
    tf = tmp.reshape(-1)
    M = B * n
    h2 = 0.5 * dt
    h6 = dt / 6.0
    r = 0
    for st in range(nsteps):
        kk = k0 + st
        h0 = 2 * kk
        if method == 0:
            rhs_all(X, k1, sig, False, N, m, indptr, indices, data, b, cl, off, lt, ln, g, GAM[h0], DIST[h0],
                    obs, cp, centers, inv, beta, dz)
            for j in range(M):
                tf[j] = Xf[j] + h2 * k1f[j]
            rhs_all(tmp, k2, sig, False, N, m, indptr, indices, data, b, cl, off, lt, ln, g, GAM[h0 + 1],
                    DIST[h0 + 1], obs, cp, centers, inv, beta, dz)
            for j in range(M):
                tf[j] = Xf[j] + h2 * k2f[j]
            rhs_all(tmp, k3, sig, False, N, m, indptr, indices, data, b, cl, off, lt, ln, g, GAM[h0 + 1],
                    DIST[h0 + 1], obs, cp, centers, inv, beta, dz)
            for j in range(M):
                tf[j] = Xf[j] + dt * k3f[j]
            rhs_all(tmp, k4, sig, False, N, m, indptr, indices, data, b, cl, off, lt, ln, g, GAM[h0 + 2],
                    DIST[h0 + 2], obs, cp, centers, inv, beta, dz)
            for j in range(M):
                Xf[j] = Xf[j] + h6 * (k1f[j] + 2.0 * k2f[j] + 2.0 * k3f[j] + k4f[j])
        elif method == 1:
            rhs_all(X, k1, sig, False, N, m, indptr, indices, data, b, cl, off, lt, ln, g, GAM[h0], DIST[h0],
                    obs, cp, centers, inv, beta, dz)
            for j in range(M):
                tf[j] = Xf[j] + dt * k1f[j]
            rhs_all(tmp, k2, sig, False, N, m, indptr, indices, data, b, cl, off, lt, ln, g, GAM[h0 + 2],
                    DIST[h0 + 2], obs, cp, centers, inv, beta, dz)
            for j in range(M):
                Xf[j] = Xf[j] + (dt / 2.0) * (k1f[j] + k2f[j])
        else:
            rhs_all(X, k1, sig, False, N, m, indptr, indices, data, b, cl, off, lt, ln, g, GAM[h0], DIST[h0],
                    obs, cp, centers, inv, beta, dz)
            for j in range(M):
                Xf[j] = Xf[j] + dt * k1f[j]
        acc = 0.0
        for j in range(M):  # a NaN or Inf anywhere makes the sum non-finite
            acc += Xf[j] * 0.0
        if acc != 0.0 or not math.isfinite(acc):
            return kk + 1
        if (kk + 1) % stride == 0:
            REC[r] = X
            r += 1
    return -1
