"""Task split, computation and transmission delays and energies (paper §III-A, §III-B).

Every function is elementwise over arrays of any (broadcastable) shape, typically [K, V, M].
Bits are in bit, frequencies in Hz (cycles/s), rates in bit/s, delays in s, energies in J.
"""
from __future__ import annotations

import numpy as np


def local_bits(task_bits, alpha):
    r"""Bits computed at the MU, :math:`D_{in} = (1 - \alpha) D_{pre}` (paper eq. local_data_size)."""
    return (1.0 - np.asarray(alpha, dtype=np.float64)) * task_bits


def offloaded_bits(task_bits, alpha):
    r"""Bits offloaded to the UAV, :math:`D_{mec} = \alpha D_{pre}`."""
    return np.asarray(alpha, dtype=np.float64) * task_bits


def result_bits(offloaded_bits_, result_ratio):
    r"""Bits of the result sent back, :math:`D_{post} = \delta D_{mec}`."""
    return result_ratio * np.asarray(offloaded_bits_, dtype=np.float64)


def compute_delay_s(bits, cycles_per_bit, cpu_hz):
    r"""Computation delay :math:`t = \beta D / c` (local: t_loc with β_u, c_in; UAV: t_mec with β_v, c_mec).

    cpu_hz must be > 0 wherever bits > 0; 0 bits take 0 s whatever the frequency.
    """
    bits = np.asarray(bits, dtype=np.float64)
    cpu_hz = np.asarray(cpu_hz, dtype=np.float64)
    return np.where(bits > 0, cycles_per_bit * bits / np.where(cpu_hz > 0, cpu_hz, 1.0), 0.0)


def compute_energy_j(bits, cycles_per_bit, cpu_hz, capacitance):
    r"""Dynamic CPU energy :math:`E = q\, c^2 \beta D` (local E_loc with q_u; UAV E_mec with q_v)."""
    return capacitance * np.asarray(cpu_hz, dtype=np.float64) ** 2 * cycles_per_bit * np.asarray(bits, dtype=np.float64)


def transmit_delay_s(bits, rate_bps, rate_floor_bps):
    r"""Transmission delay :math:`t = D / \max(R, R_{floor})` (t_ul with D_mec, t_dl with D_post).

    The floor is ours: a zero share or zero power with data to send would otherwise take forever;
    it costs D / R_floor instead (large and finite). 0 bits take 0 s.
    """
    bits = np.asarray(bits, dtype=np.float64)
    return np.where(bits > 0, bits / np.maximum(rate_bps, rate_floor_bps), 0.0)


def transmit_energy_j(delay_s, power_w):
    r"""Radio energy :math:`E = t\, p` (E_ul = t_ul p_ul at the MU, E_dl = t_dl p_{u,v} at the UAV)."""
    return np.asarray(delay_s, dtype=np.float64) * power_w


def task_delay_s(t_local_s, t_ul_s, t_mec_s, t_dl_s, model="sequential"):
    r"""Task delay of an MU.

    ``sequential`` (paper eq. remote_delay): :math:`T = t_{loc} + t_{ul} + t_{mec} + t_{dl}`;
    ``parallel`` (the usual partial-offloading model): :math:`T = \max(t_{loc}, t_{ul} + t_{mec} + t_{dl})`.
    """
    if model == "sequential":
        return t_local_s + t_ul_s + t_mec_s + t_dl_s
    if model == "parallel":
        return np.maximum(t_local_s, t_ul_s + t_mec_s + t_dl_s)
    raise ValueError(f"delay model '{model}' is not 'sequential' or 'parallel'")


def uav_cost(eta, energy_j, delay_sum_s):
    r"""Cost of a UAV in a slot, :math:`c_v = \eta E_v + (1 - \eta) \sum_{u \in U_v} T_{u,v}` (objective of P1)."""
    return eta * np.asarray(energy_j, dtype=np.float64) + (1.0 - eta) * np.asarray(delay_sum_s, dtype=np.float64)


def local_only_cost(eta, task_bits, cycles_per_bit, cpu_hz, capacitance):
    r"""Cost of an MU computing its whole task itself (α = 0) at ``cpu_hz``:
    :math:`\eta q_u c^2 \beta_u D + (1 - \eta) \beta_u D / c`, the cost of an unserved MU (dynamic network)."""
    return uav_cost(eta, compute_energy_j(task_bits, cycles_per_bit, cpu_hz, capacitance),
                    compute_delay_s(task_bits, cycles_per_bit, cpu_hz))
