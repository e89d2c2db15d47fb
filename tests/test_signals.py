"""Each controller declares the signals it records (cftlab.model.signals): the result holds the engine's generic
signals and the declared ones with their attributes; HFNA's outputs are those of before."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest

import cftlab as cft
from cftlab.errors import ConfigError
from cftlab.model.signals import CONTROLLER_SIGNALS, GENERIC, Recorded, recorded_signals

HFNA_VARS = ["q", "qd", "xhat", "vhat", "ahat", "Khat_norm", "varpi", "s", "e_hat", "ed_hat", "tau", "tau1", "tau2",
             "psi", "F", "eps", "e", "ed", "xtilde", "vtilde", "atilde", "x0", "v0", "a0", "offsets", "cluster",
             "q_initial", "qd_initial"]


def _run(*over: str) -> cft.Result:
    return cft.simulate(cft.load_scenario("paper", ["simulation.t_end=0.1", *over]), seed=0, progress=False)


def test_hfna_records_what_it_did_before_with_long_names():
    ds = _run().ds
    assert list(ds.data_vars) == HFNA_VARS and ds.sizes["neuron"] == 10
    for k in ("tau", "tau1", "tau2", "psi", "F", "eps", "Khat_norm", "varpi"):
        assert ds[k].attrs["units"] == "N m", k
    assert ds["e"].attrs["units"] == "rad" and ds["ed_hat"].attrs["units"] == "rad/s"
    assert ds["Khat_norm"].attrs["long_name"] == ("Frobenius norm of the RBF weights K_hat (simulation.record_khat "
                                                  "= true records K_hat itself)")
    assert ds["eps"].attrs["long_name"].startswith("RBF approximation error")
    assert all("long_name" in ds[k].attrs for k in (*GENERIC, *CONTROLLER_SIGNALS))


def test_the_full_khat_has_the_dimensions_hfna_declares():
    ds = _run("simulation.record_khat=true").ds
    assert ds["Khat"].dims == ("time", "robot", "neuron", "axis") and list(ds["neuron"].values) == list(range(1, 11))


def test_pd_records_no_eps_and_no_adaptive_state():
    res = _run('controller.kind="pd-consensus"')
    ds = res.ds
    assert "eps" not in ds and "varpi" not in ds and "Khat_norm" not in ds and "neuron" not in ds.dims
    assert {"s", "tau1", "tau2", "F"} <= set(ds.data_vars) and ds["s"].attrs["units"] == "rad/s"
    assert "final_varpi_max" not in res.summary()
    from cftlab.metrics import learning_metrics

    assert learning_metrics(ds, after=0.0)["eps_ratio"] == pytest.approx(1.0)
    from cftlab import plots

    fig = plots.fig10(res)
    assert "lumped uncertainty" in fig.get_suptitle()
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_a_controller_without_a_declaration_records_s_tau1_tau2():
    from tests import test_extension  # noqa: F401  (registers test-pid)

    ds = _run("controller.kind=test-pid").ds
    assert {"s", "tau1", "tau2", "z"} <= set(ds.data_vars) and "eps" not in ds
    assert np.isfinite(ds["tau"].values).all()


def test_a_declaration_names_only_the_controllers_signals():
    class Bad:
        signals: ClassVar[dict[str, Recorded]] = {"tau": Recorded("the torque")}

    with pytest.raises(ConfigError, match=r"^controller Bad: signals names 'tau'; expected some of s, tau1, tau2, "
                                          r"eps"):
        recorded_signals(Bad)


def test_record_modes_norm_by_default_and_full_on_request():
    """HFNA declares record_modes = {"Khat": "norm"}: a run records Khat_norm; simulation.record_khat = true
    records K_hat itself (neuron x axis), whose Frobenius norm is the default run's Khat_norm (float32)."""
    import numpy as np

    import cftlab as cft

    base = ["simulation.t_end=0.05", "simulation.record_every=0.01"]
    norm = cft.simulate(cft.load_scenario("paper", base), progress=False).ds
    full = cft.simulate(cft.load_scenario("paper", [*base, "simulation.record_khat=true"]), progress=False).ds
    assert "Khat_norm" in norm and "Khat" not in norm
    assert full["Khat"].dims == ("time", "robot", "neuron", "axis") and "Khat_norm" not in full
    fro = np.sqrt((full["Khat"].values.astype(float) ** 2).sum(axis=(2, 3)))
    np.testing.assert_allclose(fro, norm["Khat_norm"].values, rtol=1e-6, atol=1e-7)
