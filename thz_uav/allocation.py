r"""Exact per-UAV bandwidth and power allocation for given offloading decisions (convex subproblems).

The share and power blocks of the optimisation reference (:mod:`thz_uav.reference`, whose docstring
derives them) and :func:`allocate_given_alpha`, which the core uses under ``actions.allocation=optimal``
(the hybrid ``rmappo_opt``: α and the trajectory learned, shares and powers solved each slot the way P1.1
solves the CPU frequencies). Everything is vectorised over leading dimensions, MU slots last.
"""
from __future__ import annotations

import math

import numpy as np

from thz_uav import channel

_LN2 = math.log(2.0)
_SMALL = 1e-3
"""Below this SNR the log1p differences are evaluated by their series (no cancellation)."""
_STEP = 4.0
"""Largest Newton step in log variables."""



def _log_psi(z):
    r"""ln ψ(x) and its log-log slope at x = e^z, ψ(x) = x² (ln(1+x) − x/(1+x)) / ln²(1+x)."""
    x = np.exp(z)
    small = x < _SMALL
    xs = np.where(small, x, 0.0)
    xl = np.where(small, 1.0, x)
    lg = np.log1p(xl)
    num = lg - xl / (1.0 + xl)
    s1 = 0.5 + xs * (-2.0 / 3.0 + xs * (0.75 - 0.8 * xs))  # num = x² s1
    s2 = 1.0 + xs * (-0.5 + xs * (1.0 / 3.0 - 0.25 * xs))  # ln(1+x) = x s2
    lp = np.where(small, 2.0 * z + np.log(s1) - 2.0 * np.log(s2), 2.0 * z + np.log(num) - 2.0 * np.log(lg))
    slope = np.where(small, 2.0 + 1.0 / ((1.0 + xs) ** 2 * s1) - 2.0 / ((1.0 + xs) * s2),
                     2.0 + xl * xl / ((1.0 + xl) ** 2 * num) - 2.0 * xl / ((1.0 + xl) * lg))
    return lp, np.maximum(slope, 0.5)


def solve_shares(weight, snr_full, budget: float = 1.0, max_iter: int = 40, tol: float = 1e-12):
    r"""Exact :math:`\min_\omega \sum_u w_u / (\omega_u \ln(1 + k_u/\omega_u))` s.t. Σω ≤ budget, ω ≥ 0.

    weight w ``[..., M]`` ≥ 0 (0: the MU gets no share), snr_full k ``[..., M]`` ≥ 0 (SNR with the whole
    band; 0: no share). Convex; KKT ψ(k_u/ω_u) = λ k_u² / w_u solved by joint Newton on (ln x_u, ln λ)
    (see the module docstring). The budget binds whenever an MU is active. Returns ω ``[..., M]``.
    """
    weight = np.asarray(weight, dtype=np.float64)
    snr_full = np.asarray(snr_full, dtype=np.float64)
    active = (weight > 0) & (snr_full > 0)
    n = active.sum(axis=-1, keepdims=True)
    if max_iter <= 0:  # equal shares of the active MUs
        return np.where(active, budget / np.maximum(n, 1) * (1.0 - 1e-14), 0.0)
    any_active = n > 0
    k = np.where(active, snr_full, 1.0)
    b = 2.0 * np.log(k) - np.log(np.where(active, weight, 1.0))
    z = np.log(k * np.maximum(n, 1) / budget)  # equal shares
    lp, _ = _log_psi(z)
    t = np.where(active, lp - b, 0.0).sum(axis=-1, keepdims=True) / np.maximum(n, 1)
    for _ in range(max_iter):
        lp, slope = _log_psi(z)
        r = np.where(active, lp - t - b, 0.0)
        w = np.where(active, k * np.exp(-z), 0.0)
        s = np.where(any_active, w.sum(axis=-1, keepdims=True), budget)
        g = w / slope
        gs = np.where(any_active, g.sum(axis=-1, keepdims=True), 1.0)
        dt = (s * np.log(s / budget) + (g * r).sum(axis=-1, keepdims=True)) / gs
        dt = np.clip(dt, -_STEP, _STEP)
        dz = np.clip(np.where(active, (dt - r) / slope, 0.0), -_STEP, _STEP)
        z = z + dz
        t = t + dt
        if np.max(np.abs(dz)) < tol and np.max(np.abs(dt)) < tol:
            break
    w = np.where(active, k * np.exp(-z), 0.0)
    s = w.sum(axis=-1, keepdims=True)
    return np.where(active, w * (budget / np.where(s > 0, s, 1.0)) * (1.0 - 1e-14), 0.0)


