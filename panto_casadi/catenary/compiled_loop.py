"""The interaction time loop in C: the catenary's Newmark step with its banded factorization,
the slack-dropper active set and the penalty contact, with each pantograph's step compiled
alongside.

The catenary part is ``interaction_loop.c`` next to this module, written by hand (its header
says what a step does; it is :meth:`CatenaryStepper.step <.solver.CatenaryStepper.step>` and
:func:`~.coupling.solve_contact` line for line, the same sequence of trials, for any number of
contact points). Each pantograph brings its step as a CasADi Function
(:class:`~.coupling.CompiledTrial`: the lumped chain's affine Newmark map, the PRM's
``prm_advance``, the PAM's implicit step); its generated C is compiled into its own shared
library and the loop calls it through a function pointer. Both libraries live in the project's
compile cache (:mod:`panto_casadi.compiled`), so a later run with the same pantograph kind only
loads them.

Python prepares everything once per run (the factor, the dropper operators, the contact
geometry of every step) and calls the loop over chunks of steps, a tenth of the run each, so
progress can be reported; the state between chunks stays in numpy arrays. The Python loop of
:mod:`.solver` stays the reference the tests compare this one against.
"""

from __future__ import annotations

import ctypes
from functools import lru_cache
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..compiled import cached_library, compiler, function_library
from ..errors import COMPILER_MISSING, CompilerMissing, SolverError
from .coupling import CompiledTrial

_SOURCE = Path(__file__).with_name("interaction_loop.c")
_FLAGS = ("-O3",)  # the pantographs' generated steps
_LOOP_FLAGS = ("-O3", "-ffp-contract=off")  # no fused multiply-adds: interaction_loop.c's header

_c = ctypes.c_longlong
_d = ctypes.c_double
_pi = ctypes.POINTER(_c)
_pd = ctypes.POINTER(_d)


class _Panto(ctypes.Structure):
    _fields_ = [("trial", ctypes.c_void_p), ("sz_arg", _c), ("sz_res", _c), ("sz_iw", _c),
                ("sz_w", _c), ("nx", _c), ("x", _pd), ("p", _pd), ("res_tol", _d)]


class _Loop(ctypes.Structure):
    _fields_ = [("n", _c), ("kb", _c), ("bs", _c), ("nb", _c),
                ("BA", _pd), ("BAT", _pd), ("BW", _pd), ("BZ", _pd),
                ("n_src", _c), ("FB", _pd),
                ("rayleigh", _c), ("gamma", _d),
                ("c1", _d), ("a0", _d), ("a1", _d), ("pq", _pd),
                ("u", _pd),
                ("nd", _c), ("mw", _pi), ("cw", _pi), ("f", _pd), ("c", _pd), ("k", _pd),
                ("thr", _pd), ("damped", _c), ("A", _pd), ("DT", _pd), ("D_lo", _pi),
                ("D_hi", _pi), ("max_iter", _c),
                ("S", _pi), ("nS", _pi),
                ("P", _c), ("kc", _d), ("dt", _d), ("elem", _pi), ("dofs", _pi), ("N", _pd),
                ("gap0", _pd), ("cur", _pi), ("G4", _pd), ("G_lo", _pi), ("G_hi", _pi),
                ("HE", _pd), ("DE", _pd),
                ("F", _pd),
                ("panto", ctypes.POINTER(_Panto)),
                ("n_sup", _c), ("sup", _pi), ("force", _pd), ("panhead", _pd), ("wire", _pd),
                ("uplift", _pd), ("n_slack", _pi),
                ("unsettled", _c), ("max_passes", _c), ("uncoupled", _c),
                ("err_step", _c), ("err_panto", _c),
                ("err_res", _d), ("err_F", _d)]


def available() -> bool:
    """True when there is a C compiler to build the loop with."""
    return compiler() is not None


_LEVEL = ""  # "": the build for this processor; "_v4", "_v3", "_v1" one of them (tests)


