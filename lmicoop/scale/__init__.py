"""Large-scale CORP: structure-exploiting design and structured certificates (issue #8).

Importing this package does not import a solver; :func:`design_corp_large` loads cvxpy
on first use.
"""

from .certificate import STRUCTURED_VERSION, StructuredCertificate, load_certificate
from .problem import LargeCORP, as_large, check_large

__all__ = ["LargeCORP", "LargeDesign", "StructuredCertificate", "STRUCTURED_VERSION",
           "as_large", "check_large", "design_corp_large", "load_certificate"]


def __getattr__(name):
    if name in ("design_corp_large", "LargeDesign", "observer_matrix"):
        from . import design

        return getattr(design, name)
    raise AttributeError(f"module 'lmicoop.scale' has no attribute {name!r}")
