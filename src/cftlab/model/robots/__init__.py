"""Robot models (plant layer): the engine interface and the packaged arms."""

from .base import Robot
from .two_link import TwoLinkArm, paper_parameters

__all__ = ["Robot", "TwoLinkArm", "paper_parameters"]
