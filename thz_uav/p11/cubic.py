"""The per-MU cubic of the UAV part, x³ + x²/ρ² = 1, by Newton from a smooth-min or warm start."""
from __future__ import annotations

import numpy as np


_SMOOTH_MIN_P = 2.45
"""Exponent of the smooth-min start of the cubic's Newton iterations (exact at ρ = 1 to 3 digits)."""

_CUBIC_NEWTON_STEPS = 3
"""Newton steps of the per-user cubic; from the smooth-min start (≤ 1.3 % off) 3 reach ~3e-16 for any ρ."""

_WARM_MAX_STEP = 1e-2
"""Largest per-row relative change of ρ for which the cubic is warm-started from the previous roots."""

_WARM_NEWTON_STEPS = 2
"""Newton steps from a warm start (its error ≤ 0.44 · 1e-4 at the largest step: 2 steps reach ~3e-16)."""

_RHO_MIN, _RHO_MAX = 1e-50, 1e50
"""ρ range of the Newton iterations; outside it the root is x = ρ (below) or x = 1 (above) to double precision."""


def _cubic_start(rho):
    """Smooth-min start min(ρ, 1) (1 + min(ρ, 1/ρ)^p)^{-1/p} of the cubic's Newton iterations (≤ 1.3 % off)."""
    x = np.minimum(rho, 1.0 / rho)
    x **= _SMOOTH_MIN_P
    x += 1.0
    x **= -1.0 / _SMOOTH_MIN_P
    x *= np.minimum(rho, 1.0)
    return x


def _cubic_newton(rho, x, steps: int):
    """``steps`` Newton steps on h(x) = x²(x + 1/ρ²) − 1 from x (updated in place; ρ within the clamp range)."""
    b = 1.0 / rho
    b *= b  # 1/ρ²
    two_b = b + b
    h = np.empty_like(x)
    dh = np.empty_like(x)
    for _ in range(steps):  # h' = x(3x + 2/ρ²)
        np.add(x, b, out=h)
        h *= x
        h *= x
        h -= 1.0
        np.multiply(x, 3.0, out=dh)
        dh += two_b
        dh *= x
        h /= dh
        x -= h
    return x


def _cubic_root(rho_true, warm=None, ratio=None, cold_steps: int = _CUBIC_NEWTON_STEPS):
    r"""Positive root x of :math:`x^3 + x^2/\rho^2 = 1` and :math:`\rho\,dx/d\rho = x / (1.5 x \rho^2 + 1)`.

    ρ ≥ 0, shape [B, M] (ρ = 0 gives x = 0). The root is unique, below min(1, ρ); it is found by Newton,
    a fixed number of vectorised steps written in as few array operations as possible (this is the
    simulator's innermost loop). The caller scales: r = c_free x solves
    :math:`2\eta q r^3 + r^2 / t^2 = 1 - \eta` for ρ = (1 − η)^{1/2} t / c_free.

    Cold start (``warm`` None): :func:`_cubic_start`, 3 steps. Warm start: ``warm`` is the third output
    of a previous call at ρ_prev, ``ratio`` [B, 1] = ρ / ρ_prev per row; the tangent x + ρ x' (ratio − 1)
    is ≤ 0.44 δ² off for |ratio − 1| ≤ δ, so rows with δ ≤ 1e-2 take 2 steps from it (≤ 3e-16), the
    others a cold start. Each row's arithmetic depends on that row alone, so a result does not depend
    on which other rows share the batch.

    ``cold_steps``: Newton steps from the cold start; fewer than 3 give a model of the root (1 step: ≤ 1.2e-4
    off at any ρ), which the P1.1 solver's start uses.

    Returns (x, ρ dx/dρ, warm) with ``warm`` to pass to the next call.
    """
    # Far tails: ρ < 1e-50 gives x = ρ (the cubic term is < 1e-150 of the quadratic one), ρ > 1e50 gives
    # x = 1 to double precision; clamping keeps 1/ρ² and ρ² finite for any input. Newton works on the
    # clamped ρ_c; the result is rescaled by ρ / ρ_c (exactly 1 inside the range).
    rho = np.maximum(rho_true, _RHO_MIN)
    above = rho.max(initial=0.0) > _RHO_MAX
    if above:
        rho = np.minimum(rho, _RHO_MAX)
    near = None if warm is None else np.abs(ratio[:, 0] - 1.0) <= _WARM_MAX_STEP
    if near is None or not near.any():
        x = _cubic_newton(rho, _cubic_start(rho), cold_steps)
    elif near.all():
        x = _cubic_newton(rho, warm[0] + warm[1] * (ratio - 1.0), _WARM_NEWTON_STEPS)
    else:
        x = np.empty_like(rho)
        far = ~near
        x[near] = _cubic_newton(rho[near], warm[0][near] + warm[1][near] * (ratio[near] - 1.0), _WARM_NEWTON_STEPS)
        x[far] = _cubic_newton(rho[far], _cubic_start(rho[far]), _CUBIC_NEWTON_STEPS)
    sdx = rho * rho  # ρ_c dx/dρ_c = x / (1.5 x ρ_c² + 1)
    sdx *= x
    sdx *= 1.5
    sdx += 1.0
    np.divide(x, sdx, out=sdx)
    scale = rho_true / rho  # exact below ρ = 1e-50 (x = ρ there), exactly 1 elsewhere
    x_out, sdx_out = x * scale, sdx * scale
    if above:  # x = 1 and ρ dx/dρ ≈ 2 / (3 ρ²) < 1e-100 there (the rescaling above is only right below)
        x_out = np.where(rho_true > _RHO_MAX, 1.0, x_out)
        sdx_out = np.where(rho_true > _RHO_MAX, 0.0, sdx_out)
    return x_out, sdx_out, (x, sdx)
