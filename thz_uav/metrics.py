"""Network-level metrics of a slot, per scenario (``[K]`` arrays), for logs, infos and evaluation."""
from __future__ import annotations

import warnings

import numpy as np

from thz_uav.core import SlotResult
from thz_uav.params import Params, is_dynamic

METRICS = ("utility", "cost", "energy_j", "delay_s", "mean_rate_ul_bps", "mean_rate_dl_bps", "qos_ul", "qos_dl",
           "violation_w_ul", "violation_w_dl", "violation_power", "violation_separation", "e_fly_j", "accel_mps2",
           "alpha_mean")
"""Names returned by :func:`slot_metrics`."""

VIOLATION_RTOL = 1e-9
"""A request counts as over its budget when it exceeds it by more than this fraction of the budget: a sum of
shares that equals the budget up to float rounding (the softmax map's, e.g. 1 + 2.2e-16) is no violation."""

NETWORK_METRICS = ("served_mus", "arrivals", "departures", "handovers", "blocked", "unserved_mus", "cost_per_mu")
"""Added by :func:`slot_metrics` under a dynamic network (:func:`thz_uav.params.is_dynamic`), network-wide per
slot: MUs served; arrivals admitted, departures, handovers and blocked arrivals; blocked MUs still in the
network (unserved); and the cost per MU in the network, Σ_v c_v / (served + unserved)."""


def slot_metrics(result: SlotResult, params: Params) -> dict[str, np.ndarray]:
    """Per-scenario metrics of one slot.

    utility = −Σ_v c_v; cost = Σ_v c_v; energy_j = Σ_v E_v; delay_s = Σ_v Σ_u T_u; mean rates over present
    MUs; qos_ul / qos_dl = share of present MUs with R ≥ R_min (C3 / C4); violation_* = share of UAVs whose
    requested uplink shares, downlink shares, powers exceeded the budget (by more than :data:`VIOLATION_RTOL` of
    it), or that were closer than L_min;
    e_fly_j = Σ_v E_fly; accel_mps2 = mean over UAVs of |v(n) − v(n−1)|; alpha_mean = mean α over present MUs;
    under a dynamic network also :data:`NETWORK_METRICS` (counts over the UAVs).
    """
    mask = result.mu_mask
    count = np.maximum(mask.sum(axis=(1, 2)), 1)
    rate_min = params.channel.rate_min_bps

    def mu_mean(x):
        return np.where(mask, x, 0.0).sum(axis=(1, 2)) / count

    out = {
        "utility": result.utility,
        "cost": result.cost.sum(axis=-1),
        "energy_j": result.energy_j.sum(axis=-1),
        "delay_s": result.delay_sum_s.sum(axis=-1),
        "mean_rate_ul_bps": mu_mean(result.rate_ul_bps),
        "mean_rate_dl_bps": mu_mean(result.rate_dl_bps),
        "qos_ul": mu_mean(result.rate_ul_bps >= rate_min),
        "qos_dl": mu_mean(result.rate_dl_bps >= rate_min),
        "violation_w_ul": (result.excess_w_ul > VIOLATION_RTOL).mean(axis=-1),
        "violation_w_dl": (result.excess_w_dl > VIOLATION_RTOL).mean(axis=-1),
        "violation_power": (result.excess_power_w > VIOLATION_RTOL * params.channel.power_dl_max_w).mean(axis=-1),
        "violation_separation": result.too_close.mean(axis=-1),
        "e_fly_j": result.e_fly_j.sum(axis=-1),
        "accel_mps2": result.accel_mps2.mean(axis=-1),
        "alpha_mean": mu_mean(result.alpha),
    }
    if is_dynamic(params):
        out.update(served_mus=mask.sum(axis=(1, 2)).astype(np.float64), arrivals=result.arrivals.sum(axis=-1),
                   departures=result.departures.sum(axis=-1), handovers=result.handovers_in.sum(axis=-1),
                   blocked=result.blocked.sum(axis=-1), unserved_mus=result.unserved.sum(axis=-1).astype(np.float64))
        out["cost_per_mu"] = out["cost"] / np.maximum(out["served_mus"] + out["unserved_mus"], 1.0)
    return out


def ci95(values, axis=0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, 95 % Student-t half-width, n) along ``axis``, ignoring NaN; half-width 0 where n < 2. The one
    confidence-interval helper of the project: evaluation summaries and every figure use it."""
    from scipy import stats

    values = np.asarray(values, dtype=np.float64)
    n = np.sum(np.isfinite(values), axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(values, axis=axis) if values.size else np.nan
        std = np.nanstd(values, axis=axis, ddof=1) if values.size else np.nan
        half = stats.t.ppf(0.975, np.maximum(n - 1, 1)) * std / np.sqrt(np.maximum(n, 1))
    half = np.where(n >= 2, half, 0.0)
    return mean, half, n