def _log_a_b(z):
    r"""ln A, ln B and y A'/A, y B'/B at y = e^z, A = (1+y) ln(1+y) − y, B = (1+y) ln²(1+y)."""
    y = np.exp(z)
    small = y < _SMALL
    ys = np.where(small, y, 0.0)
    yl = np.where(small, 1.0, y)
    lg = np.log1p(yl)
    a_large = (1.0 + yl) * lg - yl
    sa = 0.5 + ys * (-1.0 / 6.0 + ys * (1.0 / 12.0 - ys / 20.0))  # A = y² sa
    s2 = 1.0 + ys * (-0.5 + ys * (1.0 / 3.0 - 0.25 * ys))  # ln(1+y) = y s2
    log_a = np.where(small, 2.0 * z + np.log(sa), np.log(a_large))
    log_b = np.where(small, np.log1p(ys) + 2.0 * (z + np.log(s2)), np.log1p(yl) + 2.0 * np.log(lg))
    # y A'/A = y ln(1+y) / A; y B'/B = y (L + 2) / ((1+y) L)
    slope_a = np.where(small, s2 / sa, yl * lg / a_large)
    slope_b = np.where(small, (ys * s2 + 2.0) / ((1.0 + ys) * s2), yl * (lg + 2.0) / ((1.0 + yl) * lg))
    return log_a, log_b, slope_a, slope_b


def solve_powers(result_bits, share, snr_per_w_full, bandwidth_hz: float, eta: float, power_max_w: float,
                 max_iter: int = 60, tol: float = 1e-12):
    r"""Exact :math:`\min_p \sum_u (1 - \eta + \eta p_u) D_u / R(\omega_u, p_u)` s.t. Σp ≤ P_max, p ≥ 0.

    result_bits D_post ``[..., M]``, share ω_dl ``[..., M]`` (MUs with D_post = 0 or ω = 0 get p = 0),
    snr_per_w_full: h / (B σ²) per MU (SNR per watt with the whole band). R = ωB log2(1 + p m), m = that / ω.
    Global minimiser by the monotone one-multiplier KKT system (module docstring). Returns p ``[..., M]`` in W.
    """
    result_bits = np.asarray(result_bits, dtype=np.float64)
    share = np.asarray(share, dtype=np.float64)
    active = (result_bits > 0) & (share > 0) & (np.asarray(snr_per_w_full) > 0)
    n = active.sum(axis=-1, keepdims=True)
    if eta >= 1.0:
        return np.zeros_like(share)
    m = np.where(active, snr_per_w_full / np.where(active, share, 1.0), 1.0)
    log_g = np.log(np.where(active, result_bits * _LN2 / (bandwidth_hz * np.where(active, share, 1.0)), 1.0))
    target = np.log((1.0 - eta) * m)
    z_eq = np.log(m * power_max_w / np.maximum(n, 1))
    log_eta = math.log(eta) if eta > 0 else -np.inf

    # unconstrained minimisers (μ = 0): η A(y) = (1 − η) m
    if eta > 0:
        z = np.log(np.sqrt(2.0 * (1.0 - eta) * m / eta))  # small-y start
        for _ in range(max_iter):
            log_a, _, slope_a, _ = _log_a_b(z)
            dz = np.clip(np.where(active, -(log_eta + log_a - target) / slope_a, 0.0), -_STEP, _STEP)
            z = z + dz
            if np.max(np.abs(dz)) < tol:
                break
        z_free = z
        p_free = np.where(active, np.exp(z_free) / m, 0.0)
        fits = p_free.sum(axis=-1, keepdims=True) <= power_max_w
    else:
        z_free = np.full_like(m, np.inf)
        p_free = np.zeros_like(m)
        fits = ~(n > 0)
    if np.all(fits):
        return p_free

    # budget binds: joint Newton on (ln y_u, ν = ln μ) from equal power
    z = np.minimum(z_eq, z_free)
    log_a, log_b, _, _ = _log_a_b(z)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = ((1.0 - eta) * m - eta * np.exp(log_a)) / np.exp(log_b)
        nu_u = np.where(active & (tau > 0), np.log(np.where(tau > 0, tau, 1.0)) + log_g, np.nan)
    cnt = np.sum(~np.isnan(nu_u), axis=-1, keepdims=True)
    nu = np.where(cnt > 0, np.nansum(nu_u, axis=-1, keepdims=True) / np.maximum(cnt, 1), 0.0)
    for _ in range(max_iter):
        log_a, log_b, slope_a, slope_b = _log_a_b(z)
        la = log_eta + log_a
        lb = nu - log_g + log_b
        top = np.maximum(la, lb)
        lsum = top + np.log(np.exp(la - top) + np.exp(lb - top))
        theta = np.exp(lb - lsum)  # ∂F/∂ν
        slope = (1.0 - theta) * slope_a + theta * slope_b  # ∂F/∂z
        r = np.where(active, lsum - target, 0.0)
        p = np.where(active, np.exp(z) / m, 0.0)
        s = np.where(n > 0, p.sum(axis=-1, keepdims=True), power_max_w)
        gz = p / slope
        denom = (gz * theta).sum(axis=-1, keepdims=True)
        dnu = (s * np.log(s / power_max_w) - (gz * r).sum(axis=-1, keepdims=True)) / np.where(denom > 0, denom, 1.0)
        dnu = np.clip(np.where(fits, 0.0, dnu), -_STEP, _STEP)
        dz = np.clip(np.where(active, -(r + theta * dnu) / slope, 0.0), -_STEP, _STEP)
        z = z + dz
        nu = nu + dnu
        if np.max(np.abs(np.where(fits, 0.0, dz))) < tol and np.max(np.abs(dnu)) < tol:
            break
    p = np.where(active, np.exp(np.minimum(z, z_free)) / m, 0.0)
    s = p.sum(axis=-1, keepdims=True)
    p = np.where(s > power_max_w, p * (power_max_w / np.where(s > 0, s, 1.0)), p)
    return np.where(fits, p_free, p * (1.0 - 1e-14))



