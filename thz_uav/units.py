"""Unit conversions, done once at the edge (SI inside the simulator)."""
from __future__ import annotations

import numpy as np


def db_to_lin(value_db):
    """Power ratio in dB to linear: 10^(x/10)."""
    return 10.0 ** (np.asarray(value_db, dtype=np.float64) / 10.0)


def lin_to_db(value_lin):
    """Linear power ratio to dB: 10 log10(x)."""
    return 10.0 * np.log10(np.asarray(value_lin, dtype=np.float64))


def dbm_to_w(power_dbm):
    """Power in dBm to watts: 10^((x - 30)/10)."""
    return 10.0 ** ((np.asarray(power_dbm, dtype=np.float64) - 30.0) / 10.0)


def w_to_dbm(power_w):
    """Power in watts to dBm: 10 log10(x) + 30 (−inf for 0 W)."""
    with np.errstate(divide="ignore"):
        return 10.0 * np.log10(np.asarray(power_w, dtype=np.float64)) + 30.0


def dbm_per_hz_to_w_per_hz(psd_dbm_per_hz):
    """Noise power spectral density in dBm/Hz to W/Hz."""
    return dbm_to_w(psd_dbm_per_hz)
