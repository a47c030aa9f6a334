"""P1.1 computation allocation: closed form, exact KKT solver against the CVXPY reference, edges."""
from __future__ import annotations

import dataclasses
import functools
import pickle
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

try:
    import thz_uav  # noqa: F401
except ImportError:  # plain `pytest` from anywhere: the package sits beside tests/
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cvxpy as cp

from thz_uav.params import load_params
from thz_uav.p11 import (CvxpyP11Solver, P11Solver, _cubic_root, local_cpu_hz, make_p11_solver, p11_objective,
                         solve_p11_exact)

PARAMS = load_params("paper")
COMPUTE = PARAMS.compute
ETA = PARAMS.objective.eta
ETAS = [0.0, 1e-4, 0.01, 0.05, 0.2, 0.5, 0.95, 1.0]
HYP = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@functools.lru_cache(maxsize=None)
def cvx_solver(max_mus, compute, eta, delay_model="sequential"):
    return CvxpyP11Solver(max_mus, compute, eta, delay_model)


def make_instance(rng, shape, n_active, alpha="random", bits=(1e9, 3e9), shuffle=True):
    """D_in, D_mec, mask [..., M] with n_active MUs per UAV at random slots."""
    M = shape[-1]
    mask = np.zeros(shape, bool)
    mask[..., :n_active] = True
    if shuffle:
        mask = np.take_along_axis(mask, np.argsort(rng.random(shape), axis=-1), axis=-1)
    task = rng.uniform(bits[0], bits[1], shape)
    if alpha == "random":
        a = rng.uniform(0.0, 1.0, shape)
    elif alpha == "mixed":  # some exact 0 and 1
        a = rng.choice([0.0, 1.0, 0.3, 0.7], size=shape) * rng.uniform(0.5, 1.0, shape)
        a = np.where(rng.random(shape) < 0.3, 1.0, a)
    else:
        a = np.full(shape, float(alpha))
    d_in, d_mec = (1.0 - a) * task, a * task
    # garbage in padded slots must be ignored
    d_in = np.where(mask, d_in, 7e9)
    d_mec = np.where(mask, d_mec, 5e9)
    assert M == shape[-1]
    return d_in, d_mec, mask


def assert_feasible(c_in, c_mec, mask, compute, rtol=1e-12):
    assert np.all(np.isfinite(c_in)) and np.all(np.isfinite(c_mec))
    assert np.all(c_in[~mask] == 0) and np.all(c_mec[~mask] == 0)
    assert np.all(c_in[mask] >= compute.cpu_min_hz) and np.all(c_in[mask] <= compute.cpu_mu_max_hz)
    assert np.all(c_mec[mask] >= compute.cpu_min_hz)
    assert np.all(c_mec.sum(axis=-1) <= compute.cpu_uav_max_hz * (1 + rtol))


def budget(compute, mode, n_active):
    if mode == "exact_min":
        return dataclasses.replace(compute, cpu_uav_max_hz=max(n_active, 1) * compute.cpu_min_hz)
    if mode == "tight":
        return dataclasses.replace(compute, cpu_uav_max_hz=max(n_active, 1) * compute.cpu_min_hz * 1.7)
    if mode == "slack":
        return dataclasses.replace(compute, cpu_uav_max_hz=1e12)
    return compute


def assert_objective_close(f_exact, f_ref, rtol=1e-6):
    # the exact solution is optimal: the reference can only be (slightly) worse
    assert np.all(f_exact <= f_ref * (1 + 1e-9) + 1e-15), (f_exact, f_ref)
    assert np.all(f_ref <= f_exact * (1 + rtol) + 1e-15), (f_exact, f_ref)


# ---------------------------------------------------------------------------------------------
# Closed form
# ---------------------------------------------------------------------------------------------