@lru_cache(maxsize=1)
def _loop_library():
    lib = ctypes.CDLL(str(cached_library(_SOURCE.read_text(), "interaction_loop", _LOOP_FLAGS)))
    lib.cat_levels.argtypes = []
    lib.cat_levels.restype = ctypes.c_int
    builds = [""] + [f"_v{v}" for v in (4, 3, 1) if lib.cat_levels() & (1 << v)]
    for b in builds:
        for name, args in (("cat_run", [ctypes.POINTER(_Loop), _c, _c]),
                           ("cat_solve", [ctypes.POINTER(_Loop), _pd]),
                           ("cat_column", [ctypes.POINTER(_Loop), _pd, _c, _pi, _pi])):
            fn = getattr(lib, name + b)
            fn.argtypes, fn.restype = args, ctypes.c_int
    return lib


def loop_builds() -> list[str]:
    """The builds of the C loop's kernels this processor runs, widest vectors first: "_v4"
    (AVX-512), "_v3" (AVX2), "_v1" (SSE2) on x86-64 Linux with GCC, else [""] (one build)."""
    levels = _loop_library().cat_levels()
    return [f"_v{v}" for v in (4, 3, 1) if levels & (1 << v)] or [""]


def _entry(name: str):
    """The loop library's ``name`` in the build ``_LEVEL`` selects."""
    return getattr(_loop_library(), name + _LEVEL)


@lru_cache(maxsize=32)
def _trial_symbol(path: str, name: str):
    """(library, function pointer, work sizes) of a generated pantograph step."""
    lib = ctypes.CDLL(path)
    sizes = [_c() for _ in range(4)]
    getattr(lib, f"{name}_work")(*(ctypes.byref(s) for s in sizes))
    return lib, ctypes.cast(getattr(lib, name), ctypes.c_void_p).value, [s.value for s in sizes]


def _check(f) -> None:
    shapes = [(f.sparsity_in(0).is_dense(), f.nnz_in(1) == 1), (f.nnz_out(1) == 1,
                                                                  f.nnz_out(2) == 1)]
    if f.n_in() != 3 or f.n_out() != 3 or not all(all(s) for s in shapes) \
            or not f.sparsity_out(0).is_dense() or f.nnz_out(0) != f.nnz_in(0):
        raise ValueError(f"{f.name()}: a compiled trial is (x, F, p) -> (x_next, z, res), "
                         "dense, x_next the size of x")


BLOCK_MAX = 32  # widest block the C loop holds (NVMAX 8-wide vectors): half-bandwidth <= 32


