"""Verified enclosure of an imaginary-axis crossing ``(omega, h)`` of a delay system.

For ``x' = A_0 x + sum_k A_k x(t - r_k h)`` a crossing is a pair ``(omega, h)``, ``omega > 0``,
with ``Delta(i omega; h) v = 0`` for some ``v != 0``,
``Delta(s; h) = sI - A_0 - sum_k A_k e^{-s r_k h}``: at the delay scale ``h`` a characteristic
root sits on the imaginary axis at ``i omega``.  The exact delay margin of
:func:`lmicoop.delay.exact_delay_margin` is the smallest such ``h``; its floating-point
value comes from a pencil / frequency sweep plus Newton.  :func:`enclose_crossing` proves the
crossing near a floating-point guess (issue 15, item 2):

unknowns ``x = (omega, h, Re v_j, Im v_j; j != k)`` (``v_k = 1``), ``2n`` real numbers;
equations ``F(x) = (Re, Im) of Delta(i omega; h) v = 0``, ``2n`` real equations.  ``F`` is
smooth in ``x``; its real Jacobian has the columns (split into real and imaginary parts)

* ``d/d omega = i Delta_s v``, ``Delta_s = I + sum_k r_k h A_k e^{-s r_k h}``,
* ``d/d h = sum_k s r_k A_k e^{-s r_k h} v``,
* ``d/d Re v_j = Delta e_j``, ``d/d Im v_j = i Delta e_j``.

The Krawczyk operator ``K(X) = x~ - Y F(x~) + (I - Y J(X))(X - x~)`` is evaluated in ball
arithmetic (python-flint ``arb`` / ``acb``, 128 bits) with ``J(X)`` an enclosure of the
Jacobian over the box ``X`` and ``Y`` a floating-point inverse of ``J(x~)`` (only a
preconditioner, proved nonsingular).  By the mean-value theorem (componentwise, with the
convex enclosure ``J(X)``) ``g(x) = x - Y F(x)`` maps ``X`` into ``K(X)``; ``K(X) subset int X``
gives a fixed point of ``g`` (Brouwer), a zero of ``F``: a crossing with
``(omega, h)`` in the ``(omega, h)``-components of ``K(X)``.  The float steps choose the box;
they never enter the conclusion.  A crossing where the root is multiple (or the crossing is
tangent) makes ``J`` singular and the test fails: the caller reports the floating-point
value, labelled as such.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from .roots import PREC, _acb_mat_of, _arb_q, _bounds, _flint

__all__ = ["enclose_crossing"]


def _float_parts(mats_f, ratios, omega, h, v, idx):
    """Floating-point ``F`` and real Jacobian at ``(omega, h, v)``."""
    n = mats_f[0].shape[0]
    s = 1j * omega
    D = s * np.eye(n) - mats_f[0]
    Ds = np.eye(n, dtype=complex)
    Dh = np.zeros((n, n), dtype=complex)
    for A, r in zip(mats_f[1:], ratios):
        e = np.exp(-s * r * h)
        D = D - A * e
        Ds = Ds + r * h * A * e
        Dh = Dh + s * r * A * e
    F = D @ v
    cols = [1j * (Ds @ v), Dh @ v]
    for j in idx:
        cols += [D[:, j], 1j * D[:, j]]
    Jc = np.column_stack(cols)
    J = np.vstack([Jc.real, Jc.imag])
    return np.concatenate([F.real, F.imag]), J


def _ball_parts(mats_b, ratios_b, n, om, h, vre, vim, idx, k):
    """Ball ``F`` (list of 2n arb) and real Jacobian (arb_mat) over the balls given."""
    fl = _flint()
    s = fl.acb(0, om)
    eye = fl.acb_mat([[1 if i == j else 0 for j in range(n)] for i in range(n)])
    D = eye * s - mats_b[0]
    Ds = eye
    Dh = fl.acb_mat(n, n)
    for A, r in zip(mats_b[1:], ratios_b):
        e = (-s * r * h).exp()
        D = D - A * e
        Ds = Ds + A * (e * r * h)
        Dh = Dh + A * (e * s * r)
    comp = [fl.acb(1)] * n
    for pos, j in enumerate(idx):
        comp[j] = fl.acb(vre[pos], vim[pos])
    v = fl.acb_mat([[z] for z in comp])
    F = D * v
    c_om = (Ds * v) * fl.acb(0, 1)
    c_h = Dh * v
    cols = [[c_om[i, 0] for i in range(n)], [c_h[i, 0] for i in range(n)]]
    for j in idx:
        cols.append([D[i, j] for i in range(n)])
        cols.append([D[i, j] * fl.acb(0, 1) for i in range(n)])
    m = 2 * n
    J = fl.arb_mat(m, m)
    for c, col in enumerate(cols):
        for i in range(n):
            J[i, c] = col[i].real
            J[n + i, c] = col[i].imag
    Fr = [F[i, 0].real for i in range(n)] + [F[i, 0].imag for i in range(n)]
    return Fr, J


def enclose_crossing(mats, ratios, omega0: float, h0: float, *, radii=(1e-12, 1e-10, 1e-8)):
    """Rigorous enclosure of a crossing ``(omega, h)`` near ``(omega0, h0)``.

    Parameters
    ----------
    mats : list of list of list of Fraction
        ``A_0, A_1, ..., A_K`` exactly (``K >= 1``).
    ratios : list of Fraction
        ``r_1, ..., r_K`` (delays ``r_k h``).
    omega0, h0 : float
        Floating-point crossing (``omega0 > 0``, ``h0 > 0``).

    Returns
    -------
    tuple or None
        ``((omega_lo, omega_hi), (h_lo, h_hi))`` exact Fractions, or None when the Krawczyk
        test fails at every radius (multiple root, tangent crossing, poor guess).
    """
    fl = _flint()
    old = fl.ctx.prec
    fl.ctx.prec = PREC
    try:
        n = len(mats[0])
        mats_f = [np.array([[float(x) for x in row] for row in M]) for M in mats]
        rat_f = [float(r) for r in ratios]
        om, h = float(omega0), float(h0)
        if not (om > 0 and h > 0):
            return None
        # Newton in floating point on (omega, h, v) (a guess; nothing is trusted)
        D = 1j * om * np.eye(n) - mats_f[0] - sum(
            A * np.exp(-1j * om * r * h) for A, r in zip(mats_f[1:], rat_f))
        _, _, Vh = np.linalg.svd(D)
        v = Vh[-1].conj()
        k = int(np.argmax(np.abs(v)))
        v = v / v[k]
        idx = [j for j in range(n) if j != k]
        x = np.concatenate([[om, h], v[idx].real, v[idx].imag])

        def unpack(x):
            vv = np.ones(n, dtype=complex)
            vv[idx] = x[2:2 + len(idx)] + 1j * x[2 + len(idx):]
            return x[0], x[1], vv

        for _ in range(40):
            F, J = _float_parts(mats_f, rat_f, *unpack(x), idx)
            try:
                step = np.linalg.solve(J, F)
            except np.linalg.LinAlgError:
                return None
            x = x - step
            if np.max(np.abs(step)) <= 1e-15 * (1 + np.max(np.abs(x))):
                break
        if not np.all(np.isfinite(x)) or not (x[0] > 0 and x[1] > 0):
            return None
        F, Jf = _float_parts(mats_f, rat_f, *unpack(x), idx)
        try:
            Yf = np.linalg.inv(Jf)
        except np.linalg.LinAlgError:
            return None
        m = 2 * n
        Y = fl.arb_mat([[fl.arb(float(Yf[i, j])) for j in range(m)] for i in range(m)])
        try:
            Y.inv()
        except ZeroDivisionError:
            return None
        mats_b = [_acb_mat_of(M) for M in mats]
        rat_b = [_arb_q(Fraction(r)) for r in ratios]
        xt = [fl.arb(float(z)) for z in x]
        nv = len(idx)
        Ft, _ = _ball_parts(mats_b, rat_b, n, xt[0], xt[1], xt[2:2 + nv], xt[2 + nv:], idx, k)
        Ftm = fl.arb_mat([[z] for z in Ft])
        for rad in radii:
            X = [fl.arb(float(z), rad * (1.0 + abs(float(z)))) for z in x]
            _, JX = _ball_parts(mats_b, rat_b, n, X[0], X[1], X[2:2 + nv], X[2 + nv:], idx, k)
            eye = fl.arb_mat([[1 if i == j else 0 for j in range(m)] for i in range(m)])
            dX = fl.arb_mat([[X[i] - xt[i]] for i in range(m)])
            K = fl.arb_mat([[z] for z in xt]) - Y * Ftm + (eye - Y * JX) * dX
            inside = True
            for i in range(m):
                a, b = _bounds(K[i, 0]), _bounds(X[i])
                if a is None or b is None or not (b[0] < a[0] and a[1] < b[1]):
                    inside = False
                    break
            if inside:
                wo, hh = _bounds(K[0, 0]), _bounds(K[1, 0])
                if wo[0] <= 0 or hh[0] <= 0:
                    return None
                return wo, hh
        return None
    finally:
        fl.ctx.prec = old