def test_local_cpu_closed_form_by_hand():
    # ((1 − 0.05) / (2 · 0.05 · 1e-28))^(1/3) = (9.5e28)^(1/3) = 4.563e9 Hz
    wide = dataclasses.replace(COMPUTE, cpu_mu_max_hz=10e9)
    assert local_cpu_hz(0.05, wide) == pytest.approx(4.5629e9, rel=1e-4)
    assert local_cpu_hz(0.05, COMPUTE) == 1e9  # clipped to C_u^max
    assert local_cpu_hz(0.999999, COMPUTE) == COMPUTE.cpu_min_hz  # clipped to C_min
    mid = dataclasses.replace(COMPUTE, capacitance_mu=1e-26)  # (0.95 / 1e-27)^(1/3) = 0.983e9
    assert local_cpu_hz(0.05, mid) == pytest.approx((0.95 / 1e-27) ** (1 / 3), rel=1e-12)


def test_local_cpu_eta_edges_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert local_cpu_hz(0.0, COMPUTE) == COMPUTE.cpu_mu_max_hz
        assert local_cpu_hz(1.0, COMPUTE) == COMPUTE.cpu_min_hz
        d_in, d_mec, mask = make_instance(np.random.default_rng(0), (3, 8), 5)
        for eta in (0.0, 1.0):
            c_in, c_mec = solve_p11_exact(d_in, d_mec, mask, COMPUTE, eta)
            assert_feasible(c_in, c_mec, mask, COMPUTE)
    with pytest.raises(ValueError):
        local_cpu_hz(1.5, COMPUTE)


# ---------------------------------------------------------------------------------------------
# Exact solver: feasibility, optimality against CVXPY, KKT
# ---------------------------------------------------------------------------------------------

instances = st.fixed_dictionaries({
    "seed": st.integers(0, 2**31 - 1),
    "eta": st.one_of(st.sampled_from(ETAS), st.floats(0.0, 1.0)),
    "M": st.sampled_from([1, 6, 32]),
    "active_frac": st.floats(0.0, 1.0),
    "alpha": st.sampled_from(["random", "mixed", 0.0, 1.0]),
    "budget": st.sampled_from(["paper", "exact_min", "tight", "slack"]),
    "log_bits": st.floats(3.0, 11.0),
})


def build(inst, V=3):
    rng = np.random.default_rng(inst["seed"])
    M = inst["M"]
    n_active = int(round(inst["active_frac"] * M))
    compute = budget(COMPUTE, inst["budget"], n_active)
    hi = 10.0 ** inst["log_bits"]
    d_in, d_mec, mask = make_instance(rng, (V, M), n_active, inst["alpha"], bits=(hi / 3, hi))
    return compute, d_in, d_mec, mask


@HYP
@given(inst=instances)
def test_exact_feasible_and_finite(inst):
    compute, d_in, d_mec, mask = build(inst, V=5)
    c_in, c_mec = solve_p11_exact(d_in, d_mec, mask, compute, inst["eta"])
    assert c_in.shape == mask.shape and c_mec.shape == mask.shape
    assert c_in.dtype == np.float64 and c_mec.dtype == np.float64
    assert_feasible(c_in, c_mec, mask, compute)
    assert np.all(c_mec[mask & (d_mec == 0)] == compute.cpu_min_hz)
    assert np.all(np.isfinite(p11_objective(c_in, c_mec, d_in, d_mec, mask, compute, inst["eta"])))


@HYP
@given(inst=instances.filter(lambda i: i["log_bits"] >= 7.0))
def test_exact_matches_cvxpy(inst):
    compute, d_in, d_mec, mask = build(inst)
    eta = inst["eta"]
    ex = solve_p11_exact(d_in, d_mec, mask, compute, eta)
    solver = cvx_solver(inst["M"], compute, eta)
    n_fb = solver.n_fallbacks
    ref = solver.solve(d_in, d_mec, mask)
    assert solver.n_fallbacks == n_fb
    assert_feasible(*ref, mask, compute)
    f_ex = p11_objective(*ex, d_in, d_mec, mask, compute, eta)
    f_ref = p11_objective(*ref, d_in, d_mec, mask, compute, eta)
    assert_objective_close(f_ex, f_ref)


