"""Local control layer: the HFNA controller (paper eq. (6)), its RBF network, and the comparison controllers.

Each controller is one file (config, parameters, state blocks, law); :mod:`cftlab.registry` names them.
"""

from .hfna import HFNAController
from .ntsm import NTSMController
from .pd import PDController
from .rbf import RBFNetwork

__all__ = ["HFNAController", "NTSMController", "PDController", "RBFNetwork"]
