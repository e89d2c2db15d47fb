"""Local control layer: the HFNA controller (paper eq. (6)) and its RBF network (spec §4)."""

from .hfna import HFNAController
from .rbf import RBFNetwork

__all__ = ["HFNAController", "RBFNetwork"]
