"""P1.1 under the parallel delay model: the exact solver by hand, against a 1-D minimisation and CVXPY."""
from __future__ import annotations

import dataclasses
import warnings

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from test_p11 import (COMPUTE, ETAS, HYP, assert_feasible, assert_objective_close, budget, build, cvx_solver,
                      instances, make_instance)
from thz_uav.core import SimCore
from thz_uav.p11 import (CvxpyP11Solver, make_p11_solver, p11_objective, solve_p11_exact,
                         solve_p11_parallel_exact)
from thz_uav.params import load_params

SLACK = dataclasses.replace(COMPUTE, cpu_uav_max_hz=1e12)


def objective(c_in, c_mec, d_in, d_mec, mask, compute, eta, t):
    return p11_objective(c_in, c_mec, d_in, d_mec, mask, compute, eta, t, "parallel")


# ---------------------------------------------------------------------------------------------
# One MU by hand (paper compute: β = 0.2 cycles/bit, q = 1e-28, C_min = 1e8 Hz, C_u^max = 1e9 Hz)
# ---------------------------------------------------------------------------------------------

def test_local_at_its_maximum_sets_the_delay():
    # D_in = D_mec = 1e9 bits, t_comm = 0, η = 0.05: the local CPU is capped at C_u^max = 1e9 Hz below its
    # free optimum (4.56e9 Hz), so T = 0.2 · 1e9 / 1e9 = 0.2 s; the UAV then needs only 0.2 · 1e9 / 0.2 = 1e9 Hz
    # (more would cost energy and save no delay)
    c_in, c_mec = solve_p11_parallel_exact([1e9], [1e9], [True], [0.0], SLACK, 0.05)
    np.testing.assert_allclose(c_in, [1e9], rtol=1e-14)
    np.testing.assert_allclose(c_mec, [1e9], rtol=1e-14)


def test_long_transfer_leaves_the_local_cpu_at_its_minimum():
    # t_comm = 10 s dwarfs any local delay: c_in = C_min, and the UAV runs at its free optimum
    # ((1 − η) / (2 η q_v))^(1/3) = (0.95 / 1e-29)^(1/3) = 4.5629e9 Hz
    c_in, c_mec = solve_p11_parallel_exact([1e9], [1e9], [True], [10.0], SLACK, 0.05)
    np.testing.assert_allclose(c_in, [1e8], rtol=1e-15)
    np.testing.assert_allclose(c_mec, [(0.95 / 1e-29) ** (1 / 3)], rtol=1e-12)


def test_nothing_offloaded_keeps_the_uav_at_minimum():
    # α = 0 with t_comm = 0: the sequential local optimum (clipped to 1e9 Hz); c_mec = C_min by convention
    c_in, c_mec = solve_p11_parallel_exact([2e9], [0.0], [True], [0.0], SLACK, 0.05)
    assert c_in[0] == 1e9 and c_mec[0] == 1e8
    # a remote branch of 0.5 s (a constant here) lets the local CPU slow to 0.2 · 2e9 / 0.5 = 8e8 Hz
    c_in, _ = solve_p11_parallel_exact([2e9], [0.0], [True], [0.5], SLACK, 0.05)
    np.testing.assert_allclose(c_in, [8e8], rtol=1e-14)


@pytest.mark.parametrize("d_in, d_mec, t, eta", [(1e8, 3e9, 0.0, 0.05), (5e8, 2e9, 0.05, 0.05), (2e9, 2e9, 0.02, 0.3),
                                                  (1e9, 1e9, 0.0, 0.001), (3e8, 1e9, 0.1, 0.6)])
def test_one_mu_equals_a_direct_minimisation_over_the_delay(d_in, d_mec, t, eta):
    """An independent route: minimise φ(T) over the epigraph delay T numerically (slack budget)."""
    c = SLACK
    w_in, w_m = c.cycles_per_bit_mu * d_in, c.cycles_per_bit_uav * d_mec

    def phi(T):
        ci = min(max(w_in / T, c.cpu_min_hz), c.cpu_mu_max_hz)
        cm = max(w_m / (T - t), c.cpu_min_hz)
        delay = max(w_in / ci, t + w_m / cm)
        return eta * (c.capacitance_mu * ci**2 * w_in + c.capacitance_uav * cm**2 * w_m) + (1 - eta) * delay

    lo = max(t, w_in / c.cpu_mu_max_hz) + 1e-12
    hi = max(w_in / c.cpu_min_hz, t + w_m / c.cpu_min_hz)
    grid = np.geomspace(lo, hi, 20001)  # a dense grid, then Brent between the best point's neighbours
    i = int(np.argmin([phi(T) for T in grid]))
    best = minimize_scalar(phi, bounds=(grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]), method="bounded",
                           options={"xatol": 1e-15, "maxiter": 5000})
    c_in, c_mec = solve_p11_parallel_exact([d_in], [d_mec], [True], [t], c, eta)
    f = objective(c_in, c_mec, [d_in], [d_mec], [True], c, eta, [t])
    assert f <= best.fun * (1 + 1e-12)  # never worse than the direct route
    assert f == pytest.approx(best.fun, rel=1e-7)  # Brent stalls near a corner optimum (T at a bound or kink)
    T = best.x
    np.testing.assert_allclose(c_mec, [max(w_m / (T - t), c.cpu_min_hz)], rtol=1e-4)