@pytest.mark.parametrize("case", ["exact_min", "slack", "alpha0", "alpha1", "empty_uav", "single_mu"])
@pytest.mark.parametrize("eta", [0.0, 0.05, 0.5, 1.0])
def test_edges_against_cvxpy(case, eta):
    rng = np.random.default_rng(1)
    M, n = 32, 17
    compute = COMPUTE
    alpha = "random"
    if case == "exact_min":
        compute = dataclasses.replace(COMPUTE, cpu_uav_max_hz=n * COMPUTE.cpu_min_hz)
    elif case == "slack":
        compute = dataclasses.replace(COMPUTE, cpu_uav_max_hz=1e12)
    elif case == "alpha0":
        alpha = 0.0
    elif case == "alpha1":
        alpha = 1.0
    elif case == "single_mu":
        n = 1
    d_in, d_mec, mask = make_instance(rng, (3, M), n, alpha)
    if case == "empty_uav":
        mask[1] = False
    c_in, c_mec = solve_p11_exact(d_in, d_mec, mask, compute, eta)
    assert_feasible(c_in, c_mec, mask, compute)
    ref = cvx_solver(M, compute, eta).solve(d_in, d_mec, mask)
    assert_feasible(*ref, mask, compute)
    f_ex = p11_objective(c_in, c_mec, d_in, d_mec, mask, compute, eta)
    f_ref = p11_objective(*ref, d_in, d_mec, mask, compute, eta)
    assert_objective_close(f_ex, f_ref)
    cmin = compute.cpu_min_hz
    if case == "exact_min" or eta == 1.0:
        assert np.all(c_mec[mask] == cmin)
    if case == "alpha0":
        assert np.all(c_mec[mask] == cmin)
    if case == "alpha1":
        assert np.all(c_in[mask] == local_cpu_hz(eta, compute))
    if case == "empty_uav":
        assert np.all(c_in[1] == 0) and np.all(c_mec[1] == 0) and f_ex[1] == 0
    if case == "slack" and 0 < eta < 1:
        c_free = ((1 - eta) / (2 * eta * compute.capacitance_uav)) ** (1 / 3)
        active = mask & (d_mec > 0)
        np.testing.assert_allclose(c_mec[active], max(c_free, cmin), rtol=1e-15)
    if case == "single_mu" and eta == 0.0:  # delay only: the single offloader takes the whole budget
        np.testing.assert_allclose(c_mec.sum(axis=-1), compute.cpu_uav_max_hz, rtol=1e-12)


@HYP
@given(inst=instances.filter(lambda i: i["eta"] < 1.0))
def test_kkt_conditions(inst):
    compute, d_in, d_mec, mask = build(inst, V=4)
    eta = inst["eta"]
    _, c_mec = solve_p11_exact(d_in, d_mec, mask, compute, eta)
    q, beta, cmin, cmax = compute.capacitance_uav, compute.cycles_per_bit_uav, compute.cpu_min_hz, compute.cpu_uav_max_hz
    for v in range(mask.shape[0]):
        act = mask[v] & (d_mec[v] > 0)
        if not act.any():
            continue
        w, c = beta * d_mec[v][act], c_mec[v][act]
        marginal = w * (2 * eta * q * c - (1 - eta) / c**2)  # ∂f/∂c = −λ for unclamped users
        scale = w * (2 * eta * q * c + (1 - eta) / c**2)
        free = c > cmin * (1 + 1e-9)
        binding = c_mec[v].sum() >= cmax * (1 - 1e-9)
        lam = -np.mean(marginal[free]) if free.any() else 0.0
        if free.any():
            assert np.all(np.abs(marginal[free] + lam) <= 1e-8 * scale[free])
            assert lam >= -1e-8 * scale[free].max()
            if not binding:
                assert np.all(np.abs(marginal[free]) <= 1e-8 * scale[free])
        if binding and free.any():
            # clamped users would like less than C_min at this λ: marginal(C_min) ≥ −λ
            assert np.all(marginal[~free] >= -lam - 1e-8 * scale.max())
        if not binding:
            assert np.all(marginal[~free] >= -1e-8 * scale[~free])


