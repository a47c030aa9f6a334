"""Task split, computation and transmission delays/energies against hand values and invariants."""


import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from thz_uav.computation import (compute_delay_s, compute_energy_j, local_bits, offloaded_bits, result_bits,
                                 task_delay_s, transmit_delay_s, transmit_energy_j, uav_cost)

bits = st.floats(0.0, 1e10)
alphas = st.floats(0.0, 1.0)
nonneg = st.floats(0.0, 1e3)


# --------------------------------------------------------------------------- split

def test_split_hand_values():
    # D_pre = 2 Gbit, α = 0.3: D_in = 1.4 Gbit, D_mec = 0.6 Gbit, D_post = 0.2 · 0.6 = 0.12 Gbit
    assert local_bits(2e9, 0.3) == pytest.approx(1.4e9, rel=1e-15)
    assert offloaded_bits(2e9, 0.3) == pytest.approx(0.6e9, rel=1e-15)
    assert result_bits(0.6e9, 0.2) == pytest.approx(0.12e9, rel=1e-15)
    assert local_bits(2e9, 0.0) == 2e9 and offloaded_bits(2e9, 0.0) == 0.0
    assert local_bits(2e9, 1.0) == 0.0 and offloaded_bits(2e9, 1.0) == 2e9


@settings(deadline=None)
@given(bits, alphas)
def test_split_conserves_bits(d_pre, alpha):
    d_in, d_mec = local_bits(d_pre, alpha), offloaded_bits(d_pre, alpha)
    assert d_in >= 0 and d_mec >= 0
    assert d_in + d_mec == pytest.approx(d_pre, rel=1e-12, abs=1e-6)


def test_split_broadcasts():
    d_pre = np.array([[1e9, 2e9, 3e9]])  # [1, 3]
    alpha = np.array([[0.0], [0.5]])     # [2, 1]
    assert local_bits(d_pre, alpha).shape == (2, 3)
    np.testing.assert_allclose(offloaded_bits(d_pre, alpha)[1], [0.5e9, 1e9, 1.5e9])


# --------------------------------------------------------------------------- computation

def test_compute_delay_and_energy_hand_values():
    # t = β D / c = 0.2 · 1e9 / 1e9 = 0.2 s;  E = q c² β D = 1e-28 · 1e18 · 0.2 · 1e9 = 0.02 J
    assert compute_delay_s(1e9, 0.2, 1e9) == pytest.approx(0.2, rel=1e-15)
    assert compute_energy_j(1e9, 0.2, 1e9, 1e-28) == pytest.approx(0.02, rel=1e-12)
    # UAV: β_v D_mec / c_mec = 0.2 · 2e9 / 5e9 = 0.08 s; E = 1e-28 · 25e18 · 0.2 · 2e9 = 1.0 J
    assert compute_delay_s(2e9, 0.2, 5e9) == pytest.approx(0.08, rel=1e-15)
    assert compute_energy_j(2e9, 0.2, 5e9, 1e-28) == pytest.approx(1.0, rel=1e-12)


def test_zero_bits_take_zero_time_and_energy_even_with_zero_cpu():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compute_delay_s(0.0, 0.2, 0.0) == 0.0
        assert compute_delay_s(0.0, 0.2, 1e9) == 0.0
        assert compute_energy_j(0.0, 0.2, 1e9, 1e-28) == 0.0
        assert transmit_delay_s(0.0, 0.0, 1e9) == 0.0
        assert transmit_delay_s(0.0, 1e11, 1e9) == 0.0
        assert transmit_energy_j(0.0, 5.0) == 0.0


@settings(deadline=None)
@given(bits, st.floats(0.01, 10.0), st.floats(1e6, 1e11), st.floats(0.0, 1e-26))
def test_compute_nonnegative(d, beta, cpu, q):
    t, e = compute_delay_s(d, beta, cpu), compute_energy_j(d, beta, cpu, q)
    assert np.isfinite(t) and t >= 0
    assert np.isfinite(e) and e >= 0
    assert t == pytest.approx(beta * d / cpu, rel=1e-12)


# --------------------------------------------------------------------------- transmission

def test_transmit_delay_hand_values():
    # D / R = 0.6e9 / 1e11 = 6 ms; E = t p = 6e-3 · 0.5 = 3 mJ
    t = transmit_delay_s(0.6e9, 1e11, 1e9)
    assert t == pytest.approx(6e-3, rel=1e-15)
    assert transmit_energy_j(t, 0.5) == pytest.approx(3e-3, rel=1e-15)


def test_transmit_delay_uses_rate_floor():
    # R = 0 (zero share) ⇒ D / R_floor = 0.6e9 / 1e9 = 0.6 s, finite
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert transmit_delay_s(0.6e9, 0.0, 1e9) == pytest.approx(0.6, rel=1e-15)
    # R below the floor also uses the floor; R above uses R
    assert transmit_delay_s(0.6e9, 1e8, 1e9) == pytest.approx(0.6, rel=1e-15)
    assert transmit_delay_s(0.6e9, 3e9, 1e9) == pytest.approx(0.2, rel=1e-15)


