"""The exact P1.1 solver of the sequential delay model: closed-form local part, one-multiplier KKT for the UAV."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from thz_uav.params import ComputeParams
from thz_uav.p11.common import _as_inputs, _check_feasible, _free_cpu_hz, _project_budget, local_cpu_hz
from thz_uav.p11.cubic import _cubic_root


def _uav_cpu_hz(d_mec, mask, compute: ComputeParams, eta: float, tol: float, max_iter: int):
    r"""UAV part of P1.1 for rows [B, M]; returns c_mec [B, M] in Hz (0 on padded slots).

    KKT: for multiplier λ ≥ 0 of :math:`\sum_u c_u \le C_v^{max}`, each active MU with D_mec > 0 takes
    c_u(λ) = max(C_min, r_u(λ)), r_u the positive root of :math:`2\eta q_v c^3 + (λ / (\beta_v D_{mec})) c^2 = 1-\eta`.
    λ = 0 if Σ c_u(0) ≤ budget (slack); otherwise Σ c_u(λ) = budget (convex decreasing in λ) is solved
    by safeguarded Newton in λ (bisection bracket), all rows at once, each row leaving as it converges,
    starting from the exact solution of the linear model c_u ≈ max(C_min, ((1−η) β_v D_mec / λ)^{1/2})
    (water-filling; exact for η = 0) refined by Newton steps on a model of the roots (:func:`_kkt_start`),
    and also using the tangent at λ = 0 (best near slack). The roots
    r_u are computed in s = λ^{-1/2}, where they are nearly linear (:func:`_cubic_root`), each evaluation
    after the first warm-started from the previous one's roots.
    """
    cmin, cmax = compute.cpu_min_hz, compute.cpu_uav_max_hz
    n_mask = mask.sum(axis=-1)
    _check_feasible(n_mask, cmin, cmax)
    act = mask & (d_mec > 0)
    n_act = act.sum(axis=-1)
    c = np.where(mask, cmin, 0.0)
    c_free = _free_cpu_hz(eta, compute.capacitance_uav)
    if c_free <= cmin or not act.any():  # η large (or 1): every MU at C_min, feasible by validation
        return c
    c_rem = cmax - (n_mask - n_act) * cmin  # budget left for the MUs that offload
    if math.isfinite(c_free):
        slack = n_act * c_free <= c_rem
    else:  # η = 0: the delay always wants more, the budget binds as soon as one MU offloads
        slack = n_act == 0
    if math.isfinite(c_free):
        c = np.where(act & slack[:, None], c_free, c)
    rows = np.flatnonzero(~slack)
    if rows.size == 0:
        return c

    a = act[rows]
    start = _kkt_start(d_mec[rows], a, c_rem[rows], n_act[rows], compute, eta, c_free, tol)
    cu_x = _kkt_newton(start, max_iter)
    sub = np.where(a, np.maximum(start.unit * cu_x, cmin), c[rows])  # C_min exactly, whatever the rounding of unit
    _project_budget(sub, mask[rows], cmin, cmax)
    c[rows] = sub
    return c


@dataclass
class _KktStart:
    """The Newton iteration's start for the rows whose budget binds (see :func:`_kkt_start`)."""

    rho0: np.ndarray
    unit: float
    roots: Callable
    x_min: float
    budget_x: np.ndarray
    tol_x: float
    lam: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    tangent_lo: np.ndarray


