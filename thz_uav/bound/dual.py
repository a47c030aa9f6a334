"""The bound's Lagrangian dual: tables of the per-MU minima over distance and price, the dual value of a slot, the
ascent of its multipliers, and the UAV's reachable cells (see :mod:`thz_uav.bound`)."""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from thz_uav import channel
from thz_uav.params import Params
from thz_uav.bound.minima import cpu_min_lb, local_cost_per_bit, reach_radius_m, share_min_lb

# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BoundTables:
    """Lower bounds of the per-bit functions of step 3 on grids (one configuration)."""

    distance_m: np.ndarray
    """[Nd] increasing UAV-MU distances in m, from (just below) H to beyond the area's diagonal."""
    mu_ul: np.ndarray
    """[Nu] uplink share prices per bit (first 0)."""
    ul: np.ndarray
    """[Nd, Nu] lower bound of U(d, μ_ul) (cost per bit)."""
    mu_w: np.ndarray
    """[Nw] downlink share prices per bit (first 0)."""
    mu_p: np.ndarray
    """[Np] downlink power prices per bit per W (first 0)."""
    dl: np.ndarray
    """[Nd, Nw, Np] lower bound of W(d, μ_w, μ_p)."""
    mu_c: np.ndarray
    """[Nc] CPU prices per bit per Hz (first 0)."""
    cpu: np.ndarray
    """[Nc] lower bound of C(μ_c)."""
    local_per_bit: float
    """ℓ, cost per locally computed bit."""


def _price_grid(scale: float, decades_below: float, decades_above: float, points: int) -> np.ndarray:
    return np.concatenate([[0.0], scale * np.logspace(-decades_below, decades_above, points)])


def _distance_grid_m(params: Params, gain_ratio: float) -> np.ndarray:
    """Distances from H·(1 − 1e-12) on which the channel gain falls by ``gain_ratio`` per step, past the diagonal."""
    s, a = params.scenario, params.channel.absorption_per_m
    d_max = math.sqrt(s.altitude_m**2 + 2.0 * s.area_side_m**2) * (1.0 + 1e-9)
    grid = [s.altitude_m * (1.0 - 1e-12)]
    step = math.log(gain_ratio)
    while grid[-1] < d_max:
        d = grid[-1]
        grid.append(d + step / (2.0 / d + a))
    return np.array(grid)


def build_tables(params: Params, gain_ratio: float = 1.05, price_points: int = 81, power_intervals: int = 32) -> BoundTables:
    """The per-bit lower-bound tables of ``params`` (about a second; cached by :func:`tables_for`).

    ``gain_ratio``: channel-gain ratio between neighbouring distances; ``price_points``: log-spaced prices per
    axis (plus 0); ``power_intervals``: intervals of [0, P_max] for the downlink (geometric from P_max/1000)."""
    ch, c, eta = params.channel, params.compute, params.objective.eta
    d = _distance_grid_m(params, gain_ratio)
    gain = channel.path_gain_lin(d, ch.gain_ref_lin, ch.absorption_per_m)
    k_ul = ch.power_ul_w * gain / (ch.bandwidth_ul_hz * ch.noise_w_per_hz)
    a_ul = eta * ch.power_ul_w + 1.0 - eta
    floor_ul = a_ul / ch.rate_floor_bps
    # natural price scales: the cost per bit at the whole band, right under the UAV
    s_ul = a_ul / (ch.bandwidth_ul_hz * math.log2(1.0 + k_ul[0])) + 1e-300
    mu_ul = _price_grid(s_ul, 3, 7, price_points)
    ul = np.minimum(floor_ul, share_min_lb(a_ul, k_ul[:, None], mu_ul[None, :], ch.bandwidth_ul_hz))

    delta, pmax = c.result_ratio, ch.power_dl_max_w
    p_edges = np.concatenate([[0.0], pmax * np.logspace(-3, 0, power_intervals)])  # [K + 1]
    p_lo, p_hi = p_edges[:-1], p_edges[1:]
    a_dl = delta * (1.0 - eta + eta * p_lo)  # [K]
    m_dl = gain / (ch.bandwidth_dl_hz * ch.noise_w_per_hz)  # SNR per watt with the whole band [Nd]
    s_dl = delta * (1.0 - eta + eta * pmax) / (ch.bandwidth_dl_hz * math.log2(1.0 + pmax * m_dl[0])) + 1e-300
    mu_w = _price_grid(s_dl, 3, 7, price_points)
    mu_p = _price_grid(s_dl / pmax, 3, 7, price_points)
    per_interval = np.minimum(a_dl[None, None, :] / ch.rate_floor_bps,
                              share_min_lb(a_dl[None, None, :], p_hi[None, None, :] * m_dl[:, None, None],
                                           mu_w[None, :, None], ch.bandwidth_dl_hz))  # [Nd, Nw, K]
    dl = np.empty((d.size, mu_w.size, mu_p.size))
    for j, price in enumerate(mu_p):
        dl[:, :, j] = np.min(per_interval + price * p_lo, axis=-1)

    beta, cmax, cmin = c.cycles_per_bit_uav, c.cpu_uav_max_hz, c.cpu_min_hz
    s_c = beta * max(1.0 - eta, 1e-3) / cmax**2
    mu_c = _price_grid(s_c, 3, 3 + 2.0 * math.log10(cmax / cmin), price_points)
    cpu = cpu_min_lb(mu_c, c, eta)
    return BoundTables(distance_m=d, mu_ul=mu_ul, ul=ul, mu_w=mu_w, mu_p=mu_p, dl=dl, mu_c=mu_c, cpu=cpu,
                       local_per_bit=local_cost_per_bit(params))


