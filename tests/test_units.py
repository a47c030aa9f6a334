"""Unit conversions against hand values (10^(x/10), 10 log10 x, dBm = dBW + 30)."""


import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from thz_uav.units import db_to_lin, dbm_per_hz_to_w_per_hz, dbm_to_w, lin_to_db, w_to_dbm


def test_zero_db_is_one():
    assert db_to_lin(0.0) == 1.0
    assert lin_to_db(1.0) == 0.0


@pytest.mark.parametrize("db, lin", [(10.0, 10.0), (20.0, 100.0), (-40.0, 1e-4), (3.0, 10 ** 0.3)])
def test_db_to_lin_hand_values(db, lin):
    assert db_to_lin(db) == pytest.approx(lin, rel=1e-14)
    assert lin_to_db(lin) == pytest.approx(db, rel=1e-14, abs=1e-14)


@pytest.mark.parametrize("dbm, watts", [(30.0, 1.0), (0.0, 1e-3), (37.0, 10 ** 0.7), (-30.0, 1e-6)])
def test_dbm_to_w_hand_values(dbm, watts):
    # P[W] = 10^((P[dBm] − 30)/10): 30 dBm = 1 W, 0 dBm = 1 mW, 37 dBm ≈ 5.01 W
    assert dbm_to_w(dbm) == pytest.approx(watts, rel=1e-14)
    assert w_to_dbm(watts) == pytest.approx(dbm, rel=1e-14, abs=1e-12)


def test_noise_psd_minus_175_dbm_per_hz():
    # 10^((−175 − 30)/10) = 10^(−20.5) = 3.16227766e-21 W/Hz
    assert dbm_per_hz_to_w_per_hz(-175.0) == pytest.approx(10 ** -20.5, rel=1e-14)
    assert dbm_per_hz_to_w_per_hz(-175.0) == pytest.approx(3.1623e-21, rel=1e-4)


def test_zero_watts_is_minus_inf_dbm_without_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert w_to_dbm(0.0) == -math.inf


def test_arrays_keep_shape():
    x = np.array([[0.0, 10.0], [20.0, -10.0]])
    np.testing.assert_allclose(db_to_lin(x), [[1.0, 10.0], [100.0, 0.1]], rtol=1e-14)
    assert dbm_to_w(x).shape == (2, 2)


@settings(deadline=None)
@given(st.floats(-300.0, 300.0))
def test_dbm_w_round_trip(dbm):
    assert w_to_dbm(dbm_to_w(dbm)) == pytest.approx(dbm, rel=1e-12, abs=1e-12)


@settings(deadline=None)
@given(st.floats(1e-200, 1e200))
def test_w_dbm_round_trip(watts):
    assert dbm_to_w(w_to_dbm(watts)) == pytest.approx(watts, rel=1e-11)


@settings(deadline=None)
@given(st.floats(-300.0, 300.0))
def test_db_lin_round_trip(db):
    assert lin_to_db(db_to_lin(db)) == pytest.approx(db, rel=1e-12, abs=1e-12)
