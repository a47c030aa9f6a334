"""The CVXPY/CLARABEL reference of P1.1 (slow; for tests, benchmarks and checks)."""
from __future__ import annotations

import warnings
from typing import Optional

import numpy as np

from thz_uav.params import ComputeParams
from thz_uav.p11.common import DELAY_MODELS, _BUDGET_RTOL, _as_inputs, _free_cpu_hz, _project_budget, local_cpu_hz, p11_objective
from thz_uav.p11.parallel import solve_p11_parallel_exact
from thz_uav.p11.sequential import solve_p11_exact


_GHZ = 1e9

CLARABEL_OPTIONS = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9}
"""CLARABEL settings of the reference (defaults 1e-8): the objective is normalised to O(1), so these are
relative accuracies; a stricter gap keeps the reference well inside the 1e-6 agreement the tests ask."""


class CvxpyP11Solver:
    r"""CVXPY reference of P1.1: one parametrised (DPP) problem for M slots, solved per UAV with CLARABEL.

    Variables are in GHz (x = c / 1e9) and the weights are divided by the objective at the exact
    sequential solution (a per-UAV scale, which leaves the minimiser unchanged) so that the objective is
    O(1) whatever the task sizes, η and budget:
    :math:`\sum_u e_{in} x_{in}^2 + e_{mec} x_{mec}^2 + \text{delay}`, with e = η q β D 1e18 and
    d = (1 − η) β D 1e-9; delay = d_in / x_in + d_mec / x_mec (``sequential``) or
    max(d_in / x_in, (1 − η) t_comm + d_mec / x_mec) (``parallel``). Constraints: C_min ≤ x_in ≤ C_u^max,
    C_min ≤ x_mec ≤ min(C_v^max, max(C_min, c_free)) (the upper bound is implied at the optimum),
    Σ mask·x_mec ≤ C_v^max (all in GHz); padded slots have zero weights.

    Status ``optimal`` is accepted; ``optimal_inaccurate`` only if feasible within 1e-6 relative
    (counted in ``n_inaccurate_accepted``); anything else, or a solver exception, falls back to the
    exact solver of the delay model (:func:`solve_p11_exact` or :func:`solve_p11_parallel_exact`) for
    that UAV and is counted in ``n_fallbacks``. ``n_solves`` counts CVXPY solve attempts (UAVs with no active MU are
    not solved). The accepted solution is projected onto the exact bounds and budget.
    """

    def __init__(self, max_mus: int, compute: ComputeParams, eta: float, delay_model: str = "sequential"):
        if delay_model not in DELAY_MODELS:
            raise ValueError(f"delay model '{delay_model}' is not one of {', '.join(DELAY_MODELS)}")
        if not (0.0 <= float(eta) <= 1.0):
            raise ValueError(f"eta = {eta} must lie in [0, 1]")
        self.max_mus = int(max_mus)
        self.compute = compute
        self.eta = float(eta)
        self.delay_model = delay_model
        self.n_solves = 0
        self.n_fallbacks = 0
        self.n_inaccurate_accepted = 0
        self.last_fallback_reason: Optional[str] = None
        self.solver_options = dict(CLARABEL_OPTIONS)
        self._build()

    def _build(self) -> None:
        import cvxpy as cp

        M, c = self.max_mus, self.compute
        self._x_in = cp.Variable(M, name="c_in_ghz")
        self._x_mec = cp.Variable(M, name="c_mec_ghz")
        self._e_in = cp.Parameter(M, nonneg=True, name="energy_in")
        self._e_mec = cp.Parameter(M, nonneg=True, name="energy_mec")
        self._d_in = cp.Parameter(M, nonneg=True, name="delay_in")
        self._d_mec = cp.Parameter(M, nonneg=True, name="delay_mec")
        self._mask = cp.Parameter(M, nonneg=True, name="mask")
        energy = cp.sum(cp.multiply(self._e_in, cp.square(self._x_in))
                        + cp.multiply(self._e_mec, cp.square(self._x_mec)))
        t_in = cp.multiply(self._d_in, cp.inv_pos(self._x_in))
        t_mec = cp.multiply(self._d_mec, cp.inv_pos(self._x_mec))
        if self.delay_model == "sequential":
            self._t_comm = None
            delay = cp.sum(t_in + t_mec)
        else:
            self._t_comm = cp.Parameter(M, nonneg=True, name="delay_comm")
            delay = cp.sum(cp.maximum(t_in, self._t_comm + t_mec))
        cmin, cmu, cuav = c.cpu_min_hz / _GHZ, c.cpu_mu_max_hz / _GHZ, c.cpu_uav_max_hz / _GHZ
        # Valid upper bound of an optimal c_mec: lowering a c_mec above max(C_min, c_free) to it lowers the
        # MU's own term and frees budget. It keeps the box small (CLARABEL struggles at η → 1 with a
        # large budget otherwise) and fixes c_mec = C_min at η = 1.
        ub_mec = min(cuav, max(cmin, _free_cpu_hz(self.eta, c.capacitance_uav) / _GHZ))
        box_mec = [self._x_mec == cmin] if ub_mec <= cmin else [self._x_mec >= cmin, self._x_mec <= ub_mec]
        constraints = [self._x_in >= cmin, self._x_in <= cmu, *box_mec,
                       cp.sum(cp.multiply(self._mask, self._x_mec)) <= cuav]
        self.problem = cp.Problem(cp.Minimize(energy + delay), constraints)
        assert self.problem.is_dcp(dpp=True)

    def __getstate__(self):
        state = {k: v for k, v in self.__dict__.items()
                 if k not in ("problem", "_x_in", "_x_mec", "_e_in", "_e_mec", "_d_in", "_d_mec", "_mask", "_t_comm")}
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._build()

    def _exact(self, d_in, d_mec, m, t_comm):
        """The exact solver of this delay model (the fallback)."""
        if self.delay_model == "parallel":
            return solve_p11_parallel_exact(d_in, d_mec, m, t_comm, self.compute, self.eta)
        return solve_p11_exact(d_in, d_mec, m, self.compute, self.eta)

    def _feasible(self, x_in, x_mec, mask, rtol: float) -> bool:
        c = self.compute
        if x_in is None or x_mec is None or not (np.all(np.isfinite(x_in)) and np.all(np.isfinite(x_mec))):
            return False
        cmin, cmu, cuav = c.cpu_min_hz / _GHZ, c.cpu_mu_max_hz / _GHZ, c.cpu_uav_max_hz / _GHZ
        x_in, x_mec = x_in[mask], x_mec[mask]
        return bool(np.all(x_in >= cmin * (1 - rtol)) and np.all(x_in <= cmu * (1 + rtol))
                    and np.all(x_mec >= cmin * (1 - rtol)) and x_mec.sum() <= cuav * (1 + rtol))

    def _solve_one(self, d_in, d_mec, m, t_comm):
        """One UAV: [M] inputs -> (c_in, c_mec) [M] in Hz, or None if it must fall back."""
        import cvxpy as cp

        c, eta = self.compute, self.eta
        w_in = np.where(m, c.cycles_per_bit_mu * d_in, 0.0)
        w_mec = np.where(m, c.cycles_per_bit_uav * d_mec, 0.0)
        e_in = eta * c.capacitance_mu * w_in * _GHZ**2
        e_mec = eta * c.capacitance_uav * w_mec * _GHZ**2
        d_in_w = (1.0 - eta) * w_in / _GHZ
        d_mec_w = (1.0 - eta) * w_mec / _GHZ
        t_w = np.where(m, (1.0 - eta) * t_comm, 0.0)
        # Normalise the objective (the minimiser is unchanged) by its value at a feasible point near the
        # optimum, the exact sequential-model solution (independent of the parallel solver this checks), so that it is O(1) whatever the task sizes, η and
        # budget: CLARABEL's absolute gap tolerance then acts as a relative one. (Equal-split or all-C_min
        # points are off by orders of magnitude at η → 0 or 1 with a large budget.)
        c_ref_in, c_ref_mec = solve_p11_exact(d_in, d_mec, m, c, eta)  # feasible for both models, and cheap
        scale = float(p11_objective(c_ref_in, c_ref_mec, d_in, d_mec, m, c, eta, t_comm, self.delay_model))
        scale = scale if np.isfinite(scale) and scale > 0 else 1.0
        self._e_in.value = e_in / scale
        self._e_mec.value = e_mec / scale
        self._d_in.value = d_in_w / scale
        self._d_mec.value = d_mec_w / scale
        self._mask.value = m.astype(np.float64)
        if self._t_comm is not None:
            self._t_comm.value = t_w / scale
        self.n_solves += 1
        try:
            with warnings.catch_warnings():  # "Solution may be inaccurate": checked and counted below
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                self.problem.solve(solver=cp.CLARABEL, warm_start=False, **self.solver_options)
        except Exception as exc:  # cp.error.SolverError and anything else the solver raises
            self.last_fallback_reason = f"{type(exc).__name__}: {exc}"
            return None
        status = self.problem.status
        x_in, x_mec = self._x_in.value, self._x_mec.value
        if status == cp.OPTIMAL and self._feasible(x_in, x_mec, m, 1e-6):
            pass
        elif status == cp.OPTIMAL_INACCURATE and self._feasible(x_in, x_mec, m, 1e-6):
            self.n_inaccurate_accepted += 1
        else:
            self.last_fallback_reason = f"status {status}"
            return None
        c_in = np.clip(x_in * _GHZ, c.cpu_min_hz, c.cpu_mu_max_hz)
        c_mec = np.maximum(x_mec * _GHZ, c.cpu_min_hz)
        c_in = np.where(d_in > 0, c_in, local_cpu_hz(eta, c))
        c_mec = np.where(d_mec > 0, c_mec, c.cpu_min_hz)
        c_in, c_mec = np.where(m, c_in, 0.0), np.where(m, c_mec, 0.0)
        _project_budget(c_mec[None], m[None], c.cpu_min_hz, c.cpu_uav_max_hz)
        return c_in, c_mec

    def solve(self, bits_local, bits_offload, mask, t_comm_s=None):
        """Solve every UAV of [..., M] inputs (a Python loop over the leading dims; see the class doc).

        t_comm_s: [..., M] t_ul + t_dl in s, used by the ``parallel`` model only (0 if None).
        Returns (c_in_hz, c_mec_hz), [..., M] float64 in Hz, conventions of :func:`solve_p11_exact`.
        """
        d_in, d_mec, m, t_comm = _as_inputs(bits_local, bits_offload, mask,
                                            0.0 if t_comm_s is None else t_comm_s)
        shape = m.shape
        M = shape[-1]
        if M != self.max_mus:
            raise ValueError(f"inputs have {M} MU slots but this solver was built for max_mus = {self.max_mus}")
        c = self.compute
        if np.any(m.sum(axis=-1) * c.cpu_min_hz > c.cpu_uav_max_hz * (1.0 + _BUDGET_RTOL)):
            raise ValueError("infeasible P1.1: a UAV has more active MUs than compute.cpu_uav_max_hz / cpu_min_hz")
        d_in, d_mec, m, t_comm = (a.reshape(-1, M) for a in (d_in, d_mec, m, t_comm))
        c_in = np.zeros(d_in.shape)
        c_mec = np.zeros(d_in.shape)
        for b in range(d_in.shape[0]):
            if not m[b].any():
                continue
            out = self._solve_one(d_in[b], d_mec[b], m[b], t_comm[b])
            if out is None:
                self.n_fallbacks += 1
                out = self._exact(d_in[b], d_mec[b], m[b], t_comm[b])
            c_in[b], c_mec[b] = out
        return c_in.reshape(shape), c_mec.reshape(shape)
