r"""P1.1, the computation allocation of one UAV for fixed offloading and association (SPEC "P1.1").

For each UAV v with its active MUs u ∈ U_v, minimise over the local frequencies c_in and the MEC
frequencies c_mec (Hz)

.. math::
    \sum_u \eta\,(q_u c_{in,u}^2 \beta_u D_{in,u} + q_v c_{mec,u}^2 \beta_v D_{mec,u})
         + (1-\eta)\,(\beta_u D_{in,u} / c_{in,u} + \beta_v D_{mec,u} / c_{mec,u})

    \text{s.t.}\quad C^{min} \le c_{in,u} \le C_u^{max},\quad C^{min} \le c_{mec,u},
    \quad \sum_u c_{mec,u} \le C_v^{max}\quad (C11\text{–}C13).

(``sequential`` delay model; the transmission delays are constants here and are left out.) The
``parallel`` delay model replaces the delay term by (1 − η) max(β_u D_in / c_in, t_comm + β_v D_mec / c_mec)
with t_comm = t_ul + t_dl: local computing overlaps the transfer and the remote computation.

Conventions of every solver here: inputs are arrays shaped [..., M] (typically [K, V, M]: scenarios,
UAVs, padded MU slots) with ``bits_local`` = D_in ≥ 0 and ``bits_offload`` = D_mec ≥ 0 in bits, and
``mask`` (bool, True = an MU is present). Outputs ``c_in_hz``, ``c_mec_hz`` are [..., M] float64 in Hz;
padded slots get 0 and do not count in the budget; an active MU with D_mec = 0 gets c_mec = C_min; an
active MU with D_in = 0 gets the closed-form c_in (every value is optimal for it).

* :func:`solve_p11_exact`: the local part in closed form, the UAV part by its one-multiplier KKT
  system, vectorised over all leading dimensions (the simulator's hot path; ``sequential``).
* :func:`solve_p11_parallel_exact`: the ``parallel`` model, per MU exact in the epigraph delay for a
  given multiplier, the multiplier by safeguarded Newton; also vectorised.
* :class:`CvxpyP11Solver`: the CVXPY/CLARABEL reference (one DPP problem, solved per UAV).
* :func:`make_p11_solver`: the one the configuration selects (``compute.p11_solver``).
"""
from __future__ import annotations

import math
import warnings
from typing import Optional

import numpy as np

from thz_uav.params import ComputeParams, Params

DELAY_MODELS = ("sequential", "parallel")

_BUDGET_RTOL = 1e-12
"""Relative budget excess the exact solver tolerates before projecting (it projects whenever Σ > C_max)."""

_SMOOTH_MIN_P = 2.45
"""Exponent of the smooth-min start of the cubic's Newton iterations (exact at ρ = 1 to 3 digits)."""

_CUBIC_NEWTON_STEPS = 3
"""Newton steps of the per-user cubic; from the smooth-min start (≤ 1.3 % off) 3 reach ~3e-16 for any ρ."""

_WARM_MAX_STEP = 1e-2
"""Largest per-row relative change of ρ for which the cubic is warm-started from the previous roots."""

_WARM_NEWTON_STEPS = 2
"""Newton steps from a warm start (its error ≤ 0.44 · 1e-4 at the largest step: 2 steps reach ~3e-16)."""

_RHO_MIN, _RHO_MAX = 1e-50, 1e50
"""ρ range of the Newton iterations; outside it the root is x = ρ (below) or x = 1 (above) to double precision."""


# ---------------------------------------------------------------------------------------------
# Closed forms
# ---------------------------------------------------------------------------------------------

def _free_cpu_hz(eta: float, capacitance: float) -> float:
    r"""Unconstrained minimiser of :math:`\eta q c^2 + (1-\eta)/c`: :math:`((1-\eta)/(2\eta q))^{1/3}` in Hz.

    ``inf`` for η = 0 (energy ignored), 0 for η = 1 (delay ignored); no warnings.
    """
    eta = float(eta)
    if not (0.0 <= eta <= 1.0):
        raise ValueError(f"eta = {eta} must lie in [0, 1]")
    if eta == 0.0:
        return math.inf
    if eta == 1.0:
        return 0.0
    # cube roots taken separately: no overflow or underflow for any η in (0, 1) (even subnormal)
    return (0.5 * (1.0 - eta)) ** (1.0 / 3.0) / (eta ** (1.0 / 3.0) * capacitance ** (1.0 / 3.0))


def local_cpu_hz(eta: float, compute: ComputeParams) -> float:
    r"""Optimal local CPU frequency of an MU, independent of D_in:

    .. math:: c_{in}^* = \mathrm{clip}\left(\left(\frac{1-\eta}{2 \eta q_u}\right)^{1/3},\ C^{min},\ C_u^{max}\right)

    (stationary point of β_u D_in (η q_u c² + (1 − η)/c)). η = 0 gives C_u^max, η = 1 gives C^min.
    Returns a float in Hz.
    """
    c = _free_cpu_hz(eta, compute.capacitance_mu)
    return float(min(max(c, compute.cpu_min_hz), compute.cpu_mu_max_hz))


# ---------------------------------------------------------------------------------------------
# Objective
# ---------------------------------------------------------------------------------------------