# ---------------------------------------------------------------------------------------------
# Against CVXPY
# ---------------------------------------------------------------------------------------------

parallel_instances = st.tuples(instances.filter(lambda i: i["log_bits"] >= 7.0),
                               st.sampled_from([0.0, 1e-3, 0.05, 0.5, 5.0]))


@HYP
@given(case=parallel_instances)
@example(case=({"seed": 0, "eta": 0.0, "M": 6, "active_frac": 1.0, "alpha": "random", "budget": "slack", "log_bits": 8.0},
               5.0))  # CVXPY stops 1.4e-6 above the optimum here (delay only, 5 s transfers)
def test_parallel_exact_matches_cvxpy(case):
    inst, t_max = case
    compute, d_in, d_mec, mask = build(inst)
    eta = inst["eta"]
    t = np.random.default_rng(inst["seed"] + 1).uniform(0.0, t_max, mask.shape) * (d_mec > 0)
    ex = solve_p11_parallel_exact(d_in, d_mec, mask, t, compute, eta)
    assert_feasible(*ex, mask, compute)
    solver = cvx_solver(inst["M"], compute, eta, "parallel")
    n_fb = solver.n_fallbacks
    ref = solver.solve(d_in, d_mec, mask, t)
    assert solver.n_fallbacks == n_fb
    # the exact solution is never worse; CVXPY's interior point may stop up to ~1e-6 above the optimum on
    # delay-dominated instances with long transfers, hence 1e-5 on that side
    assert_objective_close(objective(*ex, d_in, d_mec, mask, compute, eta, t),
                           objective(*ref, d_in, d_mec, mask, compute, eta, t), rtol=1e-5)


