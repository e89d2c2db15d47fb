"""``cftlab study learning``: the seeded, resumable alpha1 x beta grid of hfna against ft-no-compensation."""

import csv
import json

from typer.testing import CliRunner

from cftlab.cli import app

ARGS = ["study", "learning", "paper-learning", "--alpha1", "0,1000", "--beta", "5", "--samples", "2",
        "--set", "simulation.t_end=6.0", "--no-progress"]


def test_learning_study_grid_files_and_resume(tmp_path):
    out = tmp_path / "learn"
    r = CliRunner().invoke(app, [*ARGS, "--out", str(out)], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader((out / "learning.csv").open()))
    assert [(float(x["beta"]), float(x["alpha1"])) for x in rows] == [(5.0, 0.0), (5.0, 1000.0)]
    no_learning, learning = rows
    # alpha1 = 0: K_hat stays 0 and only the adaptive gain varpi_hat acts (measured: it alone cuts the error
    # ~20x at beta = 5 and keeps growing); alpha1 = 1000: the network learns F, another > 5x (paired seeds)
    assert float(learning["error_ratio"]) < 0.2
    assert float(learning["hfna_rms_error_after"]) < 0.2 * float(no_learning["hfna_rms_error_after"])
    assert float(no_learning["hfna_eps_ratio"]) == 1.0  # K_hat = 0: eps = F
    assert float(learning["hfna_eps_ratio"]) < 0.3
    assert float(no_learning["hfna_varpi_growth"]) > 0.1 > float(learning["hfna_varpi_growth"])
    assert no_learning["baseline_rms_error_after"] == learning["baseline_rms_error_after"]  # one baseline per beta
    assert (out / "learning.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (out / "learning.pdf").exists()
    assert len(list((out / "hfna" / "samples").glob("*.json"))) == 4
    assert not list(out.rglob("*.nc"))  # metrics only: no trajectories stored
    first = json.loads((out / "learning.json").read_text())
    assert first["sweeps"]["hfna"]["computed"] == 4 and first["sweeps"]["ft-no-compensation"]["computed"] == 2
    # resumed: nothing recomputed, same table
    r2 = CliRunner().invoke(app, [*ARGS, "--out", str(out)], env={"COLUMNS": "200"})
    assert r2.exit_code == 0, r2.output
    again = json.loads((out / "learning.json").read_text())
    assert again["sweeps"]["hfna"]["computed"] == 0 and again["sweeps"]["hfna"]["skipped"] == 4
    assert again["table"] == first["table"]


def test_learning_study_refuses_a_different_grid_in_the_same_directory(tmp_path):
    out = tmp_path / "learn"
    ok = CliRunner().invoke(app, [*ARGS[:4], "1000", *ARGS[5:], "--out", str(out)])
    assert ok.exit_code == 0, ok.output
    bad = CliRunner().invoke(app, [*ARGS, "--out", str(out)])
    assert bad.exit_code == 2 and "holds a different sweep" in bad.output

