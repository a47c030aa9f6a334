"""A prototype, not the solver: P1.1's multiplier start from a model accurate at every ρ (issue 11, session 7).

Superseded in session 8: the solver's start (``thz_uav.p11.sequential._kkt_start``) now takes these model steps
itself (one cubic step, one σ-step, a second where the first moved σ by more than 10 %), so run against today's
solver this adds its steps to those; ``experiments/ab_p11.py`` compares two versions of the solver instead.

    python experiments/diag_p11_start.py SIGMA_STEPS CUBIC_STEPS     # e.g. 2 2

The solver's start (``thz_uav.p11.sequential._kkt_start``) is exact for the linear model of the roots plus one
first-order correction, O(ρ⁶) off: poor for lightly loaded UAVs (ρ near 1), which then need 4–9 root evaluations
(``diag_churn_p11.py``). Here the start is refined by SIGMA_STEPS Newton steps in s/s0 on the model "smooth-min
start of the cubic + CUBIC_STEPS Newton steps of the cubic" (accurate to ~1e-4 with one step), on the P1.1
instances of ``bench_churn``'s three setups. Prints the root evaluations per call before and after, the largest
difference of the solutions (both within the solver's tolerance) and the time per call (min of 10 rounds).
"""
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import thz_uav.p11.sequential as sq  # noqa: E402
from diag_churn_p11 import SETUPS, record  # noqa: E402
from thz_uav.p11.cubic import _SMOOTH_MIN_P as P  # noqa: E402

STEPS, NEWT = int(sys.argv[1]), int(sys.argv[2])
inst = {name: record(overrides, 150) for name, overrides in SETUPS.items()}
orig_start = sq._kkt_start
def start_v2(d_mec, a, cr, na, compute, eta, c_free, tol):
    st = orig_start(d_mec, a, cr, na, compute, eta, c_free, tol)
    if not (eta > 0 and math.isfinite(c_free)):
        return st
    rho0, x_min, budget_x = st.rho0, st.x_min, st.budget_x
    sig = np.ones(rho0.shape[0])
    for _ in range(STEPS):
        r = np.maximum(rho0 * sig[:, None], 1e-300)
        x = np.minimum(r, 1.0 / r) ** P
        x = np.minimum(r, 1.0) * (1.0 + x) ** (-1.0 / P)
        b = 1.0 / (r * r)
        for _k in range(NEWT):
            x = x - (x * x * (x + b) - 1.0) / (x * (3.0 * x + 2.0 * b))
        xt = np.where(rho0 > 0, x, 0.0)
        dx = np.where(rho0 > 0, xt / (1.5 * xt * r * r + 1.0) / r, 0.0)  # dx/dρ = x / (ρ (1.5 x ρ² + 1))
        g = np.maximum(xt, x_min).sum(-1) - budget_x
        dg = np.where(xt > x_min, dx * rho0, 0.0).sum(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = sig - g / dg
        sig = np.where(np.isfinite(new) & (new > 0), new, sig)
    lam = 1.0 / sig**2
    st.lam = np.where(np.isfinite(lam) & (lam > 0), lam, st.lam)
    return st
def count(calls, start):
    sq._kkt_start = start
    evals = []; outs = []
    orig_newton = sq._kkt_newton
    def nw(st, mi):
        n = [0]; r = st.roots
        def rr(rho, w, ra):
            n[0] += 1; return r(rho, w, ra)
        st.roots = rr
        o = orig_newton(st, mi); evals.append(n[0]); return o
    sq._kkt_newton = nw
    for a in calls: outs.append(sq._uav_cpu_hz(*a))
    sq._kkt_newton = orig_newton; sq._kkt_start = orig_start
    return evals, outs
for name, calls in inst.items():
    e0, o0 = count(calls, orig_start)
    e1, o1 = count(calls, start_v2)
    cmax = calls[0][2].cpu_uav_max_hz
    diff = max(np.max(np.abs(a - b)) for a, b in zip(o0, o1)) / cmax
    sums = max(np.max(np.abs(b.sum(-1) - a.sum(-1))) for a, b in zip(o0, o1)) / cmax
    print(f"{name}: evals {np.mean(e0):.2f} (max {max(e0)}) -> {np.mean(e1):.2f} (max {max(e1)}); max |dc|/Cmax {diff:.1e}, sum diff {sums:.1e}")
best = {}
for rnd in range(10):
    for name, calls in inst.items():
        for lab, stt in (("old", orig_start), ("new", start_v2)):
            sq._kkt_start = stt
            t = time.perf_counter()
            for a in calls[:150]: sq._uav_cpu_hz(*a)
            best[name, lab] = min(best.get((name, lab), 1e9), (time.perf_counter() - t) / 150)
sq._kkt_start = orig_start
print({f"{k[0]}/{k[1]}": round(1e6 * v) for k, v in best.items()})
