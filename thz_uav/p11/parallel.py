"""The exact P1.1 solver of the parallel delay model."""
from __future__ import annotations

import math

import numpy as np

from thz_uav.params import ComputeParams
from thz_uav.p11.common import _as_inputs, _check_feasible, _free_cpu_hz, _project_budget, local_cpu_hz
from thz_uav.p11.cubic import _cubic_root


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

        # the piece below both kinks: Newton on h_loc + h_rem = 1 − η from the left
        if case_both.any():
            idx = np.flatnonzero(case_both)
            start = np.maximum(np.maximum(u_lo.flat[idx], u_loc.flat[idx]), u_rem.flat[idx])
            u.flat[idx] = _newton_below_kinks(start, w_in.flat[idx], w_m.flat[idx], t.flat[idx],
                                              lam[idx // w_in.shape[-1], 0], a_in, a_m, g)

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


def _newton_below_kinks(x, wi, wm, tt, lm, a_in: float, a_m: float, g: float):
    """u* in the piece below both kinks: Newton on h_loc + h_rem = 1 − η from the left, from ``x`` (a convex
    decreasing function: the iterates rise monotonically to the root); each MU stops when its step is ~1 ulp."""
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
    return x


def _search_multipliers(todo, a, wi, wm, tt, budget, out_ci, out_cm, c: ComputeParams, eta: float, target_tol: float,
                        max_iter: int) -> None:
    """The multiplier λ of the rows ``todo`` whose budget binds: Σ c_mec(λ) = budget by safeguarded Newton in
    λ^{-1/2} inside a bisection bracket; each row's frequencies are written into ``out_ci``, ``out_cm``."""
    cmin = c.cpu_min_hz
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
        _search_multipliers(todo, a, wi, wm, tt, budget, out_ci, out_cm, c, eta, target_tol, max_iter)
    full_ci = np.where(a & (w_in[rows] > 0), out_ci, c_in[rows])
    # a c_mec that is not finite (λ = 0 or underflowed, η = 0) asks for everything: the projection then
    # shares the budget out
    full_cm = np.where(a, np.where(np.isfinite(out_cm), out_cm, cmax), c_m[rows])
    _project_budget(full_cm, m[rows], cmin, cmax)
    c_in[rows], c_m[rows] = full_ci, full_cm
    return c_in.reshape(shape), c_m.reshape(shape)
