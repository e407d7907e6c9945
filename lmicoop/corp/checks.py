"""Standing assumptions of Chapter 2 as a report a person can act on.

Each check returns a :class:`CheckItem` that passes or fails with a reason that
names what fails: which eigenvalue of ``S`` breaks the rank test for which agent,
which agents the leader cannot reach, which leader mode no active agent detects.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.problems import CORP

__all__ = ["CheckItem", "CheckReport", "check", "pbh_defects", "RANK_TOL"]

#: Relative tolerance of the numerical rank tests (singular value / largest).
RANK_TOL = 1e-9
#: Tolerance on |Re(lambda)| for "on the imaginary axis".
AXIS_TOL = 1e-9


@dataclass(frozen=True)
class CheckItem:
    """One assumption: ``ok`` and, when it fails, a ``reason`` in the user's words."""

    name: str
    reference: str
    ok: bool
    reason: str = ""

    def __str__(self) -> str:
        mark = "PASS" if self.ok else "FAIL"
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
        for it in self.items:
            if it.name == name:
                return it
        raise KeyError(name)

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


def _rank_deficient(M: np.ndarray, need: int) -> bool:
    if M.size == 0:
        return need > 0
    s = np.linalg.svd(M, compute_uv=False)
    scale = max(1.0, float(s[0]))
    return int(np.sum(s > RANK_TOL * scale)) < need


def _fmt(lam: complex) -> str:
    lam = complex(lam)
    re, im = round(lam.real, 6) + 0.0, round(lam.imag, 6) + 0.0
    if im == 0:
        return f"{re:g}"
    return f"{re:g}{'+' if im > 0 else '-'}{abs(im):g}j"


def _distinct(eigs: np.ndarray) -> list:
    out = []
    for lam in eigs:
        if all(abs(lam - mu) > 1e-7 * max(1.0, abs(mu)) for mu in out):
            out.append(lam)
    return out


def pbh_defects(A: np.ndarray, X: np.ndarray, *, side: str, unstable_only: bool) -> list:
    """Eigenvalues of ``A`` failing the PBH rank test.

    ``side="input"``: rank ``[A - lam I, X] < n`` (not stabilizable / controllable);
    ``side="output"``: rank ``[A - lam I; X] < n`` (not detectable / observable).
    With ``unstable_only`` only eigenvalues with ``Re >= 0`` are tested.
    """
    n = A.shape[0]
    bad = []
    for lam in _distinct(np.linalg.eigvals(A)):
        if unstable_only and lam.real < -AXIS_TOL:
            continue
        Al = A - lam * np.eye(n)
        M = np.hstack([Al, X]) if side == "input" else np.vstack([Al, X])
        if _rank_deficient(M, n):
            bad.append(lam)
    return bad


def _check_exosystem(problem: CORP) -> CheckItem:
    eigs = np.linalg.eigvals(problem.S)
    off = [lam for lam in eigs if abs(lam.real) > AXIS_TOL * max(1.0, abs(lam))]
    if off:
        lst = ", ".join(_fmt(v) for v in _distinct(np.array(off)))
        return CheckItem(
            "exosystem spectrum on the imaginary axis", "Assumption 2.3.1", False,
            f"eigenvalue(s) {lst} of S are off the imaginary axis",
        )
    return CheckItem("exosystem spectrum on the imaginary axis", "Assumption 2.3.1", True)


def _check_stabilizable(problem: CORP) -> CheckItem:
    bad = []
    for i, ag in enumerate(problem.agents, start=1):
        d = pbh_defects(ag.A, ag.B, side="input", unstable_only=True)
        if d:
            bad.append(f"agent {i} at eigenvalue {', '.join(_fmt(v) for v in d)} of A")
    ok = not bad
    reason = "" if ok else "(A_i, B_i) not stabilizable: " + "; ".join(bad)
    return CheckItem("(A_i, B_i) stabilizable", "Assumption 2.3.2", ok, reason)


def _check_regulator_rank(problem: CORP) -> CheckItem:
    bad = []
    eigs = _distinct(np.linalg.eigvals(problem.S))
    for i, ag in enumerate(problem.agents, start=1):
        n, p = ag.n, ag.p
        fails = []
        for lam in eigs:
            M = np.block([[ag.A - lam * np.eye(n), ag.B], [ag.C, ag.D]])
            if _rank_deficient(M, n + p):
                fails.append(lam)
        if fails:
            bad.append(
                f"agent {i}: rank [A-lam I, B; C, D] < n+p = {n + p} at eigenvalue "
                f"{', '.join(_fmt(v) for v in fails)} of S (a transmission zero at a leader mode)"
            )
    ok = not bad
    reason = "" if ok else "; ".join(bad)
    return CheckItem("regulator equations solvable", "Assumption 2.3.3 / Remark 2.3.2", ok, reason)


def _check_combined_detectability(problem: CORP) -> CheckItem:
    active = problem.active
    q = problem.q
    Cs = [problem.agent(i).Cw for i in active if problem.agent(i).Cw.size]
    Cwa = np.vstack(Cs) if Cs else np.zeros((0, q))
    S = problem.S
    bad = []
    for lam in _distinct(np.linalg.eigvals(S)):
        if lam.real < -AXIS_TOL:
            continue
        M = np.vstack([S - lam * np.eye(q), Cwa])
        if _rank_deficient(M, q):
            # the undetected direction: right null vector of M
            _, _, vh = np.linalg.svd(M)
            v = vh[-1].conj()
            v = v / v[np.argmax(np.abs(v))]
            comps = [int(k) + 1 for k in np.flatnonzero(np.abs(v) > 1e-6)]
            bad.append(f"leader mode {_fmt(lam)} (involving w components {comps})")
    if not active:
        return CheckItem(
            "combined detectability of (S, col(Cw_active))", "Assumption 2.3.4", False,
            "no agent measures the leader (every Cw_i is zero)",
        )
    ok = not bad
    reason = "" if ok else (
        "no active agent detects " + "; ".join(bad) + f" (active agents {active})"
    )
    return CheckItem("combined detectability of (S, col(Cw_active))", "Assumption 2.3.4", ok,
                     reason)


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


def _check_output_detectable(problem: CORP) -> CheckItem:
    bad = []
    for i, ag in enumerate(problem.agents, start=1):
        if ag.Cx is None:
            bad.append(f"agent {i} has no measured output Cx")
            continue
        d = pbh_defects(ag.A, ag.Cx, side="output", unstable_only=True)
        if d:
            bad.append(f"agent {i} at eigenvalue {', '.join(_fmt(v) for v in d)} of A")
    ok = not bad
    reason = "" if ok else "(A_i, Cx_i) not detectable: " + "; ".join(bad)
    return CheckItem("(A_i, Cx_i) detectable", "Assumption 2.5.1", ok, reason)


def check(problem: CORP, *, feedback: str = "state") -> CheckReport:
    """Check Assumptions 2.3.1-2.3.5 (and 2.5.1 for output feedback) and the spanning tree.

    Parameters
    ----------
    problem : CORP
    feedback : {"state", "output"}
        With ``"output"`` Assumption 2.5.1 is checked too.

    Returns
    -------
    CheckReport
        ``report.ok`` and ``report.items`` (name, reference, ok, reason).
    """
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
