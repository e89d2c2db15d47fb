"""Every bad input and fault we tried, through the command line, with its exact exit code, its one-line message and
the files it leaves behind.

The cases below, the value-rule matrix and the list of dedicated tests (``DEDICATED``) are the source of
``docs/reliability.md``: ``test_reliability_doc_is_current`` checks that the file lists exactly these cases
(regenerate it with ``CFTLAB_WRITE_RELIABILITY=1 pytest tests/test_reliability.py``) and
``test_every_documented_case_has_a_test`` collects every test node the document names. Each case runs the real
entry point, ``cftlab.cli.main`` with ``standalone_mode=False`` (an unexpected exception fails the test instead of
being swallowed by a test runner), and checks that the working directory holds exactly what it held before
(plus a streamed run's partial file, where that is the promise). Exit codes: 2 bad input or an output that cannot
be written (nothing written), 3 divergence, 4 ``summary`` of a result that is not complete, 130 interrupted.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from .clitools import cli, tree

DOC = Path(__file__).resolve().parents[1] / "docs" / "reliability.md"
S = "--set"
# (description, arguments after 'cftlab' with {out} for the output directory, exit code, message fragment)
CASES: list[tuple[str, list[str], int, str]] = [
    ("unknown packaged scenario", ["run", "nosuch"], 2,
     "scenario 'nosuch': no packaged scenario of that name and no such file (packaged: "),
    ("missing scenario file", ["run", "missing.toml"], 2, "scenario file 'missing.toml' does not exist"),
    ("scenario path is a directory", ["run", "."], 2,
     "scenario '.' is a directory; expected a .toml file or a packaged name"),
    ("unknown key", ["check", "paper", S, "controller.bogus=1"], 2, "controller.bogus = 1: unknown key"),
    ("unknown table", ["check", "paper", S, "bogus.x=1"], 2, "bogus = {'x': 1}: unknown key"),
    ("t_end not a number", ["check", "paper", S, 'simulation.t_end="long"'], 2,
     "simulation.t_end = 'long': Input should be a valid number"),
    ("t_end negative", ["check", "paper", S, "simulation.t_end=-1.0"], 2,
     "simulation.t_end = -1.0: Input should be greater than 0"),
    ("dt zero", ["check", "paper", S, "simulation.dt=0.0"], 2, "simulation.dt = 0.0: Input should be greater than 0"),
    ("t_end not a multiple of dt", ["check", "paper", S, "simulation.dt=0.0007"], 2,
     "simulation: t_end = 15.0: expected a whole multiple of dt = 0.0007"),
    ("record_every not a multiple of dt", ["check", "paper", S, "simulation.record_every=0.0001"], 2,
     "record_every = 0.0001: expected a whole multiple of dt"),
    ("record_every beyond t_end", ["check", "paper", S, "simulation.record_every=20.0"], 2,
     "simulation.record_every = 20.0: expected <= t_end = 15.0"),
    ("unknown integrator", ["check", "paper", S, 'simulation.integrator="rk45"'], 2,
     "simulation.integrator = 'rk45': expected one of 'rk4', 'heun', 'euler', 'rkc2'..'rkc20' (fixed step)"),
    ("numpy backend", ["check", "paper", S, 'simulation.backend="numpy"'], 2,
     "simulation.backend = 'numpy': the numpy engine was removed"),
    ("negative seed", ["check", "paper", S, "simulation.seed=-1"], 2,
     "simulation.seed = -1: Input should be greater than or equal to 0"),
    ("seed beyond 63 bits", ["run", "paper", "--seed", str(2**64), "--out", "{out}"], 2,
     "simulation.seed = 18446744073709551616: Input should be less than 9223372036854775808"),
    ("even exponent m3", ["check", "paper", S, "controller.m3=8"], 2, "controller.m3 = 8: expected a positive odd"),
    ("m4 >= n4", ["check", "paper", S, "controller.m4=9"], 2, "controller.m4 = 9: expected m4 < n4 = 9"),
    ("n4 >= 2 m4", ["check", "paper", S, "controller.n4=15"], 2, "controller.n4 = 15: expected n4 < 2*m4"),
    ("m3/n3 too small", ["check", "paper", S, "controller.m3=7"], 2, "controller.m3: m3/n3 = 7/5"),
    ("negative beta", ["check", "paper", S, "controller.beta=-1.0"], 2,
     "controller.beta = -1.0: Input should be greater than or equal to 0"),
    ("beta list of wrong length", ["check", "paper", S, "controller.beta=[1.0, 2.0]"], 2,
     "controller.beta: 2 values given; expected a number or 10 values"),
    ("zero boundary layer", ["check", "paper", S, "controller.boundary_layer=0.0"], 2,
     "controller.boundary_layer = 0.0: Input should be greater than 0"),
    ("unknown sign mode", ["check", "paper", S, 'controller.sign="round"'], 2,
     "controller.sign = 'round': Input should be 'tanh', 'sat' or 'sign'"),
    ("unknown controller", ["check", "paper", S, 'controller.kind="lqr"'], 2,
     "controller.kind = 'lqr': unknown controller (known: hfna, "),
    ("negative RBF width", ["check", "paper", S, "controller.rbf.width=-2.0"], 2,
     "controller.rbf.width = -2.0: expected a number > 0 or 'haykin'"),
    ("empty RBF range", ["check", "paper", S, "controller.rbf.center_range=[1.0, 1.0]"], 2,
     "controller.rbf.center_range = [1.0, 1.0]: expected [low, high] with low < high"),
    ("zero neurons", ["check", "paper", S, "controller.rbf.n_neurons=0"], 2,
     "controller.rbf.n_neurons = 0: Input should be greater than 0"),
    ("ntsm p/q out of range", ["check", "paper", S, 'controller.kind="ntsm"', S, "controller.ntsm.p=5", S,
                               "controller.ntsm.q=5"], 2, "controller.ntsm.p = 5: expected 1 < p/q < 2 (q = 5"),
    ("ntsm even p", ["check", "paper", S, "controller.ntsm.p=8"], 2,
     "controller.ntsm.p = 8: expected a positive odd integer"),
    ("pd zero gain", ["check", "paper", S, "controller.pd.kp=0.0"], 2,
     "controller.pd.kp = 0.0: Input should be greater than 0"),
    ("observer m1 <= n1", ["check", "paper", S, "observer.m1=1"], 2, "observer.m1: m1/n1 = 1.0/1.0: expected m1 > n1"),
    ("observer m2 >= n2", ["check", "paper", S, "observer.m2=3"], 2, "observer.m2: m2/n2 = 3.0/2.0: expected m2 < n2"),
    ("observer two gains", ["check", "paper", S, "observer.sigma=[1.0, 2.0]"], 2,
     "observer.sigma = [1.0, 2.0]: List should have at least 3 items after validation, not 2"),
    ("negative varsigma", ["check", "paper", S, "observer.varsigma=-1.0"], 2,
     "observer.varsigma = -1.0: Input should be greater than or equal to 0"),
    ("deadzone breakpoints swapped", ["check", "paper", S, "actuator.delta_l=1.0"], 2,
     "actuator.delta_l = 1.0: expected delta_l <= delta_h = 0.5"),
    ("deadzone slope reaches zero", ["check", "paper", S, "actuator.right=[0.2, 0.3, 0.0]"], 2,
     "actuator.right = [0.2, 0.3, 0.0]: the slope can reach zero"),
    ("zero saturation", ["check", "paper", S, "actuator.saturation=0.0"], 2,
     "actuator.saturation = 0.0: Input should be greater than 0"),
    ("disturbance of wrong length", ["run", "paper", S, "disturbance.amplitude=[0.1]", "--out", "{out}"], 2,
     "disturbance.amplitude = [0.1]: expected d = 2 values (one per joint of robots.model = 'two_link')"),
    ("offsets missing", ["check", "paper", S, "formation.offsets=[[0.0, 0.0]]"], 2,
     "formation.offsets: 1 offsets given for graph.n_robots = 10; expected one offset per robot"),
    ("offset of wrong dimension", ["check", "paper", S, "formation.offsets.0=[0.0]"], 2,
     "formation.offsets.0 = [0.0]: expected d = 2 values"),
    ("negative mass", ["run", "paper", S, "robots.true.m1=[-1.0]", "--out", "{out}"], 2,
     "robots.true.m1 = -1.0 for robot 1: expected a finite value > 0"),
    ("robot table of wrong length", ["check", "paper", S, "robots.true.m1=[1.0, 2.0]"], 2,
     "robots.true.m1: 2 values given; expected 1 or graph.n_robots = 10"),
    ("unknown robot model", ["check", "paper", S, 'robots.model="scara"'], 2,
     "robots.model = 'scara': unknown robot model (known: three_link, two_link, urdf)"),
    ("three-link table for two-link", ["check", "paper", S, 'robots.model="three_link"'], 2,
     "robots.true.m3: required key is missing"),
    ("empty cluster", ["check", "paper", S, "graph.clusters.2=[]"], 2,
     "graph.clusters.2: cluster 3 is empty; every cluster needs a robot"),
    ("fractional robot index", ["check", "paper", S, "graph.edges.0=[1.5, 2, 1.0]"], 2,
     "graph.edges.0 = [1.5, 2, 1.0]: robot indices must be whole numbers"),
    ("Assumption 2 broken", ["check", "paper", S, "graph.edges.10=[1, 4, 2.0]"], 2,
     "Assumption 2 violated: robot 4 (cluster 2) has sum_(j in cluster 1) l_ij = -1, expected 0"),
    ("cluster graph cycle", ["check", "paper", S, "graph.edges.0=[4, 2, 1.0]", S, "graph.edges.11=[5, 1, -1.0]"],
     2, "Assumption 1 violated: the cluster graph has a cycle through clusters 1 -> 2 -> 1"),
    ("no pinned robot", ["check", "paper", S, "graph.pinning=[[1, 1.0], [4, 1.0]]"], 2,
     "Assumption 1 violated: no robot of cluster 3 is pinned to its leader (all b_i = 0)"),
    ("one leader for three clusters", ["check", "paper", S, 'leaders=[{kind = "circle", radius = 1.0, omega = 0.5}]'],
     2, "leaders: 1 leaders given for 3 clusters; expected one leader per cluster"),
    ("negative circle radius", ["check", "paper", S, "leaders.0.radius=-1.0"], 2,
     "leaders.0.radius = -1.0: Input should be greater than 0"),
    ("switching a leader kind", ["check", "paper", S, 'leaders.0.kind="sinusoid"'], 2,
     "leaders.0.amplitude: required key is missing (and 4 more problems); to switch a leader's kind, set its whole "
     "table"),
    ("python leader without opt-in", ["run", "paper", S,
                                      'leaders.0={kind = "python", target = "no_such_mod_xyz:f"}', "--out", "{out}"],
     2,
     "leaders.0.target = 'no_such_mod_xyz:f': the scenario asks to import and run this Python code"),
    ("plugin without opt-in", ["check", "paper", S, 'plugins=["no_such_mod_xyz"]'], 2,
     "plugins.0 = 'no_such_mod_xyz': the scenario asks to import and run this Python code"),
    ("initial range reversed", ["check", "paper", S, "initial.q=[5.0, -5.0]"], 2,
     "initial.q = [5.0, -5.0]: expected [low, high] with low <= high"),
    ("override without =", ["check", "paper", S, "controller.beta"], 2,
     "--set: 'controller.beta': expected key.path=value"),
    ("override list index out of range", ["check", "paper", S, "leaders.7.radius=1.0"], 2,
     "leaders.7: list index '7' out of range (length 3)"),
    ("bad --generate key", ["check", "paper", "--generate", "n_clusters=2,bogus=3"], 2,
     "--generate: unknown key 'bogus' (expected n_clusters, "),
    ("records beyond memory", ["run", "paper", S, "simulation.dt=1e-9", S, "simulation.record_every=1e-9", S,
                               "simulation.t_end=1.0", "--out", "{out}"], 2,
     "GiB (1,000,000,001 recorded times x 10 robots x 1 sample(s)), more than the"),
    ("out is a file", ["run", "paper", "--out", "{file}"], 2,
     "--out = '{file}': cannot write there (it exists and is not a directory)"),
    ("divergence", ["run", "paper", "--t-end", "1", "--dt", "0.01", S, "observer.sigma=[5000.0, 5000.0, 5000.0]",
                    "--out", "{out}"], 3, "simulation diverged at t = 0.01 s (seed 0): qd of robot 2 is not finite"),
    ("streamed divergence", ["run", "paper", "--stream", "--t-end", "0.5", "--dt", "5e-4", S,
                             "initial.qd=[-1000.0, 1000.0]",
                             "--out", "{out}"], 3,
     "s (seed 0): q of robot 1 is not finite (component 0)"),
    ("summary of a missing file", ["summary", "nothing.nc"], 2, "result file 'nothing.nc' does not exist"),
    ("summary of a directory", ["summary", "."], 2, "result file '.' is a directory; expected a result.nc file"),
    ("animate to a .txt", ["animate", "nothing.nc", "--out", "a.txt"], 2,
     "--out = 'a.txt': expected a .gif or .mp4 file name"),
    ("unknown update law", ["check", "paper", S, 'controller.update_law="gradient"'], 2,
     "controller.update_law = 'gradient': Input should be 'paper' or 'lyapunov'"),
    ("negative adaptation start", ["check", "paper", S, "controller.adapt_start=-1.0"], 2,
     "controller.adapt_start = -1.0: Input should be greater than or equal to 0"),
    ("zero projection bound", ["check", "paper", S, "controller.khat_max=0.0"], 2,
     "controller.khat_max = 0.0: Input should be greater than 0"),
    ("learning grid not numbers", ["study", "learning", "paper-learning", "--alpha1", "1,fast", "--out", "{out}"],
     2, "--alpha1 = '1,fast': 'fast' is not a number"),
    ("learning grid negative", ["study", "learning", "paper-learning", "--beta", "-5", "--out", "{out}"], 2,
     "--beta = '-5': -5 is not a finite number >= 0"),
    ("learning grid repeated", ["study", "learning", "paper-learning", "--beta", "5,5", "--out", "{out}"], 2,
     "--beta = [5.0, 5.0]: a value is given twice"),
    ("atol names no state block", ["run", "paper", "--t-end", "0.1", S, 'simulation.integrator="bs3"', S,
                                   "simulation.atol={Kh = 1e-9}", "--out", "{out}"], 2,
     "simulation.atol: 'Kh' is not a state block (blocks: q, qd, xi, Khat, varpi)"),
    ("min_step above max_step", ["check", "paper", S, 'simulation.integrator="bs3"', S, "simulation.max_step=1e-6", S,
                                 "simulation.min_step=1e-5"], 2, "simulation.min_step = 1e-05: expected < max_step"),
    ("python leader with an adaptive integrator", ["--allow-python", "check", "paper", S,
                                                   'simulation.integrator="dopri5"', S,
                                                   'leaders.0={kind = "python", target = "math:sin"}'], 2,
     "leaders.0.kind = 'python' is tabulated at the stage times of a fixed step; use a fixed-step "
     "integrator"),
    ("integrator with too many Chebyshev stages", ["check", "paper", S, 'simulation.integrator="rkc40"'], 2,
     "simulation.integrator = 'rkc40': expected one of 'rk4', 'heun', 'euler', 'rkc2'..'rkc20'"),
    ("initial rows of the wrong count", ["check", "paper", S, "initial.q=[[0.0, 0.0]]"], 2,
     "initial.q: 1 rows given for graph.n_robots = 10"),
    ("tolerance below round-off", ["run", "paper", "--t-end", "0.1", S, 'simulation.integrator="dopri5"', S,
                                   "simulation.rtol=1e-16", S, "simulation.atol=1e-20", S, "simulation.min_step=1e-7",
                                   "--out", "{out}"], 3,
     "integration stalled at t = 0 s (seed 0): the step size fell below simulation.min_step = 1e-07 s"),
    ("convergence factor not above 1", ["converge", "paper", "--factor", "1", "--set", "simulation.t_end=0.1"], 2,
     "factor = 1.0: expected a number > 1"),
    ("unreachable Dask scheduler", ["sweep", "paper", "--samples", "1", "--seed", "0", "--scheduler",
                                    "tcp://127.0.0.1:1", "--out", "{out}"], 2,
     "--scheduler = 'tcp://127.0.0.1:1': cannot connect"),
]


TWO63 = str(2**63)
# issue 28: cases found by the second audit ({result}: a finished result.nc, {sweep}: a finished one-sample sweep)
CASES += [
    ("record_every does not divide t_end", ["check", "paper", S, "simulation.t_end=0.5", S,
                                            "simulation.record_every=0.3"], 2,
     "simulation.record_every = 0.3: expected a divisor of simulation.t_end = 0.5"),
    ("record_every does not divide t_end (run)", ["run", "paper", "--t-end", "0.05", S, "simulation.record_every=0.02",
                                                  "--out", "{out}"], 2,
     "simulation.record_every = 0.02: expected a divisor of simulation.t_end = 0.05"),
    ("compare --out is a file (checked before 100,000 runs)", ["compare", "paper", "--seeds", "0-99999", "--out",
                                                                "{file}"], 2,
     "--out = '{file}': cannot write there (it exists and is not a directory)"),
    ("compare --out under a file", ["compare", "paper", "--out", "{file}/sub"], 2,
     "--out = '{file}/sub': cannot write there ('{file}' is not a directory)"),
    ("sweep --out is a file (checked before 100,000 samples)", ["sweep", "paper", "--samples", "100000", "--out",
                                                                 "{file}"], 2,
     "--out = '{file}': cannot write there (it exists and is not a directory)"),
    ("converge --out is a file (checked before a 10,000 s run)", ["converge", "paper", S, "simulation.t_end=10000.0",
                                                                   "--out", "{file}"], 2,
     "--out = '{file}': cannot write there (it exists and is not a directory)"),
    ("figures --out is a file", ["figures", "{result}", "--out", "{file}"], 2,
     "--out = '{file}': cannot write there (it exists and is not a directory)"),
    ("rerun --out is a file", ["rerun", "{sweep}", "0", "--out", "{file}"], 2,
     "--out = '{file}': cannot write there (it exists and is not a directory)"),
    ("rerun --out holds a result", ["rerun", "{sweep}", "0", "--out", "{resultdir}"], 2,
     "the directory already holds a result; choose another --out"),
    ("study fixed-time --out is a file", ["study", "fixed-time", "paper", "--out", "{file}"], 2,
     "--out = '{file}': cannot write there (it exists and is not a directory)"),
    ("study learning --out is a file", ["study", "learning", "paper-learning", "--out", "{file}"], 2,
     "--out = '{file}': cannot write there (it exists and is not a directory)"),
    ("study robustness --out is a file", ["study", "robustness", "paper", "--out", "{file}"], 2,
     "--out = '{file}': cannot write there (it exists and is not a directory)"),
    ("Dask scheduler address of an unknown scheme", ["sweep", "paper", "--scheduler", "garbage://x", "--out", "{out}"],
     2, "--scheduler = 'garbage://x': expected a Dask scheduler address scheme://host:port"),
    ("Dask scheduler address without a port", ["sweep", "paper", "--scheduler", "tcp://localhost", "--out", "{out}"],
     2, "--scheduler = 'tcp://localhost': expected a Dask scheduler address scheme://host:port"),
    ("Dask scheduler address for a study", ["study", "learning", "paper-learning", "--scheduler", "garbage://x",
                                            "--out", "{out}"], 2,
     "--scheduler = 'garbage://x': expected a Dask scheduler address"),
    ("converge negative seed", ["converge", "paper", "--seed", "-1"], 2,
     "--seed = -1: expected an integer 0 <= seed < 2**63"),
    ("converge seed of 64 bits", ["converge", "paper", "--seed", str(2**64)], 2,
     f"--seed = {2**64}: expected an integer 0 <= seed < 2**63"),
    ("converge seed 2**63", ["converge", "paper", "--seed", TWO63], 2,
     f"--seed = {TWO63}: expected an integer 0 <= seed < 2**63"),
    ("sweep negative seed", ["sweep", "paper", "--seed", "-1", "--out", "{out}"], 2,
     "--seed = -1: expected an integer 0 <= seed < 2**63"),
    ("study seed of 64 bits", ["study", "robustness", "paper", "--seed", str(2**64), "--out", "{out}"], 2,
     f"--seed = {2**64}: expected an integer 0 <= seed < 2**63"),
    ("compare seeds beyond memory", ["compare", "paper", "--seeds", "0-99999999999", "--out", "{out}"], 2,
     "--seeds = '0-99999999999': 100,000,000,000 seeds; expected at most 100,000"),
    ("claims samples beyond memory", ["claims", "--samples", "99999999999", "--out", "{out}"], 2,
     "--samples = 99999999999: expected 1 <= samples <= 100,000"),
    ("compare seed of 64 bits", ["compare", "paper", "--seeds", str(2**64), "--out", "{out}"], 2,
     f"--seeds = '{2**64}': seed {2**64} is not below 2**63"),
    ("claims seed of 64 bits", ["claims", "--seed", str(2**64), "--out", "{out}"], 2,
     f"--seed = {2**64}: expected an integer 0 <= seed < 2**63"),
    ("compare seeds reversed", ["compare", "paper", "--seeds", "9-0", "--out", "{out}"], 2,
     "--seeds = '9-0': expected e.g. 0-9 or 1,4,7"),
    ("compare seeds not numbers", ["compare", "paper", "--seeds", "a-b", "--out", "{out}"], 2,
     "--seeds = 'a-b': expected e.g. 0-9 or 1,4,7"),
    ("robustness loss 1 (validated before anything runs)", ["study", "robustness", "paper", "--loss", "1.0", "--out",
                                                            "{out}"], 2,
     "--loss = 1: Input should be less than 1 (as packet_loss.p = 1)"),
    ("robustness loss above 1", ["study", "robustness", "paper", "--loss", "0.1,1.5", "--out", "{out}"], 2,
     "--loss = 1.5: Input should be less than 1 (as packet_loss.p = 1.5)"),
    ("robustness zero delay", ["study", "robustness", "paper", "--delay", "0", "--out", "{out}"], 2,
     "--delay = [0.0]: expected values > 0"),
    ("robustness unknown controller", ["study", "robustness", "paper", "--controllers", "hfna,lqr", "--out", "{out}"],
     2, "--controllers: 'lqr' is not a controller kind"),
    ("python leader builtins:input without opt-in", ["check", "paper", S,
                                                     'leaders.0={kind = "python", target = "builtins:input"}'], 2,
     "leaders.0.target = 'builtins:input': the scenario asks to import and run this Python code"),
    ("python leader sys:exit without opt-in", ["run", "paper", S, 'leaders.0={kind = "python", target = "sys:exit"}',
                                               "--out", "{out}"], 2,
     "leaders.0.target = 'sys:exit': the scenario asks to import and run this Python code"),
    ("python leader os:system without opt-in", ["check", "paper", S,
                                                'leaders.0={kind = "python", target = "os:system"}'], 2,
     "leaders.0.target = 'os:system': the scenario asks to import and run this Python code"),
    ("rtol of 1000", ["check", "paper", S, "simulation.rtol=1000.0"], 2,
     "simulation.rtol = 1000.0: Input should be less than 1"),
    ("rtol of exactly 1", ["check", "paper", S, "simulation.rtol=1.0"], 2,
     "simulation.rtol = 1.0: Input should be less than 1"),
    ("rerun of a directory that is no sweep", ["rerun", "{out}", "0"], 2, "sweep.json' does not exist"),
    ("rerun sample out of range", ["rerun", "{sweep}", "99"], 2, "sample = 99: expected 0..0"),
    ("summary of a file that is not NetCDF", ["summary", "{file}"], 2, "is not a readable NetCDF file"),
    ("figures of a file that is not NetCDF", ["figures", "{file}", "--no-fig11"], 2, "is not a readable NetCDF file"),
    ("animate of a file that is not NetCDF", ["animate", "{file}", "--out", "{out}/a.gif"], 2,
     "is not a readable NetCDF file"),
    ("animate with no frames", ["animate", "{result}", "--frames", "1", "--out", "{out}/a.gif"], 2,
     "--fps = 20, --frames = 1: expected fps >= 1 and frames >= 2"),
    ("animate into a directory under a file", ["animate", "{result}", "--out", "{file}/a.gif"], 2,
     "--out's directory = '{file}': cannot write there (it exists and is not a directory)"),
    ("figures baseline missing", ["figures", "{result}", "--baseline", "nothing.nc", "--out", "{out}"], 2,
     "result file 'nothing.nc' does not exist"),
    ("streamed records beyond the free disk", ["run", "paper", "--stream", S, "simulation.dt=1e-9", S,
                                               "simulation.record_every=1e-9", S, "simulation.t_end=1.0", "--out",
                                               "{out}"], 2,
     "--stream: the streamed result needs at least"),
    ("controller period not a multiple of dt", ["check", "paper", S, "controller.period=0.0007"], 2,
     "controller.period = 0.0007: expected a whole multiple of simulation.dt = 0.0005"),
    ("sampled controller with an adaptive integrator", ["check", "paper", S, "controller.period=0.001", S,
                                                        'simulation.integrator="dopri5"'], 2,
     "controller.period = 0.001: a sampled layer needs a fixed-step integrator"),
    ("observer period not a multiple of dt", ["check", "paper", S, "observer.period=0.0012"], 2,
     "observer.period = 0.0012: expected a whole multiple of simulation.dt = 0.0005"),
    ("computation delay without a period", ["check", "paper", S, "controller.delay=true"], 2,
     "controller.delay = true: a computation delay needs a sampled controller"),
    ("encoders without a sampled controller", ["check", "paper", S, "sensors.resolution=0.001"], 2,
     "sensors: encoders are read at the controller's samples: set controller.period"),
    ("encoder resolutions of the wrong length", ["check", "paper", S, "controller.period=0.001", S,
                                                 "sensors.resolution=[0.001, 0.001, 0.001]"], 2,
     "sensors.resolution = [0.001, 0.001, 0.001]: expected one value or d = 2 values"),
    ("effort limits of a robot without them", ["check", "paper", S, 'actuator.saturation="effort_limits"'], 2,
     "actuator.saturation = \"effort_limits\": robots.model = 'two_link' gives no effort limit"),
    ("saturation limits of the wrong length", ["check", "paper", S, "actuator.saturation=[10.0, 10.0, 10.0]"], 2,
     "actuator.saturation = [10.0, 10.0, 10.0]: expected one limit or d = 2 limits"),
    ("unknown command", ["simulate", "paper"], 2, "No such command 'simulate'"),
    ("unknown option", ["run", "paper", "--frobnicate"], 2, "No such option: --frobnicate"),
    ("option value not a number", ["run", "paper", "--seed", "abc"], 2, "Invalid value for '--seed'"),
]

# (key, kind): the value rules of scalar keys, each tried with a string, NaN, infinity, a negative number, zero and a
# boolean through `cftlab check paper --set key=value`; kind says which rule the message must name
VALUE_KEYS: list[tuple[str, str]] = [
    *[(f"simulation.{k}", "pos") for k in ("t_end", "dt", "record_every", "min_step", "atol")],
    *[(f"observer.{k}", "pos") for k in ("m1", "n1", "m2", "n2")], ("observer.varsigma", "nonneg"),
    ("robots.g", "num"), ("actuator.delta_l", "num"),
    *[(f"controller.{k}", "pos") for k in ("sigma0", "eta0", "sigma4", "eta4", "boundary_layer")],
    *[(f"controller.{k}", "int") for k in ("m3", "n3", "m4", "n4")],
    *[(f"controller.{k}", "nonneg") for k in ("beta", "alpha1", "alpha2", "leakage", "adapt_start")],
    ("controller.rbf.n_neurons", "int"), ("controller.rbf.width", "width"),
    ("controller.ntsm.gamma", "pos"), ("controller.ntsm.p", "int"), ("controller.ntsm.q", "int"),
    ("controller.ntsm.k", "nonneg"), ("controller.pd.kp", "pos"), ("controller.pd.kd", "pos"),
    ("leaders.0.radius", "pos"), ("leaders.0.omega", "num"), ("leaders.0.phase", "num"),
    ("graph.n_robots", "int"),
]
VALUES = {"string": ('"abc"', "'abc'"), "nan": ("nan", "nan"), "inf": ("inf", "inf"), "negative": ("-1.0", "-1.0"),
          "zero": ("0.0", "0.0"), "boolean": ("true", "True")}


def _rule(kind: str, value: str) -> str | None:
    """The rule the message must state for ``kind`` and ``value`` (None: the value is valid for this key)."""
    if kind == "width":
        return "expected a number > 0 or 'haykin'"
    if kind == "int":
        return "Input should be a valid integer"
    if value in ("string", "boolean"):
        return "Input should be a valid number"
    if value in ("nan", "inf"):
        return "Input should be a finite number"
    if kind == "pos" and value in ("negative", "zero"):
        return "Input should be greater than 0"
    if kind == "nonneg" and value == "negative":
        return "Input should be greater than or equal to 0"
    return None


VALUE_CASES = [(key, value, _rule(kind, value)) for key, kind in VALUE_KEYS for value in VALUES
               if _rule(kind, value) is not None]

# cases checked by a dedicated test: (case, promised outcome, test node id)
F = "tests/test_reliability_files.py"
B = "tests/test_bad_input.py"
R = "tests/test_run_dir.py"
A = f"{F}::test_result_attribute_problems_are_one_line"
M = f"{F}::test_damaged_sweep_manifest_is_one_line"
KC = "tests/test_kernel_cache.py"
V = "tests/test_view.py"
VE = f"{V}::test_errors_are_one_line_with_exit_codes"
DEDICATED: list[tuple[str, str, str]] = [
    ("kernel cache: two configurations of the loop (another law bound) in one cache", "each compiles once into its "
     "own directory and loads its own entries; the cache holds numba's tagged entries only, no source",
     f"{KC}::test_each_configuration_has_its_own_entries_and_the_cache_holds_no_source"),
    ("kernel cache: a truncated numba entry (.nbi, .nbc)", "never unpickled; compiled again with one warning line; "
     "the next process loads the new entry silently",
     f"{KC}::test_a_damaged_numba_entry_is_never_unpickled_and_compiles_again[truncate]"),
    ("kernel cache: random bytes in a numba entry", "the same",
     f"{KC}::test_a_damaged_numba_entry_is_never_unpickled_and_compiles_again[random]"),
    ("kernel cache: a valid pickle that runs code when loaded, put in place of an entry", "never unpickled (its "
     "HMAC tag fails); compiled again with one warning line",
     f"{KC}::test_a_damaged_numba_entry_is_never_unpickled_and_compiles_again[foreign]"),
    ("kernel cache: entries written under another secret (CFTLAB_CACHE_SECRET)", "compiled again, one warning line",
     f"{KC}::test_entries_written_under_another_secret_compile_again"),
    ("kernel cache: the cache directory is under a file (or cannot be written)", "a temporary directory for the "
     "process, one warning line naming the directory and CFTLAB_CACHE_DIR; the run completes",
     f"{KC}::test_an_unusable_cache_directory_falls_back_to_a_temporary_one"),
    ("kernel cache: a docstring, comment or unrelated function edited next to a law", "same key: nothing recompiles; "
     "an edit to the law or a constant it reads changes the key",
     f"{KC}::test_key_ignores_docstrings_comments_and_unrelated_code_and_follows_called_code"),
    ("kernel cache: a helper module a law imports is edited", "the key changes (no stale kernel)",
     f"{KC}::test_key_follows_a_helper_module_the_law_imports"),
    ("URDF: a mimic joint whose master is actuated", "one line naming both joints and the way out (lock the master); "
     "it was welded at angle 0", "tests/test_urdf.py::test_a_mimic_of_an_actuated_joint_is_an_error"),
    ("result naming a python leader: summary, animate, figures --no-fig11 with CFTLAB_ALLOW_PYTHON=1",
     "exit 0, the module (which records its import) is never imported; Fig. 11 without the opt-in: exit 2 naming "
     "the module; with it: says which module it imports",
     f"{B}::test_result_naming_python_code_never_runs_it[leader]"),
    ("result naming a plugin: the same commands", "the same outcomes",
     f"{B}::test_result_naming_python_code_never_runs_it[plugin]"),
    ("sweep.json naming a plugin: rerun without the opt-in", "exit 2 naming the module and --allow-python; never "
     "imported", f"{F}::test_rerun_of_a_sweep_naming_python_code_needs_the_opt_in"),
    ("sweep.json naming a plugin: rerun with --allow-python", "says which module it imports before importing it",
     f"{F}::test_rerun_of_a_sweep_naming_python_code_needs_the_opt_in"),
    ("python leader builtins:input in a result (figures with the opt-in)", "never called: data names no callable "
     "that runs without the opt-in; exit 2", f"{F}::test_result_naming_builtins_input_never_calls_it"),
    ("a plugin that registers the packaged name hfna", "exit 2: 'controller kind = 'hfna': already registered by "
     "cftlab...; a plugin cannot replace a packaged kind'; hfna unchanged",
     f"{F}::test_plugin_cannot_replace_a_packaged_kind[controller]"),
    ("a plugin that registers the packaged leader kind circle", "refused the same way",
     f"{F}::test_plugin_cannot_replace_a_packaged_kind[leader]"),
    ("run --force --figures with figures/ a symbolic link", "exit 2 before simulating; the link's target is untouched",
     f"{F}::test_symlinked_figures_is_never_followed"),
    ("compare.png a symbolic link to a user's file", "the link is replaced, the user's file untouched (compare, "
     "studies: every output renamed into place)", f"{F}::test_study_and_sweep_outputs_never_follow_links"),
    ("a sweep whose samples/ is a symbolic link", "exit 2 before anything is written",
     f"{F}::test_study_and_sweep_outputs_never_follow_links"),
    ("figures with the default figures/ a symbolic link", "exit 2; nothing written through the link",
     f"{F}::test_symlinked_figures_is_never_followed"),
    ("run --force: a file of the user's in the run directory and in figures/", "kept; only the files listed in "
     ".cftlab-outputs.json are replaced or removed", f"{F}::test_force_deletes_only_files_cftlab_listed"),
    ("run --force: a listed figure replaced by a symbolic link", "the link and its target are kept",
     f"{F}::test_force_deletes_only_files_cftlab_listed"),
    ("run --force: stale figures of the previous run (no --figures now)", "removed (they were cftlab's, listed)",
     f"{R}::test_existing_result_needs_force_and_only_cftlabs_stale_files_go"),
    ("run --force that diverges (exit 3)", "the previous run's result, summary and figures are byte for byte as "
     "they were", f"{F}::test_failed_force_rerun_leaves_the_previous_run_as_it_was"),
    ("run --force that is refused (bad input, exit 2)", "the previous run's files as they were",
     f"{F}::test_failed_force_rerun_leaves_the_previous_run_as_it_was"),
    ("result.nc edited after writing (a variable changed, sealed checksum kept)", "summary, figures, animate: exit 2 "
     "'do not match the checksum'", f"{F}::test_edited_result_fails_its_checksum"),
    ("result.nc with random 2 kB patches at five offsets", "exit 2 (unreadable or checksum), or exit 0 with data "
     "identical to the original; never different numbers", f"{F}::test_random_patches_are_never_silently_accepted"),
    ("result without a checksum (older file)", "read with one warning line saying it is not verified",
     f"{F}::test_result_without_checksum_warns"),
    ("result whose seed attribute is 'abc'", "summary: exit 2 'the attribute seed = 'abc': expected an integer'",
     f"{A}[seed-abc]"),
    ("result whose seed attribute is -3", "exit 2, the same rule", f"{A}[seed-neg]"),
    ("result whose seed attribute is 1.5", "exit 2, the same rule", f"{A}[seed-frac]"),
    ("result whose dt attribute is 'x'", "exit 2 'the attribute dt = 'x': expected a number'",
     f"{A}[dt-str]"),
    ("result whose last_time attribute is 'x' (status diverged)", "exit 2 naming the attribute",
     f"{A}[last_time-str]"),
    ("result whose format attribute is missing", "exit 2 'is not a cftlab result'",
     f"{A}[format-missing]"),
    ("result whose scenario_toml is a TOML list", "figures: exit 2 naming scenario_toml",
     f"{A}[toml-garbage]"),
    ("truncated result.nc", "summary, figures, animate: exit 2 'is not a readable NetCDF file'",
     f"{F}::test_truncated_result_is_one_line"),
    ("sweep.json truncated (resume)", "exit 2 'is not valid JSON ... damaged or partial'; no sample computed",
     f"{M}[truncated]"),
    ("sweep.json not an object (rerun)", "exit 2 naming the format", f"{M}[list]"),
    ("sweep.json with samples = 'x', checksum valid (rerun)", "exit 2 naming samples", f"{M}[samples]"),
    ("sweep.json with a grid of the wrong shape (rerun)", "exit 2 naming the grid item",
     f"{M}[grid]"),
    ("sweep.json with scenario_toml not TOML (rerun)", "exit 2 naming scenario_toml",
     f"{M}[toml]"),
    ("sweep.json edited after writing (rerun)", "exit 2 'the content does not match the checksum cftlab stored'",
     f"{M}[edited]"),
    ("sweep.json empty (resume)", "exit 2 'is not valid JSON'", f"{M}[empty]"),
    ("sweep.json of another sweep (resume)", "exit 2 'holds a different sweep'",
     f"{M}[other]"),
    ("two sweeps into one directory at once", "the second: exit 2 'another sweep is writing into this directory'; the "
     "first's temporary files untouched", f"{F}::test_second_sweep_into_a_locked_directory_is_refused"),
    ("resumed sweep with some samples of a chunk done", "the counts say samples, not chunks ('N computed now, M "
     "already done' with N + M = total)", f"{F}::test_resumed_sweep_counts_samples"),
    ("full disk while writing result.nc (a file-size limit: EFBIG)", "the installed script: exit 2, one line 'cannot "
     "write ...'; no result.nc, no temporary file; the previous result kept",
     f"{F}::test_write_failure_is_one_line_and_leaves_nothing[plain]"),
    ("full disk during a --stream run", "exit 2, one line; the partial file is readable or removed",
     f"{F}::test_write_failure_is_one_line_and_leaves_nothing[stream]"),
    ("full disk during a sweep (any command)", "exit 2, one line 'cannot write ... is the disk full?'; no "
     "temporary file left", f"{F}::test_write_failure_is_one_line_and_leaves_nothing[sweep]"),
    ("Ctrl-C (KeyboardInterrupt) during a run", "exit 130, one line 'interrupted; nothing was written'; the new "
     "directory removed", f"{F}::test_interrupt_and_sys_exit_in_a_leader[interrupt]"),
    ("a python leader calling sys.exit(7)", "exit 2, one line naming sys.exit(7); the new directory removed",
     f"{F}::test_interrupt_and_sys_exit_in_a_leader[exit]"),
    ("an unexpected exception in a command (a bug)", "the installed script: exit 1, one line 'internal error "
     "(...)', no traceback (CFTLAB_DEBUG=1 shows it)", f"{F}::test_a_bug_is_one_line_in_the_script"),
    ("usage error through the installed script", "exit 2, no traceback", f"{F}::test_a_bug_is_one_line_in_the_script"),
    ("a point mass on a joint axis (singular M)", "check: exit 2 'the mass matrix M(q) of robot 1 is singular'",
     f"{F}::test_check_refuses_a_singular_mass_matrix"),
    ("initial.q = [-500, 500] rad (questionable)", "runs, with one warning line 'joint angles of up to 500 rad'",
     f"{F}::test_huge_initial_angles_warn"),
    ("check of an events interval that loses Assumption 1 (questionable)", "the title no longer says 'valid': "
     "'Assumptions 1-2 lost on 1 events interval(s)'", f"{F}::test_check_title_when_assumptions_are_lost"),
    ("animate / 3-D figures of a URDF whose mesh file is missing (questionable)", "drawn without it, with one "
     "warning naming the first missing mesh", f"{F}::test_missing_meshes_are_said_not_silent"),
    ("a URDF that is not XML (questionable)", "exit 2, one line 'robots.true.urdf = ...: not a readable URDF'; "
     "yourdfpy's log lines are not printed", f"{F}::test_urdf_that_is_not_xml_is_one_line"),
    ("simulation.damping = 1e6 for rkc10 (questionable)", "accepted: a valid over-damped RKC whose stability interval "
     "shrinks from 64.7 to 18; the stability check judges dt against it",
     f"{F}::test_huge_rkc_damping_is_accepted_with_its_smaller_stability_limit"),
    ("rtol with a fixed-step integrator (questionable)", "accepted and unused (rtol/atol apply to the adaptive "
     "integrators only); the run equals the run without it", f"{F}::test_rtol_with_rk4_is_unused"),
    ("a --force run's summary.json replaced by a link to a user's file", "the link is replaced, the user's file "
     "untouched", f"{F}::test_force_deletes_only_files_cftlab_listed"),
    ("streamed run that diverges", "its partial file (status diverged) is sealed with its checksum too",
     f"{R}::test_streamed_divergence_keeps_the_complete_run_and_says_where_it_stopped"),
    ("streamed result", "sealed with its checksum once complete; no checksum warning while it is read back",
     f"{R}::test_streamed_run_is_renamed_when_complete"),
    ("figures of a result without tau", "exit 2 'variable 'tau' is missing' (edited file: first its checksum)",
     f"{B}::test_result_file_problems_are_one_line"),
    ("result without scenario_toml", "figures: exit 2 'scenario_toml is missing or empty'",
     f"{B}::test_result_without_scenario_toml"),
    ("a run into a directory another run has locked", "exit 2 'another cftlab run is writing into this directory'; "
     "nothing written", f"{R}::test_second_run_into_a_locked_directory_is_refused"),
    ("streamed run that diverges after a complete run (--force)", "exit 3; the complete run untouched, the partial "
     "file beside it with status diverged",
     f"{R}::test_streamed_divergence_keeps_the_complete_run_and_says_where_it_stopped"),
    ("a python leader that raises", "exit 2 'raised RuntimeError at t = ...'; nothing written",
     f"{B}::test_python_leader_error_through_the_cli_exits_2"),
]
DEDICATED += [   # cftlab view (src/cftlab/view.py)
    ("view: a result file that does not exist", "exit 2; says `result file '...' does not exist`", VE),
    ("view: a directory in place of the result", "exit 2; says `... is a directory; expected a result.nc file`", VE),
    ("view: a NetCDF file that is not a cftlab result", "exit 2; says `... is not a cftlab result (format attribute "
     "None`", VE),
    ("view: a result edited after writing (an attribute changed)", "exit 2; says `the variables do not match the "
     "checksum`; nothing written", VE),
    ("view --time outside the run, negative or nan", "exit 2; says `--time = 99: outside the run [0, 1] s` or "
     "`--time = nan: expected a finite time in seconds`", VE),
    ("view --port 70000", "exit 2; says `--port = 70000: expected a port number 0..65535 (0: a free one)`", VE),
    ("view --host 256.1.2.3", "exit 2; says `--host = '256.1.2.3': not an address of this machine`", VE),
    ("view --screenshot x.jpg", "exit 2; says `--screenshot = '...x.jpg': expected a .png file name`", VE),
    ("view --screenshot x.png --size 10x10", "exit 2; says `--size = '10x10': expected WIDTHxHEIGHT in pixels, each "
     "64..8192`", VE),
    ("view --screenshot with CFTLAB_CHROMIUM naming no program", "exit 2; says `CFTLAB_CHROMIUM = '/no/such/chromium':"
     " no such program`", VE),
    ("view --port of a port another viewer listens on", "exit 2; says `--port = N: already in use on 127.0.0.1 "
     "(another program listens there); choose another --port, or --port 0 for a free one`",
     f"{V}::test_server_serves_the_page_only_and_stops_on_ctrl_c"),
    ("view without the viewer extra (viser not importable)", "exit 2; says `cftlab view needs the viewer extra: pip "
     "install \"cftlab[viewer]\"`", f"{V}::test_without_the_viewer_extra"),
    ("view of a diverged run (NaN after its last finite state)", "viewed up to its last finite state",
     f"{V}::test_a_stopped_run_is_viewed_up_to_its_last_state"),
]


def _placeholders(args: list[str], tmp: Path, request) -> list[str]:
    joined = " ".join(args)
    subs = {"{out}": str(tmp / "out"), "{file}": str(tmp / "afile")}
    if "{result}" in joined or "{resultdir}" in joined:
        src = request.getfixturevalue("finished_result")
        shutil.copytree(src.parent, tmp / "run")
        subs["{result}"] = str(tmp / "run" / "result.nc")
        subs["{resultdir}"] = str(tmp / "run")
    if "{sweep}" in joined:
        shutil.copytree(request.getfixturevalue("finished_sweep"), tmp / "sweep")
        subs["{sweep}"] = str(tmp / "sweep")
    out = []
    for a in args:
        for k, v in subs.items():
            a = a.replace(k, v)
        out.append(a)
    return out


@pytest.fixture(scope="module")
def finished_result(tmp_path_factory) -> Path:
    r = cli(["run", "paper", "--t-end", "0.1", "--out", str(tmp_path_factory.mktemp("res") / "run"),
             "--no-progress"])
    assert r.code == 0, r.err
    path = Path(r.out.split("wrote ")[-1].split(" and ")[0])
    assert path.is_file()
    return path


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sw") / "sweep"
    r = cli(["sweep", "paper", "--samples", "1", "--batch", "1", "--set", "simulation.t_end=0.05", "--out", str(out),
             "--no-progress"])
    assert r.code == 0, r.err
    return out


@pytest.mark.parametrize(("desc", "args", "code", "frag"), CASES, ids=[c[0] for c in CASES])
def test_case(tmp_path, request, desc, args, code, frag):
    (tmp_path / "afile").write_text("x")
    argv = _placeholders(args, tmp_path, request)
    if argv[0] in ("run", "sweep", "study", "compare", "converge") and argv[0:2] != ["study", "--help"]:
        argv = [*argv, "--no-progress"]
    before = tree(tmp_path)
    r = cli(argv, cwd=tmp_path)
    frag = frag.replace("{file}", str(tmp_path / "afile"))
    assert r.code == code, f"{desc}: exit {r.code}, expected {code}: {r.text}"
    if code == 2 and "Usage: cftlab" in r.err:   # a usage error, formatted by Typer (a box, not an error: line)
        assert frag in r.text and "Traceback" not in r.err, r.text
    elif code in (2, 3):
        line = r.one_line_error()
        assert frag in line, f"{desc}: {frag!r} not in the error line {line!r}"
    else:
        assert frag in r.text, f"{desc}: {frag!r} not in {r.text!r}"
    after = tree(tmp_path)
    if "--stream" in argv and code == 3:   # a streamed run keeps its partial file, by design
        assert set(after) - set(before) == {"out", "out/result.partial.nc"}
        after = {k: v for k, v in after.items() if k not in ("out", "out/result.partial.nc")}
    assert after == before, f"{desc}: files changed: {sorted(set(after) ^ set(before))}"


@pytest.mark.parametrize(("key", "value", "rule"), VALUE_CASES, ids=[f"{k}={v}" for k, v, _ in VALUE_CASES])
def test_value_rule(tmp_path, key, value, rule):
    raw, shown = VALUES[value]
    r = cli(["check", "paper", "--set", f"{key}={raw}"], cwd=tmp_path)
    assert r.code == 2, r.text
    line = r.one_line_error()
    assert f"{key} = {shown}: {rule}" in line, line
    assert not any(tmp_path.iterdir())


def _doc_rows() -> list[tuple[str, str, str, str]]:
    """(case, command, promised outcome, test node id) of every documented case."""
    rows = []
    for desc, args, code, frag in CASES:
        cmd = "cftlab " + " ".join(args)
        rows.append((desc, cmd, f"exit {code}; says `{frag}`; " + (
            "leaves only `result.partial.nc`" if "--stream" in args and code == 3 else "nothing written or changed"),
            f"tests/test_reliability.py::test_case[{desc}]"))
    for key, value, rule in VALUE_CASES:
        raw, shown = VALUES[value]
        rows.append((f"{key} {value}", f"cftlab check paper --set {key}={raw}",
                     f"exit 2; says `{key} = {shown}: {rule}`; nothing written",
                     f"tests/test_reliability.py::test_value_rule[{key}={value}]"))
    for desc, outcome, node in DEDICATED:
        rows.append((desc, "", outcome, node))
    return rows


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _table() -> str:
    rows = _doc_rows()
    lines = ["# Reliability: every bad input and fault tried", "",
             "Generated by `tests/test_reliability.py` (which checks that this file is current, and that every test "
             "named here exists). Every case runs the real entry point (`cftlab.cli.main`, or the installed `cftlab` "
             "script in a subprocess) and checks the exit code, the one error line and the files left behind.", "",
             "Exit codes: 0 done; 1 an internal error (a bug: one line, `CFTLAB_DEBUG=1` shows the traceback); "
             "2 bad input, an output that cannot be written, or a damaged file (one line, nothing written, a "
             "previous run's files as they were); 3 divergence (nothing written; a streamed run leaves "
             "`result.partial.nc`); 4 `summary` of a result that is not complete; 130 interrupted.", "",
             "Promises: opening data (a result file, a sweep manifest) never imports or runs the Python code it "
             "names, whatever `--allow-python` or `CFTLAB_ALLOW_PYTHON` say; re-simulating from data needs the "
             "opt-in and names the modules first. A python leader's target needs the opt-in even if its module is "
             "already imported. Result files carry `checksum` (sha256 over every variable and attribute), verified "
             "by `summary`, `figures`, `animate` and every load; `sweep.json` carries one of its content, "
             "verified by `rerun` and a resumed sweep. `--force` replaces only files listed in the run "
             "directory's `.cftlab-outputs.json`, only after the new run succeeded, and never follows a symbolic "
             "link.", "",
             "Questionable cases, decided: `initial.q` beyond two turns runs with a warning; `rtol >= 1` is refused, "
             "`rtol` with a fixed-step integrator is accepted and unused; the `check` title no longer says valid "
             "when an events interval loses its assumptions; Ctrl-C and `sys.exit` in a leader give one line; "
             "`damping = 1e6` is accepted (a valid over-damped RKC); missing meshes are drawn without, with a "
             "warning; two sweeps into one directory: the second is refused. A URDF that is not XML: one line "
             "(yourdfpy's log lines are not printed). A `--stream` run whose recorded "
             "signals alone exceed the free disk is refused up front (a lower bound: the recorded state is not "
             "counted). The kernel cache is data too: it holds no source (the loop is real code), and numba's "
             "entries carry an HMAC tag checked before unpickling (docs/design.md).",
             "", f"{len(rows)} cases.", "", "| # | case | command | promised outcome | test |", "|---|---|---|---|---|"]
    for k, (desc, cmd, outcome, node) in enumerate(rows, 1):
        lines.append(f"| {k} | {_cell(desc)} | {('`' + _cell(cmd) + '`') if cmd else ''} | {_cell(outcome)} | "
                     f"`{_cell(node)}` |")
    return "\n".join(lines) + "\n"


def test_reliability_doc_is_current():
    assert len(_doc_rows()) >= 250
    text = _table()
    if os.environ.get("CFTLAB_WRITE_RELIABILITY") == "1":
        DOC.write_text(text)
    assert DOC.read_text() == text, "docs/reliability.md is stale: CFTLAB_WRITE_RELIABILITY=1 pytest " \
                                    "tests/test_reliability.py"


def test_every_documented_case_has_a_test():
    """Parse docs/reliability.md (not the list it is made from) and collect every test node it names."""
    nodes = []
    for line in DOC.read_text().splitlines():
        m = re.match(r"^\| \d+ \|.*\| `([^`]+)` \|$", line)
        if m:
            nodes.append(m.group(1).replace("\\|", "|"))
    n = int(re.search(r"^(\d+) cases\.$", DOC.read_text(), re.M).group(1))
    assert len(nodes) == n >= 250
    files = sorted({node.split("::")[0] for node in nodes})
    root = DOC.parents[1]
    r = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-o", "addopts=", "-p", "no:xdist",
                        "-p", "no:cacheprovider", *files], cwd=root, capture_output=True, text=True, timeout=600)
    collected = {ln.strip() for ln in r.stdout.splitlines() if "::" in ln}
    assert collected, r.stdout + r.stderr
    missing = [node for node in nodes if node not in collected]
    assert not missing, f"{len(missing)} documented cases name no existing test, e.g. {missing[:5]}"