@pytest.mark.parametrize("eta", [1e-4, 0.05, 0.5])
def test_budget_just_below_slack(eta):
    # Σ c_free barely above the budget: λ* → 0, the regime where Newton in s = λ^{-1/2} crawls
    c_free = ((1 - eta) / (2 * eta * COMPUTE.capacitance_uav)) ** (1 / 3)
    rng = np.random.default_rng(7)
    n, M = 17, 32
    d_in, d_mec, mask = make_instance(rng, (4, M), n, 1.0)
    for eps in (1e-1, 1e-4, 1e-8, 1e-13):
        compute = dataclasses.replace(COMPUTE, cpu_uav_max_hz=n * c_free / (1 + eps))
        c_in, c_mec = solve_p11_exact(d_in, d_mec, mask, compute, eta, max_iter=8)  # converges in a few steps
        assert_feasible(c_in, c_mec, mask, compute)
        np.testing.assert_allclose(c_mec.sum(-1), compute.cpu_uav_max_hz, rtol=1e-12)
        assert np.all(c_mec[mask] <= c_free)
    ref = cvx_solver(M, compute, eta).solve(d_in, d_mec, mask)
    assert_objective_close(p11_objective(c_in, c_mec, d_in, d_mec, mask, compute, eta),
                           p11_objective(*ref, d_in, d_mec, mask, compute, eta))


def test_vectorised_equals_per_uav():
    rng = np.random.default_rng(3)
    K, V, M = 6, 3, 32
    d_in, d_mec, mask = make_instance(rng, (K, V, M), 17, "mixed")
    mask[0, 1] = False
    mask[2, 0, :] = False
    mask[2, 0, 4] = True  # single MU
    d_mec[3, 2] = np.where(mask[3, 2], 1e3, 0.0)  # tiny offloads: slack-like UAV
    c_in, c_mec = solve_p11_exact(d_in, d_mec, mask, COMPUTE, ETA)
    assert c_in.shape == (K, V, M)
    for k in range(K):
        for v in range(V):
            ci, cm = solve_p11_exact(d_in[k, v], d_mec[k, v], mask[k, v], COMPUTE, ETA)
            # bit for bit: each UAV's arithmetic depends on its own inputs alone
            np.testing.assert_array_equal(c_in[k, v], ci)
            np.testing.assert_array_equal(c_mec[k, v], cm)


@settings(max_examples=150, deadline=None)
@given(bits=st.lists(st.tuples(st.one_of(st.just(0.0), st.floats(0.0, 1e15)),
                               st.one_of(st.just(0.0), st.floats(0.0, 1e15)), st.booleans()),
                     min_size=1, max_size=12),
       eta=st.one_of(st.sampled_from(ETAS), st.floats(0.0, 1.0)),
       cap=st.sampled_from(["paper", "exact_min"]))
def test_exact_any_valid_input_is_finite_and_feasible(bits, eta, cap):
    # any D ≥ 0 (subnormal to 1e15 bits) and any η ∈ [0, 1]: no NaN/inf, feasible, KKT-consistent sum
    d_in, d_mec, mask = (np.array(x) for x in zip(*bits))
    compute = budget(COMPUTE, cap, int(mask.sum()))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c_in, c_mec = solve_p11_exact(d_in, d_mec, mask, compute, eta)
    assert_feasible(c_in, c_mec, mask, compute)
    if eta == 0.0 and np.any(mask & (d_mec > 0)):  # delay only: the whole budget is used
        np.testing.assert_allclose(c_mec.sum(), compute.cpu_uav_max_hz, rtol=1e-12)


