"""Every bad input and fault we tried, through the command line, with its exact exit code and message.

The table of cases below is the source of ``docs/reliability.md``: this test runs every case and checks that
the file lists exactly these outcomes (regenerate it with ``CFTLAB_WRITE_RELIABILITY=1 pytest
tests/test_reliability.py``). Exit codes: 2 bad input (nothing written), 3 divergence, 4 ``summary`` of a
result that is not complete.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cftlab.cli import app

DOC = Path(__file__).resolve().parents[1] / "docs" / "reliability.md"
S = "--set"
# (description, arguments after 'cftlab' with {out} for the output directory, exit code, message fragment)
CASES: list[tuple[str, list[str], int, str]] = [
    ("unknown packaged scenario", ["run", "nosuch"], 2, "no packaged scenario of that name"),
    ("missing scenario file", ["run", "missing.toml"], 2, "does not exist"),
    ("scenario path is a directory", ["run", "."], 2, "is a directory"),
    ("unknown key", ["check", "paper", S, "controller.bogus=1"], 2, "controller.bogus = 1: unknown key"),
    ("unknown table", ["check", "paper", S, "bogus.x=1"], 2, "bogus = {'x': 1}: unknown key"),
    ("t_end not a number", ["check", "paper", S, 'simulation.t_end="long"'], 2, "simulation.t_end = 'long'"),
    ("t_end negative", ["check", "paper", S, "simulation.t_end=-1.0"], 2, "simulation.t_end = -1.0"),
    ("dt zero", ["check", "paper", S, "simulation.dt=0.0"], 2, "simulation.dt = 0.0"),
    ("t_end not a multiple of dt", ["check", "paper", S, "simulation.dt=0.0007"], 2, "whole multiple of dt"),
    ("record_every not a multiple of dt", ["check", "paper", S, "simulation.record_every=0.0001"], 2,
     "record_every = 0.0001: expected a whole multiple of dt"),
    ("record_every beyond t_end", ["check", "paper", S, "simulation.record_every=20.0"], 2, "expected <= t_end"),
    ("unknown integrator", ["check", "paper", S, 'simulation.integrator="rk45"'], 2, "simulation.integrator"),
    ("numpy backend", ["check", "paper", S, 'simulation.backend="numpy"'], 2, "the numpy engine was removed"),
    ("negative seed", ["check", "paper", S, "simulation.seed=-1"], 2, "simulation.seed = -1"),
    ("seed beyond 63 bits", ["run", "paper", "--seed", str(2**64), "--out", "{out}"], 2, "simulation.seed"),
    ("even exponent m3", ["check", "paper", S, "controller.m3=8"], 2, "controller.m3 = 8: expected a positive odd"),
    ("m4 >= n4", ["check", "paper", S, "controller.m4=9"], 2, "controller.m4 = 9: expected m4 < n4 = 9"),
    ("n4 >= 2 m4", ["check", "paper", S, "controller.n4=15"], 2, "controller.n4 = 15: expected n4 < 2*m4"),
    ("m3/n3 too small", ["check", "paper", S, "controller.m3=7"], 2, "controller.m3: m3/n3 = 7/5"),
    ("negative beta", ["check", "paper", S, "controller.beta=-1.0"], 2, "controller.beta"),
    ("beta list of wrong length", ["check", "paper", S, "controller.beta=[1.0, 2.0]"], 2, "2 values given"),
    ("zero boundary layer", ["check", "paper", S, "controller.boundary_layer=0.0"], 2, "controller.boundary_layer"),
    ("unknown sign mode", ["check", "paper", S, 'controller.sign="round"'], 2, "controller.sign = 'round'"),
    ("unknown controller", ["check", "paper", S, 'controller.kind="lqr"'], 2, "controller.kind = 'lqr'"),
    ("negative RBF width", ["check", "paper", S, "controller.rbf.width=-2.0"], 2, "expected a number > 0 or 'haykin'"),
    ("empty RBF range", ["check", "paper", S, "controller.rbf.center_range=[1.0, 1.0]"], 2, "center_range"),
    ("zero neurons", ["check", "paper", S, "controller.rbf.n_neurons=0"], 2, "controller.rbf.n_neurons = 0"),
    ("ntsm p/q out of range", ["check", "paper", S, 'controller.kind="ntsm"', S, "controller.ntsm.p=5", S,
                               "controller.ntsm.q=5"], 2, "controller.ntsm.p = 5"),
    ("ntsm even p", ["check", "paper", S, "controller.ntsm.p=8"], 2, "controller.ntsm.p = 8"),
    ("pd zero gain", ["check", "paper", S, "controller.pd.kp=0.0"], 2, "controller.pd.kp = 0.0"),
    ("observer m1 <= n1", ["check", "paper", S, "observer.m1=1"], 2, "observer.m1: m1/n1 = 1.0/1.0: expected m1 > n1"),
    ("observer m2 >= n2", ["check", "paper", S, "observer.m2=3"], 2, "observer.m2: m2/n2 = 3.0/2.0: expected m2 < n2"),
    ("observer two gains", ["check", "paper", S, "observer.sigma=[1.0, 2.0]"], 2, "observer.sigma"),
    ("negative varsigma", ["check", "paper", S, "observer.varsigma=-1.0"], 2, "observer.varsigma"),
    ("deadzone breakpoints swapped", ["check", "paper", S, "actuator.delta_l=1.0"], 2, "actuator.delta_l = 1.0"),
    ("deadzone slope reaches zero", ["check", "paper", S, "actuator.right=[0.2, 0.3, 0.0]"], 2,
     "actuator.right = [0.2, 0.3, 0.0]: the slope can reach zero"),
    ("zero saturation", ["check", "paper", S, "actuator.saturation=0.0"], 2, "actuator.saturation = 0.0"),
    ("disturbance of wrong length", ["run", "paper", S, "disturbance.amplitude=[0.1]", "--out", "{out}"], 2,
     "disturbance.amplitude"),
    ("offsets missing", ["check", "paper", S, "formation.offsets=[[0.0, 0.0]]"], 2, "1 offsets given"),
    ("offset of wrong dimension", ["check", "paper", S, "formation.offsets.0=[0.0]"], 2, "expected d = 2"),
    ("negative mass", ["run", "paper", S, "robots.true.m1=[-1.0]", "--out", "{out}"], 2, "robots.true.m1"),
    ("robot table of wrong length", ["check", "paper", S, "robots.true.m1=[1.0, 2.0]"], 2, "2 values given"),
    ("unknown robot model", ["check", "paper", S, 'robots.model="scara"'], 2, "robots.model = 'scara'"),
    ("three-link table for two-link", ["check", "paper", S, 'robots.model="three_link"'], 2,
     "robots.true.m3: required key is missing"),
    ("empty cluster", ["check", "paper", S, "graph.clusters.2=[]"], 2, "cluster 3 is empty"),
    ("fractional robot index", ["check", "paper", S, "graph.edges.0=[1.5, 2, 1.0]"], 2, "whole numbers"),
    ("Assumption 2 broken", ["check", "paper", S, "graph.edges.10=[1, 4, 2.0]"], 2, "Assumption 2 violated"),
    ("cluster graph cycle", ["check", "paper", S, "graph.edges.0=[4, 2, 1.0]", S, "graph.edges.11=[5, 1, -1.0]"],
     2, "Assumption"),
    ("no pinned robot", ["check", "paper", S, "graph.pinning=[[1, 1.0], [4, 1.0]]"], 2, "no robot of cluster 3"),
    ("one leader for three clusters", ["check", "paper", S, 'leaders=[{kind = "circle", radius = 1.0, omega = 0.5}]'],
     2, "1 leaders given for 3 clusters"),
    ("negative circle radius", ["check", "paper", S, "leaders.0.radius=-1.0"], 2, "leaders.0.radius = -1.0"),
    ("switching a leader kind", ["check", "paper", S, 'leaders.0.kind="sinusoid"'], 2, "set its whole table"),
    ("python leader without opt-in", ["run", "paper", S,
                                      'leaders.0={kind = "python", target = "no_such_mod_xyz:f"}', "--out", "{out}"],
     2, "asks to import and run"),
    ("plugin without opt-in", ["check", "paper", S, 'plugins=["no_such_mod_xyz"]'], 2, "asks to import and run"),
    ("initial range reversed", ["check", "paper", S, "initial.q=[5.0, -5.0]"], 2, "expected [low, high]"),
    ("override without =", ["check", "paper", S, "controller.beta"], 2, "expected key.path=value"),
    ("override list index out of range", ["check", "paper", S, "leaders.7.radius=1.0"], 2, "out of range"),
    ("bad --generate key", ["check", "paper", "--generate", "n_clusters=2,bogus=3"], 2, "unknown key 'bogus'"),
    ("records beyond memory", ["run", "paper", S, "simulation.dt=1e-9", S, "simulation.record_every=1e-9", S,
                               "simulation.t_end=1.0", "--out", "{out}"], 2, "GiB"),
    ("out is a file", ["run", "paper", "--out", "{file}"], 2, "cannot write there"),
    ("divergence", ["run", "paper", "--t-end", "1", "--dt", "0.01", S, "observer.sigma=[5000.0, 5000.0, 5000.0]",
                    "--out", "{out}"], 3, "simulation diverged at t ="),
    ("streamed divergence", ["run", "paper", "--stream", "--t-end", "0.5", "--dt", "5e-4", S,
                             "initial.qd=[-1000.0, 1000.0]",
                             "--out", "{out}"], 3, "simulation diverged at t ="),
    ("summary of a missing file", ["summary", "nothing.nc"], 2, "does not exist"),
    ("summary of a directory", ["summary", "."], 2, "is a directory"),
    ("animate to a .txt", ["animate", "nothing.nc", "--out", "a.txt"], 2, "expected a .gif or .mp4"),
    ("unknown update law", ["check", "paper", S, 'controller.update_law="gradient"'], 2,
     "controller.update_law = 'gradient'"),
    ("negative adaptation start", ["check", "paper", S, "controller.adapt_start=-1.0"], 2, "controller.adapt_start"),
    ("zero projection bound", ["check", "paper", S, "controller.khat_max=0.0"], 2, "controller.khat_max = 0.0"),
    ("learning grid not numbers", ["study", "learning", "paper-learning", "--alpha1", "1,fast", "--out", "{out}"],
     2, "--alpha1 = '1,fast': 'fast' is not a number"),
    ("learning grid negative", ["study", "learning", "paper-learning", "--beta", "-5", "--out", "{out}"], 2,
     "--beta = '-5': -5 is not a finite number >= 0"),
    ("learning grid repeated", ["study", "learning", "paper-learning", "--beta", "5,5", "--out", "{out}"], 2,
     "--beta = [5.0, 5.0]: a value is given twice"),
    ("atol names no state block", ["run", "paper", "--t-end", "0.1", S, 'simulation.integrator="bs3"', S,
                                   "simulation.atol={Kh = 1e-9}", "--out", "{out}"], 2,
     "simulation.atol: 'Kh' is not a state block"),
    ("min_step above max_step", ["check", "paper", S, 'simulation.integrator="bs3"', S, "simulation.max_step=1e-6", S,
                                 "simulation.min_step=1e-5"], 2, "simulation.min_step = 1e-05: expected < max_step"),
    ("python leader with an adaptive integrator", ["--allow-python", "check", "paper", S,
                                                   'simulation.integrator="dopri5"', S,
                                                   'leaders.0={kind = "python", target = "math:sin"}'], 2,
     "is tabulated at the stage times of a fixed step"),
    ("integrator with too many Chebyshev stages", ["check", "paper", S, 'simulation.integrator="rkc40"'], 2,
     "simulation.integrator = 'rkc40': expected one of 'rk4', 'heun', 'euler', 'rkc2'..'rkc20'"),
    ("initial rows of the wrong count", ["check", "paper", S, "initial.q=[[0.0, 0.0]]"], 2,
     "initial.q: 1 rows given for graph.n_robots = 10"),
    ("tolerance below round-off", ["run", "paper", "--t-end", "0.1", S, 'simulation.integrator="dopri5"', S,
                                   "simulation.rtol=1e-16", S, "simulation.atol=1e-20", S, "simulation.min_step=1e-7",
                                   "--out", "{out}"], 3, "integration stalled at t ="),
    ("convergence factor not above 1", ["converge", "paper", "--factor", "1", "--set", "simulation.t_end=0.1"], 2,
     "factor = 1.0: expected a number > 1"),
    ("unreachable Dask scheduler", ["sweep", "paper", "--samples", "1", "--seed", "0", "--scheduler",
                                    "tcp://127.0.0.1:1", "--out", "{out}"], 2, "cannot connect"),
]


def _run(args: list[str], tmp: Path) -> tuple[int, str, bool]:
    out = tmp / "out"
    f = tmp / "afile"
    f.write_text("x")
    argv = [a.replace("{out}", str(out)).replace("{file}", str(f)) for a in args]
    cwd = os.getcwd()
    os.chdir(tmp)
    try:
        r = CliRunner().invoke(app, [*argv, "--no-progress"] if argv[0] in ("run", "sweep", "study") else argv,
                               env={"COLUMNS": "300"})
    finally:
        os.chdir(cwd)
    leftover = out.exists() and "--stream" not in argv  # a streamed run keeps its partial file, by design
    return r.exit_code, " ".join(r.output.split()), leftover


def _table(rows: list[tuple[str, list[str], int, str]]) -> str:
    lines = ["# Reliability: every bad input and fault tried", "",
             "Generated by `tests/test_reliability.py` (which also checks that this file is current). Each row is",
             "run through the command line; the outcome is its exit code and the first line it prints. Exit codes:",
             "2 bad input (nothing written), 3 divergence (nothing written; a streamed run leaves",
             "`result.partial.nc`), 4 `summary` of a result that is not complete.", "",
             f"{len(rows)} cases.", "", "| # | input or fault | command | exit | message contains |",
             "|---|---|---|---|---|"]
    for k, (desc, args, code, frag) in enumerate(rows, 1):
        cmd = "cftlab " + " ".join(args).replace("|", "\\|")
        lines.append(f"| {k} | {desc} | `{cmd}` | {code} | {frag.replace('|', chr(92) + '|')} |")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(("desc", "args", "code", "frag"), CASES, ids=[c[0] for c in CASES])
def test_case(tmp_path, desc, args, code, frag):
    got, text, leftover = _run(args, tmp_path)
    assert got == code, f"{desc}: exit {got}, expected {code}: {text}"
    assert frag in text, f"{desc}: {frag!r} not in {text!r}"
    assert "Traceback" not in text
    assert not leftover, f"{desc}: the output directory was left behind"


def test_reliability_doc_is_current():
    assert len(CASES) >= 50
    text = _table(CASES)
    if os.environ.get("CFTLAB_WRITE_RELIABILITY") == "1":
        DOC.write_text(text)
    assert DOC.read_text() == text, "docs/reliability.md is stale: CFTLAB_WRITE_RELIABILITY=1 pytest " \
                                    "tests/test_reliability.py"