@functools.lru_cache(maxsize=16)
def tables_for(params: Params) -> BoundTables:
    """:func:`build_tables` at its default resolution, cached per (frozen, hashable) configuration."""
    return build_tables(params)


def distance_index(tables: BoundTables, distance_m) -> np.ndarray:
    """Index of the grid distance at or below each distance (0 below the grid's first point, which is < H)."""
    idx = np.searchsorted(tables.distance_m, np.asarray(distance_m, dtype=np.float64), side="right") - 1
    return np.clip(idx, 0, tables.distance_m.size - 1)


def _chord(grid: np.ndarray, price):
    """(lower index, weight) of linear interpolation on ``grid`` (0, then geometric), clamped at the last point.

    The index is guessed from the geometric spacing and then lowered until grid[index] ≤ price (the chord then
    lies below the concave function; a price past grid[index + 1] is clamped there, which is below it too)."""
    n = grid.size
    price = np.asarray(price, dtype=np.float64)
    with np.errstate(divide="ignore"):
        guess = 1.0 + np.floor(np.log(price / grid[1]) / math.log(grid[2] / grid[1]))
    j = np.clip(np.nan_to_num(guess, nan=0.0, neginf=0.0, posinf=n - 2), 0, n - 2).astype(np.intp)
    while True:
        high = grid[j] > price
        if not high.any():
            break
        j = np.where(high, j - 1, j)
    w = np.clip((price - grid[j]) / (grid[j + 1] - grid[j]), 0.0, 1.0)
    return j, w


def _per_bit_term(tables: BoundTables, which: int, d_idx, mu_ul, mu_w, mu_p, mu_c):
    """One of :func:`per_bit_terms`' three terms (0: uplink, 1: downlink, 2: CPU), the others not computed."""
    if which == 0:
        j, w = _chord(tables.mu_ul, mu_ul)
        return (1.0 - w) * tables.ul[d_idx, j] + w * tables.ul[d_idx, j + 1]
    if which == 1:
        jw, ww = _chord(tables.mu_w, mu_w)
        jp, wp = _chord(tables.mu_p, mu_p)
        t = tables.dl
        return ((1.0 - ww) * ((1.0 - wp) * t[d_idx, jw, jp] + wp * t[d_idx, jw, jp + 1])
                + ww * ((1.0 - wp) * t[d_idx, jw + 1, jp] + wp * t[d_idx, jw + 1, jp + 1]))
    jc, wc = _chord(tables.mu_c, mu_c)
    return (1.0 - wc) * tables.cpu[jc] + wc * tables.cpu[jc + 1]


_TERM_OF = (0, 1, 1, 2)
"""Which per-bit term each multiplier (λ_ul, λ_dl, λ_p, λ_c) moves."""


def per_bit_terms(tables: BoundTables, d_idx, mu_ul, mu_w, mu_p, mu_c):
    """Lower bounds (U, W, C) of the uplink, downlink and CPU per-bit functions, broadcast ``[...]``
    (distance at its grid index below, prices interpolated: the functions are concave in the prices)."""
    return tuple(_per_bit_term(tables, k, d_idx, mu_ul, mu_w, mu_p, mu_c) for k in range(3))


