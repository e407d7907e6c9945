"""A structure-exploiting interior-point backend for the LK programs (CVXOPT ``conelp``).

The max-margin SDP of a part (:class:`lmicoop.delay.solve._PartSolver`: maximise ``t``
subject to ``F_l(X) + t I << 0`` (or ``F_l(X) - t I >> 0``), ``sum tr X <= sum sizes`` and
``t <= 1``) is handed to :func:`cvxopt.solvers.conelp` (the interior-point method is
CVXOPT's; Nesterov-Todd scaling, Vandenberghe's ``coneprog``) with a **custom KKT solver**
that exploits how the LMIs are made.

Every LMI is ``F(X) = sym(sum_tau c_tau A_tau^T X_tau B_tau)`` with small constant factors
``A_tau`` (``r x d``) and ``B_tau`` (``c x d``) of the decision matrices ``X_tau``
(``r x c``) -- the terms of :class:`lmicoop.delay.lk._Term`.  With ``S = R^{-T} R^{-1}``
the scaling of a cone of order ``d`` (``W_s(u) = R^T u R``), the KKT system reduces to the
normal equations ``H u = r`` with ``m x m`` (``m`` unknowns)

``H_ij = sum_cones tr(F_i S F_j S)``.

For two entries ``E_ab`` of ``X_tau`` and ``E_ce`` of ``X_tau'``,
``tr(sym(A^T E_ab B) S sym(A'^T E_ce B') S) = 1/2 (K2[e,a] K1[b,c] + K4[c,a] K3[b,e])``
with ``K1 = B S A'^T``, ``K2 = B' S A^T``, ``K3 = B S B'^T``, ``K4 = A' S A^T``: the block
of ``H`` of a pair of terms is a sum of two Kronecker products of matrices of the size of
the decision matrices (``12 x 12`` for the dense 12-state system), not the ``d^2 x d^2``
scaling block a general-purpose solver forms (``Clarabel``: order ``d(d+1)/2`` per cone).
Per iteration that is ``O(#term pairs * (d r^2 + r^4))`` flops plus one Cholesky
factorisation of order ``m``.  Symmetric decision matrices enter through their upper
triangles (a sparse reduction of the Kronecker blocks).

The solver only proposes: every point is decided by the rigorous check of
:func:`lmicoop.delay.solve._check_point`, as for the cvxpy path.

References
----------
Vandenberghe, *The CVXOPT linear and quadratic cone program solvers* (2010), Sections 5
and 8 (the KKT system and its custom solvers); Andersen, Dahl & Vandenberghe, CVXOPT 1.3.
"""

from __future__ import annotations

import time
from fractions import Fraction

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .. import sdp
from ..errors import SolverError
from .gevp import affine_power, lmi_powers
from .lk import _Program

__all__ = []

#: name of this backend in the solver lists, results and progress lines
NAME = "CVXOPT-KKT"

#: conelp options: its tolerances are relaxed as Clarabel's are (the rigorous check decides)
OPTIONS = {"show_progress": False, "abstol": 1e-8, "reltol": 1e-7, "feastol": 1e-8,
           "maxiters": 100, "refinement": 1}


#: pairs of decision matrices whose full Kronecker block has more entries are gathered
#: in the unknowns' coordinates instead (:meth:`CvxoptKktSolver._add_gathered`)
KRON_MAX = 4_000_000

#: entries of one row chunk of a gathered block
CHUNK = 2_000_000


def _merge(terms: list) -> list:
    """Terms ``c A^T X B`` of one decision matrix with the same ``A`` (or then the same
    ``B``) merged into one: ``A^T X (sum c B)``."""
    by_a: dict = {}
    for c, A, B in terms:
        key = (A.shape, A.tobytes())
        if key in by_a:
            by_a[key] = (1.0, A, by_a[key][2] + c * B)
        else:
            by_a[key] = (1.0, A, c * B)
    by_b: dict = {}
    for _c, A, B in by_a.values():
        key = (B.shape, B.tobytes())
        by_b[key] = (1.0, by_b[key][1] + A, B) if key in by_b else (1.0, A, B)
    return list(by_b.values())


