"""Euler-Lagrange robot models (spec §5, §9.1)."""

from .base import EulerLagrange
from .two_link import TwoLinkArm, paper_parameters

__all__ = ["EulerLagrange", "TwoLinkArm", "paper_parameters"]