def dual_value(params: Params, tables: BoundTables, task_bits, mask, d_idx, lam, alternative=None,
               budget_copies: float = 1.0) -> np.ndarray:
    r"""g(λ) of step 3 for one UAV's MUs: ``task_bits``, ``mask``, ``d_idx`` ``[..., M]`` (tasks in bits,
    presence, distance grid indices), ``lam`` ``[..., 4]`` = (λ_ul, λ_dl, λ_p in 1/W, λ_c in 1/Hz) ≥ 0.
    Returns ``[...]``: a lower bound of the UAV's MU cost Σ_u f_u at distances ≥ the grid's.

    ``alternative`` ``[..., M]``: a cost an MU may pay instead of being served (the dynamic network's blocked MUs;
    inf: none); ``budget_copies``: how many UAVs' budgets the MUs share (the dynamic network's pooled relaxation)."""
    c, ch = params.compute, params.channel
    lam = np.asarray(lam, dtype=np.float64)
    D = np.where(mask, task_bits, 1.0)
    inv = 1.0 / D
    mu = [lam[..., i, None] * inv for i in range(4)]
    up, down, cpu = per_bit_terms(tables, d_idx, *mu)
    m = D * np.minimum(tables.local_per_bit + mu[3] * c.cpu_min_hz, up + down + cpu)
    if alternative is not None:
        m = np.minimum(m, alternative)
    budget = lam[..., 0] + lam[..., 1] + lam[..., 2] * ch.power_dl_max_w + lam[..., 3] * c.cpu_uav_max_hz
    return np.where(mask, m, 0.0).sum(axis=-1) - budget_copies * budget


# ---------------------------------------------------------------------------------------------
# Multipliers, cells, the front door
# ---------------------------------------------------------------------------------------------

def _initial_multipliers(params: Params, task_bits, mask, distance_m) -> np.ndarray:
    """A starting λ ``[..., 4]`` from equal shares of every budget (marginal values of a resource at an equal split)."""
    ch, c, eta = params.channel, params.compute, params.objective.eta
    n = np.maximum(mask.sum(axis=-1, keepdims=True), 1)
    D = np.where(mask, task_bits, 0.0)
    gain = channel.path_gain_lin(distance_m, ch.gain_ref_lin, ch.absorption_per_m)
    w = 1.0 / n
    r_ul = channel.rate_from_gain_bps(w, ch.bandwidth_ul_hz, ch.power_ul_w, gain, ch.noise_w_per_hz)
    r_dl = channel.rate_from_gain_bps(w, ch.bandwidth_dl_hz, ch.power_dl_max_w / n, gain, ch.noise_w_per_hz)
    per_mu = np.stack([
        D * (eta * ch.power_ul_w + 1.0 - eta) / np.maximum(r_ul, 1.0) / w,
        D * c.result_ratio * (1.0 - eta) / np.maximum(r_dl, 1.0) / w,
        D * c.result_ratio * (1.0 - eta) / np.maximum(r_dl, 1.0) / (ch.power_dl_max_w / n) * 0.2,
        D * c.cycles_per_bit_uav * max(1.0 - eta, 1e-3) / (c.cpu_uav_max_hz / n) ** 2,
    ], axis=-1)
    return np.where(mask[..., None], per_mu, 0.0).sum(axis=-2) / n


_SWEEPS = ((30.0, 15), (4.0, 9), (1.5, 7), (1.15, 5)) * 2 + ((1.05, 5), (1.02, 5))
"""Coordinate-ascent sweeps on ln λ: (largest factor, candidates) per sweep, each coordinate in turn (paper preset:
the bound rises by 0.14 % from one round of the first four to this, and by 0.005 % more with a third round)."""