def available() -> bool:
    """True when CVXOPT imports (the optional extra ``lmicoop[ipm]``; GPL-3.0)."""
    try:
        import cvxopt  # noqa: F401
    except ImportError:
        return False
    return True


def _reduction(r: int, c: int, symm: bool):
    """Sparse map from the unknowns of a decision matrix to its row-major entries.

    Symmetric: the unknowns are the upper triangle ``(a, b), a <= b`` (row-major order),
    ``X[a, b] = X[b, a] = x_k``; otherwise every entry ``X[a, b] = x_(a c + b)``.
    Returns ``(R, rows, cols)`` with ``vec(X) = R x`` and the unknowns' positions.
    """
    if not symm:
        k = r * c
        a, b = np.divmod(np.arange(k), c)
        return sp.identity(k, format="csr"), a, b
    a, b = np.triu_indices(r)
    k = np.arange(len(a))
    rows = np.concatenate([a * r + b, (b * r + a)[a != b]])
    cols = np.concatenate([k, k[a != b]])
    R = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(r * r, len(a)))
    return R, a, b


class _Cone:
    """One LMI as ``sym(sum_tau coef_tau g^q_tau A_tau^T X_tau B_tau)`` (solver scaling)."""

    def __init__(self, lmi):
        self.name, self.size, self.sense = lmi.name, lmi.size, lmi.sense
        self.terms: list = []  # (variable, coef, q, A, B)
        for term in lmi.terms:
            for p, pairs in term.parts().items():
                for c, La, Rb in pairs:
                    coef = 2.0 * c if term.he else c
                    self.terms.append((term.var, coef, p - lmi.shift,
                                       np.asarray(La, float), np.asarray(Rb, float)))


