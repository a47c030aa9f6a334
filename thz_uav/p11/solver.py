"""The P1.1 solver a configuration selects: the front door, :func:`make_p11_solver`."""
from __future__ import annotations

from typing import Optional

import numpy as np

from thz_uav.params import Params
from thz_uav.p11.common import DELAY_MODELS
from thz_uav.p11.cvxpy_reference import CvxpyP11Solver
from thz_uav.p11.parallel import solve_p11_parallel_exact
from thz_uav.p11.sequential import solve_p11_exact


class P11Solver:
    """The P1.1 solver that ``params.compute.p11_solver`` selects (``exact`` or ``cvxpy``).

    ``exact`` is :func:`solve_p11_exact` for the ``sequential`` delay model (which ignores t_comm_s) and
    :func:`solve_p11_parallel_exact` for ``parallel``; ``cvxpy`` builds one :class:`CvxpyP11Solver` per
    number of MU slots M, on first use, for ``params.compute.delay_model``.
    """

    def __init__(self, params: Params):
        c = params.compute
        if c.p11_solver not in ("exact", "cvxpy"):
            raise ValueError(f"compute.p11_solver '{c.p11_solver}' is not 'exact' or 'cvxpy'")
        if c.delay_model not in DELAY_MODELS:
            raise ValueError(f"compute.delay_model '{c.delay_model}' is not one of {', '.join(DELAY_MODELS)}")
        self.compute = c
        self.eta = float(params.objective.eta)
        self.method = c.p11_solver
        self.delay_model = c.delay_model
        self.max_mus = params.scenario.max_mus_per_uav
        self._cvxpy: dict[int, CvxpyP11Solver] = {}

    def cvxpy_solver(self, max_mus: Optional[int] = None) -> CvxpyP11Solver:
        """The CVXPY solver for M = max_mus slots (built once, then cached)."""
        M = self.max_mus if max_mus is None else int(max_mus)
        if M not in self._cvxpy:
            self._cvxpy[M] = CvxpyP11Solver(M, self.compute, self.eta, self.delay_model)
        return self._cvxpy[M]

    def solve(self, bits_local, bits_offload, mask, t_comm_s=None, check_inputs: bool = True):
        """(c_in_hz, c_mec_hz) [..., M] in Hz for [..., M] inputs; see :func:`solve_p11_exact`
        (``check_inputs=False``: the caller guarantees float64 bits ≥ 0 and a bool mask of one shape)."""
        if self.method == "exact" and self.delay_model == "parallel":
            return solve_p11_parallel_exact(bits_local, bits_offload, mask, t_comm_s, self.compute, self.eta,
                                            check_inputs=check_inputs)
        if self.method == "exact":
            return solve_p11_exact(bits_local, bits_offload, mask, self.compute, self.eta, check_inputs=check_inputs)
        M = np.shape(mask)[-1]
        return self.cvxpy_solver(M).solve(bits_local, bits_offload, mask, t_comm_s)

    @property
    def n_solves(self) -> int:
        return sum(s.n_solves for s in self._cvxpy.values())

    @property
    def n_fallbacks(self) -> int:
        return sum(s.n_fallbacks for s in self._cvxpy.values())

    @property
    def n_inaccurate_accepted(self) -> int:
        return sum(s.n_inaccurate_accepted for s in self._cvxpy.values())


def make_p11_solver(params: Params) -> P11Solver:
    """The P1.1 solver of a configuration: ``P11Solver(params)``."""
    return P11Solver(params)
