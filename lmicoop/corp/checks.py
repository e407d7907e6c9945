"""Standing assumptions of Chapter 2 as a report a person can act on.

Each check returns a :class:`CheckItem` that passes or fails with a reason that
names what fails: which eigenvalue of ``S`` breaks the rank test for which agent,
which agents the leader cannot reach, which leader mode no active agent detects.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..claims import _by_name
from ..model.problems import CORP

__all__ = ["CheckItem", "CheckReport", "check", "pbh_defects", "RANK_TOL"]

#: Relative tolerance of the numerical rank tests (singular value / largest).
RANK_TOL = 1e-9
#: Tolerance on |Re(lambda)| for "on the imaginary axis" (relative to the spectrum's size).
AXIS_TOL = 1e-9


@dataclass(frozen=True)
class CheckItem:
    """One assumption: ``ok`` and, when it fails, a ``reason`` in the user's words."""

    name: str
    reference: str
    ok: bool
    reason: str = ""
    #: False when floating point cannot decide the test ("cannot decide at this precision");
    #: such an item does not fail the report: a design's certificate then decides.
    decided: bool = True

    def __str__(self) -> str:
        mark = ("PASS" if self.ok else "FAIL") if self.decided else "????"
        tail = f": {self.reason}" if self.reason else ""
        return f"[{mark}] {self.name} ({self.reference}){tail}"


@dataclass(frozen=True)
class CheckReport:
    """All checks of a problem; ``ok`` iff every item passes."""

    items: tuple = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        return all(it.ok for it in self.items)

    @property
    def failures(self) -> list:
        return [it for it in self.items if not it.ok]

    def __getitem__(self, name: str) -> CheckItem:
        return _by_name(self.items, name)

    def first_failure(self) -> str:
        """One-line message of the first failing item ('' if all pass)."""
        f = self.failures
        return f"{f[0].name} fails ({f[0].reference}): {f[0].reason}" if f else ""

    def __str__(self) -> str:
        return "\n".join(str(it) for it in self.items)

    def to_dict(self) -> dict:
        return {
            "ok": self.ok,
            "items": [
                {"name": i.name, "reference": i.reference, "ok": i.ok, "reason": i.reason}
                for i in self.items
            ],
        }


def _normalised(M: np.ndarray) -> np.ndarray:
    """``M`` divided by a power of two near its largest entry (exact; avoids overflow)."""
    a = np.abs(M)
    amax = float(np.max(a[np.isfinite(a)])) if M.size and np.any(np.isfinite(a)) else 0.0
    if amax == 0.0 or not np.isfinite(amax):
        return M
    k = -int(np.ceil(np.log2(amax)))
    if np.iscomplexobj(M):
        return np.ldexp(M.real, k) + 1j * np.ldexp(M.imag, k)
    return np.ldexp(M, k)


def _rank_status(M: np.ndarray, need: int) -> tuple[str, float]:
    """``("full" | "deficient" | "undecided", ratio)`` for ``rank M >= need``.

    ``M`` must already be balanced (see :func:`_balanced`); the ``need``-th singular
    value relative to the largest decides with two thresholds
    (:data:`lmicoop.corp.numerics.FULL_TOL` / ``DEFICIENT_TOL``).
    """
    from .numerics import DEFICIENT_TOL, FULL_TOL

    if need <= 0:
        return "full", 1.0
    if M.size == 0 or min(M.shape) < need:
        return "deficient", 0.0
    Mn = _normalised(M)
    if not np.all(np.isfinite(Mn)):
        return "undecided", float("nan")
    s = np.linalg.svd(Mn, compute_uv=False)
    if s[0] == 0:
        return "deficient", 0.0
    r = float(s[need - 1] / s[0])
    if r >= FULL_TOL:
        return "full", r
    if r <= DEFICIENT_TOL:
        return "deficient", r
    return "undecided", r


def _rank_deficient(M: np.ndarray, need: int) -> bool:
    return _rank_status(M, need)[0] == "deficient"


