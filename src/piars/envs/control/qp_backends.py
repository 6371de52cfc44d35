"""The stance-force QP's two solvers behind one interface.

Both solve  min 1/2 z'Pz + q'z  s.t.  fz_min <= fz <= fz_max  and the friction pyramid
|fx|, |fy| <= mu fz, for `num_forces` stance forces z (units of m*g). P arrives as the values of
its upper triangle in OSQP's CSC order (the row-major lower triangle, P being symmetric).

- `OsqpStanceQP`: OSQP, a sparse ADMM solver, warm-started with the previous primal and dual
  iterates and accurate to its tolerances (eps_abs, eps_rel).
- `DaqpStanceQP`: DAQP (Arnstrom, Bemporad and Axehill 2022), a dense dual active-set solver,
  exact up to round-off and warm-started with the previous active set, read from the signs of
  the previous duals. On these problems (up to 120 variables) it is several times faster than
  OSQP: `benchmarks/mpc_speed.py --variants default,osqp`, figures in docs/BENCHMARKS.md.

Duals follow OSQP's sign convention in both: negative where a lower bound is active, positive
where an upper one is.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Protocol

import daqp
import numba
import numpy as np
import osqp
import scipy.sparse as sp

ROWS_PER_FORCE = 5  # fz bounds, then the four faces of the friction pyramid
QP_SOLVERS = ("daqp", "osqp")
_INF = 1e30
# DAQP's constraint flags (daqp's types.h): ACTIVE, and LOWER for "the lower bound is active".
_DAQP_ACTIVE = 1
_DAQP_LOWER = 2
_DAQP_DUAL_ACTIVE = 1e-9  # |dual| above which a constraint counts as active (units of m*g)


class QPParams(Protocol):
    """What the solvers read from `piars.envs.control.mpc.MPCParams` (which has these fields;
    a protocol, so that this module does not import the MPC's)."""

    qp_solver: str
    friction_coeff: float
    fz_min_factor: float  # times m*g, per stance force
    fz_max_factor: float
    eps_abs: float
    eps_rel: float
    max_iter: int
    polishing: bool
    osqp_scaling: int


@dataclass
class QPResult:
    x: np.ndarray  # (3 num_forces,) forces in units of m*g
    y: np.ndarray  # (5 num_forces,) duals, OSQP's sign convention
    ok: bool
    status: str
    iterations: int


class StanceQP(Protocol):
    """One problem size (number of stance forces); keeps its solver workspace between calls."""

    num_forces: int

    def solve(self, px: np.ndarray, q: np.ndarray, z_ws: np.ndarray, y_ws: np.ndarray) -> QPResult:
        """Solve for new P (upper-triangle values) and q, warm-started from z_ws and y_ws."""
        ...


def stance_constraints(
    num_forces: int, params: QPParams
) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
    """A (CSC, 5 rows per force), l and u of the force bounds and friction pyramids (the
    caller's own copies)."""
    a_mat, lower, upper = _stance_constraints(num_forces, *_bounds_key(params))
    return a_mat.copy(), lower.copy(), upper.copy()


def _bounds_key(params: QPParams) -> tuple[float, float, float]:
    return (float(params.friction_coeff), float(params.fz_min_factor),
            float(params.fz_max_factor))


# The constant data of the QPs are cached for the whole process: a new controller per episode
# builds new solvers, and scipy's kron and the dense copies cost ~0.1 ms per problem size.
@functools.lru_cache(maxsize=256)
def _stance_constraints(num_forces: int, mu: float, fz_min_factor: float, fz_max_factor: float
                        ) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
    block = np.array(
        [
            [0.0, 0.0, 1.0],
            [-1.0, 0.0, mu],
            [1.0, 0.0, mu],
            [0.0, -1.0, mu],
            [0.0, 1.0, mu],
        ]
    )
    a_mat = sp.kron(sp.identity(num_forces, format="csc"), sp.csc_matrix(block), format="csc")
    a_mat.sort_indices()
    block_l = np.array([fz_min_factor, 0.0, 0.0, 0.0, 0.0])
    block_u = np.array([fz_max_factor, _INF, _INF, _INF, _INF])
    arrays = (a_mat, np.tile(block_l, num_forces), np.tile(block_u, num_forces))
    for array in (a_mat.data, a_mat.indices, a_mat.indptr, *arrays[1:]):
        array.setflags(write=False)  # shared by every solver: they take copies
    return arrays


@functools.lru_cache(maxsize=256)
def _dense_layout(num_forces: int, mu: float, fz_min_factor: float, fz_max_factor: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DAQP's dense A, and the flat positions in the dense H of P's upper-triangle values and
    of their mirror (read-only: shared by all the solvers of one size)."""
    a_mat, _, _ = _stance_constraints(num_forces, mu, fz_min_factor, fz_max_factor)
    n = 3 * num_forces
    rows, cols = np.tril_indices(n)
    layout = (np.ascontiguousarray(a_mat.toarray()), rows * n + cols, cols * n + rows)
    for array in layout:
        array.setflags(write=False)
    return layout


def make_stance_qp(num_forces: int, params: QPParams) -> StanceQP:
    """The solver that `params.qp_solver` names, for `num_forces` stance forces."""
    if params.qp_solver == "daqp":
        return DaqpStanceQP(num_forces, params)
    return OsqpStanceQP(num_forces, params)


class OsqpStanceQP:
    def __init__(self, num_forces: int, params: QPParams) -> None:
        n = 3 * num_forces
        self.num_forces = num_forces
        self._n = n
        _, tril_j = np.tril_indices(n)
        self._p_indices = tril_j.astype(np.int64)
        self._p_indptr = np.concatenate(([0], np.cumsum(np.arange(1, n + 1)))).astype(np.int64)
        self._a_mat, self._l, self._u = stance_constraints(num_forces, params)
        self._eps_abs = params.eps_abs
        self._settings = {
            "verbose": False,
            "warm_starting": True,
            "polishing": params.polishing,
            "eps_abs": params.eps_abs,
            "eps_rel": params.eps_rel,
            "max_iter": params.max_iter,
            "adaptive_rho_interval": 25,
            "check_termination": 5,
            "scaling": params.osqp_scaling,
        }
        self._solver: osqp.OSQP | None = None

    def solve(self, px: np.ndarray, q: np.ndarray, z_ws: np.ndarray, y_ws: np.ndarray) -> QPResult:
        if self._solver is None:
            # First problem of this size: OSQP's scaling is computed from real data.
            p_mat = sp.csc_matrix((px, self._p_indices, self._p_indptr), shape=(self._n, self._n))
            solver = osqp.OSQP()
            solver.setup(p_mat, q, self._a_mat, self._l, self._u, **self._settings)
            self._solver = solver
        else:
            self._solver.update(Px=px, q=q)
        self._solver.warm_start(x=z_ws, y=y_ws)
        result = self._solver.solve(raise_error=False)
        info = result.info
        ok = info.status_val == osqp.SolverStatus.OSQP_SOLVED or (
            info.status_val == osqp.SolverStatus.OSQP_SOLVED_INACCURATE
            and np.isfinite(info.prim_res)
            and info.prim_res < 100.0 * self._eps_abs
        )
        return QPResult(result.x, result.y, ok, str(info.status), int(info.iter))


class DaqpStanceQP:
    def __init__(self, num_forces: int, params: QPParams) -> None:
        n = 3 * num_forces
        self.num_forces = num_forces
        key = _bounds_key(params)
        _, lower, upper = _stance_constraints(num_forces, *key)
        a_dense, self._tril_flat, self._triu_flat = _dense_layout(num_forces, *key)
        # DAQP takes writable buffers only: this solver's own copies.
        self._a_dense = a_dense.copy()
        self._lower = lower.copy()
        self._upper = upper.copy()
        self._h = np.zeros((n, n))
        self._h_flat = self._h.reshape(-1)  # a view: writing it fills H
        self._sense = np.zeros(ROWS_PER_FORCE * num_forces, dtype=np.intc)
        self._iter_limit = params.max_iter

    def _daqp(self, q: np.ndarray) -> tuple:
        # The functional call: a fresh factorisation of H costs less than daqp.Model.update(H=...),
        # which took several times longer in daqp 0.11.
        return daqp.solve(self._h, q, self._a_dense, self._upper, self._lower, self._sense,
                          iter_limit=self._iter_limit)

    def solve(self, px: np.ndarray, q: np.ndarray, z_ws: np.ndarray, y_ws: np.ndarray) -> QPResult:
        sense = self._sense
        _fill_h_and_sense(np.ascontiguousarray(px, dtype=np.float64), self._tril_flat,
                          self._triu_flat, self._h_flat,
                          np.ascontiguousarray(y_ws, dtype=np.float64), sense)
        q = np.ascontiguousarray(q)
        x, _, flag, info = self._daqp(q)
        if flag < 0 and sense.any():
            # A stale warm start can be infeasible or cycle; the cold start is the fallback.
            sense[:] = 0
            x, _, flag, info = self._daqp(q)
        ok = flag == 1
        status = "solved" if ok else f"daqp exit flag {flag}"
        return QPResult(np.array(x), np.array(info["lam"]), ok, status, int(info["iterations"]))


@numba.njit(cache=True, nogil=True)
def _fill_h_and_sense(px: np.ndarray, tril_flat: np.ndarray, triu_flat: np.ndarray,
                      h_flat: np.ndarray, y_ws: np.ndarray, sense: np.ndarray) -> None:
    """The dense H from P's upper-triangle values (both triangles), and DAQP's warm-start
    active set from the signs of the previous duals (one compiled pass for two fancy-index
    writes and three masked ones)."""
    for k in range(px.shape[0]):
        h_flat[triu_flat[k]] = px[k]
        h_flat[tril_flat[k]] = px[k]
    for k in range(sense.shape[0]):
        y = y_ws[k]
        if y > _DAQP_DUAL_ACTIVE:
            sense[k] = _DAQP_ACTIVE
        elif y < -_DAQP_DUAL_ACTIVE:
            sense[k] = _DAQP_ACTIVE | _DAQP_LOWER
        else:
            sense[k] = 0