def ascend_multipliers(params: Params, tables: BoundTables, task_bits, mask, d_idx, lam0, alternative=None,
                       budget_copies: float = 1.0) -> np.ndarray:
    """λ ``[..., 4]`` ≥ 0 that (approximately) maximises the concave g of :func:`dual_value` (``alternative``,
    ``budget_copies``: its keywords), by coordinate ascent in ln λ from ``lam0`` (candidates include 0 and the
    current value, so g never decreases). Only the term a multiplier moves is recomputed per candidate; the
    bound itself is evaluated afterwards with the λ returned, so the ascent affects its tightness only."""
    c, ch = params.compute, params.channel
    lam = np.array(lam0, dtype=np.float64)
    scale = np.where(lam > 0, lam, 1e-300)
    D = np.where(mask, task_bits, 1.0)[..., None, :]  # [..., 1, M]
    inv = 1.0 / D
    d_idx = d_idx[..., None, :]
    alt = None if alternative is None else alternative[..., None, :]
    weights = np.array([1.0, 1.0, ch.power_dl_max_w, c.cpu_uav_max_hz])

    def terms(lam_c):  # [..., C, 4] -> the three per-bit terms [..., C, M]
        mu = [lam_c[..., i, None] * inv for i in range(4)]
        return [_per_bit_term(tables, k, d_idx, *mu) for k in range(3)]

    current = terms(lam[..., None, :])
    for top, count in _SWEEPS:
        factors = np.concatenate([[0.0], np.geomspace(1.0 / top, top, count)])
        for i in range(4):
            base = np.where(lam[..., i] > 0, lam[..., i], scale[..., i])
            cand = np.repeat(lam[..., None, :], factors.size + 1, axis=-2)  # [..., C, 4]
            cand[..., :-1, i] = base[..., None] * factors
            k = _TERM_OF[i]
            mu = [cand[..., j, None] * inv for j in range(4)]
            moved = _per_bit_term(tables, k, d_idx, *mu)
            parts = [moved if j == k else current[j] for j in range(3)]
            m = D * np.minimum(tables.local_per_bit + mu[3] * c.cpu_min_hz, parts[0] + parts[1] + parts[2])
            if alt is not None:
                m = np.minimum(m, alt)
            g = np.where(mask[..., None, :], m, 0.0).sum(axis=-1) - budget_copies * (cand @ weights)
            best = np.argmax(g, axis=-1)
            lam = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
            current[k] = np.take_along_axis(moved, best[..., None, None], axis=-2)
    return lam


def _cell_rectangles(area_m: float, cells: int) -> np.ndarray:
    """[cells², 4] (x0, x1, y0, y1) of the square cells of the area."""
    edges = np.linspace(0.0, area_m, cells + 1)
    x0, y0 = np.meshgrid(edges[:-1], edges[:-1], indexing="ij")
    x1, y1 = np.meshgrid(edges[1:], edges[1:], indexing="ij")
    return np.stack([x0.ravel(), x1.ravel(), y0.ravel(), y1.ravel()], axis=-1)


def _split_cells(parent, split: int) -> np.ndarray:
    """[..., 4] rectangles -> [..., split, split, 4] cells tiling each exactly (the outer edges are the parent's)."""
    t = np.linspace(0.0, 1.0, split + 1)
    xe = parent[..., 0, None] + (parent[..., 1] - parent[..., 0])[..., None] * t
    ye = parent[..., 2, None] + (parent[..., 3] - parent[..., 2])[..., None] * t
    xe[..., -1], ye[..., -1] = parent[..., 1], parent[..., 3]
    x0, x1 = xe[..., :-1, None], xe[..., 1:, None]
    y0, y1 = ye[..., None, :-1], ye[..., None, 1:]
    return np.stack(np.broadcast_arrays(x0, x1, y0, y1), axis=-1)


def _rect_distance_m(rect, xy):
    """Horizontal distance from points ``xy`` [..., 2] to rectangles ``rect`` [..., 4] (0 inside), broadcast."""
    dx = np.maximum(np.maximum(rect[..., 0] - xy[..., 0], xy[..., 0] - rect[..., 1]), 0.0)
    dy = np.maximum(np.maximum(rect[..., 2] - xy[..., 1], xy[..., 1] - rect[..., 3]), 0.0)
    return np.sqrt(dx * dx + dy * dy)


def _term_columns(params: Params, tables: BoundTables, task_bits, mask, lam):
    """Each MU's term m_u of :func:`dual_value` at every grid distance, ``[N, M, Nd]`` (0 for absent MUs), and the
    budget term λ·b ``[N]``: the same numbers as :func:`dual_value`, gathered once per slot instead of per cell."""
    c, ch = params.compute, params.channel
    D = np.where(mask, task_bits, 1.0)
    mu = [lam[:, i, None] / D for i in range(4)]  # [N, M]
    up, down, cpu = per_bit_terms(tables, np.arange(tables.distance_m.size)[:, None, None], *mu)  # [Nd, N, M]
    m = D * np.minimum(tables.local_per_bit + mu[3] * c.cpu_min_hz, up + down + cpu)  # [Nd, N, M]
    m = np.where(mask, m, 0.0)
    budget = lam[:, 0] + lam[:, 1] + lam[:, 2] * ch.power_dl_max_w + lam[:, 3] * c.cpu_uav_max_hz
    return np.ascontiguousarray(m.transpose(1, 2, 0)), budget