def _kkt_start(d_mec, a, cr, na, compute: ComputeParams, eta: float, c_free: float, tol: float) -> _KktStart:
    """The multiplier's start and bracket, and the roots' units, for rows [B, M] of D_mec with active mask ``a``,
    budget left ``cr`` and active count ``na`` (the rows of :func:`_uav_cpu_hz` whose budget binds)."""
    cmin, cmax = compute.cpu_min_hz, compute.cpu_uav_max_hz
    # σ_u = (β_v D_mec)^{1/2} in (cycles)^{1/2}, rooted factor by factor (no underflow); 1 on unused slots
    sigma = math.sqrt(compute.cycles_per_bit_uav) * np.sqrt(np.where(a, d_mec, 1.0))
    # Initial s0: exact for the linear model Σ max(C_min, s k_u) = c_rem, k_u = ((1−η) w_u)^{1/2}, which
    # overestimates every c_u: s0 ≤ s* = λ*^{-1/2}.
    k = np.where(a, math.sqrt(1.0 - eta) * sigma, 0.0)
    cum = np.cumsum(-np.sort(-k, axis=-1), axis=-1)
    j = np.arange(1, k.shape[-1] + 1)
    num = cr[:, None] - (na[:, None] - j) * cmin
    with np.errstate(divide="ignore"):
        s0 = np.where(cum > 0, num / np.where(cum > 0, cum, 1.0), np.inf).min(axis=-1)
    t0 = sigma * s0[:, None]  # [Hz]; the iterate is λ normalised by λ0 = s0^{-2}, so t = t0 / sqrt(λ / λ0)
    target_tol = tol * cmax

    # The roots in units of c_free: x_u = r_u / c_free solves x³ + x²/ρ_u² = 1 with ρ_u = (1 − η)^{1/2} t_u / c_free
    # (η = 0: r_u = t_u, unit 1 Hz). Unused slots get ρ = 0, hence x = 0 < C_min: max(x, C_min) counts
    # C_min for each of them, subtracted once in the budget below, so the loop needs no mask.
    if math.isfinite(c_free):
        unit = c_free
        rho0 = np.where(a, (math.sqrt(1.0 - eta) / c_free) * t0, 0.0)

        def roots(rho, warm, ratio):
            return _cubic_root(rho, warm, ratio)
    else:
        unit = 1.0
        rho0 = np.where(a, t0, 0.0)

        def roots(rho, warm, ratio):
            return rho, rho, None
    x_min = cmin / unit
    budget_x = (cr + (k.shape[-1] - na) * cmin) / unit  # c_rem plus C_min per unused slot, in units
    tol_x = target_tol / unit

    # S(λ) = Σ c_u(λ) is convex and decreasing in λ (each r_u is the inverse of the convex decreasing
    # λ = w((1−η)/r² − 2ηq r), and max(C_min, ·) keeps convexity), so every Newton point
    # λ − (S(λ) − C)/S'(λ) is a lower bound of λ*, from either side; iterates approach λ* from below.
    lam = np.ones_like(s0)  # λ / λ0; λ0 is an upper bound of λ* (S ≤ C there), exact for η = 0
    if eta > 0 and math.isfinite(c_free):
        # Newton steps in σ = s/s0 from σ = 1 on a model of the roots accurate at every ρ (the cubic's smooth-min
        # start and one Newton step, ≤ 1.2e-4 off): S is nearly linear in s, so one step lands within ~1e-3
        # of s* at the paper's loads, two for lightly loaded UAVs (ρ near 1), where the first-order series
        # start used before (x ≈ ρ (1 − ρ³/2)) overshot and cost up to 6 root evaluations. Only a starting
        # point: the loop below is unchanged.
        sig = _model_newton_s(rho0, x_min, budget_x, np.ones_like(s0))
        far = np.flatnonzero(sig > 1.0 + _SECOND_STEP)
        if far.size:
            sig[far] = _model_newton_s(rho0[far], x_min, budget_x[far], sig[far])
        lam = 1.0 / (sig * sig)
    lo = np.zeros_like(lam)  # evaluated bracket: S(lo) > C (lo = 0: not slack), S(hi) < C
    hi = np.full_like(lam, np.inf)
    if eta > 0:  # tangent at λ = 0: S(0) = n c_free, S'(0) = −Σ 1 / (6 η q_v w_u); best near slack
        with np.errstate(divide="ignore", over="ignore"):
            inv_w_norm = np.where(a, 1.0 / t0**2, 0.0).sum(axis=-1)  # Σ 1 / (w_u λ0^{-1})
            tangent_lo = 6.0 * eta * compute.capacitance_uav * (na * c_free - cr) / inv_w_norm
    else:
        tangent_lo = np.zeros_like(lam)
    return _KktStart(rho0, unit, roots, x_min, budget_x, tol_x, lam, lo, hi, tangent_lo)


_SECOND_STEP = 0.1
"""A row whose first model step moved σ = s/s0 by more than this takes a second one (lightly loaded UAVs, where
S(s) bends most between s0 and s*); at the paper's loads (U = 50, random actions) no row does, so the start costs
one model evaluation there."""


def _model_newton_s(rho0, x_min, budget_x, sig):
    """One Newton step in σ = s/s0 on the roots' model, from σ ≥ 1 (rows [B, M]); σ where it does not apply."""
    x, sdx, _ = _cubic_root(rho0 * sig[:, None], cold_steps=1)
    g = np.maximum(x, x_min).sum(axis=-1) - budget_x
    dg = np.where(x > x_min, sdx, 0.0).sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        new = sig * (1.0 - g / dg)
    return np.where(np.isfinite(new) & (new >= 1.0) & (dg > 0), new, sig)


