"""Sub-THz geometry and rate against hand-computed values and limiting cases."""


import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from thz_uav.channel import distance_m, path_gain_lin, thz_rate_bps

B_HZ = 0.2e12
G0 = 1e-4             # −40 dB
A_PER_M = 0.005
NOISE = 3.1623e-21    # −175 dBm/Hz in W/Hz


def hand_rate(share, band_hz, power_w, d_m, g0, a, noise):
    """R = ωB log2(1 + p g0 / (ωB d² e^{ad} σ²)), written out with math (independent of the module)."""
    wb = share * band_hz
    snr = power_w * g0 / (wb * d_m ** 2 * math.exp(a * d_m) * noise)
    return wb * math.log2(1.0 + snr)


# --------------------------------------------------------------------------- distance

def test_distance_directly_under_uav_is_altitude():
    assert distance_m([100.0, 200.0], [100.0, 200.0], 50.0) == 50.0


@pytest.mark.parametrize("uav, mu, h, d", [
    ([0.0, 0.0], [40.0, 0.0], 30.0, 50.0),    # 30-40-50
    ([0.0, 0.0], [0.0, 3.0], 4.0, 5.0),       # 3-4-5
    ([10.0, 10.0], [13.0, 14.0], 12.0, 13.0),  # horizontal 3-4-5, then 5-12-13
    ([0.0, 0.0], [120.0, 0.0], 50.0, 130.0),  # 50-120-130
])
def test_distance_pythagorean_cases(uav, mu, h, d):
    assert distance_m(uav, mu, h) == pytest.approx(d, rel=1e-15)


def test_distance_broadcasts_uavs_against_mus():
    uav = np.array([[0.0, 0.0], [30.0, 40.0]])[:, None, :]    # [V=2, 1, 2]
    mu = np.array([[0.0, 0.0], [30.0, 40.0], [0.0, 40.0]])[None, :, :]  # [1, U=3, 2]
    d = distance_m(uav, mu, 0.0)
    np.testing.assert_allclose(d, [[0.0, 50.0, 40.0], [50.0, 0.0, 30.0]], rtol=1e-15)


coord = st.floats(-1e4, 1e4)


@settings(deadline=None)
@given(coord, coord, coord, coord, st.floats(0.0, 1e3))
def test_distance_at_least_altitude_and_horizontal(x1, y1, x2, y2, h):
    d = distance_m([x1, y1], [x2, y2], h)
    horizontal = math.hypot(x1 - x2, y1 - y2)
    assert d >= h * (1 - 1e-15) - 1e-150        # abs slack: squares of ~1e-200 underflow to 0
    assert d >= horizontal * (1 - 1e-15) - 1e-150
    assert d == pytest.approx(math.sqrt(h * h + horizontal * horizontal), rel=1e-12, abs=1e-150)


# --------------------------------------------------------------------------- path gain

def test_path_gain_hand_value():
    # 1e-4 / (50² e^{0.25}) = 1e-4 / (2500 · 1.2840254166877414)
    assert path_gain_lin(50.0, G0, A_PER_M) == pytest.approx(1e-4 / (2500 * 1.2840254166877414), rel=1e-14)
    assert path_gain_lin(1.0, G0, 0.0) == pytest.approx(G0, rel=1e-15)


# --------------------------------------------------------------------------- rate

def test_rate_hand_case():
    # ωB = 0.2e12/17 = 1.17647e10 Hz; d² e^{ad} = 2500·e^{0.25} = 3210.06
    # SNR = 0.5·1e-4 / (1.17647e10 · 3210.06 · 3.1623e-21) = 5e-5 / 1.19427e-7 ≈ 418.7
    # R = 1.17647e10 · log2(419.7) ≈ 1.17647e10 · 8.713 ≈ 1.025e11 bit/s
    wb = 0.2e12 / 17
    snr = 0.5 * 1e-4 / (wb * 50.0 ** 2 * math.exp(0.005 * 50.0) * 3.1623e-21)
    expected = wb * math.log2(1.0 + snr)
    assert expected == pytest.approx(1.03e11, rel=0.01)
    assert thz_rate_bps(1 / 17, B_HZ, 0.5, 50.0, G0, A_PER_M, NOISE) == pytest.approx(expected, rel=1e-12)


def test_rate_no_absorption_is_free_space():
    # a = 0: R = ωB log2(1 + p g0 / (ωB d² σ²)), no exponential
    for d in (1.0, 50.0, 300.0):
        wb = 0.1 * B_HZ
        expected = wb * math.log2(1.0 + 0.5 * G0 / (wb * d ** 2 * NOISE))
        assert thz_rate_bps(0.1, B_HZ, 0.5, d, G0, 0.0, NOISE) == pytest.approx(expected, rel=1e-12)


