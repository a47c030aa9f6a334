"""P1.1's shared pieces: constants, closed forms (the local frequency, the free UAV frequency), the
objective, input checks and the budget projection."""
from __future__ import annotations

import math

import numpy as np

from thz_uav.params import ComputeParams


DELAY_MODELS = ("sequential", "parallel")

_BUDGET_RTOL = 1e-12
"""Relative budget excess the exact solver tolerates before projecting (it projects whenever Σ > C_max)."""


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