def _balanced(A: np.ndarray, X: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
    """``(T^{-1} A T, T^{-1} X D)`` (input side) or ``(T^{-1} A T, D^{-1} X T)`` (output
    side) with power-of-two diagonal ``T``, ``D`` from geometric balancing: the PBH tests
    become independent of the units of the states (a controllable double integrator with
    ``A[0, 1] = 1e10`` stays controllable)."""
    from .numerics import state_scaling

    A = np.asarray(A, float)
    X = np.asarray(X, float)
    if X.size == 0:
        return A, X
    ins, outs = ([X], []) if side == "input" else ([], [X])
    d, din, dout = state_scaling(A, ins, outs)
    As = np.ldexp(A, (d[None, :] - d[:, None]))
    if side == "input":
        Xs = np.ldexp(X, (din[0][None, :] - d[:, None]))
    else:
        Xs = np.ldexp(X, (d[None, :] - dout[0][:, None]))
    return As, Xs


def _fmt(lam: complex) -> str:
    lam = complex(lam)
    re, im = round(lam.real, 6) + 0.0, round(lam.imag, 6) + 0.0
    if im == 0:
        return f"{re:g}"
    return f"{re:g}{'+' if im > 0 else '-'}{abs(im):g}j"


def _distinct(eigs: np.ndarray, scale: float = 1.0) -> list:
    out = []
    for lam in eigs:
        if all(abs(lam - mu) > 1e-7 * max(scale, abs(mu)) for mu in out):
            out.append(lam)
    return out


def _eigvals(A: np.ndarray) -> np.ndarray:
    """Eigenvalues, computed on a power-of-two normalised copy (no overflow at 1e308)."""
    A = np.asarray(A, float)
    if A.size == 0:
        return np.zeros(0)
    a = float(np.max(np.abs(A)))
    if a == 0.0:
        return np.zeros(A.shape[0], dtype=complex)
    k = int(np.ceil(np.log2(a)))
    with np.errstate(all="ignore"):
        lam = np.linalg.eigvals(np.ldexp(A, -k)).astype(complex)
        return np.ldexp(lam.real, k) + 1j * np.ldexp(lam.imag, k)


def pbh_test(A: np.ndarray, X: np.ndarray, *, side: str, unstable_only: bool
             ) -> tuple[list, list]:
    """PBH rank test at every eigenvalue of ``A``: ``(failing, undecided)`` eigenvalues.

    ``side="input"``: rank ``[A - lam I, X] < n`` (not stabilizable / controllable);
    ``side="output"``: rank ``[A - lam I; X] < n`` (not detectable / observable).
    With ``unstable_only`` only eigenvalues with ``Re >= 0`` (relative to ``||A||``) are
    tested.  The data are balanced first (:func:`_balanced`), so the verdict does not
    depend on the units of the states; an eigenvalue whose test cannot be decided in
    floating point is returned as undecided, never as failing.
    """
    As, Xs = _balanced(A, X, side)
    n = As.shape[0]
    nrm = float(np.max(np.abs(As))) if As.size else 0.0
    bad, und = [], []
    for lam in _distinct(_eigvals(As), max(nrm, 1e-300)):
        if unstable_only and lam.real < -AXIS_TOL * max(nrm, abs(lam)):
            continue
        Al = As - lam * np.eye(n)
        M = np.hstack([Al, Xs]) if side == "input" else np.vstack([Al, Xs])
        st, _ = _rank_status(M, n)
        if st == "deficient":
            bad.append(lam)
        elif st == "undecided":
            und.append(lam)
    return bad, und


def pbh_defects(A: np.ndarray, X: np.ndarray, *, side: str, unstable_only: bool) -> list:
    """Eigenvalues of ``A`` failing the PBH rank test (decided failures only; see
    :func:`pbh_test`)."""
    return pbh_test(A, X, side=side, unstable_only=unstable_only)[0]


def _undecided_note(und: list, what: str) -> str:
    from .numerics import DEFICIENT_TOL, FULL_TOL

    return (f"cannot decide at this precision ({what}: the PBH singular-value ratio lies "
            f"between {DEFICIENT_TOL:g} and {FULL_TOL:g}; the design's certificate decides)"
            if und else "")


def _check_exosystem(problem: CORP) -> CheckItem:
    eigs = _eigvals(problem.S)
    scale = float(np.max(np.abs(eigs))) if eigs.size else 0.0
    off = [lam for lam in eigs if abs(lam.real) > AXIS_TOL * max(scale, abs(lam), 1e-300)]
    if off:
        lst = ", ".join(_fmt(v) for v in _distinct(np.array(off), scale))
        return CheckItem(
            "exosystem spectrum on the imaginary axis", "Assumption 2.3.1", False,
            f"eigenvalue(s) {lst} of S are off the imaginary axis",
        )
    return CheckItem("exosystem spectrum on the imaginary axis", "Assumption 2.3.1", True)


def _pbh_item(name, ref, pairs, side, label) -> CheckItem:
    bad, und = [], []
    for i, A, X in pairs:
        d, u = pbh_test(A, X, side=side, unstable_only=True)
        if d:
            bad.append(f"agent {i} at eigenvalue {', '.join(_fmt(v) for v in d)} of A")
        if u:
            und.append(f"agent {i} at eigenvalue {', '.join(_fmt(v) for v in u)}")
    if bad:
        return CheckItem(name, ref, False, f"{label}: " + "; ".join(bad))
    if und:
        return CheckItem(name, ref, True, _undecided_note(und, "; ".join(und)), decided=False)
    return CheckItem(name, ref, True)


def _check_stabilizable(problem: CORP) -> CheckItem:
    return _pbh_item("(A_i, B_i) stabilizable", "Assumption 2.3.2",
                     [(i, ag.A, ag.B) for i, ag in enumerate(problem.agents, start=1)],
                     "input", "(A_i, B_i) not stabilizable")


def _regulator_matrix(ag, lam) -> np.ndarray:
    """``[A - lam I, B; C, D]`` with states, inputs and outputs balanced by powers of two."""
    from .numerics import state_scaling

    d, (du,), (de,) = state_scaling(ag.A, [ag.B], [ag.C])
    n = ag.n
    As = np.ldexp(ag.A, d[None, :] - d[:, None])
    Bs = np.ldexp(ag.B, du[None, :] - d[:, None])
    Cs = np.ldexp(ag.C, d[None, :] - de[:, None])
    Ds = np.ldexp(ag.D, du[None, :] - de[:, None])
    top = np.hstack([As - lam * np.eye(n), Bs])
    if abs(lam) > 1e8 * max(float(np.max(np.abs(As))), 1e-300):
        # |lam| >> ||A||: scale the state rows by 1/|lam| and the input columns by |lam|
        # (a row/column scaling, rank preserving) so B is not drowned by lam
        k = int(np.round(np.log2(abs(lam))))
        top = np.hstack([np.ldexp(top[:, :n].real, -k) + 1j * np.ldexp(top[:, :n].imag, -k),
                         Bs.astype(complex)])
        Ds = np.ldexp(Ds, k)
    return np.vstack([top, np.hstack([Cs, Ds])])


def _far_regulator_status(ag, lam) -> str:
    """Rank of ``[A - lam I, B; C, D]`` for ``|lam| >> ||A||`` via the invariant zeros.

    For a square system (``p == m``) the rank drops exactly at the invariant zeros, the
    finite generalised eigenvalues of the pencil ``[[A, B], [C, D]] - s [[I, 0], [0, 0]]``;
    ``lam`` is a zero only if one of them is close to it.  Otherwise: undecided.
    """
    from scipy.linalg import eigvals

    n, m, p = ag.n, ag.m, ag.p
    if p != m:
        return "undecided"
    Mp = np.block([[ag.A, ag.B], [ag.C, ag.D]])
    Np = np.zeros_like(Mp)
    Np[:n, :n] = np.eye(n)
    z = eigvals(Mp, Np)
    z = z[np.isfinite(z)]
    if z.size and np.min(np.abs(z - lam)) <= 1e-6 * abs(lam):
        return "deficient"
    if not z.size or np.max(np.abs(z)) < 1e-3 * abs(lam):
        return "full"
    return "undecided"


def _check_regulator_rank(problem: CORP) -> CheckItem:
    bad, und = [], []
    eigs = _eigvals(problem.S)
    eigs = _distinct(eigs, float(np.max(np.abs(eigs))) if eigs.size else 1.0)
    for i, ag in enumerate(problem.agents, start=1):
        n, p = ag.n, ag.p
        fails, unk = [], []
        for lam in eigs:
            with np.errstate(all="ignore"):
                st, _ = _rank_status(_regulator_matrix(ag, lam), n + p)
            if st == "deficient" and abs(lam) > 1e8 * max(float(np.max(np.abs(ag.A))), 1e-300):
                # far outside A's spectrum the rank rests on terms ~||A|| / |lam| below
                # double precision: decide by the invariant zeros instead (square case)
                st = _far_regulator_status(ag, lam)
            if st == "deficient":
                fails.append(lam)
            elif st == "undecided":
                unk.append(lam)
        if fails:
            bad.append(
                f"agent {i}: rank [A-lam I, B; C, D] < n+p = {n + p} at eigenvalue "
                f"{', '.join(_fmt(v) for v in fails)} of S (a transmission zero at a leader mode)"
            )
        if unk:
            und.append(f"agent {i} at eigenvalue {', '.join(_fmt(v) for v in unk)} of S")
    name, ref = "regulator equations solvable", "Assumption 2.3.3 / Remark 2.3.2"
    if bad:
        return CheckItem(name, ref, False, "; ".join(bad))
    if und:
        return CheckItem(name, ref, True, _undecided_note(und, "; ".join(und)), decided=False)
    return CheckItem(name, ref, True)


def _check_combined_detectability(problem: CORP) -> CheckItem:
    active = problem.active
    q = problem.q
    Cs = [problem.agent(i).Cw for i in active if problem.agent(i).Cw.size]
    Cwa = np.vstack(Cs) if Cs else np.zeros((0, q))
    name, ref = "combined detectability of (S, col(Cw_active))", "Assumption 2.3.4"
    if not active or Cwa.shape[0] == 0:
        return CheckItem(name, ref, False, "no agent measures the leader (every Cw_i is zero)")
    Ss, Cws = _balanced(problem.S, Cwa, "output")
    bad_l, und = pbh_test(problem.S, Cwa, side="output", unstable_only=True)
    bad = []
    for lam in bad_l:
        M = np.vstack([Ss - lam * np.eye(q), Cws])
        # the undetected direction: right null vector of M
        _, _, vh = np.linalg.svd(_normalised(M))
        v = vh[-1].conj()
        v = v / v[np.argmax(np.abs(v))]
        comps = [int(k) + 1 for k in np.flatnonzero(np.abs(v) > 1e-6)]
        bad.append(f"leader mode {_fmt(lam)} (involving w components {comps})")
    if bad:
        return CheckItem(name, ref, False, "no active agent detects " + "; ".join(bad)
                         + f" (active agents {active})")
    if und:
        return CheckItem(name, ref, True,
                         _undecided_note(und, "leader modes " + ", ".join(map(_fmt, und))),
                         decided=False)
    return CheckItem(name, ref, True)


def _check_active_connectivity(problem: CORP) -> CheckItem:
    g = problem.graph
    name, ref = "active agents strongly connected with a leader child", "Assumption 2.3.5"
    meas = problem.measuring
    if not meas:
        return CheckItem(name, ref, False, "no agent measures the leader")
    parts = [c for c in g.strongly_connected_parts() if set(c) & set(meas)]
    if len(parts) > 1:
        return CheckItem(
            name, ref, False,
            "the agents measuring the leader lie in different strongly connected parts "
            + ", ".join(str(c) for c in parts)
            + "; the active agents must form one strongly connected part",
        )
    active = problem.active
    a0 = g.leader_weights
    issues = []
    for i in meas:
        if a0[i - 1] <= 0:
            issues.append(f"agent {i} measures the leader (Cw != 0) but has no leader link a_{i}0")
    for i in range(1, g.N + 1):
        if a0[i - 1] > 0 and i not in meas:
            issues.append(f"agent {i} has a leader link a_{i}0 > 0 but Cw_{i} = 0")
    passive = set(problem.passive)
    for i in active:
        srcs = [j for j in passive if g.adjacency[i, j] > 0]
        if srcs:
            issues.append(f"active agent {i} listens to passive agent(s) {srcs}")
    if issues:
        return CheckItem(name, ref, False, "; ".join(issues))
    return CheckItem(name, ref, True)


def _check_spanning_tree(problem: CORP) -> CheckItem:
    un = problem.graph.unreachable()
    ok = not un
    reason = "" if ok else f"the leader cannot reach agent(s) {un}: no spanning tree rooted at 0"
    return CheckItem("spanning tree rooted at the leader", "Theorem 2.4.4 / Lemma 2.4.1", ok,
                     reason)


def _pbh_failures(pairs, side: str, missing: str = "") -> list[str]:
    """``"<who> at eigenvalue ... of A"`` for every ``(who, A, X)`` whose unstable eigenvalues
    fail the PBH test (decided failures, :func:`pbh_defects`); ``X`` None:
    ``"<who> has no measured output <missing>"``."""
    bad = []
    for who, A, X in pairs:
        if X is None:
            bad.append(f"{who} has no measured output {missing}")
            continue
        d = pbh_defects(A, X, side=side, unstable_only=True)
        if d:
            bad.append(f"{who} at eigenvalue {', '.join(_fmt(v) for v in d)} of A")
    return bad


def _failures_item(name: str, ref: str, bad: list, label: str) -> CheckItem:
    """A check that holds when ``bad`` is empty; else its reason is ``label: bad; ...``."""
    return CheckItem(name, ref, not bad, f"{label}: " + "; ".join(bad) if bad else "")


def _check_output_detectable(problem: CORP) -> CheckItem:
    bad = _pbh_failures([(f"agent {i}", ag.A, ag.Cx) for i, ag in
                         enumerate(problem.agents, start=1)], "output", "Cx")
    return _failures_item("(A_i, Cx_i) detectable", "Assumption 2.5.1", bad,
                          "(A_i, Cx_i) not detectable")


def check(problem: CORP, *, feedback: str = "state") -> CheckReport:
    """Check Assumptions 2.3.1-2.3.5 (and 2.5.1 for output feedback) and the spanning tree.

    Parameters
    ----------
    problem : CORP or path
        A problem, or the path of a problem file (YAML/JSON, see ``docs/problem-files.md``).
    feedback : {"state", "output"}
        With ``"output"`` Assumption 2.5.1 is checked too.

    Returns
    -------
    CheckReport
        ``report.ok`` and ``report.items`` (name, reference, ok, reason).
    """
    from ..model.io import as_problem

    problem = as_problem(problem, where="check")
    if feedback not in ("state", "output"):
        from ..errors import InputValueError

        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    with np.errstate(all="ignore"):  # overflow at extreme scales -> inf -> "undecided"
        return _check_all(problem, feedback)


def _check_all(problem: CORP, feedback: str) -> CheckReport:
    items = [
        _check_exosystem(problem),
        _check_stabilizable(problem),
        _check_regulator_rank(problem),
        _check_combined_detectability(problem),
        _check_active_connectivity(problem),
        _check_spanning_tree(problem),
    ]
    if feedback == "output":
        items.append(_check_output_detectable(problem))
    return CheckReport(tuple(items))