def _cells_bound(params, tables, rect, start_xy, radius, mu_xy, columns, static_mus: bool):
    """g(λ) of each cell ``[N, C]`` (inf for cells out of reach): rect [N or 1, C, 4], mu_xy [N, M, 2],
    ``columns`` from :func:`_term_columns`; ``static_mus``: the MUs stand still (distances computed once)."""
    H = params.scenario.altitude_m
    m_col, budget = columns
    N, M, Nd = m_col.shape
    xy = mu_xy[:1] if static_mus and rect.shape[0] == 1 else mu_xy
    h = _rect_distance_m(rect[..., None, :], xy[:, None, :, :])  # [N or 1, C, M]
    d_idx = distance_index(tables, np.sqrt(H * H + h * h))
    flat = (np.arange(N)[:, None, None] * M + np.arange(M)) * Nd + d_idx  # [N, C, M]
    g = m_col.ravel()[flat].sum(axis=-1) - budget[:, None]
    reach = _rect_distance_m(rect, start_xy) <= radius[:, None] * (1.0 + 1e-9) + 1e-9  # float slack on the disc
    return np.where(reach, g, np.inf)


def uav_mu_cost_lb(params: Params, tables: BoundTables, start_xy, mu_xy, task_bits, mask,
                   coarse_cells: int = 25, refine: int = 4, split: int = 4, positions_xy=None, slot_chunk: int = 100):
    """Lower bound ``[N]`` of one UAV's MU cost Σ_u f_u in each slot of an episode (steps 2-3).

    start_xy [2] its start in m; mu_xy [N, M, 2], task_bits [N, M], mask [N, M] its MUs per slot.
    ``positions_xy`` [N, 2]: the bound at these positions instead of over the reachable set (the diagnostic
    "position fixed at a method's path"). Otherwise: branch and bound over ``coarse_cells``² cells, the
    ``refine`` lowest per slot split into ``split``² cells, ``slot_chunk`` slots at a time (memory: slots × cells × M
    floats per array; the result does not depend on it)."""
    s = params.scenario
    N = mask.shape[0]
    radius = reach_radius_m(params)[:N]
    H = s.altitude_m
    if positions_xy is not None:
        rep = np.asarray(positions_xy, dtype=np.float64)
    else:  # the MUs' centroid, pulled into the reachable disc
        cnt = np.maximum(mask.sum(axis=-1, keepdims=True), 1)
        centre = np.where(mask[..., None], mu_xy, 0.0).sum(axis=-2) / cnt
        off = centre - start_xy
        dist = np.linalg.norm(off, axis=-1, keepdims=True)
        rep = np.clip(start_xy + off * np.minimum(1.0, radius[:, None] / np.maximum(dist, 1e-300)), 0.0, s.area_side_m)
    d_rep = channel.distance_m(rep[:, None, :], mu_xy, H)
    d_rep = np.where(mask, d_rep, H)
    lam0 = _initial_multipliers(params, task_bits, mask, d_rep)
    lam = ascend_multipliers(params, tables, task_bits, mask, distance_index(tables, d_rep), lam0)
    if positions_xy is not None:
        return np.maximum(dual_value(params, tables, task_bits, mask, distance_index(tables, d_rep), lam), 0.0)
    m_col, budget = _term_columns(params, tables, task_bits, mask, lam)
    static_mus = bool(np.all(mu_xy == mu_xy[:1]))
    rect = _cell_rectangles(s.area_side_m, coarse_cells)[None]  # [1, C, 4]
    out = np.empty(N)
    for lo in range(0, N, slot_chunk):
        sl = slice(lo, min(lo + slot_chunk, N))
        n = sl.stop - sl.start
        cols = (m_col[sl], budget[sl])
        g1 = _cells_bound(params, tables, rect, start_xy, radius[sl], mu_xy[sl], cols, static_mus)  # [n, C]
        r = min(refine, g1.shape[1])
        best = np.argpartition(g1, r - 1, axis=1)[:, :r]  # [n, r]
        sub = _split_cells(rect[0][best], split).reshape(n, r * split * split, 4)
        g2 = _cells_bound(params, tables, sub, start_xy, radius[sl], mu_xy[sl], cols, static_mus)
        np.put_along_axis(g1, best, np.inf, axis=1)  # refined cells: their children's values instead
        out[sl] = np.minimum(g1.min(axis=1), g2.min(axis=1))
    return np.maximum(out, 0.0)