def block_size(kb: int) -> int | None:
    """The C solve's block size for half-bandwidth kb: the smallest multiple of 8 >= kb (None
    when the band is wider than the blocks the loop holds)."""
    bs = 8 * max(1, -(-kb // 8))
    return bs if bs <= BLOCK_MAX else None


def _blocks(band: np.ndarray, kb: int, bs: int):
    """The upper band Cholesky factor U (LAPACK storage (kb+1, n)) by blocks of bs >= kb DOFs:
    U is block upper bidiagonal with diagonal blocks D_I (upper triangular) and super-diagonal
    blocks E_I = U[block I-1, block I]; n is padded to nb bs with an identity. Returns nb and,
    per block, A = D_I^-T and A^T by columns (nb, bs, bs), and the kb columns that can be
    nonzero of W = A E_I^T (the last kb: the forward sweep) and Z = A^T E_{I+1} (the first kb:
    the back sweep), (nb, kb, bs), in the layout interaction_loop.c reads."""
    n = band.shape[1]
    nb = -(-n // bs)
    full = np.zeros((kb + 1, nb * bs))
    full[:, :n] = band
    full[kb, n:] = 1.0
    a = np.arange(bs)
    J = np.arange(nb)[:, None, None]
    cols = J * bs + a[None, None, :]

    def U(rows):
        d = rows - cols  # U[i, j] sits at full[kb + i - j, j] for 0 <= j - i <= kb
        ok = (d <= 0) & (d >= -kb) & (rows >= 0)
        return np.where(ok, full[np.clip(kb + d, 0, kb), np.broadcast_to(cols, d.shape)], 0.0)

    D = U(J * bs + a[None, :, None])
    E = U((J - 1) * bs + a[None, :, None])
    A = np.transpose(np.linalg.inv(D), (0, 2, 1))
    W = A @ np.transpose(E, (0, 2, 1))
    Z = np.zeros_like(A)
    Z[:-1] = np.transpose(A[:-1], (0, 2, 1)) @ E[1:]
    assert not W[:, :, : bs - kb].any() and not Z[:, :, kb:].any()
    by_columns = (0, 2, 1)
    return (nb, np.transpose(A, by_columns), A, np.transpose(W, by_columns)[:, bs - kb:],
            np.transpose(Z, by_columns)[:, :kb])


def _is_rayleigh(M, C, K, alpha: float, beta: float) -> bool:
    """C = alpha M + beta K to round-off, and M exactly symmetric: the loop's history product
    is then M's alone, on p + c1 q (:func:`_history_blocks`), and its update u0 += gamma q
    (the symmetry test is kept from the loop before the blocked solve: the path it selects
    is unchanged)."""
    R = C - (alpha * M + beta * K)
    scale = abs(C).max()
    return bool(scale > 0 and (abs(R).max() <= 1e-12 * scale) and (M != M.T).nnz == 0)


def _history_blocks(M, C, rayleigh: bool, A: np.ndarray, kb: int):
    """The forward sweep's first term A_I b_I with the history product b = M p + C q folded
    in: per block I and source (p, or p + c1 q when ``rayleigh`` and the product is M's alone;
    then q), the columns of A_I X_I, X_I the matrix's rows of block I and its columns I bs - kb
    .. I bs + bs + kb - 1 (zero outside the matrix; the band holds every nonzero of M and C).
    ``A`` (nb, bs, bs) the blocks' A_I. Returns (nb, n_src, bs + 2 kb, bs)."""
    nb, bs = A.shape[0], A.shape[1]
    wd = bs + 2 * kb
    out = []
    for mat in [M] if rayleigh else [M, C]:
        m = sp.coo_matrix(mat)
        if m.nnz and np.abs(m.col - m.row).max() > kb:
            raise ValueError("the mass or damping matrix is wider than K_eff's band")
        X = np.zeros((nb, bs, wd))
        I, a = np.divmod(m.row, bs)
        np.add.at(X, (I, a, m.col - I * bs + kb), m.data)
        out.append(np.transpose(A @ X, (0, 2, 1)))
    return np.stack(out, axis=1)


def _nonzero_ranges(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[lo, hi) of each row's entries that are normal numbers (the loop treats subnormals as
    zero, so the sums over that range are the full sums)."""
    big = np.abs(rows) >= np.finfo(float).tiny
    any_ = big.any(axis=1)
    lo = np.where(any_, big.argmax(axis=1), 0)
    hi = np.where(any_, rows.shape[1] - big[:, ::-1].argmax(axis=1), 0)
    return lo, hi


def _ptr(a: np.ndarray, kind):
    return a.ctypes.data_as(kind)


def _solve_fields(L: _Loop, factor, arr) -> tuple[int, int, np.ndarray]:
    """Fill the solve's fields of ``L`` from a :class:`~.newmark.BandedCholesky` (``arr`` keeps
    each array alive and contiguous); returns the number of blocks, the block size and the
    blocks' A_I (nb, bs, bs)."""
    kb = factor.bandwidth
    bs = block_size(kb)
    if bs is None:
        raise SolverError(f"compiled interaction loop: half-bandwidth {kb} is wider than the "
                          f"{BLOCK_MAX} its blocks hold")
    nb, BA, BAT, BW, BZ = _blocks(factor._factor, kb, bs)
    L.n, L.kb, L.bs, L.nb = factor.n, kb, bs, nb
    L.BA, L.BAT, L.BW, L.BZ = (_ptr(arr(B), _pd) for B in (BA, BAT, BW, BZ))
    return nb, bs, BAT


class BlockSolve:
    """The C loop's solve with a :class:`~.newmark.BandedCholesky` factor alone, for tests:
    ``solve(b)`` is K^-1 b, ``column(j)`` K^-1 e_j with the nonzero range the loop uses."""

    def __init__(self, factor):
        self._keep: list = []

        def arr(a, dtype=np.float64):
            a = np.ascontiguousarray(a, dtype=dtype)
            self._keep.append(a)
            return a

        self._L = _Loop()
        self.nb, self.bs, _ = _solve_fields(self._L, factor, arr)
        self.n = factor.n
        self._solve, self._column = _entry("cat_solve"), _entry("cat_column")

    def solve(self, b: np.ndarray) -> np.ndarray:
        x = np.zeros(self.nb * self.bs)
        x[: self.n] = b
        assert self._solve(ctypes.byref(self._L), _ptr(x, _pd)) == 0
        return x[: self.n]

    def column(self, j: int) -> tuple[np.ndarray, int, int]:
        x = np.zeros(self.nb * self.bs)
        lo, hi = _c(), _c()
        assert self._column(ctypes.byref(self._L), _ptr(x, _pd), j, ctypes.byref(lo),
                                    ctypes.byref(hi)) == 0
        assert not x[self.n:].any()  # the padding stays zero
        return x[: self.n], lo.value, hi.value


class CompiledLoop:
    """The run's data in the layout the C loop reads, and the loop over a range of steps.

    ``stepper`` a started :class:`~.solver.CatenaryStepper`; ``trials`` one
    :class:`~.coupling.CompiledTrial` per contact point; ``elem`` (steps + 1, P), ``dofs`` and
    ``weights`` (steps + 1, P, 4), ``gap0`` (steps + 1, P) the contact geometry of every step
    (a pinned DOF at any valid index with weight 0); ``stiffness`` the penalty k_c [N/m];
    ``support_dofs`` the contact-wire DOF at each mast; ``forces`` the contact forces at t = 0
    [N], the first step's guesses.
    """

    def __init__(self, stepper, trials: list[CompiledTrial], elem, dofs, weights, gap0,
                 stiffness: float, support_dofs, forces):
        nm, d = stepper.newmark, stepper.drop
        n, P = stepper.model.n_dof, len(trials)
        n_rows = elem.shape[0]
        keep = self._keep = []  # every array the C structure points into

        def arr(a, dtype=np.float64):
            a = np.ascontiguousarray(a, dtype=dtype)
            keep.append(a)
            return a

        damping = stepper.model.cfg.damping
        rayleigh = _is_rayleigh(nm.M, nm.C, nm.K, damping.alpha, damping.beta)
        self.pq = arr(nm._pq.copy())
        L = _Loop()
        nb, bs, A = _solve_fields(L, nm.factor, arr)
        FB = _history_blocks(nm.M, nm.C, rayleigh, A, L.kb)
        L.n_src, L.FB = FB.shape[1], _ptr(arr(FB), _pd)
        self.u = arr(np.zeros(nb * bs))              # the C loop's new displacements, padded
        self.u[:n] = nm.u
        self._n = n
        self.S = arr(np.zeros(d.A.shape[0] + 1), np.int64)
        self.S[: stepper.S.size] = stepper.S
        self.nS = arr([stepper.S.size], np.int64)
        self.force = arr(np.zeros((n_rows, P)))
        self.panhead = arr(np.zeros((n_rows, P)))
        self.wire = arr(np.zeros((n_rows, P)))
        self.uplift = arr(np.zeros((n_rows, len(support_dofs))))
        self.n_slack = arr(np.zeros(n_rows), np.int64)
        self.F = arr(np.asarray(forces, dtype=float).reshape(P))
        self.trials = trials
        self.states = [arr(t.x0) for t in trials]
        pantos = (_Panto * P)()
        self._libs = []
        for i, t in enumerate(trials):
            _check(t.function)
            lib, fn, (sa, sr, si, sw) = _trial_symbol(
                str(function_library(t.function, _FLAGS)), t.function.name())
            self._libs.append(lib)
            par = arr(t.p)
            pantos[i] = _Panto(fn, sa, sr, si, sw, t.function.nnz_in(0),
                               _ptr(self.states[i], _pd), _ptr(par, _pd), float(t.res_tol))
        self._pantos = pantos
        if rayleigh:
            a, b = damping.alpha, damping.beta
            L.rayleigh, L.gamma = 1, b / (1.0 + nm.a1 * b)
            L.c1 = a - L.gamma * (nm.a0 + nm.a1 * a)
        L.a0, L.a1 = nm.a0, nm.a1
        L.pq, L.u = _ptr(self.pq, _pd), _ptr(self.u, _pd)
        L.nd = len(d.f)
        L.mw, L.cw = _ptr(arr(d.mw, np.int64), _pi), _ptr(arr(d.cw, np.int64), _pi)
        L.f, L.c = _ptr(arr(d.f), _pd), _ptr(arr(d.c), _pd)
        L.k, L.thr = _ptr(arr(stepper.k_step), _pd), _ptr(arr(stepper.thr), _pd)
        L.damped = int(stepper.damped)
        L.A, L.DT = _ptr(arr(d.A), _pd), _ptr(arr(d.DT), _pd)
        lo, hi = _nonzero_ranges(d.DT)
        L.D_lo, L.D_hi = _ptr(arr(lo, np.int64), _pi), _ptr(arr(hi, np.int64), _pi)
        L.max_iter = stepper.max_iter
        L.S, L.nS = _ptr(self.S, _pi), _ptr(self.nS, _pi)
        L.P, L.kc, L.dt = P, float(stiffness), float(nm.dt)
        L.elem = _ptr(arr(elem, np.int64), _pi)
        L.dofs = _ptr(arr(dofs, np.int64), _pi)
        L.N, L.gap0 = _ptr(arr(weights), _pd), _ptr(arr(gap0), _pd)
        L.cur = _ptr(arr(-np.ones(P), np.int64), _pi)
        L.G4 = _ptr(arr(np.zeros((P, 4, nb * bs))), _pd)
        L.G_lo = _ptr(arr(np.zeros(4 * P), np.int64), _pi)
        L.G_hi = _ptr(arr(np.zeros(4 * P), np.int64), _pi)
        L.HE = _ptr(arr(np.zeros((P, L.nd, 4))), _pd)
        L.DE = _ptr(arr(np.zeros((P, L.nd, 4))), _pd)
        L.F = _ptr(self.F, _pd)
        L.panto = pantos
        L.n_sup, L.sup = len(support_dofs), _ptr(arr(support_dofs, np.int64), _pi)
        L.force, L.panhead = _ptr(self.force, _pd), _ptr(self.panhead, _pd)
        L.wire, L.uplift = _ptr(self.wire, _pd), _ptr(self.uplift, _pd)
        L.n_slack = _ptr(self.n_slack, _pi)
        L.err_step = -1
        self._L = L
        self._run = _entry("cat_run")

    def run(self, k_begin: int, k_end: int) -> None:
        """Steps k_begin .. k_end - 1 (row k of the records is the end of step k)."""
        status = self._run(ctypes.byref(self._L), k_begin, k_end)
        if status == 2:  # pragma: no cover - malloc of a few hundred kB failed
            raise MemoryError("compiled interaction loop: out of memory")
        if status == 3:  # pragma: no cover - the constructor checks the band
            raise SolverError("compiled interaction loop: band wider than its blocks")
        if status == 1:
            L = self._L
            name = self.trials[L.err_panto].function.name()
            raise SolverError(f"pantograph {L.err_panto + 1} ({name}) on the catenary: the time "
                              f"step did not converge at step {L.err_step} (residual "
                              f"{L.err_res:.2e} at contact force {L.err_F:.1f} N)")

    def finish(self) -> None:
        """Hand each pantograph its state after the run."""
        for t, x in zip(self.trials, self.states):
            t.finish(x.copy())

    @property
    def displacement(self) -> np.ndarray:
        """The catenary's displacement after the last step run [m, rad]."""
        return self.u[: self._n].copy()

    @property
    def unsettled(self) -> int:
        return int(self._L.unsettled)

    @property
    def uncoupled(self) -> int:
        return int(self._L.uncoupled)

    @property
    def max_passes(self) -> int:
        return int(self._L.max_passes)


def trial_of(pantograph, dt: float, compiled: bool | None) -> CompiledTrial | None:
    """The pantograph's compiled step when the run should use the compiled loop, else None.

    ``compiled`` None: when there is a C compiler and the pantograph offers one; True: required
    (CompilerMissing without a compiler, SolverError for a pantograph without a compiled step);
    False: never.
    """
    if compiled is False:
        return None
    if compiled and not available():
        raise CompilerMissing(f"compiled interaction loop: {COMPILER_MISSING}")
    make = getattr(pantograph, "compiled_trial", None)
    trial = make(dt) if make is not None and available() else None
    if trial is None and compiled:
        raise SolverError(f"compiled interaction loop: {type(pantograph).__name__} has no "
                          "compiled step")
    return trial
