"""Helpers shared by the switching tests (importable; conftest.py holds fixtures only)."""

import numpy as np

from lmicoop.certificate import Certificate


def rebuilt(cert, **changes):
    """Same claims, some stored matrices replaced (a *valid* hash: only the claims can fail)."""
    mats = {k: cert.matrix(k) for k in cert.matrices}
    for k, v in changes.items():
        mats[k] = np.atleast_2d(np.asarray(v, dtype=float))
    return Certificate.build(kind=cert.kind, title=cert.title, matrices=mats,
                             claims=cert.claims, problem=cert.problem)