def test_rate_matches_spec_operating_point():
    # SPEC: with an equal share a near MU gets ~0.1 Tbps, a far one ~0.02 Tbps, so R_min = 0.05 Tbps binds.
    near = thz_rate_bps(1 / 17, B_HZ, 0.5, 50.0, G0, A_PER_M, NOISE)
    far = thz_rate_bps(1 / 17, B_HZ, 0.5, math.hypot(50.0, 300.0), G0, A_PER_M, NOISE)
    assert near > 0.05e12 > far > 0.005e12


def test_rate_elementwise_matches_hand_rate():
    share = np.array([0.1, 0.5, 1.0])
    power = np.array([0.5, 1.0, 5.0])
    d = np.array([50.0, 120.0, 400.0])
    got = thz_rate_bps(share, B_HZ, power, d, G0, A_PER_M, NOISE)
    want = [hand_rate(s, B_HZ, p, x, G0, A_PER_M, NOISE) for s, p, x in zip(share, power, d)]
    np.testing.assert_allclose(got, want, rtol=1e-12)


@pytest.mark.parametrize("share, power", [(0.0, 0.5), (0.3, 0.0), (0.0, 0.0), (-0.2, 0.5), (0.3, -1.0)])
def test_zero_share_or_power_gives_exact_zero_without_warning(share, power):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(all="raise"):
            r = thz_rate_bps(share, B_HZ, power, 50.0, G0, A_PER_M, NOISE)
    assert r == 0.0


def test_zero_share_in_array_without_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = thz_rate_bps(np.array([0.0, 0.2, 0.0]), B_HZ, np.array([0.5, 0.5, 0.0]), 60.0, G0, A_PER_M, NOISE)
    assert r[0] == 0.0 and r[2] == 0.0 and r[1] > 0


shares = st.floats(0.0, 1e3)
powers = st.floats(0.0, 1e3)
dists = st.floats(1.0, 1e5)


@settings(deadline=None, max_examples=300)
@given(shares, powers, dists)
def test_rate_finite_nonnegative_no_warnings(share, power, d):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = thz_rate_bps(share, B_HZ, power, d, G0, A_PER_M, NOISE)
    assert np.isfinite(r) and r >= 0.0
    if share == 0.0 or power == 0.0:
        assert r == 0.0


@settings(deadline=None)
@given(st.floats(1e-6, 1e3), st.floats(1e-6, 1e3), st.floats(1.0, 2000.0), st.floats(1.0, 2000.0))
def test_rate_falls_with_distance(share, power, d1, d2):
    d_near, d_far = sorted((d1, d2))
    r_near = thz_rate_bps(share, B_HZ, power, d_near, G0, A_PER_M, NOISE)
    r_far = thz_rate_bps(share, B_HZ, power, d_far, G0, A_PER_M, NOISE)
    assert r_far <= r_near * (1 + 1e-12)


@settings(deadline=None)
@given(st.floats(0.0, 1e3), st.floats(0.0, 1e3), st.floats(1e-3, 1e3), st.floats(1.0, 2000.0))
def test_rate_rises_with_share(s1, s2, power, d):
    s_lo, s_hi = sorted((s1, s2))
    r_lo = thz_rate_bps(s_lo, B_HZ, power, d, G0, A_PER_M, NOISE)
    r_hi = thz_rate_bps(s_hi, B_HZ, power, d, G0, A_PER_M, NOISE)
    assert r_lo <= r_hi * (1 + 1e-12)


@settings(deadline=None)
@given(st.floats(1e-3, 10.0), st.floats(1e-3, 10.0), st.floats(1.0, 2000.0))
def test_rate_rises_with_power(p1, p2, d):
    p_lo, p_hi = sorted((p1, p2))
    assert thz_rate_bps(0.2, B_HZ, p_lo, d, G0, A_PER_M, NOISE) <= thz_rate_bps(0.2, B_HZ, p_hi, d, G0, A_PER_M, NOISE) * (1 + 1e-12)


@settings(deadline=None)
@given(st.floats(1e-3, 1.0), st.floats(1e-2, 5.0), st.floats(1.0, 1000.0))
def test_rate_below_shannon_bound_linear_in_snr(share, power, d):
    # log2(1 + x) ≤ x / ln 2  ⇒  R ≤ p g / (σ² ln 2), the infinite-bandwidth limit
    r = thz_rate_bps(share, B_HZ, power, d, G0, A_PER_M, NOISE)
    bound = power * G0 / (d ** 2 * math.exp(A_PER_M * d) * NOISE * math.log(2))
    assert r <= bound * (1 + 1e-12)