def _kkt_newton(st: _KktStart, max_iter: int) -> np.ndarray:
    """Safeguarded Newton in the multiplier from ``st``; max(x_u, C_min / unit) per row of the last evaluation."""
    rho0, roots, x_min, budget_x, tol_x = st.rho0, st.roots, st.x_min, st.budget_x, st.tol_x
    lam, lo, hi, tangent_lo = st.lam, st.lo, st.hi, st.tangent_lo
    # Rows leave the iteration as they converge (all computations are per row), so late iterations
    # only pay for the few rows still moving.
    # Each evaluation after the first starts Newton from the previous roots' tangent: ρ moves by the
    # factor (λ_prev / λ)^{1/2} per row, small once λ's Newton iteration has settled.
    cu_x = np.empty_like(rho0)  # max(x_u, C_min / unit) of the last evaluation, per row
    todo = np.arange(lam.size)
    warm = inv_s_prev = None
    for it in range(max_iter + 1):
        inv_s = 1.0 / np.sqrt(lam)  # (λ0 / λ)^{1/2} = s / s0 per row
        ratio = None if warm is None else (inv_s / inv_s_prev)[:, None]
        x, sdx, warm = roots(rho0 * inv_s[:, None], warm, ratio)
        inv_s_prev = inv_s
        cu = np.maximum(x, x_min)
        cu_x[todo] = cu
        if it == max_iter:  # not converged: keep this last evaluation (the budget is projected below)
            break
        f = cu.sum(axis=-1) - budget_x
        done = np.abs(f) <= tol_x
        if done.all():
            break
        deriv = np.where(x > x_min, sdx, 0.0).sum(axis=-1)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            lam_newton = lam * (1.0 + 2.0 * f / deriv)  # S'(λ) = −deriv s² / 2, deriv = s S'(s)
        above = f > 0
        lo = np.where(above, lam, lo)
        hi = np.where(f < 0, lam, hi)
        tangent_lo = np.where(above, lam_newton, tangent_lo)
        proposal = np.where(above, lam_newton, np.fmax(lam_newton, tangent_lo))
        ok = (proposal > lo) & (proposal < hi)  # False on NaN
        bisect = np.where(np.isfinite(hi), 0.5 * (lo + hi), 2.0 * lam)
        lam = np.where(ok, proposal, bisect)
        if done.any():
            keep = ~done
            todo, rho0, budget_x, lam, lo, hi, tangent_lo, inv_s_prev = (
                todo[keep], rho0[keep], budget_x[keep], lam[keep], lo[keep], hi[keep], tangent_lo[keep], inv_s_prev[keep])
            if warm is not None:
                warm = (warm[0][keep], warm[1][keep])
    return cu_x


def solve_p11_exact(bits_local, bits_offload, mask, compute: ComputeParams, eta: float,
                    tol: float = 1e-9, max_iter: int = 100, check_inputs: bool = True):
    r"""Exact P1.1 (sequential delay model), vectorised over every leading dimension.

    Local part: :math:`c_{in}^*` = :func:`local_cpu_hz` for every active MU. UAV part: the one-multiplier
    KKT system (see :func:`_uav_cpu_hz`), solved to :math:`|\sum_u c_{mec,u} - C_v^{max}| \le` tol·C_v^max
    for the UAVs whose budget binds; the result never exceeds the budget (projected if rounding would).

    bits_local, bits_offload: [..., M] D_in, D_mec ≥ 0 in bits; mask: [..., M] bool.
    Returns (c_in_hz, c_mec_hz), both [..., M] float64 in Hz, 0 on padded slots.
    Raises ValueError if a UAV has more active MUs than its budget can give C_min each.
    """
    if check_inputs:
        d_in, d_mec, m = _as_inputs(bits_local, bits_offload, mask)
    else:  # the simulator's hot path: it hands over sanitised float64 arrays of one shape
        d_mec, m = bits_offload, mask
    shape = m.shape
    M = shape[-1]
    c_in = np.where(m, local_cpu_hz(eta, compute), 0.0)
    c_mec = _uav_cpu_hz(d_mec.reshape(-1, M), m.reshape(-1, M), compute, float(eta), tol, max_iter)
    return c_in, c_mec.reshape(shape)
