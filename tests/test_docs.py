"""Documentation that cannot rot: README's Python tour runs, the benchmark records are complete and the
Performance page is generated from the newest one."""

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _hook(name: str):
    spec = importlib.util.spec_from_file_location(f"docs_hook_{name}", ROOT / "docs" / "hooks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_readme_is_a_front_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    assert ".venv/bin/python -m pytest -q -n auto" in text           # .ci/run runs this command
    assert ".venv/bin/python -m pytest -q -n auto" in (ROOT / ".ci" / "run").read_text()
    for link in [*re.findall(r"\]\(((?:docs|benchmarks)/[^)#]+)\)", text), "CHANGELOG.md"]:
        assert (ROOT / link).exists(), link


def test_readme_python_tour_runs(tmp_path, monkeypatch):
    """The Python block of README's five-minute tour, as written (figures to a non-interactive backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.close("all")   # the block draws into pyplot's current figure: not one another test left behind
    text = (ROOT / "README.md").read_text()
    block = text.split("### Python", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    assert ns["sc4"].graph.n_robots == 4 and len(ns["runs"]) == 3
    assert (tmp_path / "run.nc").is_file()
    plt.close("all")


def test_every_benchmark_record_has_its_provenance():
    files = sorted((ROOT / "benchmarks" / "results").glob("*.json"))
    assert len(files) >= 11
    for f in files:
        rec = json.loads(f.read_text())
        for key in ("benchmark", "commit", "commit_provenance", "date", "date_provenance", "figures", "source_text"):
            assert rec.get(key), (f.name, key)
        assert re.fullmatch(r"[0-9a-f]{40}", rec["commit"]), f.name
        for fig in rec["figures"]:
            assert fig["min_s"] <= fig["median_s"], (f.name, fig)
            assert f"{fig['min_s']:.4f}"[:5] in rec["source_text"] or fig.get("note"), (f.name, fig)


def test_the_performance_page_is_the_newest_record():
    perf = _hook("performance")
    path, rec = perf.newest_record()
    dates = [json.loads(f.read_text())["date"] for f in (ROOT / "benchmarks" / "results").glob("*.json")]
    assert rec["date"] == max(dates)
    page = perf.on_page_markdown("a\n" + perf.MARKER + "\nb", None, None, None)
    assert perf.MARKER not in page and path.name in page and rec["commit"][:12] in page
    paper = next(f for f in rec["figures"] if f["case"] == "paper")
    assert f"{paper['min_s']:.4g}" in page


def test_log_to_record_reads_both_formats(tmp_path):
    import subprocess
    import sys

    for rec_file in ("20261215T225934-149a0c8.json", "20261214T062239-a702e1f.json"):
        src = json.loads((ROOT / "benchmarks" / "results" / rec_file).read_text())
        log = tmp_path / "run.txt"
        log.write_text(src["source_text"])
        out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "log_to_record.py"), str(log), "--commit",
                              src["commit"], "--date", src["date"]], capture_output=True, text=True, check=True).stdout
        again = json.loads(out)
        assert again["figures"] == src["figures"] and again.get("targets") == src.get("targets")


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "docs" / "tutorials").glob("[0-9][0-9]_*.py")))
def test_tutorial_pages_show_their_figures(script):
    """Each tutorial writes the figures its page shows (the scripts themselves run in .ci/run, not here)."""
    text = (ROOT / "docs" / "tutorials" / script).read_text()
    shown = set(re.findall(r"\(figures/([\w.]+\.png)\)", text))
    written = {f"{n}.png" for n in re.findall(r"save\([^\n]*?\"(\w+)\"\)", text)}
    assert shown and shown == written, (shown, written)
