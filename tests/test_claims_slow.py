"""``cftlab claims`` on the packaged regimes at their full 15 s (slow tier; issue 29).

The fast tests use 6 s horizons; here the real windows are used: three samples per regime through the command
with two worker processes, and the claim that paper-learning's RK4 at 5e-4 s judges every criterion as its
converged integration (bs3 at rtol 1e-6) does, on two samples (docs/claims.md, "Integration").
"""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

import cftlab as cft
from cftlab import claims
from cftlab.bounds import observer_time
from cftlab.cli import app

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("claims")]


def test_three_samples_through_the_command(tmp_path):
    r = CliRunner().invoke(app, ["claims", "--samples", "3", "--workers", "2", "--out", str(tmp_path / "c"),
                                 "--json", str(tmp_path / "c.json"), "--markdown"])
    assert r.exit_code == 0, r.output
    res = json.loads((tmp_path / "c.json").read_text())
    by = {(x["regime"], x["key"], x["baseline_variant"]): x for x in res["records"]}
    assert by[("paper", "band", None)]["successes"] == 3 and by[("paper-learning", "band", None)]["successes"] == 3
    assert by[("paper-learning", "error", "designed")]["successes"] == 3
    assert by[("paper", "error", "designed")]["successes"] == 0
    assert by[("paper-learning", "error", "alpha2_0")]["successes"] == 0      # varpi_hat adds nothing there
    assert by[("paper-learning", "khat", None)]["verdict"] == "holds by design"
    assert by[("paper", "varpi", None)]["successes"] == 0 and by[("paper", "varpi", None)]["exact_sign"]
    assert res["regimes"]["paper"]["failed_samples"] == 0


def test_rk4_judges_as_the_converged_integration(tmp_path):
    ref = cft.load_scenario("paper-learning")
    tight = ref.with_overrides({"simulation.integrator": "bs3", "simulation.rtol": 1e-6, "simulation.atol": 1e-8})
    claims.claims_table(2, 0, tmp_path / "a", regimes=[ref])
    claims.claims_table(2, 0, tmp_path / "b", regimes=[tight])
    a, b = claims._read(tmp_path / "a" / "paper-learning"), claims._read(tmp_path / "b" / "paper-learning")
    for rule in claims._rules(ref, observer_time(ref)):
        assert [rule["test"](r) for r in a] == [rule["test"](r) for r in b], (rule["key"], rule.get("baseline"))
