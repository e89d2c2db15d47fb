"""Configuration loading: the scenario schema (composed from the parts' configurations), files, overrides."""

from .loader import apply_overrides, from_dict, load_scenario, packaged_scenarios, parse_override
from .schema import ScenarioBase as Scenario
from .schema import _scenario_methods

_scenario_methods()

__all__ = ["Scenario", "apply_overrides", "from_dict", "load_scenario", "packaged_scenarios", "parse_override"]
