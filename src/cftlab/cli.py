"""The ``cftlab`` command line (typer + rich). Heavy modules are imported inside the commands."""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Annotated, Any

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode="rich",
                  help="cftlab: simulate and verify cluster formation tracking of networked robot manipulators.")

ScenarioArg = Annotated[str, typer.Argument(help="Packaged scenario name (e.g. 'paper') or path to a .toml file.")]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="Override a scenario key: key.path=value "
                                                  "(repeatable; list items by 0-based index).")]


def _console(stderr: bool = False):
    from rich.console import Console

    return Console(stderr=stderr, highlight=False)


def _fail(msg: str, code: int = 2) -> None:
    from rich.markup import escape

    _console(stderr=True).print(f"[bold red]error:[/] {escape(msg)}", markup=True, soft_wrap=True)
    raise typer.Exit(code)


def _load(scenario: str, overrides: list[str] | None):
    from .scenario import load_scenario

    return load_scenario(scenario, overrides or None)


def _fmt(v: Any) -> str:
    if v is None:
        return "never"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _summary_table(summary: dict[str, Any], title: str):
    from rich.table import Table

    rows = [
        ("observer settled (max|x~|,|v~|,|a~| < tol)", "observer_time", "s"),
        ("  position estimate |x~| < tol", "observer_time_x", "s"),
        ("  velocity estimate |v~| < tol", "observer_time_v", "s"),
        ("  acceleration estimate |a~| < tol", "observer_time_a", "s"),
        ("observer tolerance", "observer_tol", ""),
        ("all |e_i| within ±band from", "tracking_time", "s"),
        ("  band", "tracking_band", "rad"),
        ("all |e_i| within ±fine band from", "tracking_time_fine", "s"),
        ("  fine band", "tracking_band_fine", "rad"),
        ("final max |e_i|", "final_max_abs_e", "rad"),
        ("final max |ė_i|", "final_max_abs_ed", "rad/s"),
        ("peak |τ|", "peak_abs_tau", "N·m"),
        (f"peak |τ| after t = {summary.get('after', 5.0):g} s", "peak_abs_tau_after", "N·m"),
        ("final max ϖ̂_i", "final_varpi_max", ""),
        ("simulation wall time", "wall_time_s", "s"),
    ]
    t = Table(title=title, show_header=True, header_style="bold")
    t.add_column("metric")
    t.add_column("value", justify="right")
    t.add_column("unit")
    for label, key, unit in rows:
        if key in summary:
            t.add_row(label, _fmt(summary[key]), unit)
    return t


def _write_outputs(out: Path, files: dict[str, Any]) -> None:
    """Write every output to a temporary name first, then rename all: no half-written directory."""
    out.mkdir(parents=True, exist_ok=True)
    tmps: list[tuple[str, Path]] = []
    try:
        for name, writer in files.items():
            fd, tmp = tempfile.mkstemp(prefix=f".tmp-{name}-", dir=out)
            os.close(fd)
            tmps.append((name, Path(tmp)))
            writer(Path(tmp))
            os.chmod(tmp, 0o644)
        for name, tmp in tmps:
            os.replace(tmp, out / name)
    finally:
        for _, tmp in tmps:
            tmp.unlink(missing_ok=True)


@app.command()
def run(scenario: ScenarioArg = "paper",
        seed: Annotated[int | None, typer.Option(help="Seed of the initial state (default: the scenario's).")] = None,
        out: Annotated[Path | None, typer.Option(help="Output directory (default: runs/<scenario>-seed<seed>).")
                       ] = None,
        dt: Annotated[float | None, typer.Option(help="Integration step (s).")] = None,
        t_end: Annotated[float | None, typer.Option("--t-end", help="Horizon (s).")] = None,
        set_: SetOpt = None,
        progress: Annotated[bool, typer.Option(help="Show a progress bar on long runs.")] = True) -> None:
    """Simulate a scenario; write DIR/result.nc and DIR/summary.json and print a summary table."""
    from .errors import CftlabError

    t_start = time.perf_counter()
    try:
        sc = _load(scenario, set_)
        ov = {k: v for k, v in (("simulation.dt", dt), ("simulation.t_end", t_end),
                                ("simulation.seed", seed)) if v is not None}
        if ov:
            sc = sc.with_overrides(ov)
        sc.topology().check()
        from .simulation import simulate

        res = simulate(sc, sc.simulation.seed, progress=progress)
    except CftlabError as exc:
        _fail(str(exc), 3 if type(exc).__name__ == "SimulationDiverged" else 2)
    summ = res.summary()
    out_dir = out if out is not None else Path("runs") / f"{sc.name}-seed{sc.simulation.seed}"
    summ["total_wall_time_s"] = time.perf_counter() - t_start

    def write_json(p: Path) -> None:
        p.write_text(json.dumps(summ, indent=2) + "\n")

    _write_outputs(out_dir, {"result.nc": lambda p: res.ds.to_netcdf(p, engine="netcdf4"),
                             "summary.json": write_json})
    con = _console()
    con.print(_summary_table(summ, f"cftlab run {sc.name} (seed {sc.simulation.seed}, {sc.simulation.integrator}, "
                                   f"dt = {sc.simulation.dt:g} s, t_end = {sc.simulation.t_end:g} s)"))
    con.print(f"wrote {out_dir / 'result.nc'} and {out_dir / 'summary.json'} "
              f"(total {time.perf_counter() - t_start:.1f} s)")


