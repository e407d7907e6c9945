"""Shared helpers of the verification-core tests."""

from __future__ import annotations

import pytest
from verif_helpers import BACKENDS

from lmicoop.verification import numbers as nb


@pytest.fixture(params=BACKENDS)
def backend(request):
    """Run a test once per exact backend (pure Python and python-flint)."""
    with nb.use_backend(request.param):
        yield request.param