@settings(deadline=None)
@given(bits, st.floats(0.0, 1e13), st.floats(1e6, 1e11), nonneg)
def test_transmit_nonnegative_and_bounded_by_floor(d, rate, floor, power):
    t = transmit_delay_s(d, rate, floor)
    assert np.isfinite(t) and t >= 0
    assert t <= d / floor * (1 + 1e-12)
    assert t == pytest.approx(d / max(rate, floor), rel=1e-12)
    e = transmit_energy_j(t, power)
    assert np.isfinite(e) and e >= 0


# --------------------------------------------------------------------------- task delay

def test_task_delay_hand_values():
    # t_loc = 0.5, t_ul = 0.1, t_mec = 0.2, t_dl = 0.05
    assert task_delay_s(0.5, 0.1, 0.2, 0.05, "sequential") == pytest.approx(0.85)
    assert task_delay_s(0.5, 0.1, 0.2, 0.05, "parallel") == pytest.approx(0.5)    # max(0.5, 0.35)
    assert task_delay_s(0.2, 0.1, 0.2, 0.05, "parallel") == pytest.approx(0.35)   # max(0.2, 0.35)
    assert task_delay_s(0.5, 0.1, 0.2, 0.05) == pytest.approx(0.85)               # default sequential


def test_task_delay_unknown_model():
    with pytest.raises(ValueError, match="delay model 'fast'"):
        task_delay_s(0.1, 0.1, 0.1, 0.1, "fast")


@settings(deadline=None)
@given(nonneg, nonneg, nonneg, nonneg)
def test_parallel_at_most_sequential(t_loc, t_ul, t_mec, t_dl):
    seq = task_delay_s(t_loc, t_ul, t_mec, t_dl, "sequential")
    par = task_delay_s(t_loc, t_ul, t_mec, t_dl, "parallel")
    assert seq == pytest.approx(t_loc + t_ul + t_mec + t_dl, rel=1e-15)
    assert par == max(t_loc, t_ul + t_mec + t_dl)
    assert 0 <= par <= seq * (1 + 1e-15)
    assert par >= max(t_loc, t_ul, t_mec, t_dl)


def test_task_delay_elementwise():
    t_loc = np.array([0.5, 0.1])
    remote = np.array([0.2, 0.3])
    np.testing.assert_allclose(task_delay_s(t_loc, remote, 0.0, 0.0, "parallel"), [0.5, 0.3])
    np.testing.assert_allclose(task_delay_s(t_loc, remote, 0.0, 0.0, "sequential"), [0.7, 0.4])


# --------------------------------------------------------------------------- end to end, one MU

def test_one_mu_end_to_end_hand_values():
    # D_pre = 2e9, α = 0.5 ⇒ D_in = D_mec = 1e9, D_post = 2e8; β = 0.2, c_in = 1e9, c_mec = 4e9
    # R_ul = 1e11, R_dl = 5e10, p_ul = 0.5, p_dl = 1, q = 1e-28
    # t_loc = 0.2 s; t_ul = 0.01 s; t_mec = 0.05 s; t_dl = 0.004 s
    # E_loc = 1e-28·1e18·0.2·1e9 = 0.02; E_ul = 0.005; E_mec = 1e-28·16e18·0.2·1e9 = 0.32; E_dl = 0.004
    d_in, d_mec = local_bits(2e9, 0.5), offloaded_bits(2e9, 0.5)
    d_post = result_bits(d_mec, 0.2)
    t_loc = compute_delay_s(d_in, 0.2, 1e9)
    t_ul = transmit_delay_s(d_mec, 1e11, 1e9)
    t_mec = compute_delay_s(d_mec, 0.2, 4e9)
    t_dl = transmit_delay_s(d_post, 5e10, 1e9)
    assert (t_loc, t_ul, t_mec, t_dl) == pytest.approx((0.2, 0.01, 0.05, 0.004), rel=1e-12)
    energy = (compute_energy_j(d_in, 0.2, 1e9, 1e-28) + transmit_energy_j(t_ul, 0.5)
              + compute_energy_j(d_mec, 0.2, 4e9, 1e-28) + transmit_energy_j(t_dl, 1.0))
    assert energy == pytest.approx(0.02 + 0.005 + 0.32 + 0.004, rel=1e-12)
    assert task_delay_s(t_loc, t_ul, t_mec, t_dl) == pytest.approx(0.264, rel=1e-12)
    assert task_delay_s(t_loc, t_ul, t_mec, t_dl, "parallel") == pytest.approx(0.2, rel=1e-12)


# --------------------------------------------------------------------------- cost

def test_uav_cost_hand_values():
    # 0.05 · 150 + 0.95 · 7 = 7.5 + 6.65 = 14.15
    assert uav_cost(0.05, 150.0, 7.0) == pytest.approx(14.15, rel=1e-14)


@settings(deadline=None)
@given(st.floats(0.0, 1e4), st.floats(0.0, 1e3))
def test_uav_cost_limits(energy, delay):
    assert uav_cost(0.0, energy, delay) == delay
    assert uav_cost(1.0, energy, delay) == energy


@settings(deadline=None)
@given(alphas, st.floats(0.0, 1e4), st.floats(0.0, 1e3))
def test_uav_cost_is_convex_combination(eta, energy, delay):
    c = uav_cost(eta, energy, delay)
    assert min(energy, delay) * (1 - 1e-12) <= c <= max(energy, delay) * (1 + 1e-12)


def test_uav_cost_arrays():
    np.testing.assert_allclose(uav_cost(0.5, np.array([2.0, 4.0]), np.array([0.0, 2.0])), [1.0, 3.0])