class CvxoptKktSolver:
    """Max-margin SDP of one part, solved by CVXOPT ``conelp`` with the structured KKT solver.

    Same interface as :class:`lmicoop.delay.solve._PartSolver` (``signature``,
    ``solve(g) -> (SolveResult, values, t)``, ``slope``), so :class:`_SolverCache` can hand
    it out.  ``parametrized`` is accepted for that interface: the powers ``g^q`` are
    applied at each solve (nothing is compiled).
    """

    solvers = (NAME,)

    def __init__(self, prog: _Program, parametrized: bool = True):
        from .solve import _signature

        guard(prog)
        self.signature = _signature(prog)
        self.variables = dict(prog.variables)
        self.lmis = list(prog.lmis)
        self.power = affine_power(prog)
        self.slope: float | None = None
        self.stats: dict = {}
        # unknowns: the decision matrices' free entries, then t
        self.vars: dict = {}
        off = 0
        for name, (r, c, symm) in prog.variables.items():
            R, a, b = _reduction(r, c, symm)
            self.vars[name] = (off, R.shape[1], r, c, symm, R, a, b)
            off += R.shape[1]
        self.nt = off  # index of t
        self.nx = off + 1
        self.cones = [_Cone(lmi) for lmi in prog.lmis]
        self._build_G()

    # -- the conic form  G x + s = h,  s in R^2_+ x S^d1 x ... ----------------------------

    def _build_G(self):
        nx = self.nx
        lin = np.zeros((2, nx))
        sym_size = 0
        for _name, (off, _k, r, _c, symm, _R, a, b) in self.vars.items():
            if symm:
                lin[0, off + np.flatnonzero(a == b)] = 1.0
                sym_size += r
        lin[1, self.nt] = 1.0
        self.h_lin = np.array([float(sym_size), 1.0])
        self.G_lin = lin
        self.Gq: list = []  # per cone: {q: csr (d^2 x nx)} with the sign of the cone
        for cone in self.cones:
            d = cone.size
            sign = 1.0 if cone.sense == "<" else -1.0
            perm = (np.arange(d * d).reshape(d, d).T).ravel()  # (i, j) -> (j, i)
            by_q: dict = {}
            for var, coef, q, A, B in cone.terms:
                off, k, r, c, _s, R, _a, _b = self.vars[var]
                M = sp.kron(sp.csr_matrix(A.T), sp.csr_matrix(B.T), format="csr") @ R
                M = (M + M[perm]) * (0.5 * sign * coef)
                M = sp.csr_matrix(M)
                blk = sp.hstack([sp.csr_matrix((d * d, off)), M,
                                 sp.csr_matrix((d * d, nx - off - k))], format="csr")
                by_q[q] = by_q[q] + blk if q in by_q else blk
            eye = sp.csr_matrix((np.ones(d), (np.arange(d) * (d + 1), np.full(d, self.nt))),
                                shape=(d * d, nx))
            by_q[0] = by_q[0] + eye if 0 in by_q else eye
            self.Gq.append(by_q)

    def _G_at(self, gf: float) -> list:
        return [sum((gf**q) * M for q, M in by_q.items()).tocsr() for by_q in self.Gq]

    # -- the KKT solver ----------------------------------------------------------------

    def _kktsolver(self, gf: float, Gs: list, GT: list):
        groups = []  # per cone: {var: [(coef g^q, A, B)]}
        for cone in self.cones:
            gr: dict = {}
            for var, coef, q, A, B in cone.terms:
                gr.setdefault(var, []).append((coef * gf**q, A, B))
            groups.append(gr)
        nt = self.nt
        sizes = [c.size for c in self.cones]
        stats = self.stats

        # one buffer for every factorisation of this solve (conelp uses only the newest)
        H = np.empty((self.nx, self.nx), order="F")

        def factor(W):
            t0 = time.perf_counter()
            di2 = np.asarray(W["di"]).ravel() ** 2
            H[...] = self.G_lin.T @ (di2[:, None] * self.G_lin)
            Ss = []
            for cone_i, gr in enumerate(groups):
                rti = np.asarray(W["rti"][cone_i])
                S = rti @ rti.T
                Ss.append(S)
                self._add_cone(H, S, gr)
                col = GT[cone_i] @ (S @ S).ravel()
                H[:, nt] += col
                H[nt, :nt] += col[:nt]
            t1 = time.perf_counter()
            try:
                L = sla.cho_factor(H, lower=True, overwrite_a=True, check_finite=False)
            except np.linalg.LinAlgError:
                raise ArithmeticError("normal matrix not positive definite") from None
            stats["form_s"] = stats.get("form_s", 0.0) + t1 - t0
            stats["chol_s"] = stats.get("chol_s", 0.0) + time.perf_counter() - t1
            stats["factors"] = stats.get("factors", 0) + 1
            rtis = [np.asarray(r) for r in W["rti"]]
            di = np.sqrt(di2)

            def solve(x, y, z):
                bx = np.asarray(x).ravel()
                bz = np.asarray(z).ravel()
                rhs = bx + self.G_lin.T @ (di2 * bz[:2])
                off = 2
                Bs = []
                for cone_i, d in enumerate(sizes):
                    Z = bz[off:off + d * d].reshape(d, d).T  # column-major, lower triangle
                    Z = np.tril(Z) + np.tril(Z, -1).T
                    Bs.append(Z)
                    rhs += GT[cone_i] @ (Ss[cone_i] @ Z @ Ss[cone_i]).ravel()
                    off += d * d
                ux = sla.cho_solve(L, rhs, check_finite=False)
                out = np.empty_like(bz)
                out[:2] = di * (self.G_lin @ ux - bz[:2])
                off = 2
                for cone_i, d in enumerate(sizes):
                    M = (Gs[cone_i] @ ux).reshape(d, d) - Bs[cone_i]
                    rti = rtis[cone_i]
                    out[off:off + d * d] = (rti.T @ M @ rti).T.ravel()
                    off += d * d
                bx[:] = ux
                bz[:] = out

            return solve

        return factor

    def _add_cone(self, H, S, gr: dict) -> None:
        """``H += [tr(F_i S F_j S)]`` over the decision-matrix unknowns of one cone.

        Per pair of terms (``x`` of ``v``, ``y`` of ``v2``): ``K1 = B_x S A_y^T``,
        ``K2 = B_y S A_x^T``, ``K3 = B_x S B_y^T``, ``K4 = A_y S A_x^T`` and
        ``H4[a, b, c, e] = K2[e, a] K1[b, c] + K4[c, a] K3[b, e]`` (module doc).  Small
        pairs: ``H4`` in full (one ``einsum``), then reduced to the unknowns; pairs whose
        full block exceeds :data:`KRON_MAX` entries: gathered directly in the unknowns'
        coordinates, in row chunks (:meth:`_add_gathered`).
        """
        gr = {v: _merge(terms) for v, terms in gr.items()}
        names = list(gr)
        SA = {v: [S @ A.T for _c, A, _B in gr[v]] for v in names}
        SB = {v: [S @ B.T for _c, _A, B in gr[v]] for v in names}
        # every K of the cone from three products: rows/columns of term t at ra[t], cb[t]
        flat = [(v, ct, A, B) for v in names for ct, A, B in gr[v]]
        ra = np.cumsum([0] + [A.shape[0] for _v, _c, A, _B in flat])
        cb = np.cumsum([0] + [B.shape[0] for _v, _c, _A, B in flat])
        Acat = np.vstack([A for _v, _c, A, _B in flat])
        Bcat = np.vstack([B for _v, _c, _A, B in flat])
        SAc, SBc = S @ Acat.T, S @ Bcat.T
        BA, AA, BB = Bcat @ SAc, Acat @ SAc, Bcat @ SBc
        ids: dict = {}
        for t, (v, _c, _A, _B) in enumerate(flat):
            ids.setdefault(v, []).append(t)
        wt = np.array([ct for _v, ct, _A, _B in flat])
        for i, v in enumerate(names):
            off, k, r, c, _s, _R, _a, _b = self.vars[v]
            for v2 in names[i:]:
                off2, k2, r2, c2, _s2, _R2, _a2, _b2 = self.vars[v2]
                if r * c * r2 * c2 > KRON_MAX:
                    self._add_gathered(H, v, v2, gr, SA, SB)
                    continue
                X, Y = ids[v], ids[v2]
                w = np.array([wt[x] * wt[y] for x in X for y in Y])[:, None]
                # rows (x, y): K2 = B_y S A_x^T [e, a], K1 = B_x S A_y^T [b, c'],
                # K4 = A_y S A_x^T [c', a], K3 = B_x S B_y^T [b, e]
                P2 = np.stack([BA[cb[y]:cb[y + 1], ra[x]:ra[x + 1]].ravel() for x in X for y in Y])
                P1 = np.stack([BA[cb[x]:cb[x + 1], ra[y]:ra[y + 1]].ravel() for x in X for y in Y])
                P4 = np.stack([AA[ra[y]:ra[y + 1], ra[x]:ra[x + 1]].ravel() for x in X for y in Y])
                P3 = np.stack([BB[cb[x]:cb[x + 1], cb[y]:cb[y + 1]].ravel() for x in X for y in Y])
                T1 = (P2.T @ (w * P1)).reshape(c2, r, c, r2).transpose(1, 2, 3, 0)
                T2 = (P4.T @ (w * P3)).reshape(r2, r, c, c2).transpose(1, 2, 0, 3)
                H4 = (T1 + T2).reshape(r * c, r2 * c2)
                blk = 0.5 * self._reduce(self._reduce(H4, v).T, v2).T
                H[off:off + k, off2:off2 + k2] += blk
                if v2 != v:
                    H[off2:off2 + k2, off:off + k] += blk.T

    def _reduce(self, M: np.ndarray, v) -> np.ndarray:
        """``R_v^T M`` (rows: entries of ``v`` -> its unknowns) by index gathers."""
        _o, _k, r, c, symm, _R, a, b = self.vars[v]
        if not symm:
            return M
        out = M[a * c + b] + M[b * c + a]
        out[a == b] *= 0.5
        return out

    def _add_gathered(self, H, v, v2, gr, SA, SB) -> None:
        """Add the block of ``H`` of the unknowns of ``v`` and ``v2``, gathered entrywise.

        A symmetric unknown ``(a, b)`` is ``E_ab + E_ba`` (``E_aa`` on the diagonal): the
        sum over both orders of its indices, with weight 1/2 on the diagonal.  Row chunks
        of :data:`CHUNK` entries are added into ``H`` in place (no block-sized copies).
        """
        off, k, _r, _c, s1, _R, a1, b1 = self.vars[v]
        off2, k2, _r2, _c2, s2, _R2, a2, b2 = self.vars[v2]
        wr = np.where(a1 == b1, 0.5, 1.0) if s1 else np.ones(k)
        wc = np.where(a2 == b2, 0.5, 1.0) if s2 else np.ones(k2)
        cols = [(a2, b2), (b2, a2)] if s2 else [(a2, b2)]
        step = max(1, int(CHUNK // max(k2, 1)))
        for x, (cx, _A, B) in enumerate(gr[v]):
            for y, (cy, A2, B2) in enumerate(gr[v2]):
                K1 = B @ SA[v2][y]
                K2T = (B2 @ SA[v][x]).T
                K3 = B @ SB[v2][y]
                K4T = (A2 @ SA[v][x]).T
                for lo in range(0, k, step):
                    ra, rb = a1[lo:lo + step], b1[lo:lo + step]
                    rows = [(ra, rb), (rb, ra)] if s1 else [(ra, rb)]
                    acc = np.zeros((len(ra), k2))
                    for al, be in rows:
                        for ga, ep in cols:
                            acc += K2T[np.ix_(al, ep)] * K1[np.ix_(be, ga)]
                            acc += K4T[np.ix_(al, ga)] * K3[np.ix_(be, ep)]
                    acc *= (0.5 * cx * cy) * wr[lo:lo + step, None]
                    acc *= wc[None, :]
                    H[off + lo:off + lo + len(ra), off2:off2 + k2] += acc
                    if v2 != v:
                        H[off2:off2 + k2, off + lo:off + lo + len(ra)] += acc.T

    # -- one solve ---------------------------------------------------------------------

    def solve(self, g: Fraction):
        from cvxopt import matrix, solvers

        gf = float(g)
        t0 = time.perf_counter()
        self.stats = {}
        Gs = self._G_at(gf)
        GT = [G.T.tocsr() for G in Gs]
        Gall = sp.vstack([sp.csr_matrix(self.G_lin)] + Gs, format="csr")
        GallT = sp.hstack([sp.csr_matrix(self.G_lin.T)] + GT, format="csr")
        h = np.zeros(Gall.shape[0])
        h[:2] = self.h_lin
        c = np.zeros(self.nx)
        c[self.nt] = -1.0
        Gf = _operator(Gall, GallT, [cone.size for cone in self.cones])
        dims = {"l": 2, "q": [], "s": [cone.size for cone in self.cones]}
        try:
            sol = solvers.conelp(matrix(c), Gf, matrix(h), dims,
                                 kktsolver=self._kktsolver(gf, Gs, GT), options=dict(OPTIONS))
        except (ArithmeticError, ValueError) as exc:
            dt = time.perf_counter() - t0
            attempt = {"solver": NAME, "status": f"error: {exc}", "time_s": round(dt, 4)}
            self.slope = None
            return sdp.SolveResult("error", {}, None, NAME, [attempt]), {}, None
        dt = time.perf_counter() - t0
        raw = sol["status"]
        status = "optimal" if raw == "optimal" else "inaccurate"
        attempt = {"solver": NAME, "status": raw, "time_s": round(dt, 4),
                   "iterations": sol.get("iterations"), "settings": dict(OPTIONS),
                   **{k: round(v, 4) if isinstance(v, float) else v
                      for k, v in self.stats.items()}}
        x = np.array(sol["x"]).ravel() if sol["x"] is not None else None
        if x is None or not np.all(np.isfinite(x)):
            self.slope = None
            return sdp.SolveResult("error", {}, None, NAME, [attempt]), {}, None
        values = {}
        for name, (off, k, r, cc, symm, R, _a, _b) in self.vars.items():
            X = (R @ x[off:off + k]).reshape(r, cc)
            values[name] = (X + X.T) / 2 if symm else X
        tval = float(x[self.nt])
        self.slope = None
        if self.power is not None and status == "optimal" and sol["z"] is not None:
            self.slope = self._slope(np.array(sol["z"]).ravel(), values)
        res = sdp.SolveResult(status, {**values, "t": tval}, -float(sol["primal objective"]),
                              NAME, [attempt])
        return res, values, tval

    def _slope(self, z: np.ndarray, values: dict) -> float | None:
        """``dt/d(g^power)`` from the duals (as :func:`lmicoop.delay.gevp.margin_slope`)."""
        s, off = 0.0, 2
        for lmi in self.lmis:
            d = lmi.size
            Z = z[off:off + d * d].reshape(d, d).T
            off += d * d
            Z = np.tril(Z) + np.tril(Z, -1).T
            F = lmi_powers(lmi, values).get(self.power)
            if F is None:
                continue
            v = float(np.sum(Z * F))
            s += -v if lmi.sense == "<" else v
        return s


def _operator(G, GT, sizes: list):
    """``G`` (csr, with its transpose ``GT``) as the function CVXOPT calls (``v := alpha G u
    + beta v``, or with ``G'``).

    Passed as a function, not a ``spmatrix`` (building one of two million entries takes
    ~10 s).  ``G'`` reads each ``'s'`` block of ``u`` from its lower triangle (CVXOPT's
    unpacked ``'L'`` storage), as :func:`cvxopt.misc.sgemv` does.
    """
    idx = [np.arange(2)]
    off = 2
    for d in sizes:
        i, j = np.arange(d * d) % d, np.arange(d * d) // d  # column-major j*d + i
        lo_i, lo_j = np.maximum(i, j), np.minimum(i, j)
        idx.append(off + lo_j * d + lo_i)
        off += d * d
    gather = np.concatenate(idx)

    def Gf(u, v, alpha=1.0, beta=0.0, trans="N"):
        un = np.asarray(u).ravel()
        vn = np.asarray(v).ravel()
        w = G @ un if trans == "N" else GT @ un[gather]
        if beta == 0.0:
            vn[:] = alpha * w
        else:
            vn *= beta
            vn += alpha * w

    return Gf


# ---------------------------------------------------------------------------
# memory
# ---------------------------------------------------------------------------


def memory_estimate(prog: _Program) -> float:
    """Bytes this backend needs: the normal matrix and the per-cone products.

    ``8 m^2`` for the normal matrix (factored in place, ``m`` unknowns); per cone its
    scaling, ``S`` and the right-hand-side products (``~6 d^2`` doubles); the Kronecker
    blocks of a pair of decision matrices (``3 (r c)(r' c')`` doubles, at most
    :data:`KRON_MAX` entries) or, for larger ones, the row chunks of the gathered block
    (added into the normal matrix in place); and the sparse coefficient matrices ``G``
    (``~2 x 16`` bytes per nonzero, estimated from the factors' nonzeros).
    """
    m, big = 1, 0
    for r, c, symm in prog.variables.values():
        k = r * (r + 1) // 2 if symm else r * c
        m += k
        big = max(big, r * c)
    nnz = 0
    for lmi in prog.lmis:
        for term in lmi.terms:
            for _p, pairs in term.parts().items():
                for _c, La, Rb in pairs:
                    nnz += 2 * np.count_nonzero(La) * np.count_nonzero(Rb)
    cones = sum(6.0 * lmi.size**2 for lmi in prog.lmis)
    pair = 24.0 * min(big * big, KRON_MAX)
    if big * big > KRON_MAX:
        pair = max(pair, 64.0 * CHUNK)
    return float(8.0 * m * m + 8.0 * cones + pair + 32.0 * nnz)


def guard(prog: _Program) -> None:
    """Refuse a program whose :func:`memory_estimate` exceeds the memory limit."""
    from . import solve

    need = memory_estimate(prog)
    if need > solve.MEMORY_LIMIT:
        m = 1 + sum(r * (r + 1) // 2 if s else r * c for r, c, s in prog.variables.values())
        raise SolverError(
            f"the LK program has {m} unknowns: the {NAME} interior-point solve would need "
            f"about {need / 2**30:.1f} GB (limit {solve.MEMORY_LIMIT / 2**30:.1f} GB); "
            "refused. Use a lower Bessel-Legendre order or method='jensen', the decoupled "
            "path (lmicoop.delay.decouple) or the structured first-order path "
            "(lmicoop.delay.structured)")
