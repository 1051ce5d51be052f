"""Comparison layer, diagnostics, plots and the sphgrid command line.

Public API for users' own comparison tests: :func:`assert_agree`.
"""

from .assertions import DisagreementError, assert_agree

__all__ = ["assert_agree", "DisagreementError"]