def test_no_nan_when_nothing_to_compute():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for eta in ETAS:
            zeros = np.zeros((2, 3, 8))
            mask = np.zeros((2, 3, 8), bool)
            mask[..., :5] = True
            c_in, c_mec = solve_p11_exact(zeros, zeros, mask, COMPUTE, eta)
            assert_feasible(c_in, c_mec, mask, COMPUTE)
            assert np.all(c_mec[mask] == COMPUTE.cpu_min_hz)
            assert np.all(c_in[mask] == local_cpu_hz(eta, COMPUTE))
            f = p11_objective(c_in, c_mec, zeros, zeros, mask, COMPUTE, eta)
            assert np.all(f == 0)
            ref = cvx_solver(8, COMPUTE, eta).solve(zeros[0], zeros[0], mask[0])
            np.testing.assert_array_equal(ref[1], c_mec[0])
            # nothing active at all
            c_in, c_mec = solve_p11_exact(zeros, zeros, np.zeros_like(mask), COMPUTE, eta)
            assert np.all(c_in == 0) and np.all(c_mec == 0)


def test_invalid_inputs_are_refused():
    mask = np.ones(8, bool)
    tiny = dataclasses.replace(COMPUTE, cpu_uav_max_hz=7 * COMPUTE.cpu_min_hz)
    with pytest.raises(ValueError, match="infeasible"):
        solve_p11_exact(np.ones(8), np.ones(8), mask, tiny, ETA)
    with pytest.raises(ValueError, match="bits_offload"):
        solve_p11_exact(np.ones(8), -np.ones(8), mask, COMPUTE, ETA)
    with pytest.raises(ValueError, match="bits_local"):
        solve_p11_exact(np.full(8, np.nan), np.ones(8), mask, COMPUTE, ETA)
    # padded slots may hold anything (NaN, negative): ignored
    d_in, d_mec, mask = make_instance(np.random.default_rng(6), (3, 8), 5)
    ref = solve_p11_exact(d_in, d_mec, mask, COMPUTE, ETA)
    junk = np.where(mask, d_in, np.nan), np.where(mask, d_mec, -1.0)
    got = solve_p11_exact(*junk, mask, COMPUTE, ETA)
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])
    got = cvx_solver(8, COMPUTE, ETA).solve(*junk, mask)
    assert_feasible(*got, mask, COMPUTE)
    assert_objective_close(p11_objective(*ref, d_in, d_mec, mask, COMPUTE, ETA),
                           p11_objective(*got, *junk, mask, COMPUTE, ETA))


# ---------------------------------------------------------------------------------------------
# CVXPY reference: fallback, parallel model, factory
# ---------------------------------------------------------------------------------------------

def test_fallback_is_counted_and_equals_exact(monkeypatch):
    rng = np.random.default_rng(4)
    d_in, d_mec, mask = make_instance(rng, (2, 3, 10), 6)
    mask[1, 2] = False  # not solved, not a fallback
    solver = CvxpyP11Solver(10, COMPUTE, ETA)

    def broken(*args, **kwargs):
        raise cp.error.SolverError("forced failure")

    monkeypatch.setattr(solver.problem, "solve", broken)
    c_in, c_mec = solver.solve(d_in, d_mec, mask)
    ex = solve_p11_exact(d_in, d_mec, mask, COMPUTE, ETA)
    np.testing.assert_array_equal(c_in, ex[0])
    np.testing.assert_array_equal(c_mec, ex[1])
    assert solver.n_fallbacks == 5 and solver.n_solves == 5 and solver.n_inaccurate_accepted == 0
    assert "forced failure" in solver.last_fallback_reason

    def bad_status(*args, **kwargs):  # solver returns without an optimal point
        return None

    monkeypatch.setattr(solver.problem, "solve", bad_status)
    monkeypatch.setattr(type(solver.problem), "status", property(lambda self: cp.INFEASIBLE))
    c_in, c_mec = solver.solve(d_in[0], d_mec[0], mask[0])
    np.testing.assert_array_equal(c_mec, ex[1][0])
    assert solver.n_fallbacks == 8


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), eta=st.sampled_from([0.0, 0.05, 0.3, 1.0]), n=st.integers(1, 12),
       t_max=st.sampled_from([0.0, 0.05, 0.5, 3.0]))