@app.command()
def check(scenario: ScenarioArg, set_: SetOpt = None) -> None:
    """Validate a scenario and the graph assumptions (1-2) without simulating."""
    from rich.table import Table

    from .errors import CftlabError

    try:
        sc = _load(scenario, set_)
        topo = sc.topology()
        rep = topo.check()
        model = sc.build(check_graph=False)
    except CftlabError as exc:
        _fail(str(exc))
    c, o = sc.controller, sc.observer
    t = Table(title=f"scenario {sc.name} ({sc.source}): valid", header_style="bold")
    t.add_column("check")
    t.add_column("result")
    t.add_row("robots / clusters / edges", f"{rep.n_robots} / {rep.n_clusters} / {rep.n_edges} "
              f"({rep.n_inter_cluster_edges} inter-cluster)")
    t.add_row("every robot in exactly one cluster, no self-loop", "ok")
    t.add_row("Assumption 1: cluster graph acyclic (order)",
              "ok (" + " -> ".join(topo.cluster_label(k) for k in rep.cluster_order) + ")")
    t.add_row("Assumption 1: every robot reachable from its leader", "ok")
    t.add_row("Assumption 2: zero inter-cluster row sums", "ok")
    if rep.eigenvalues is not None:
        ev = sorted(rep.eigenvalues, key=lambda z: (z.real, z.imag))
        evs = ", ".join(f"{z.real:.4g}" if abs(z.imag) < 1e-12 else f"{z:.3g}" for z in ev)
    else:
        evs = "(large graph: not listed)"
    t.add_row("eig(L + B)", f"min Re = {rep.eig_min_real:.4g}; {{{evs}}}")
    t.add_row("controller: m4 < n4 < 2 m4", f"ok ({c.m4} < {c.n4} < {2 * c.m4})")
    t.add_row("controller: m3/n3 >= 1 + m4/n4 (spec §11.2)", f"ok ({c.m3 / c.n3:.4g} >= {1 + c.m4 / c.n4:.4g})")
    t.add_row("observer: m1/n1 > 1 > m2/n2", f"ok ({o.m1 / o.n1:g} > 1 > {o.m2 / o.n2:g})")
    bounds = model.leaders.acceleration_bounds(sc.simulation.t_end)
    t.add_row("Assumption 3: leader acceleration bounds", ", ".join(f"{b:.4g}" for b in bounds))
    t.add_row("integration", f"{sc.simulation.integrator}, dt = {sc.simulation.dt:g} s, "
              f"t_end = {sc.simulation.t_end:g} s, record every {sc.simulation.record_every:g} s")
    _console().print(t)


@app.command()
def summary(result: Annotated[Path, typer.Argument(help="A result.nc written by 'cftlab run'.")]) -> None:
    """Print the summary table of a saved result."""
    from .errors import CftlabError
    from .results import Result

    try:
        res = Result.load(result)
    except CftlabError as exc:
        _fail(str(exc))
    _console().print(_summary_table(res.summary(), f"{result}"))


@app.command()
def scenarios() -> None:
    """List the packaged scenarios."""
    from .scenario import load_scenario, packaged_scenarios

    for name in packaged_scenarios():
        _console().print(f"{name}: {load_scenario(name).description}")


def main() -> None:
    """Entry point of the ``cftlab`` script."""
    app(prog_name="cftlab")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
