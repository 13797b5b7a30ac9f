"""The Theorem 2 design at many reference positions, at the solver's own speed.

The DPP problem of :func:`vfcert.certify.design.theorem2.compiled_theorem2_problem` has conic
data (what Clarabel receives) that is affine in its parameters, and the only
parameters are ``B(p_d) = I + [[0, 0], [hat(p_d), 0]]`` (linear in p_d) and, for
the effort objective, ``s_target``.  So the data at any pose is
``A(theta) = A_0 + sum_k theta_k A_k`` with ``theta = (p_x, p_y, p_z, s_target)``,
sampled once from cvxpy at the basis points and checked at a random point.
Each solve then only fills the nonzeros of a fixed sparsity pattern, hands the
data straight to Clarabel and reads the gains off ``x`` through a linear map
obtained once from cvxpy's own solution inversion: what remains per pose is
Clarabel's setup and solve.  Statuses follow :mod:`vfcert.certify.solver`.
"""

from types import SimpleNamespace
import time

import numpy as np

from vfcert.errors import SolverError
from vfcert.certify.model import B
from vfcert.certify.solver import SOLVER_TOLERANCES, is_solver_panic, status_error

__all__ = ["PoseSolver"]

_AFFINE_CHECK = 1e-10


class PoseSolver:
    """One (structure, limits, objective) Theorem 2 design, solved at any pose.

    Parameters
    ----------
    problem, B_param, s_target, variables
        As returned by :func:`vfcert.certify.design.theorem2.compiled_theorem2_problem`.
    """

    def __init__(self, problem, B_param, s_target, variables):
        from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import dims_to_solver_cones
        self._outputs = [variables["K_c"], variables["K_e"], variables["s"]]
        thetas = [np.zeros(4)] + [np.eye(4)[k] for k in range(4)]
        data = [self._data(problem, B_param, s_target, th) for th in thetas]
        d0, chain, inverse = data[0]
        dense = [d[0]["A"].toarray() for d in data]
        self._A_basis = [dense[0]] + [D - dense[0] for D in dense[1:]]
        self._b_basis = [data[0][0]["b"]] + [d[0]["b"] - data[0][0]["b"] for d in data[1:]]
        self._c = d0["c"]
        if any(np.abs(d[0]["c"] - self._c).max() > 0 for d in data):
            raise SolverError("pose solver: the objective depends on the pose, not supported")
        # one sparsity pattern for every pose: the union of the basis patterns
        mask = np.any([np.abs(A) > 0 for A in self._A_basis], axis=0)
        cols_, rows_ = np.nonzero(mask.T)  # entries in column-major (CSC) order
        self._rows, self._cols = rows_, cols_
        self._shape = dense[0].shape
        self._cones = dims_to_solver_cones(d0["dims"])
        # check the affine model against cvxpy at a random point
        rng = np.random.default_rng(7)
        th = np.r_[rng.uniform(-0.5, 0.5, 2), rng.uniform(0.5, 2.0), rng.uniform(1.5, 5.0)]
        dr = self._data(problem, B_param, s_target, th)[0]
        if (np.abs(self._A_dense(th) - dr["A"].toarray()).max() > _AFFINE_CHECK
                or np.abs(self._b(th) - dr["b"]).max() > _AFFINE_CHECK):
            raise SolverError("pose solver: the problem data is not affine in the pose")
        self._map = self._output_map(problem, chain, inverse, d0["c"].size)
        import scipy.sparse as sp
        self._P = sp.csc_matrix((self._shape[1], self._shape[1]))

    @staticmethod
    def _data(problem, B_param, s_target, theta):
        import cvxpy as cp
        B_param.value = B(theta[:3])  # any vector: the basis points include z = 0
        s_target.value = float(theta[3])
        return problem.get_problem_data(cp.CLARABEL)

    def _A_dense(self, th):
        A = self._A_basis[0].copy()
        for k in range(4):
            A += th[k] * self._A_basis[k + 1]
        return A

    def _b(self, th):
        return self._b_basis[0] + sum(th[k] * self._b_basis[k + 1] for k in range(4))

    def _A_csc(self, th):
        import scipy.sparse as sp
        vals = self._A_dense(th)[self._rows, self._cols]
        return sp.csc_matrix((vals, (self._rows, self._cols)), shape=self._shape)

    def _output_map(self, problem, chain, inverse, n):
        """Linear map from Clarabel's x to (vec K_c, vec K_e, s), via cvxpy's own inversion."""
        inverse[-1].solver_options = {}
        cols = []
        for j in range(n + 1):
            x = np.zeros(n)
            if j < n:
                x[j] = 1.0
            fake = SimpleNamespace(status="Solved", x=x, z=None, s=None, obj_val=0.0,
                                   solve_time=0.0, iterations=0)
            problem.unpack_results(fake, chain, inverse)
            cols.append(np.concatenate([np.ravel(np.asarray(o.value, dtype=float)) for o in self._outputs]))
        offset = cols[-1]
        return np.stack(cols[:-1], axis=1) - offset[:, None], offset

    def _settings(self, tol):
        import clarabel
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = tol
        from vfcert.certify.solver import CLARABEL_SETTINGS
        for name, value in CLARABEL_SETTINGS.items():  # the same factorisation as every other solve
            setattr(st, name, value)
        return st

    def solve(self, p_d, s_target=2.0):
        """Solve at one pose; returns ``(K_c, K_e, s, info)`` straight from the solver.

        A new Clarabel solver per pose: in-place data updates would need
        chordal decomposition off, which makes these LMIs both slower (about 3x)
        and less robust (the rate-limited problems stall), so only cvxpy's work
        is skipped, not Clarabel's setup.
        """
        import clarabel
        t0 = time.perf_counter()
        th = np.r_[np.asarray(p_d, dtype=float), s_target]
        A = self._A_csc(th)
        b = self._b(th)
        solve_time = 0.0
        for tol in SOLVER_TOLERANCES:
            try:
                solver = clarabel.DefaultSolver(self._P, self._c, A, b, self._cones, self._settings(tol))
                sol = solver.solve()
            except BaseException as exc:  # noqa: B036 - a Rust panic is a BaseException
                if not is_solver_panic(exc):
                    raise
                raise SolverError(f"theorem2 design: Clarabel stopped with an internal error ({exc}); "
                                  "the problem data are probably outside its numerical range") from None
            solve_time += sol.solve_time
            status = str(sol.status)
            # as in certify.solver: a stall or numerical trouble earns a looser try;
            # a proof of infeasibility does not
            if status in ("Solved", "PrimalInfeasible", "DualInfeasible"):
                break
        from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL
        cvx_status = CLARABEL.STATUS_MAP.get(status, "solver_error")
        info = {"name": "CLARABEL", "status": cvx_status, "tolerance": tol, "solve_time": solve_time,
                "wall_time": time.perf_counter() - t0, "iterations": sol.iterations}
        if status != "Solved":
            raise status_error(cvx_status, "theorem2 design")
        M, off = self._map
        out = M @ np.asarray(sol.x) + off
        return out[:36].reshape(6, 6, order="F"), out[36:72].reshape(6, 6, order="F"), float(out[72]), info