def _rate(share, bandwidth_hz, snr_full):
    """R = ω B log2(1 + k / ω) with k the SNR with the whole band (0 for ω = 0 or k = 0)."""
    active = (share > 0) & (snr_full > 0)
    w = np.where(active, share, 1.0)
    return np.where(active, w * bandwidth_hz * np.log1p(snr_full / w) / _LN2, 0.0)


def allocate_given_alpha(params, distance_m, task_bits, mask, alpha, rounds: int = 3):
    r"""Shares and powers ``(w_ul, w_dl, p_dl_w)`` ``[..., M]`` minimising the MU cost for fixed α.

    The uplink shares solve :math:`\min \sum_u A_u / R_{ul}(\omega_u)`, A_u = (η p_ul + 1 − η) α_u D_u, exactly
    (:func:`solve_shares`); the downlink shares and powers are coupled and are solved by ``rounds`` of
    alternating exact blocks (:func:`solve_shares`, :func:`solve_powers`), starting from equal power among the
    offloaders. MUs that do not offload get nothing; budgets are met (Σω ≤ 1, Σp ≤ P_max). The CPU
    frequencies are left to P1.1 (the rate floor and the frequencies do not enter these blocks).
    """
    ch, c, eta = params.channel, params.compute, params.objective.eta
    mask = np.asarray(mask, dtype=bool)
    d = np.where(mask, np.asarray(distance_m, dtype=np.float64), params.scenario.altitude_m)
    gain = channel.path_gain_lin(d, ch.gain_ref_lin, ch.absorption_per_m)
    k_ul = np.where(mask, ch.power_ul_w * gain / (ch.bandwidth_ul_hz * ch.noise_w_per_hz), 0.0)
    m_dl = np.where(mask, gain / (ch.bandwidth_dl_hz * ch.noise_w_per_hz), 0.0)
    bits = np.where(mask, np.asarray(task_bits, dtype=np.float64) * np.clip(alpha, 0.0, 1.0), 0.0)  # D_mec
    off = bits > 0
    n_off = off.sum(axis=-1, keepdims=True)
    w_ul = solve_shares(np.where(off, (eta * ch.power_ul_w + 1.0 - eta) * bits, 0.0), k_ul)
    p = np.where(off, ch.power_dl_max_w / np.maximum(n_off, 1) * (1.0 - 1e-14), 0.0)
    result = c.result_ratio * bits
    w_dl = solve_shares(np.where(off, (1.0 - eta + eta * p) * result, 0.0), p * m_dl)
    for _ in range(rounds - 1):
        p = solve_powers(result, w_dl, m_dl, ch.bandwidth_dl_hz, eta, ch.power_dl_max_w)
        w_dl = solve_shares(np.where(off, (1.0 - eta + eta * p) * result, 0.0), p * m_dl)
    return w_ul, w_dl, p
