"""Flight energy: rotary-wing model (Zeng, Xu & Zhang 2019) and the paper's printed fixed-wing formula."""


import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from thz_uav.energy import flight_energy_j, paper_flight_energy_j, rotary_flight_energy_j, rotary_power_w
from thz_uav.params import UavParams

P0, PI, U_TIP, V0, D0, RHO, S, A = 79.86, 88.63, 120.0, 4.03, 0.6, 1.225, 0.05, 0.503


def hand_rotary_power(v):
    """Zeng, Xu & Zhang 2019 eq. (12) written literally (the module uses a cancellation-free rewrite)."""
    blade = P0 * (1 + 3 * v ** 2 / U_TIP ** 2)
    induced = PI * math.sqrt(math.sqrt(1 + v ** 4 / (4 * V0 ** 4)) - v ** 2 / (2 * V0 ** 2))
    parasite = 0.5 * D0 * RHO * S * A * v ** 3
    return blade + induced + parasite


# --------------------------------------------------------------------------- rotary

def test_rotary_hover_power():
    # P(0) = P0 + Pi = 79.86 + 88.63 = 168.49 W
    assert rotary_power_w(0.0) == pytest.approx(168.49, rel=1e-14)


@pytest.mark.parametrize("v", [1.0, 4.03, 10.0, 15.0, 20.0, 30.0])
def test_rotary_power_matches_literal_formula(v):
    assert rotary_power_w(v) == pytest.approx(hand_rotary_power(v), rel=1e-10)


def test_rotary_power_at_10_mps_hand_value():
    # blade: 79.86 (1 + 300/14400) = 81.52375; parasite: ½·0.6·1.225·0.05·0.503·1000 = 9.242625
    # induced: r = 100/(2·16.2409) = 3.078647; sqrt(sqrt(1 + r²) − r) = sqrt(3.236987 − 3.078647) = 0.397920
    #          88.63 · 0.397920 = 35.2677;  total ≈ 126.034 W
    assert rotary_power_w(10.0) == pytest.approx(81.52375 + 9.242625 + 35.2677, rel=1e-5)


def test_rotary_minimum_near_10_mps():
    v = np.linspace(0.0, 40.0, 40001)  # 1 mm/s grid
    p = rotary_power_w(v)
    v_best, p_best = v[np.argmin(p)], p.min()
    assert 9.0 <= v_best <= 11.0
    assert p_best == pytest.approx(126.0, abs=1.0)
    assert p_best < rotary_power_w(0.0)


def test_rotary_monotone_beyond_15_mps():
    v = np.linspace(15.0, 100.0, 8501)
    assert np.all(np.diff(rotary_power_w(v)) > 0)


def test_rotary_energy_is_slot_times_power():
    for v in (0.0, 7.0, 20.0):
        assert rotary_flight_energy_j(v, 1.0) == pytest.approx(hand_rotary_power(v), rel=1e-10)
        assert rotary_flight_energy_j(v, 0.5) == pytest.approx(0.5 * hand_rotary_power(v), rel=1e-10)
        assert rotary_flight_energy_j(v, 2.0) == pytest.approx(2.0 * rotary_power_w(v), rel=1e-15)


def test_rotary_no_cancellation_at_high_speed():
    # the literal induced term suffers from cancellation at high v; the module's is ≈ P_i v0 / v there
    v = 1e4
    induced = rotary_power_w(v) - P0 * (1 + 3 * v ** 2 / U_TIP ** 2) - 0.5 * D0 * RHO * S * A * v ** 3
    # sqrt(sqrt(1 + r²) − r) → 1/sqrt(2r) = v0/v for r = v²/(2v0²) ≫ 1: P_i v0 / v = 88.63·4.03/1e4 = 0.0357 W
    assert np.isfinite(rotary_power_w(v))
    assert induced == pytest.approx(88.63 * 4.03 / 1e4, abs=1e-3)  # total ≈ 9.2e9 W, rounding ≈ 1e-6 W


def test_rotary_custom_coefficients():
    # hover with P0 = 10, Pi = 5 gives 15 W
    assert rotary_power_w(0.0, blade_power_w=10.0, induced_power_w=5.0) == pytest.approx(15.0)


# --------------------------------------------------------------------------- paper (fixed wing)

