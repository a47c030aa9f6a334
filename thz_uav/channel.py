"""Sub-THz link geometry and rate (paper §III-B, eqs. for R_ul and R_dl)."""
from __future__ import annotations

import numpy as np


def distance_m(uav_xy_m, mu_xy_m, altitude_m):
    r"""UAV-MU distance :math:`d = \sqrt{H^2 + \lVert l_v - l_u \rVert^2}`.

    uav_xy_m, mu_xy_m: [..., 2] horizontal positions in m (broadcast against each other).
    altitude_m: scalar H in m. Returns [...] in m, always ≥ H.
    """
    uav_xy_m = np.asarray(uav_xy_m, dtype=np.float64)
    mu_xy_m = np.asarray(mu_xy_m, dtype=np.float64)
    # component by component: a numpy sum over an axis of length 2 costs ~5x these few passes
    dx = uav_xy_m[..., 0] - mu_xy_m[..., 0]
    dy = uav_xy_m[..., 1] - mu_xy_m[..., 1]
    dx *= dx
    dy *= dy
    dx += dy
    dx += float(altitude_m) ** 2
    return np.sqrt(dx)


def path_gain_lin(distance_m_, gain_ref_lin, absorption_per_m):
    r"""Sub-THz channel power gain :math:`g_0 / (d^2 e^{a d})` (spreading and molecular absorption).

    distance_m_: [...] in m; gain_ref_lin: g0 at 1 m (linear); absorption_per_m: a in 1/m.
    """
    d = np.asarray(distance_m_, dtype=np.float64)
    return gain_ref_lin / (d**2 * np.exp(absorption_per_m * d))


def thz_rate_bps(share, bandwidth_hz, power_w, distance_m_, gain_ref_lin, absorption_per_m, noise_w_per_hz):
    r"""Achievable rate :math:`R = \omega B \log_2\!\left(1 + \frac{p\, g_0}{\omega B\, d^2 e^{a d} \sigma^2}\right)`.

    The same formula serves the uplink (p = p_ul) and the downlink (p = p_{u,v}); paper eq. for R_ul, R_dl.
    share: [...] ω ≥ 0 (dimensionless fraction of B); bandwidth_hz: B in Hz; power_w: [...] p ≥ 0 in W;
    distance_m_: [...] in m; noise_w_per_hz: σ² in W/Hz. Returns [...] in bit/s.
    Limits: ω = 0 or p = 0 gives 0 (the limit ω log(1 + c/ω) → 0); never NaN for finite inputs.
    """
    return rate_from_gain_bps(share, bandwidth_hz, power_w, path_gain_lin(distance_m_, gain_ref_lin, absorption_per_m),
                              noise_w_per_hz)


def rate_from_gain_bps(share, bandwidth_hz, power_w, gain_lin, noise_w_per_hz):
    r"""The rate of :func:`thz_rate_bps` from a precomputed channel gain :math:`g = g_0 / (d^2 e^{a d})`:
    :math:`R = \omega B \log_2(1 + p g / (\omega B \sigma^2))` (the uplink and downlink share one gain).

    share [...] ω ≥ 0; bandwidth_hz B; power_w [...] ≥ 0; gain_lin [...] linear; noise_w_per_hz σ². Returns bit/s.
    """
    share = np.maximum(np.asarray(share, dtype=np.float64), 0.0)
    power_w = np.maximum(np.asarray(power_w, dtype=np.float64), 0.0)
    band_hz = share * bandwidth_hz
    received_w = power_w * gain_lin
    active = (band_hz > 0) & (received_w > 0)
    # ω B σ² underflows for subnormal shares: floor the noise and cap the SNR so the rate stays finite
    # (and → 0 as ω → 0); for any physical input neither bound is reached.
    noise_w = np.maximum(band_hz * noise_w_per_hz, 1e-300)
    snr = np.minimum(received_w / noise_w, 1e300)
    return np.where(active, band_hz * np.log1p(snr) / np.log(2.0), 0.0)
