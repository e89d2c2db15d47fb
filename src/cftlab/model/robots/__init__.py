"""Robot models (plant layer): the engine interface and the packaged arms."""

from .base import Robot
from .two_link import TwoLinkArm, paper_parameters
from .urdf import UrdfArm, from_urdf

__all__ = ["Robot", "TwoLinkArm", "UrdfArm", "from_urdf", "paper_parameters"]