def _as_inputs(bits_local, bits_offload, mask, t_comm_s=None):
    """Broadcast to one shape [..., M], float64 bits ≥ 0 (finite) and a bool mask."""
    d_in = np.asarray(bits_local, dtype=np.float64)
    d_mec = np.asarray(bits_offload, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    arrays = [d_in, d_mec, m]
    if t_comm_s is not None:
        arrays.append(np.asarray(t_comm_s, dtype=np.float64))
    arrays = np.broadcast_arrays(*arrays)
    if arrays[0].ndim == 0:
        raise ValueError("P1.1 inputs must have at least one axis (the MU slots, last)")
    names = ("bits_local", "bits_offload", "mask", "t_comm_s")
    m = arrays[2]
    for name, a in zip(names, arrays):
        if name == "mask":
            continue
        a = np.where(m, a, 0.0)  # padded slots may hold anything
        if not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ValueError(f"{name} must be finite and ≥ 0 on active MU slots")
    return tuple(np.array(a) for a in arrays)  # writable copies, not broadcast views


def p11_objective(c_in_hz, c_mec_hz, bits_local, bits_offload, mask, compute: ComputeParams, eta: float,
                  t_comm_s=None, delay_model: str = "sequential"):
    r"""P1.1 objective per UAV, summed over the active MUs of the last axis.

    ``sequential``: :math:`\sum_u \eta(q_u c_{in}^2 \beta_u D_{in} + q_v c_{mec}^2 \beta_v D_{mec})
    + (1-\eta)(\beta_u D_{in}/c_{in} + \beta_v D_{mec}/c_{mec})` (t_comm_s, a constant, is ignored);
    ``parallel``: the delay term is :math:`(1-\eta)\max(\beta_u D_{in}/c_{in},\ t_{comm} + \beta_v D_{mec}/c_{mec})`
    with t_comm_s [..., M] in s (0 if None).

    c_in_hz, c_mec_hz, bits_*, mask: [..., M] (Hz, bits, bool). Returns [...] float64 (J and s mixed by η).
    A zero frequency with bits to compute gives inf. Padded slots count nothing.
    """
    if delay_model not in DELAY_MODELS:
        raise ValueError(f"delay model '{delay_model}' is not one of {', '.join(DELAY_MODELS)}")
    c_in = np.asarray(c_in_hz, dtype=np.float64)
    c_mec = np.asarray(c_mec_hz, dtype=np.float64)
    d_in = np.asarray(bits_local, dtype=np.float64)
    d_mec = np.asarray(bits_offload, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    c = compute
    w_in = np.where(m, c.cycles_per_bit_mu * d_in, 0.0)  # padded slots count nothing
    w_mec = np.where(m, c.cycles_per_bit_uav * d_mec, 0.0)
    energy = c.capacitance_mu * c_in**2 * w_in + c.capacitance_uav * c_mec**2 * w_mec
    with np.errstate(divide="ignore", invalid="ignore"):
        t_loc = np.where(w_in > 0, w_in / c_in, 0.0)
        t_mec = np.where(w_mec > 0, w_mec / c_mec, 0.0)
    t_loc = np.where(np.isnan(t_loc), np.inf, t_loc)
    t_mec = np.where(np.isnan(t_mec), np.inf, t_mec)
    if delay_model == "sequential":
        delay = t_loc + t_mec
    else:
        t_comm = 0.0 if t_comm_s is None else np.asarray(t_comm_s, dtype=np.float64)
        delay = np.maximum(t_loc, t_comm + t_mec)
    per_mu = (eta * energy if eta > 0 else 0.0) + ((1.0 - eta) * delay if eta < 1 else 0.0)  # no 0 · inf
    return np.sum(np.where(m, per_mu, 0.0), axis=-1)


# ---------------------------------------------------------------------------------------------
# Exact solver
# ---------------------------------------------------------------------------------------------

def _check_feasible(n_mask, cmin: float, cmax: float) -> None:
    """Raise if a UAV has more active MUs (``n_mask`` per row) than its budget can give C_min each."""
    if np.any(n_mask * cmin > cmax * (1.0 + _BUDGET_RTOL)):
        worst = int(n_mask.max())
        raise ValueError(f"infeasible P1.1: a UAV has {worst} active MUs, {worst} × C_min = {worst * cmin:.4g} Hz "
                         f"> compute.cpu_uav_max_hz = {cmax:.4g} Hz")


def _project_budget(c_mec, mask, cpu_min_hz: float, cpu_max_hz: float):
    r"""Scale the part above C_min down where :math:`\sum_u c_{mec,u} > C_v^{max}` (in place, [B, M]).

    Keeps every active c ≥ C_min; rows within the budget are untouched.
    """
    c_act = np.where(mask, c_mec, 0.0)
    total = c_act.sum(axis=-1)
    over = total > cpu_max_hz
    if np.any(over):
        n = mask.sum(axis=-1)
        base = n * cpu_min_hz
        excess = np.where(mask, c_act - cpu_min_hz, 0.0)
        room = np.maximum(cpu_max_hz - base, 0.0)
        denom = np.maximum(total - base, np.finfo(float).tiny)
        factor = np.divide(room, denom, out=np.ones_like(total), where=over)[..., None]  # only rows over budget
        scaled = cpu_min_hz + excess * factor
        c_mec[...] = np.where(mask & over[..., None], scaled, c_mec)
    return c_mec


def _cubic_start(rho):
    """Smooth-min start min(ρ, 1) (1 + min(ρ, 1/ρ)^p)^{-1/p} of the cubic's Newton iterations (≤ 1.3 % off)."""
    x = np.minimum(rho, 1.0 / rho)
    x **= _SMOOTH_MIN_P
    x += 1.0
    x **= -1.0 / _SMOOTH_MIN_P
    x *= np.minimum(rho, 1.0)
    return x


def _cubic_newton(rho, x, steps: int):
    """``steps`` Newton steps on h(x) = x²(x + 1/ρ²) − 1 from x (updated in place; ρ within the clamp range)."""
    b = 1.0 / rho
    b *= b  # 1/ρ²
    two_b = b + b
    h = np.empty_like(x)
    dh = np.empty_like(x)
    for _ in range(steps):  # h' = x(3x + 2/ρ²)
        np.add(x, b, out=h)
        h *= x
        h *= x
        h -= 1.0
        np.multiply(x, 3.0, out=dh)
        dh += two_b
        dh *= x
        h /= dh
        x -= h
    return x


def _cubic_root(rho_true, warm=None, ratio=None):
    r"""Positive root x of :math:`x^3 + x^2/\rho^2 = 1` and :math:`\rho\,dx/d\rho = x / (1.5 x \rho^2 + 1)`.

    ρ ≥ 0, shape [B, M] (ρ = 0 gives x = 0). The root is unique, below min(1, ρ); it is found by Newton,
    a fixed number of vectorised steps written in as few array operations as possible (this is the
    simulator's innermost loop). The caller scales: r = c_free x solves
    :math:`2\eta q r^3 + r^2 / t^2 = 1 - \eta` for ρ = (1 − η)^{1/2} t / c_free.

    Cold start (``warm`` None): :func:`_cubic_start`, 3 steps. Warm start: ``warm`` is the third output
    of a previous call at ρ_prev, ``ratio`` [B, 1] = ρ / ρ_prev per row; the tangent x + ρ x' (ratio − 1)
    is ≤ 0.44 δ² off for |ratio − 1| ≤ δ, so rows with δ ≤ 1e-2 take 2 steps from it (≤ 3e-16), the
    others a cold start. Each row's arithmetic depends on that row alone, so a result does not depend
    on which other rows share the batch.

    Returns (x, ρ dx/dρ, warm) with ``warm`` to pass to the next call.
    """
    # Far tails: ρ < 1e-50 gives x = ρ (the cubic term is < 1e-150 of the quadratic one), ρ > 1e50 gives
    # x = 1 to double precision; clamping keeps 1/ρ² and ρ² finite for any input. Newton works on the
    # clamped ρ_c; the result is rescaled by ρ / ρ_c (exactly 1 inside the range).
    rho = np.maximum(rho_true, _RHO_MIN)
    above = rho.max(initial=0.0) > _RHO_MAX
    if above:
        rho = np.minimum(rho, _RHO_MAX)
    near = None if warm is None else np.abs(ratio[:, 0] - 1.0) <= _WARM_MAX_STEP
    if near is None or not near.any():
        x = _cubic_newton(rho, _cubic_start(rho), _CUBIC_NEWTON_STEPS)
    elif near.all():
        x = _cubic_newton(rho, warm[0] + warm[1] * (ratio - 1.0), _WARM_NEWTON_STEPS)
    else:
        x = np.empty_like(rho)
        far = ~near
        x[near] = _cubic_newton(rho[near], warm[0][near] + warm[1][near] * (ratio[near] - 1.0), _WARM_NEWTON_STEPS)
        x[far] = _cubic_newton(rho[far], _cubic_start(rho[far]), _CUBIC_NEWTON_STEPS)
    sdx = rho * rho  # ρ_c dx/dρ_c = x / (1.5 x ρ_c² + 1)
    sdx *= x
    sdx *= 1.5
    sdx += 1.0
    np.divide(x, sdx, out=sdx)
    scale = rho_true / rho  # exact below ρ = 1e-50 (x = ρ there), exactly 1 elsewhere
    x_out, sdx_out = x * scale, sdx * scale
    if above:  # x = 1 and ρ dx/dρ ≈ 2 / (3 ρ²) < 1e-100 there (the rescaling above is only right below)
        x_out = np.where(rho_true > _RHO_MAX, 1.0, x_out)
        sdx_out = np.where(rho_true > _RHO_MAX, 0.0, sdx_out)
    return x_out, sdx_out, (x, sdx)


def _uav_cpu_hz(d_mec, mask, compute: ComputeParams, eta: float, tol: float, max_iter: int):
    r"""UAV part of P1.1 for rows [B, M]; returns c_mec [B, M] in Hz (0 on padded slots).

    KKT: for multiplier λ ≥ 0 of :math:`\sum_u c_u \le C_v^{max}`, each active MU with D_mec > 0 takes
    c_u(λ) = max(C_min, r_u(λ)), r_u the positive root of :math:`2\eta q_v c^3 + (λ / (\beta_v D_{mec})) c^2 = 1-\eta`.
    λ = 0 if Σ c_u(0) ≤ budget (slack); otherwise Σ c_u(λ) = budget (convex decreasing in λ) is solved
    by safeguarded Newton in λ (bisection bracket), all rows at once, each row leaving as it converges,
    starting from the exact solution of the linear model c_u ≈ max(C_min, ((1−η) β_v D_mec / λ)^{1/2})
    (water-filling; exact for η = 0), and also using the tangent at λ = 0 (best near slack). The roots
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
    cr = c_rem[rows]
    na = n_act[rows]
    # σ_u = (β_v D_mec)^{1/2} in (cycles)^{1/2}, rooted factor by factor (no underflow); 1 on unused slots
    sigma = math.sqrt(compute.cycles_per_bit_uav) * np.sqrt(np.where(a, d_mec[rows], 1.0))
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
        # One Newton step in s on the first-order model r_u ≈ s k_u (1 − ρ_u³ / 2), ρ_u = s k_u / c_free
        # (x³ + x²/ρ² = 1 gives x ≈ ρ (1 − ρ³ / 2)): the start's error drops from O(ρ³) to O(ρ⁶), which
        # saves one of the (costly) root evaluations below. Only a starting point: the loop is unchanged.
        sk = k * s0[:, None]
        free = a & (sk > cmin)
        rho3 = np.where(free, (sk / c_free) ** 3, 0.0)
        g = -0.5 * np.sum(sk * rho3, axis=-1)
        dg = np.sum(np.where(free, k * (1.0 - 2.0 * rho3), 0.0), axis=-1)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            s1 = s0 - g / dg
            start = (s0 / s1) ** 2
        lam = np.where(np.isfinite(start) & (start > 0) & (start <= 1.0) & (dg > 0), start, lam)
    lo = np.zeros_like(lam)  # evaluated bracket: S(lo) > C (lo = 0: not slack), S(hi) < C
    hi = np.full_like(lam, np.inf)
    if eta > 0:  # tangent at λ = 0: S(0) = n c_free, S'(0) = −Σ 1 / (6 η q_v w_u); best near slack
        with np.errstate(divide="ignore", over="ignore"):
            inv_w_norm = np.where(a, 1.0 / t0**2, 0.0).sum(axis=-1)  # Σ 1 / (w_u λ0^{-1})
            tangent_lo = 6.0 * eta * compute.capacitance_uav * (na * c_free - cr) / inv_w_norm
    else:
        tangent_lo = np.zeros_like(lam)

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
    sub = np.where(a, np.maximum(unit * cu_x, cmin), c[rows])  # C_min exactly, whatever the rounding of unit
    _project_budget(sub, mask[rows], cmin, cmax)
    c[rows] = sub
    return c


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


# ---------------------------------------------------------------------------------------------
# Exact solver, parallel delay model
# ---------------------------------------------------------------------------------------------

def _parallel_given_lambda(lam, w_in, w_m, t, compute: ComputeParams, eta: float):
    r"""Each offloading MU's minimiser of its Lagrangian term under the ``parallel`` model, for multipliers λ.

    Per MU, :math:`\min\ \eta (q_u c_{in}^2 w_{in} + q_v c_{mec}^2 w_{mec}) + \lambda c_{mec}
    + (1-\eta)\max(w_{in}/c_{in},\ t + w_{mec}/c_{mec})` over C_min ≤ c_in ≤ C_u^max, c_mec ≥ C_min, with
    w = β D in cycles and t = t_comm. In the epigraph delay T = t + u (u ≥ 0, the remote computing time;
    working in u avoids cancelling t when u ≪ t), c_in(u) = max(w_in/(t + u), C_min),
    c_mec(u) = max(w_mec/u, C_min), and the 1-D objective φ(u) is convex with
    :math:`(1-\eta) - φ'(u) = h(u) = [u < U_1]\, 2\eta q_u c_{in}^3 + [u < U_2]\,(2\eta q_v c_{mec}^3 + \lambda c_{mec}^2 / w_{mec})`,
    decreasing, with downward jumps at U1 = w_in / C_min − t and U2 = w_mec / C_min. So u* is where h
    crosses 1 − η: u_lo = max(0, w_in / C_u^max − t) if h(u_lo+) ≤ 1 − η; otherwise in the piece below
    both kinks (Newton from the left: h is convex there), at the lower kink, in the piece between the
    kinks (closed form: one term is left), or at the upper kink. Every case is located first from h's
    values at the kinks, so no iteration crosses a jump.

    lam [B, 1] ≥ 0; w_in ≥ 0, w_m > 0, t ≥ 0, all [B, M].
    Returns (c_in, c_mec, dc_mec/dλ), [B, M]; c_in is meaningful where w_in > 0.
    """
    c = compute
    g = 1.0 - eta
    a_in, a_m = eta * c.capacitance_mu, eta * c.capacitance_uav
    cmin, cmax_mu = c.cpu_min_hz, c.cpu_mu_max_hz
    c_free = _free_cpu_hz(eta, c.capacitance_uav)
    c_loc = _free_cpu_hz(eta, c.capacitance_mu)

    def h_loc(u):
        x = w_in / (t + u)
        return 2.0 * a_in * x * x * x

    def h_rem(u):
        x = w_m / u
        return 2.0 * a_m * x * x * x + lam * x * x / w_m

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        k1 = w_in / cmin - t
        k2 = w_m / cmin
        local_mid = k1 > k2  # the local term outlives the remote one between the kinks
        p_, q_ = np.minimum(k1, k2), np.maximum(k1, k2)
        u_lo = np.maximum(w_in / cmax_mu - t, 0.0)
        # h_rem(0+) is infinite, except for η = 0 at λ = 0 where the remote term vanishes (then c_mec = inf)
        h_at_0 = np.where(lam > 0, np.inf, np.inf if eta > 0 else 0.0)
        h_lo = (np.where(u_lo < k1, h_loc(u_lo), 0.0)
                + np.where(u_lo < k2, np.where(u_lo > 0, h_rem(u_lo), h_at_0), 0.0))
        # the remote-only root (the sequential cubic 2ηq_v c³ + λc²/w = 1 − η) and the local-only root
        if math.isfinite(c_free):
            r, _, _ = _cubic_root(np.sqrt(g * w_m / lam) / c_free)  # λ = 0: ρ = inf, r = c_free
            r = c_free * r
        else:  # η = 0: r = ((1 − η) w / λ)^{1/2}
            r = np.sqrt(g * w_m / lam)
        u_rem = w_m / r
        u_loc = w_in / c_loc - t  # η = 0: −t
        h_mid_p = np.where(local_mid, h_loc(p_), h_rem(p_))
        h_mid_q = np.where(local_mid, 2.0 * a_in * cmin**3, 2.0 * a_m * cmin**3 + lam * cmin * cmin / w_m)
        first = u_lo < p_
        case_lo = h_lo <= g
        case_both = ~case_lo & first & (h_loc(p_) + h_rem(p_) <= g)
        case_p = ~case_lo & ~case_both & first & (h_mid_p <= g)
        case_mid = ~case_lo & ~case_both & ~case_p & (h_mid_q <= g)
        u = np.select([case_lo, case_p, case_mid & local_mid, case_mid], [u_lo, p_, u_loc, u_rem], q_)

        # the piece below both kinks: Newton on h_loc + h_rem = 1 − η from the left (a convex decreasing
        # function: iterates rise monotonically to the root); each MU stops when its step is ~1 ulp
        if case_both.any():
            idx = np.flatnonzero(case_both)
            rows = idx // w_in.shape[-1]
            wi, wm, tt, lm = w_in.flat[idx], w_m.flat[idx], t.flat[idx], lam[rows, 0]
            x = np.maximum(np.maximum(u_lo.flat[idx], u_loc.flat[idx]), u_rem.flat[idx])
            moving = np.ones(x.shape, dtype=bool)
            for _ in range(100):
                ci, cm = wi / (tt + x), wm / x
                f = 2.0 * a_in * ci**3 + 2.0 * a_m * cm**3 + lm * cm * cm / wm - g
                df = -6.0 * a_in * ci**3 / (tt + x) - (6.0 * a_m * cm**3 + 2.0 * lm * cm * cm / wm) / x
                step = f / df
                moving &= np.abs(step) > 4e-16 * x
                if not moving.any():
                    break
                x = np.where(moving, x - step, x)
            u.flat[idx] = x

        cm_raw = w_m / u
        c_in = np.clip(w_in / (t + u), cmin, cmax_mu)
        c_m = np.maximum(cm_raw, cmin)
        # dc_mec/dλ: implicit differentiation in the two smooth cases, 0 where u* sits at a bound or kink
        ci_raw = w_in / (t + u)
        dh_du = -6.0 * a_in * ci_raw**3 / (t + u) - (6.0 * a_m * cm_raw**3 + 2.0 * lam * cm_raw**2 / w_m) / u
        d_both = (cm_raw / u) * (cm_raw**2 / w_m) / dh_du  # dc/du · du/dλ, du/dλ = −(c²/w) / h'
        d_rem = -c_m / (6.0 * a_m * c_m * w_m + 2.0 * lam)
        dc = np.where(case_both, d_both, np.where(case_mid & ~local_mid, d_rem, 0.0))
    return c_in, c_m, np.where(np.isfinite(dc), dc, 0.0)


def solve_p11_parallel_exact(bits_local, bits_offload, mask, t_comm_s, compute: ComputeParams, eta: float,
                             tol: float = 1e-9, max_iter: int = 200, check_inputs: bool = True):
    r"""Exact P1.1 under the ``parallel`` delay model, vectorised over every leading dimension.

    Minimises :math:`\sum_u \eta(q_u c_{in}^2 \beta_u D_{in} + q_v c_{mec}^2 \beta_v D_{mec})
    + (1-\eta)\max(\beta_u D_{in}/c_{in},\ t_{comm} + \beta_v D_{mec}/c_{mec})` under C11–C13. For the
    multiplier λ of :math:`\sum_u c_{mec,u} \le C_v^{max}` each MU's minimiser is exact
    (:func:`_parallel_given_lambda`); λ = 0 if the budget is slack there, otherwise Σ c_mec(λ) = C_v^max
    (continuous, decreasing) is solved by safeguarded Newton in λ^{-1/2} with a bisection bracket, to
    tol·C_v^max, per UAV. MUs that offload nothing take c_mec = C_min and c_in = clip(min(c*, w_in/t_comm)),
    c* the free local optimum (:func:`local_cpu_hz` when D_in = 0). The result never exceeds the budget.

    bits_local, bits_offload, mask, t_comm_s: [..., M] (bits, bits, bool, s with t_comm = t_ul + t_dl).
    Returns (c_in_hz, c_mec_hz) [..., M] float64 in Hz, 0 on padded slots.
    """
    if check_inputs:
        d_in, d_mec, m, t_comm = _as_inputs(bits_local, bits_offload, mask, 0.0 if t_comm_s is None else t_comm_s)
    else:
        d_in, d_mec, m = bits_local, bits_offload, mask
        t_comm = np.broadcast_to(0.0 if t_comm_s is None else t_comm_s, m.shape)
    eta = float(eta)
    c = compute
    cmin, cmax = c.cpu_min_hz, c.cpu_uav_max_hz
    shape = m.shape
    M = shape[-1]
    d_in, d_mec, t_comm = (np.asarray(x, dtype=np.float64).reshape(-1, M) for x in (d_in, d_mec, t_comm))
    m = np.asarray(m, dtype=bool).reshape(-1, M)
    n_mask = m.sum(axis=-1)
    _check_feasible(n_mask, cmin, cmax)
    w_in = np.where(m, c.cycles_per_bit_mu * d_in, 0.0)
    w_m = np.where(m, c.cycles_per_bit_uav * d_mec, 0.0)
    t = np.where(m, t_comm, 0.0)
    c_star = local_cpu_hz(eta, c)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # t = 0 (or subnormal): no bound, inf
        c_in = np.where(w_in > 0, np.clip(np.minimum(_free_cpu_hz(eta, c.capacitance_mu), w_in / t), c.cpu_min_hz,
                                          c.cpu_mu_max_hz), c_star)
    c_in = np.where(m, c_in, 0.0)
    c_m = np.where(m, cmin, 0.0)
    act = m & (w_m > 0)
    if eta == 1.0:  # delay ignored: every frequency at C_min
        return np.where(m, c_star, 0.0).reshape(shape), c_m.reshape(shape)
    if not act.any():
        return c_in.reshape(shape), c_m.reshape(shape)

    rows = np.flatnonzero(act.any(axis=-1))
    a = act[rows]
    # unused slots (not offloading) get harmless stand-ins; they are masked out of every sum below
    wi, wm, tt = np.where(a, w_in[rows], 1.0), np.where(a, w_m[rows], 1.0), np.where(a, t[rows], 0.0)
    budget = cmax - (n_mask[rows] - a.sum(axis=-1)) * cmin  # left for the MUs that offload
    target_tol = tol * cmax

    out_ci, out_cm, _ = _parallel_given_lambda(np.zeros((rows.size, 1)), wi, wm, tt, c, eta)  # λ = 0
    f = np.where(a, out_cm, 0.0).sum(axis=-1) - budget
    todo = np.flatnonzero(~(f <= 0))  # rows whose budget binds (S = inf at λ = 0 for η = 0)
    if todo.size:
        sub_a, sub_wi, sub_wm, sub_tt, sub_b = a[todo], wi[todo], wm[todo], tt[todo], budget[todo]
        # bracket: S(0) > budget; λ ≥ (1 − η) w_mec / C_min² puts every c_mec at C_min (S = n C_min ≤ budget)
        lo = np.zeros(todo.size)
        hi = 2.0 * (1.0 - eta) * np.where(sub_a, sub_wm, 0.0).max(axis=-1) / cmin**2
        # start: the water-filling multiplier of c_mec = ((1 − η) w_mec / λ)^{1/2} (exact for η = 0 when
        # every remote branch binds)
        root_w = np.where(sub_a, np.sqrt((1.0 - eta) * sub_wm), 0.0).sum(axis=-1)
        lam_t = np.minimum((root_w / sub_b) ** 2, hi)
        for _ in range(max_iter):
            ci_t, cm_t, dcm_t = _parallel_given_lambda(lam_t[:, None], sub_wi, sub_wm, sub_tt, c, eta)
            f_t = np.where(sub_a, cm_t, 0.0).sum(axis=-1) - sub_b
            d_t = np.where(sub_a, dcm_t, 0.0).sum(axis=-1)
            lo = np.where(f_t > 0, lam_t, lo)
            hi = np.where(f_t < 0, lam_t, hi)
            # converged, or the bracket has closed (λ underflows for subnormal offloads: the guard below)
            done = (np.abs(f_t) <= target_tol) | ~(hi > lo)
            out_ci[todo[done]], out_cm[todo[done]] = ci_t[done], cm_t[done]
            if done.all():
                break
            # Newton in s = λ^{-1/2}, where c_mec is nearly linear: λ' = λ / (1 + (S − C) / (2 λ S'(λ)))²
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                ratio = 1.0 + f_t / (2.0 * lam_t * d_t)
                newton = lam_t / ratio**2
            ok = np.isfinite(newton) & (ratio > 0) & (newton > lo) & (newton < hi)
            bisect = np.where(lo > 0, np.where(hi > 4.0 * lo, np.sqrt(lo * hi), 0.5 * (lo + hi)), 1e-3 * hi)
            lam_t = np.where(ok, newton, bisect)
            keep = ~done
            todo, lam_t, lo, hi = todo[keep], lam_t[keep], lo[keep], hi[keep]
            sub_a, sub_wi, sub_wm, sub_tt, sub_b = sub_a[keep], sub_wi[keep], sub_wm[keep], sub_tt[keep], sub_b[keep]
        else:  # not converged within max_iter: the feasible side of the bracket
            ci_t, cm_t, _ = _parallel_given_lambda(hi[:, None], sub_wi, sub_wm, sub_tt, c, eta)
            out_ci[todo], out_cm[todo] = ci_t, cm_t
    full_ci = np.where(a & (w_in[rows] > 0), out_ci, c_in[rows])
    # a c_mec that is not finite (λ = 0 or underflowed, η = 0) asks for everything: the projection then
    # shares the budget out
    full_cm = np.where(a, np.where(np.isfinite(out_cm), out_cm, cmax), c_m[rows])
    _project_budget(full_cm, m[rows], cmin, cmax)
    c_in[rows], c_m[rows] = full_ci, full_cm
    return c_in.reshape(shape), c_m.reshape(shape)


# ---------------------------------------------------------------------------------------------
# CVXPY reference
# ---------------------------------------------------------------------------------------------

_GHZ = 1e9

CLARABEL_OPTIONS = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9}
"""CLARABEL settings of the reference (defaults 1e-8): the objective is normalised to O(1), so these are
relative accuracies; a stricter gap keeps the reference well inside the 1e-6 agreement the tests ask."""


class CvxpyP11Solver:
    r"""CVXPY reference of P1.1: one parametrised (DPP) problem for M slots, solved per UAV with CLARABEL.

    Variables are in GHz (x = c / 1e9) and the weights are divided by the objective at the exact
    sequential solution (a per-UAV scale, which leaves the minimiser unchanged) so that the objective is
    O(1) whatever the task sizes, η and budget:
    :math:`\sum_u e_{in} x_{in}^2 + e_{mec} x_{mec}^2 + \text{delay}`, with e = η q β D 1e18 and
    d = (1 − η) β D 1e-9; delay = d_in / x_in + d_mec / x_mec (``sequential``) or
    max(d_in / x_in, (1 − η) t_comm + d_mec / x_mec) (``parallel``). Constraints: C_min ≤ x_in ≤ C_u^max,
    C_min ≤ x_mec ≤ min(C_v^max, max(C_min, c_free)) (the upper bound is implied at the optimum),
    Σ mask·x_mec ≤ C_v^max (all in GHz); padded slots have zero weights.

    Status ``optimal`` is accepted; ``optimal_inaccurate`` only if feasible within 1e-6 relative
    (counted in ``n_inaccurate_accepted``); anything else, or a solver exception, falls back to the
    exact solver of the delay model (:func:`solve_p11_exact` or :func:`solve_p11_parallel_exact`) for
    that UAV and is counted in ``n_fallbacks``. ``n_solves`` counts CVXPY solve attempts (UAVs with no active MU are
    not solved). The accepted solution is projected onto the exact bounds and budget.
    """

    def __init__(self, max_mus: int, compute: ComputeParams, eta: float, delay_model: str = "sequential"):
        if delay_model not in DELAY_MODELS:
            raise ValueError(f"delay model '{delay_model}' is not one of {', '.join(DELAY_MODELS)}")
        if not (0.0 <= float(eta) <= 1.0):
            raise ValueError(f"eta = {eta} must lie in [0, 1]")
        self.max_mus = int(max_mus)
        self.compute = compute
        self.eta = float(eta)
        self.delay_model = delay_model
        self.n_solves = 0
        self.n_fallbacks = 0
        self.n_inaccurate_accepted = 0
        self.last_fallback_reason: Optional[str] = None
        self.solver_options = dict(CLARABEL_OPTIONS)
        self._build()

    def _build(self) -> None:
        import cvxpy as cp

        M, c = self.max_mus, self.compute
        self._x_in = cp.Variable(M, name="c_in_ghz")
        self._x_mec = cp.Variable(M, name="c_mec_ghz")
        self._e_in = cp.Parameter(M, nonneg=True, name="energy_in")
        self._e_mec = cp.Parameter(M, nonneg=True, name="energy_mec")
        self._d_in = cp.Parameter(M, nonneg=True, name="delay_in")
        self._d_mec = cp.Parameter(M, nonneg=True, name="delay_mec")
        self._mask = cp.Parameter(M, nonneg=True, name="mask")
        energy = cp.sum(cp.multiply(self._e_in, cp.square(self._x_in))
                        + cp.multiply(self._e_mec, cp.square(self._x_mec)))
        t_in = cp.multiply(self._d_in, cp.inv_pos(self._x_in))
        t_mec = cp.multiply(self._d_mec, cp.inv_pos(self._x_mec))
        if self.delay_model == "sequential":
            self._t_comm = None
            delay = cp.sum(t_in + t_mec)
        else:
            self._t_comm = cp.Parameter(M, nonneg=True, name="delay_comm")
            delay = cp.sum(cp.maximum(t_in, self._t_comm + t_mec))
        cmin, cmu, cuav = c.cpu_min_hz / _GHZ, c.cpu_mu_max_hz / _GHZ, c.cpu_uav_max_hz / _GHZ
        # Valid upper bound of an optimal c_mec: lowering a c_mec above max(C_min, c_free) to it lowers the
        # MU's own term and frees budget. It keeps the box small (CLARABEL struggles at η → 1 with a
        # large budget otherwise) and fixes c_mec = C_min at η = 1.
        ub_mec = min(cuav, max(cmin, _free_cpu_hz(self.eta, c.capacitance_uav) / _GHZ))
        box_mec = [self._x_mec == cmin] if ub_mec <= cmin else [self._x_mec >= cmin, self._x_mec <= ub_mec]
        constraints = [self._x_in >= cmin, self._x_in <= cmu, *box_mec,
                       cp.sum(cp.multiply(self._mask, self._x_mec)) <= cuav]
        self.problem = cp.Problem(cp.Minimize(energy + delay), constraints)
        assert self.problem.is_dcp(dpp=True)

    def __getstate__(self):
        state = {k: v for k, v in self.__dict__.items()
                 if k not in ("problem", "_x_in", "_x_mec", "_e_in", "_e_mec", "_d_in", "_d_mec", "_mask", "_t_comm")}
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._build()

    def _exact(self, d_in, d_mec, m, t_comm):
        """The exact solver of this delay model (the fallback)."""
        if self.delay_model == "parallel":
            return solve_p11_parallel_exact(d_in, d_mec, m, t_comm, self.compute, self.eta)
        return solve_p11_exact(d_in, d_mec, m, self.compute, self.eta)

    def _feasible(self, x_in, x_mec, mask, rtol: float) -> bool:
        c = self.compute
        if x_in is None or x_mec is None or not (np.all(np.isfinite(x_in)) and np.all(np.isfinite(x_mec))):
            return False
        cmin, cmu, cuav = c.cpu_min_hz / _GHZ, c.cpu_mu_max_hz / _GHZ, c.cpu_uav_max_hz / _GHZ
        x_in, x_mec = x_in[mask], x_mec[mask]
        return bool(np.all(x_in >= cmin * (1 - rtol)) and np.all(x_in <= cmu * (1 + rtol))
                    and np.all(x_mec >= cmin * (1 - rtol)) and x_mec.sum() <= cuav * (1 + rtol))

    def _solve_one(self, d_in, d_mec, m, t_comm):
        """One UAV: [M] inputs -> (c_in, c_mec) [M] in Hz, or None if it must fall back."""
        import cvxpy as cp

        c, eta = self.compute, self.eta
        w_in = np.where(m, c.cycles_per_bit_mu * d_in, 0.0)
        w_mec = np.where(m, c.cycles_per_bit_uav * d_mec, 0.0)
        e_in = eta * c.capacitance_mu * w_in * _GHZ**2
        e_mec = eta * c.capacitance_uav * w_mec * _GHZ**2
        d_in_w = (1.0 - eta) * w_in / _GHZ
        d_mec_w = (1.0 - eta) * w_mec / _GHZ
        t_w = np.where(m, (1.0 - eta) * t_comm, 0.0)
        # Normalise the objective (the minimiser is unchanged) by its value at a feasible point near the
        # optimum, the exact sequential-model solution (independent of the parallel solver this checks), so that it is O(1) whatever the task sizes, η and
        # budget: CLARABEL's absolute gap tolerance then acts as a relative one. (Equal-split or all-C_min
        # points are off by orders of magnitude at η → 0 or 1 with a large budget.)
        c_ref_in, c_ref_mec = solve_p11_exact(d_in, d_mec, m, c, eta)  # feasible for both models, and cheap
        scale = float(p11_objective(c_ref_in, c_ref_mec, d_in, d_mec, m, c, eta, t_comm, self.delay_model))
        scale = scale if np.isfinite(scale) and scale > 0 else 1.0
        self._e_in.value = e_in / scale
        self._e_mec.value = e_mec / scale
        self._d_in.value = d_in_w / scale
        self._d_mec.value = d_mec_w / scale
        self._mask.value = m.astype(np.float64)
        if self._t_comm is not None:
            self._t_comm.value = t_w / scale
        self.n_solves += 1
        try:
            with warnings.catch_warnings():  # "Solution may be inaccurate": checked and counted below
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                self.problem.solve(solver=cp.CLARABEL, warm_start=False, **self.solver_options)
        except Exception as exc:  # cp.error.SolverError and anything else the solver raises
            self.last_fallback_reason = f"{type(exc).__name__}: {exc}"
            return None
        status = self.problem.status
        x_in, x_mec = self._x_in.value, self._x_mec.value
        if status == cp.OPTIMAL and self._feasible(x_in, x_mec, m, 1e-6):
            pass
        elif status == cp.OPTIMAL_INACCURATE and self._feasible(x_in, x_mec, m, 1e-6):
            self.n_inaccurate_accepted += 1
        else:
            self.last_fallback_reason = f"status {status}"
            return None
        c_in = np.clip(x_in * _GHZ, c.cpu_min_hz, c.cpu_mu_max_hz)
        c_mec = np.maximum(x_mec * _GHZ, c.cpu_min_hz)
        c_in = np.where(d_in > 0, c_in, local_cpu_hz(eta, c))
        c_mec = np.where(d_mec > 0, c_mec, c.cpu_min_hz)
        c_in, c_mec = np.where(m, c_in, 0.0), np.where(m, c_mec, 0.0)
        _project_budget(c_mec[None], m[None], c.cpu_min_hz, c.cpu_uav_max_hz)
        return c_in, c_mec

    def solve(self, bits_local, bits_offload, mask, t_comm_s=None):
        """Solve every UAV of [..., M] inputs (a Python loop over the leading dims; see the class doc).

        t_comm_s: [..., M] t_ul + t_dl in s, used by the ``parallel`` model only (0 if None).
        Returns (c_in_hz, c_mec_hz), [..., M] float64 in Hz, conventions of :func:`solve_p11_exact`.
        """
        d_in, d_mec, m, t_comm = _as_inputs(bits_local, bits_offload, mask,
                                            0.0 if t_comm_s is None else t_comm_s)
        shape = m.shape
        M = shape[-1]
        if M != self.max_mus:
            raise ValueError(f"inputs have {M} MU slots but this solver was built for max_mus = {self.max_mus}")
        c = self.compute
        if np.any(m.sum(axis=-1) * c.cpu_min_hz > c.cpu_uav_max_hz * (1.0 + _BUDGET_RTOL)):
            raise ValueError("infeasible P1.1: a UAV has more active MUs than compute.cpu_uav_max_hz / cpu_min_hz")
        d_in, d_mec, m, t_comm = (a.reshape(-1, M) for a in (d_in, d_mec, m, t_comm))
        c_in = np.zeros(d_in.shape)
        c_mec = np.zeros(d_in.shape)
        for b in range(d_in.shape[0]):
            if not m[b].any():
                continue
            out = self._solve_one(d_in[b], d_mec[b], m[b], t_comm[b])
            if out is None:
                self.n_fallbacks += 1
                out = self._exact(d_in[b], d_mec[b], m[b], t_comm[b])
            c_in[b], c_mec[b] = out
        return c_in.reshape(shape), c_mec.reshape(shape)


# ---------------------------------------------------------------------------------------------
# The configured solver
# ---------------------------------------------------------------------------------------------

class P11Solver:
    """The P1.1 solver that ``params.compute.p11_solver`` selects (``exact`` or ``cvxpy``).

    ``exact`` is :func:`solve_p11_exact` for the ``sequential`` delay model (which ignores t_comm_s) and
    :func:`solve_p11_parallel_exact` for ``parallel``; ``cvxpy`` builds one :class:`CvxpyP11Solver` per
    number of MU slots M, on first use, for ``params.compute.delay_model``.
    """

    def __init__(self, params: Params):
        c = params.compute
        if c.p11_solver not in ("exact", "cvxpy"):
            raise ValueError(f"compute.p11_solver '{c.p11_solver}' is not 'exact' or 'cvxpy'")
        if c.delay_model not in DELAY_MODELS:
            raise ValueError(f"compute.delay_model '{c.delay_model}' is not one of {', '.join(DELAY_MODELS)}")
        self.compute = c
        self.eta = float(params.objective.eta)
        self.method = c.p11_solver
        self.delay_model = c.delay_model
        self.max_mus = params.scenario.max_mus_per_uav
        self._cvxpy: dict[int, CvxpyP11Solver] = {}

    def cvxpy_solver(self, max_mus: Optional[int] = None) -> CvxpyP11Solver:
        """The CVXPY solver for M = max_mus slots (built once, then cached)."""
        M = self.max_mus if max_mus is None else int(max_mus)
        if M not in self._cvxpy:
            self._cvxpy[M] = CvxpyP11Solver(M, self.compute, self.eta, self.delay_model)
        return self._cvxpy[M]

    def solve(self, bits_local, bits_offload, mask, t_comm_s=None, check_inputs: bool = True):
        """(c_in_hz, c_mec_hz) [..., M] in Hz for [..., M] inputs; see :func:`solve_p11_exact`
        (``check_inputs=False``: the caller guarantees float64 bits ≥ 0 and a bool mask of one shape)."""
        if self.method == "exact" and self.delay_model == "parallel":
            return solve_p11_parallel_exact(bits_local, bits_offload, mask, t_comm_s, self.compute, self.eta,
                                            check_inputs=check_inputs)
        if self.method == "exact":
            return solve_p11_exact(bits_local, bits_offload, mask, self.compute, self.eta, check_inputs=check_inputs)
        M = np.shape(mask)[-1]
        return self.cvxpy_solver(M).solve(bits_local, bits_offload, mask, t_comm_s)

    @property
    def n_solves(self) -> int:
        return sum(s.n_solves for s in self._cvxpy.values())

    @property
    def n_fallbacks(self) -> int:
        return sum(s.n_fallbacks for s in self._cvxpy.values())

    @property
    def n_inaccurate_accepted(self) -> int:
        return sum(s.n_inaccurate_accepted for s in self._cvxpy.values())


def make_p11_solver(params: Params) -> P11Solver:
    """The P1.1 solver of a configuration: ``P11Solver(params)``."""
    return P11Solver(params)
