"""The controller table (issue 26, item 6): the generic fields, the chosen kind's own keys at the top level (or in
its sub-table), other kinds' tables as sub-tables, one-line errors naming the key and the kind, and kind switches
that lose nothing."""

from __future__ import annotations

import sys
import tomllib

import pytest

import cftlab as cft
from cftlab.config.schema import ControllerBase, switch_controller
from cftlab.errors import ScenarioError
from cftlab.model.local.hfna import HFNAConfig
from cftlab.model.local.ntsm import NTSMConfig
from cftlab.model.local.pd import PDConfig


def test_the_base_table_holds_only_the_generic_fields():
    assert set(ControllerBase.model_fields) == {"kind", "period", "delay"}   # generic: every kind samples (§13)
    assert not issubclass(ControllerBase, HFNAConfig)


def test_the_packaged_files_load_with_their_numbers_at_the_top_level():
    sc = cft.load_scenario("three_link")
    c = sc.controller
    assert c.kind == "hfna" and c.beta == 10.0 and c.alpha1 == 0.1
    assert c.kind_config() == HFNAConfig(**{k: getattr(c, k) for k in HFNAConfig.model_fields})
    text = sc.to_toml()   # the other kinds' tables are left out: none was given
    assert "[controller.pd]" not in text and "[controller.ntsm]" not in text and "[controller.hfna]" not in text
    again = cft.Scenario.from_dict(tomllib.loads(text))
    assert again.controller.model_dump() == c.model_dump()


@pytest.mark.parametrize(("over", "message"), [
    (["controller.kind=\"pd-consensus\"", "controller.beta=3.0"],
     "controller.beta = 3.0: unknown key (not one of the keys of controller.kind = 'pd-consensus': kp, kd); it is a "
     "key of 'hfna': put it in [controller.hfna]"),
    (["controller.kind=\"pd-consensus\"", "controller.pd.kp=1.0", "controller.pd.kd=-1.0"],
     "controller.pd.kd = -1.0: Input should be greater than 0"),
    (["controller.ntsm.beta=[1.0, 2.0]", "controller.kind=\"ntsm\""], "controller.beta: the ntsm baseline takes one "
     "beta for all robots"),
])
def test_a_key_of_another_kind_or_a_bad_value_is_one_line(over, message):
    with pytest.raises(ScenarioError) as info:
        cft.load_scenario("paper", over).build()
    assert str(info.value).startswith(message), str(info.value)


def test_a_key_given_at_the_top_and_in_the_kinds_table_is_refused():
    data = cft.load_scenario("paper").to_dict()
    data["controller"]["hfna"] = {"beta": 20.0}
    with pytest.raises(ScenarioError, match=r"^controller\.hfna\.beta: is given twice, as controller\.beta and "
                                            r"controller\.hfna\.beta; give it once"):
        cft.Scenario.from_dict(data)


def test_the_kinds_table_as_a_sub_table_and_overrides_of_either_form():
    data = {**cft.load_scenario("paper").to_dict(), "controller": {"kind": "pd-consensus", "pd": {"kp": 50.0}}}
    sc = cft.Scenario.from_dict(data)
    assert sc.controller.kp == 50.0 and sc.controller.pd == PDConfig(kp=50.0)
    assert sc.with_overrides(["controller.pd.kp=60.0"]).controller.kp == 60.0
    assert sc.with_overrides(["controller.kp=70.0"]).controller.kp == 70.0


def test_a_kind_switch_loses_nothing_and_carries_shared_keys():
    sc = cft.load_scenario("three_link")          # beta = 10
    nt = sc.with_overrides({"controller.kind": "ntsm"})
    assert type(nt.controller.kind_config()) is NTSMConfig
    assert (nt.controller.beta, nt.controller.sign, nt.controller.boundary_layer) == (10.0, "tanh", 0.05)
    assert nt.controller.hfna.beta == 10.0        # HFNA's table kept
    back = nt.with_overrides({"controller.kind": "hfna"})
    assert back.controller.kind_config() == sc.controller.kind_config()
    # a key the new kind's table gives wins over the carried one
    raw = {"kind": "hfna", "beta": 10.0, "ntsm": {"beta": 3.0}}
    assert switch_controller(raw, "ntsm")["ntsm"] == {"beta": 3.0} and "beta" not in switch_controller(raw, "ntsm")
    # the HFNA kinds share one table
    fc = sc.with_overrides({"controller.kind": "ft-no-compensation"}).controller
    assert fc.kind_config() == sc.controller.kind_config()


def test_compare_switches_keep_the_numbers_of_before():
    """The three_link ntsm run of cftlab compare used HFNA's beta = 10 (shared table); it still does."""
    sc = cft.load_scenario("three_link", ["controller.kind=ntsm"])
    assert sc.build().controller.params().gain == 10.0 + 5.0   # k + beta


def test_a_kind_switch_to_a_plugin_named_by_an_override(tmp_path):
    """``load_scenario("paper", ['plugins=[...]', 'controller.kind=...'])`` (benchmarks/bench_compile.py): the
    plugin is imported before the switch, so HFNA's gains move to [controller.hfna]."""
    (tmp_path / "ct_switch_mod.py").write_text(
        "from typing import Any, ClassVar\nimport cftlab as cft\nfrom cftlab.engine.part import Config, Part\n"
        "from tests.test_extension import pid_law\n\n"
        "class Cfg(Config):\n    kp: float = 1.0\n\n"
        "class Ctl(Part):\n    Config = Cfg\n    laws: ClassVar[dict[str, Any]] = {'control': pid_law}\n\n"
        "cft.register_controller('ct-switch', Ctl)\n")
    from cftlab import registry

    try:
        sc = cft.load_scenario("paper", [f'plugins=["{tmp_path / "ct_switch_mod.py"}"]', "controller.kind=ct-switch",
                                         "controller.kp=3.0"], allow_python=True)
        assert sc.controller.kp == 3.0 and sc.controller.hfna.beta == 50.0
    finally:
        registry.CONTROLLERS.pop("ct-switch", None)
        registry._VERSION[0] += 1
        sys.modules.pop("ct_switch_mod", None)