@pytest.mark.parametrize("case", ["exact_min", "slack", "alpha0", "alpha1", "no_transfer", "long_transfer"])
@pytest.mark.parametrize("eta", [0.0, 0.05, 0.5, 1.0])
def test_parallel_edges_against_cvxpy(case, eta):
    rng = np.random.default_rng(2)
    M, n = 12, 9
    alpha = {"alpha0": 0.0, "alpha1": 1.0}.get(case, "mixed")
    d_in, d_mec, mask = make_instance(rng, (3, M), n, alpha)
    compute = budget(COMPUTE, {"exact_min": "exact_min", "slack": "slack"}.get(case, "paper"), n)
    t_max = {"no_transfer": 0.0, "long_transfer": 30.0}.get(case, 0.3)
    t = rng.uniform(0.0, t_max, mask.shape) * (d_mec > 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ex = solve_p11_parallel_exact(d_in, d_mec, mask, t, compute, eta)
    assert_feasible(*ex, mask, compute)
    ref = CvxpyP11Solver(M, compute, eta, "parallel").solve(d_in, d_mec, mask, t)
    assert_objective_close(objective(*ex, d_in, d_mec, mask, compute, eta, t),
                           objective(*ref, d_in, d_mec, mask, compute, eta, t))


def test_parallel_never_worse_than_the_sequential_allocation():
    rng = np.random.default_rng(7)
    d_in, d_mec, mask = make_instance(rng, (20, 16), 11, "random")
    t = rng.uniform(0.0, 0.4, mask.shape) * (d_mec > 0)
    for eta in ETAS:
        par = solve_p11_parallel_exact(d_in, d_mec, mask, t, COMPUTE, eta)
        seq = solve_p11_exact(d_in, d_mec, mask, COMPUTE, eta)
        f_par = objective(*par, d_in, d_mec, mask, COMPUTE, eta, t)
        f_seq = objective(*seq, d_in, d_mec, mask, COMPUTE, eta, t)
        assert np.all(f_par <= f_seq * (1 + 1e-12)), eta


def test_parallel_budget_binds_when_delay_is_all_that_counts():
    rng = np.random.default_rng(8)
    d_in, d_mec, mask = make_instance(rng, (5, 12), 8, 1.0)  # everything offloaded, η = 0
    t = rng.uniform(0.0, 0.1, mask.shape) * mask
    _, c_mec = solve_p11_parallel_exact(d_in, d_mec, mask, t, COMPUTE, 0.0)
    np.testing.assert_allclose(c_mec.sum(axis=-1), COMPUTE.cpu_uav_max_hz, rtol=1e-9)


# ---------------------------------------------------------------------------------------------
# Robustness, vectorisation, wiring
# ---------------------------------------------------------------------------------------------

@settings(max_examples=150, deadline=None)
@given(mus=st.lists(st.tuples(st.one_of(st.just(0.0), st.floats(0.0, 1e15)),
                              st.one_of(st.just(0.0), st.floats(0.0, 1e15)),
                              st.one_of(st.just(0.0), st.floats(0.0, 1e6)), st.booleans()),
                    min_size=1, max_size=12),
       eta=st.one_of(st.sampled_from(ETAS), st.floats(0.0, 1.0)),
       cap=st.sampled_from(["paper", "exact_min", "slack"]))
def test_parallel_any_valid_input_is_finite_and_feasible(mus, eta, cap):
    d_in, d_mec, t, mask = (np.array(x) for x in zip(*mus))
    compute = budget(COMPUTE, cap, int(mask.sum()))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c_in, c_mec = solve_p11_parallel_exact(d_in, d_mec, mask, t, compute, eta)
    assert_feasible(c_in, c_mec, mask, compute)
    assert np.all(c_mec[mask & (d_mec == 0)] == compute.cpu_min_hz)


def test_parallel_vectorised_equals_per_uav_bit_for_bit():
    rng = np.random.default_rng(3)
    K, V, M = 4, 3, 16
    d_in, d_mec, mask = make_instance(rng, (K, V, M), 10, "mixed")
    mask[0, 1] = False
    t = rng.uniform(0.0, 0.5, mask.shape) * (d_mec > 0)
    c_in, c_mec = solve_p11_parallel_exact(d_in, d_mec, mask, t, COMPUTE, 0.05)
    for k in range(K):
        for v in range(V):
            ci, cm = solve_p11_parallel_exact(d_in[k, v], d_mec[k, v], mask[k, v], t[k, v], COMPUTE, 0.05)
            np.testing.assert_array_equal(c_in[k, v], ci)
            np.testing.assert_array_equal(c_mec[k, v], cm)


def test_configuration_selects_the_exact_parallel_solver_and_cvxpy_falls_back_to_it(monkeypatch):
    params = load_params("paper", ["compute.delay_model=parallel"])
    solver = make_p11_solver(params)
    assert solver.method == "exact" and solver.delay_model == "parallel"
    rng = np.random.default_rng(5)
    d_in, d_mec, mask = make_instance(rng, (2, 3, 20), 12)
    t = rng.uniform(0.0, 0.5, mask.shape) * (d_mec > 0)
    got = solver.solve(d_in, d_mec, mask, t)
    want = solve_p11_parallel_exact(d_in, d_mec, mask, t, params.compute, params.objective.eta)
    np.testing.assert_array_equal(got[1], want[1])
    assert not np.allclose(got[0], solve_p11_exact(d_in, d_mec, mask, params.compute, params.objective.eta)[0])

    ref = CvxpyP11Solver(20, params.compute, params.objective.eta, "parallel")

    def broken(*args, **kwargs):
        raise cp.error.SolverError("forced failure")

    monkeypatch.setattr(ref.problem, "solve", broken)
    fb = ref.solve(d_in, d_mec, mask, t)
    assert ref.n_fallbacks == 6
    np.testing.assert_array_equal(fb[0], want[0])
    np.testing.assert_array_equal(fb[1], want[1])


def test_simulator_runs_the_parallel_model_with_the_exact_solver():
    base = ["scenario.num_slots=6", "compute.delay_model=parallel"]
    cores = {s: SimCore(load_params("paper", base + [f"compute.p11_solver={s}"]), 2) for s in ("exact", "cvxpy")}
    for core in cores.values():
        core.reset(seed=4)
    rng = np.random.default_rng(4)
    K, V, M = cores["exact"].shape
    from thz_uav.core import PhysicalActions
    for _ in range(6):
        acts = PhysicalActions(w_ul=rng.uniform(0, 0.2, (K, V, M)), w_dl=rng.uniform(0, 0.2, (K, V, M)),
                               p_dl_w=rng.uniform(0, 0.5, (K, V, M)), alpha=rng.uniform(0, 1, (K, V, M)),
                               move_m=rng.normal(0, 10, (K, V, 2)))
        ex, ref = cores["exact"].step(acts), cores["cvxpy"].step(acts)
        assert np.all(np.isfinite(ex.cost))
        # delays are the parallel model's, and the exact solver's cost is never above the reference's
        remote = ex.t_ul_s + ex.t_mec_s + ex.t_dl_s
        np.testing.assert_allclose(ex.delay_s[ex.mu_mask], np.maximum(ex.t_local_s, remote)[ex.mu_mask], rtol=1e-15)
        assert np.all(ex.cost <= ref.cost * (1 + 1e-7))
        np.testing.assert_allclose(ex.cost, ref.cost, rtol=1e-5)