def test_parallel_model_reference(seed, eta, n, t_max):
    rng = np.random.default_rng(seed)
    M = 12
    d_in, d_mec, mask = make_instance(rng, (3, M), n, "mixed")
    t_comm = rng.uniform(0.0, t_max, (3, M)) * (d_mec > 0)
    solver = cvx_solver(M, COMPUTE, eta, "parallel")
    n_fb = solver.n_fallbacks
    c_in, c_mec = solver.solve(d_in, d_mec, mask, t_comm)
    assert solver.n_fallbacks == n_fb
    assert_feasible(c_in, c_mec, mask, COMPUTE)
    seq = solve_p11_exact(d_in, d_mec, mask, COMPUTE, eta)
    f_par = p11_objective(c_in, c_mec, d_in, d_mec, mask, COMPUTE, eta, t_comm, "parallel")
    f_seq = p11_objective(*seq, d_in, d_mec, mask, COMPUTE, eta, t_comm, "parallel")
    assert np.all(np.isfinite(f_par))
    assert np.all(f_par <= f_seq * (1 + 1e-7) + 1e-15)
    # the parallel delay never exceeds the sequential one (t_comm is a constant of the latter)
    f_seq_model = p11_objective(*seq, d_in, d_mec, mask, COMPUTE, eta)
    bound = f_seq_model + (1 - eta) * np.where(mask, t_comm, 0).sum(-1)
    assert np.all(f_par <= bound * (1 + 1e-7) + 1e-15)


def test_objective_models_by_hand():
    c = dataclasses.replace(COMPUTE, capacitance_mu=1e-27, capacitance_uav=2e-27)
    d_in, d_mec, mask = np.array([1e9, 2e9, 5e9]), np.array([2e9, 0.0, 5e9]), np.array([True, True, False])
    c_in, c_mec = np.array([1e9, 0.5e9, 0.0]), np.array([2e9, 1e8, 0.0])
    eta, t = 0.25, np.array([0.1, 0.2, 9.0])
    e = 1e-27 * 1e18 * 0.2 * 1e9 + 2e-27 * 4e18 * 0.2 * 2e9 + 1e-27 * 0.25e18 * 0.2 * 2e9
    seq = 0.2 * 1e9 / 1e9 + 0.2 * 2e9 / 2e9 + 0.2 * 2e9 / 0.5e9
    par = max(0.2, 0.1 + 0.2) + max(0.8, 0.2 + 0.0)
    f = p11_objective(c_in, c_mec, d_in, d_mec, mask, c, eta, t)
    assert f == pytest.approx(eta * e + (1 - eta) * seq, rel=1e-14)
    f = p11_objective(c_in, c_mec, d_in, d_mec, mask, c, eta, t, "parallel")
    assert f == pytest.approx(eta * e + (1 - eta) * par, rel=1e-14)


