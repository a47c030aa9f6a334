r"""P1.1, the computation allocation of one UAV for fixed offloading and association (SPEC "P1.1").

For each UAV v with its active MUs u ∈ U_v, minimise over the local frequencies c_in and the MEC
frequencies c_mec (Hz)

.. math::
    \sum_u \eta\,(q_u c_{in,u}^2 \beta_u D_{in,u} + q_v c_{mec,u}^2 \beta_v D_{mec,u})
         + (1-\eta)\,(\beta_u D_{in,u} / c_{in,u} + \beta_v D_{mec,u} / c_{mec,u})

    \text{s.t.}\quad C^{min} \le c_{in,u} \le C_u^{max},\quad C^{min} \le c_{mec,u},
    \quad \sum_u c_{mec,u} \le C_v^{max}\quad (C11\text{–}C13).

(``sequential`` delay model; the transmission delays are constants here and are left out.) The
``parallel`` delay model replaces the delay term by (1 − η) max(β_u D_in / c_in, t_comm + β_v D_mec / c_mec)
with t_comm = t_ul + t_dl: local computing overlaps the transfer and the remote computation.

Conventions of every solver here: inputs are arrays shaped [..., M] (typically [K, V, M]: scenarios,
UAVs, padded MU slots) with ``bits_local`` = D_in ≥ 0 and ``bits_offload`` = D_mec ≥ 0 in bits, and
``mask`` (bool, True = an MU is present). Outputs ``c_in_hz``, ``c_mec_hz`` are [..., M] float64 in Hz;
padded slots get 0 and do not count in the budget; an active MU with D_mec = 0 gets c_mec = C_min; an
active MU with D_in = 0 gets the closed-form c_in (every value is optimal for it).

* :func:`solve_p11_exact`: the local part in closed form, the UAV part by its one-multiplier KKT
  system, vectorised over all leading dimensions (the simulator's hot path; ``sequential``).
* :func:`solve_p11_parallel_exact`: the ``parallel`` model, per MU exact in the epigraph delay for a
  given multiplier, the multiplier by safeguarded Newton; also vectorised.
* :class:`CvxpyP11Solver`: the CVXPY/CLARABEL reference (one DPP problem, solved per UAV).
* :func:`make_p11_solver`: the one the configuration selects (``compute.p11_solver``).
"""
from thz_uav.p11.common import DELAY_MODELS, local_cpu_hz, p11_objective
from thz_uav.p11.cubic import _cubic_root  # noqa: F401 - tested directly
from thz_uav.p11.cvxpy_reference import CLARABEL_OPTIONS, CvxpyP11Solver
from thz_uav.p11.parallel import solve_p11_parallel_exact
from thz_uav.p11.sequential import solve_p11_exact
from thz_uav.p11.solver import P11Solver, make_p11_solver


__all__ = ["CLARABEL_OPTIONS", "CvxpyP11Solver", "DELAY_MODELS", "P11Solver", "local_cpu_hz", "make_p11_solver",
           "p11_objective", "solve_p11_exact", "solve_p11_parallel_exact"]