def test_paper_model_hand_value_at_10_mps():
    # τ v (c1 v² + c2 / v²) = 1 · 10 · (9.26e-4 · 100 + 2250 / 100) = 10 · 22.5926 = 225.926 J
    assert paper_flight_energy_j(10.0, 1.0, c1=9.26e-4, c2=2250.0) == pytest.approx(225.926, rel=1e-12)
    assert paper_flight_energy_j(10.0, 2.0) == pytest.approx(451.852, rel=1e-12)


def test_paper_model_finite_at_hover_uses_floor():
    # v = 0 floored to 1 m/s: 1 · (9.26e-4 · 1 + 2250 / 1) = 2250.000926 J
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        e0 = paper_flight_energy_j(0.0, 1.0)
    assert np.isfinite(e0)
    assert e0 == pytest.approx(2250.000926, rel=1e-12)
    # floor 2 m/s: 2 · (9.26e-4 · 4 + 2250 / 4) = 1125.007408 J
    assert paper_flight_energy_j(0.0, 1.0, speed_floor_mps=2.0) == pytest.approx(1125.007408, rel=1e-12)
    assert paper_flight_energy_j(0.5, 1.0) == e0  # below the floor too


# --------------------------------------------------------------------------- dispatch

def test_flight_energy_dispatch_rotary():
    u = UavParams()
    assert u.flight_model == "rotary"
    assert flight_energy_j(10.0, u, 1.0) == pytest.approx(hand_rotary_power(10.0), rel=1e-10)
    assert flight_energy_j(0.0, u, 1.0) == pytest.approx(168.49, rel=1e-14)


def test_flight_energy_dispatch_rotary_uses_params():
    u = dataclasses.replace(UavParams(), blade_power_w=10.0, induced_power_w=5.0)
    assert flight_energy_j(0.0, u, 2.0) == pytest.approx(30.0)


def test_flight_energy_dispatch_paper():
    u = dataclasses.replace(UavParams(), flight_model="paper")
    assert flight_energy_j(10.0, u, 1.0) == pytest.approx(225.926, rel=1e-12)
    assert flight_energy_j(0.0, u, 1.0) == pytest.approx(2250.000926, rel=1e-12)
    u2 = dataclasses.replace(u, fixed_wing_c1=1.0, fixed_wing_c2=0.0, speed_floor_mps=3.0)
    assert flight_energy_j(0.0, u2, 1.0) == pytest.approx(27.0)  # 3 · (1 · 9 + 0)


def test_flight_energy_dispatch_unknown_model():
    u = dataclasses.replace(UavParams(), flight_model="jet")
    with pytest.raises(ValueError, match="flight_model 'jet'"):
        flight_energy_j(1.0, u, 1.0)


def test_flight_energy_arrays():
    v = np.array([[0.0, 10.0], [20.0, 5.0]])
    e = flight_energy_j(v, UavParams(), 1.0)
    assert e.shape == (2, 2)
    np.testing.assert_allclose(e, [[hand_rotary_power(x) for x in row] for row in v], rtol=1e-10)


# --------------------------------------------------------------------------- invariants

speeds = st.floats(-100.0, 1e3)


@settings(deadline=None)
@given(speeds, st.floats(0.0, 10.0))
def test_energies_nonnegative_and_finite(v, slot):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for e in (rotary_flight_energy_j(v, slot), paper_flight_energy_j(v, slot),
                  flight_energy_j(v, UavParams(), slot),
                  flight_energy_j(v, dataclasses.replace(UavParams(), flight_model="paper"), slot)):
            assert np.isfinite(e) and e >= 0


@settings(deadline=None)
@given(st.floats(0.0, 200.0))
def test_rotary_power_at_least_its_blade_and_parasite_terms(v):
    # the induced term is ≥ 0, so P(v) ≥ blade + parasite; and P(v) ≥ the global minimum ≈ 126 W
    p = rotary_power_w(v)
    assert p >= P0 * (1 + 3 * v ** 2 / U_TIP ** 2) + 0.5 * D0 * RHO * S * A * v ** 3 - 1e-9 * p
    assert p >= 125.9


@settings(deadline=None)
@given(st.floats(-100.0, 0.0))
def test_negative_speeds_are_hover(v):
    assert rotary_power_w(v) == rotary_power_w(0.0)
    assert paper_flight_energy_j(v, 1.0) == paper_flight_energy_j(0.0, 1.0)