def test_factory_dispatch_and_pickle():
    rng = np.random.default_rng(5)
    d_in, d_mec, mask = make_instance(rng, (2, 3, 32), 17)
    exact = make_p11_solver(PARAMS)
    assert isinstance(exact, P11Solver) and exact.method == "exact"
    ex = exact.solve(d_in, d_mec, mask, t_comm_s=np.ones(mask.shape))  # exact ignores t_comm
    np.testing.assert_array_equal(ex[1], solve_p11_exact(d_in, d_mec, mask, COMPUTE, ETA)[1])

    ref = make_p11_solver(PARAMS.replace(**{"compute.p11_solver": "cvxpy"}))
    c_in, c_mec = ref.solve(d_in, d_mec, mask)
    assert ref.n_solves == 6 and ref.n_fallbacks == 0
    assert_objective_close(p11_objective(*ex, d_in, d_mec, mask, COMPUTE, ETA),
                           p11_objective(c_in, c_mec, d_in, d_mec, mask, COMPUTE, ETA))

    par = make_p11_solver(PARAMS.replace(**{"compute.p11_solver": "cvxpy", "compute.delay_model": "parallel"}))
    t_comm = np.full(mask.shape, 0.05)
    out = par.solve(d_in[0], d_mec[0], mask[0], t_comm[0])
    assert_feasible(*out, mask[0], COMPUTE)
    assert par.cvxpy_solver(32).delay_model == "parallel"

    clone = pickle.loads(pickle.dumps(cvx_solver(32, COMPUTE, ETA)))
    np.testing.assert_allclose(clone.solve(d_in[0], d_mec[0], mask[0])[1],
                               cvx_solver(32, COMPUTE, ETA).solve(d_in[0], d_mec[0], mask[0])[1], rtol=1e-9)
    with pytest.raises(ValueError, match="max_mus"):
        clone.solve(d_in[0, :, :8], d_mec[0, :, :8], mask[0, :, :8])


def _cubic_reference(rho):
    """Root of x³ + x²/ρ² = 1 in extended precision (bisection-safe Newton from above, 200 steps)."""
    r = np.asarray(rho, dtype=np.longdouble)
    x = np.ones_like(r)  # h(1) ≥ 0 and h is convex on x > 0: Newton from above decreases monotonically
    for _ in range(200):
        x = x - (x**3 + x**2 / r**2 - 1) / (3 * x**2 + 2 * x / r**2)
    return x


RHO_GRID = np.logspace(-45, 45, 901)  # where 1/ρ² stays finite in extended precision


def test_cubic_root_cold_start_is_exact_with_its_derivative():
    x, sdx, _ = _cubic_root(RHO_GRID[None, :])
    ref = _cubic_reference(RHO_GRID)
    np.testing.assert_allclose(x[0], ref.astype(float), rtol=4e-16, atol=0)
    # ρ dx/dρ by implicit differentiation: x / (1.5 x ρ² + 1); also a central difference in log ρ
    np.testing.assert_allclose(sdx[0], x[0] / (1.5 * x[0] * RHO_GRID**2 + 1.0), rtol=1e-15)
    eps = 1e-6  # (for ρ ≫ 1, x → 1 and the difference cancels: checked by the formula above only)
    mid = (RHO_GRID > 1e-6) & (RHO_GRID < 1e3)
    fd = (_cubic_reference(RHO_GRID[mid] * (1 + eps)) - _cubic_reference(RHO_GRID[mid] * (1 - eps))) / (2 * eps)
    np.testing.assert_allclose(sdx[0, mid], fd.astype(float), rtol=1e-8)
    # limits: x = ρ far below 1, x = 1 far above, 0 at ρ = 0, and the clamped tails
    x, sdx, _ = _cubic_root(np.array([[0.0, 1e-300, 1e-60, 1e60, 1e300, np.inf]]))
    np.testing.assert_allclose(x[0], [0.0, 1e-300, 1e-60, 1.0, 1.0, 1.0], rtol=1e-15)
    np.testing.assert_allclose(sdx[0], [0.0, 1e-300, 1e-60, 0.0, 0.0, 0.0], rtol=1e-15, atol=1e-100)


@pytest.mark.parametrize("step", [1e-2, -1e-2, 1e-4, -1e-6, 0.0])
def test_cubic_root_warm_start_is_as_exact_as_cold(step):
    rho_prev = RHO_GRID[:900].reshape(9, -1)
    ratio = np.full((9, 1), 1.0 + step)
    _, _, warm = _cubic_root(rho_prev)
    x, sdx, _ = _cubic_root(rho_prev * ratio, warm, ratio)
    np.testing.assert_allclose(x, _cubic_reference(rho_prev * ratio).astype(float), rtol=4e-16, atol=0)


def test_cubic_root_mixed_rows_are_row_independent():
    """Rows far from their previous ρ restart cold; every row equals its own single-row evaluation."""
    rho_prev = RHO_GRID[:800].reshape(8, -1)
    ratio = np.array([1.0, 1.5, 1.0 + 1e-3, 0.2, 1.0 - 1e-2, 1.0 + 2e-2, 1.0, 3.0])[:, None]
    _, _, warm = _cubic_root(rho_prev)
    x, sdx, _ = _cubic_root(rho_prev * ratio, warm, ratio)
    np.testing.assert_allclose(x, _cubic_reference(rho_prev * ratio).astype(float), rtol=4e-16, atol=0)
    for i in range(8):
        _, _, w1 = _cubic_root(rho_prev[i:i + 1])
        x1, s1, _ = _cubic_root(rho_prev[i:i + 1] * ratio[i:i + 1], w1, ratio[i:i + 1])
        np.testing.assert_array_equal(x1[0], x[i])
        np.testing.assert_array_equal(s1[0], sdx[i])


def test_cubic_root_uses_the_warm_start_when_close():
    """A deliberately poor warm state (1e-3 off) is visible in the result: the warm path really runs."""
    rho = RHO_GRID[300:600].reshape(3, -1)
    x, sdx, _ = _cubic_root(rho)
    ratio = np.ones((3, 1))
    poor, _, _ = _cubic_root(rho, (x * (1 + 1e-3), sdx), ratio)
    assert 1e-13 < np.max(np.abs(poor / x - 1)) < 1e-9
    ratio[1] = 1.5  # far: that row restarts cold and is exact again
    mixed, _, _ = _cubic_root(rho * ratio, (x * (1 + 1e-3), sdx), ratio)
    np.testing.assert_allclose(mixed[1], _cubic_reference(rho[1] * 1.5).astype(float), rtol=4e-16, atol=0)


def test_cubic_root_one_step_model_is_accurate_at_every_rho():
    """The model of the solver's start (smooth-min start + one Newton step) is ≤ 1.2e-4 off at any ρ."""
    x, _, _ = _cubic_root(RHO_GRID[None, :], cold_steps=1)
    ref = _cubic_reference(RHO_GRID).astype(float)
    assert np.max(np.abs(x[0] / ref - 1.0)) <= 1.2e-4


@pytest.mark.parametrize("per_mu, most", [(0.26, 3), (0.45, 3), (0.63, 3), (0.9, 4)])
def test_lightly_loaded_uavs_converge_in_few_root_evaluations(per_mu, most, monkeypatch):
    """The start is good at every load: UAVs with a budget per MU from the paper's (0.26 c_free) to nearly
    slack need at most 3 root evaluations, 4 at 0.9 c_free (ρ ≈ 2; the first-order series start used before
    needed 3 / 4 / 5 / 5)."""
    import thz_uav.p11.sequential as sequential

    c_free = ((1 - ETA) / (2 * ETA * COMPUTE.capacitance_uav)) ** (1 / 3)
    rng = np.random.default_rng(11)
    n, M = 9, 24
    d_in, d_mec, mask = make_instance(rng, (40, M), n, 1.0)
    compute = dataclasses.replace(COMPUTE, cpu_uav_max_hz=per_mu * n * c_free)
    evaluations, newton = [], sequential._kkt_newton

    def counted(start, max_iter):
        roots, calls = start.roots, [0]

        def counting(*args):
            calls[0] += 1
            return roots(*args)

        start.roots = counting
        out = newton(start, max_iter)
        evaluations.append(calls[0])
        return out

    monkeypatch.setattr(sequential, "_kkt_newton", counted)
    c_in, c_mec = solve_p11_exact(d_in, d_mec, mask, compute, ETA)
    assert_feasible(c_in, c_mec, mask, compute)
    np.testing.assert_allclose(c_mec.sum(-1), compute.cpu_uav_max_hz, rtol=1e-9)
    assert evaluations[0] <= most, evaluations
