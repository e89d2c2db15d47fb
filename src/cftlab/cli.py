"""The ``cftlab`` command line (typer + rich). Heavy modules are imported inside the commands."""

from __future__ import annotations

import json
import math
import os
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Annotated, Any

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode="rich",
                  help="cftlab: simulate and verify cluster formation tracking of networked robot manipulators.")

GENERATE_HELP = ("Use a generated network instead, e.g. 'n_clusters=10, robots_per_cluster=100' (keys: n_clusters, "
                 "robots_per_cluster, seed, t_end, spread, pairs_per_cluster).")
ScenarioArg = Annotated[str, typer.Argument(help="Packaged scenario name (e.g. 'paper') or path to a .toml file.")]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="Override a scenario key: key.path=value "
                                                  "(repeatable; list items by 0-based index).")]


def _console(stderr: bool = False):
    import os
    import sys

    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    # a log or a pipe is not 80 columns wide: the study tables would be cut; COLUMNS still decides when set
    wide = not getattr(stream, "isatty", lambda: False)() and "COLUMNS" not in os.environ
    return Console(stderr=stderr, highlight=False, width=160 if wide else None)


def _fail(msg: str, code: int = 2) -> None:
    from rich.markup import escape

    _console(stderr=True).print(f"[bold red]error:[/] {escape(msg)}", markup=True, soft_wrap=True)
    raise typer.Exit(code)


def _load(scenario: str, overrides: list[str] | None):
    from .config import load_scenario

    return load_scenario(scenario, overrides or None)


def _load_or_generate(scenario: str, overrides: list[str] | None, generate: str | None):
    if generate is None:
        return _load(scenario, overrides)
    from .scenarios import generate as gen
    from .scenarios import parse_generate

    kw = parse_generate(generate)
    n = kw["n_clusters"] * kw["robots_per_cluster"]
    if n >= 10_000:  # say at once what is happening: generating and validating 10^6 robots takes tens of seconds
        _console(stderr=True).print(f"generating a network of {n:,} robots in {kw['n_clusters']:,} clusters ...")
    sc = gen(**kw)
    return sc.with_overrides(overrides) if overrides else sc


def _fmt(v: Any) -> str:
    if v is None:
        return "never"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _summary_table(summary: dict[str, Any], title: str, controller: str | None = None):
    from rich.table import Table

    u = summary.get("joint_unit", "rad")   # rad, m (prismatic joints) or "rad, m"
    force = {"rad": "N·m", "m": "N"}.get(u, "N·m, N")
    rows = [
        ("controller", "controller_kind", ""),
        ("  control", "control", ""),
        ("true plant", "plant", ""),
        ("observer settled (max|x~|,|v~|,|a~| < tol)", "observer_time", "s"),
        ("  position estimate |x~| < tol", "observer_time_x", "s"),
        ("  velocity estimate |v~| < tol", "observer_time_v", "s"),
        ("  acceleration estimate |a~| < tol", "observer_time_a", "s"),
        ("observer tolerance", "observer_tol", ""),
        ("all |e_i| within ±band from", "tracking_time", "s"),
        ("  band", "tracking_band", u),
        ("all |e_i| within ±fine band from", "tracking_time_fine", "s"),
        ("  fine band", "tracking_band_fine", u),
        ("settled (all |e_i| within ±band until the end)", "settled", ""),
        ("final max |e_i|", "final_max_abs_e", u),
        ("final max |ė_i|", "final_max_abs_ed", ", ".join(f"{x}/s" for x in u.split(", "))),
        ("peak |τ|", "peak_abs_tau", force),
        (f"peak |τ| after t = {summary.get('after', 5.0):g} s", "peak_abs_tau_after", force),
        ("final max ϖ̂_i", "final_varpi_max", ""),
        ("simulation wall time", "wall_time_s", "s"),
        ("kernel compile time (not in the wall time)", "compile_time_s", "s"),
        ("steps accepted / rejected", "steps", ""),
        ("step size min / max", "step_range", "s"),
        ("right-hand side evaluations", "rhs_evaluations", ""),
        ("stiff stretches (stability-limited steps)", "stiff_stretches", ""),
        ("stability check: max |R(hλ)| (> 1: unstable) at h|λ|", "stability", ""),
        ("convergence check", "convergence_passed", ""),
    ]
    summary = dict(summary)
    if controller:
        summary["controller_kind"] = controller
    if "steps_accepted" in summary:
        summary["steps"] = f"{summary['steps_accepted']} / {summary['steps_rejected']}"
        summary["step_range"] = f"{summary['step_min']:.3g} / {summary['step_max']:.3g}"
    if "stability_amplification_max" in summary:
        summary["stability"] = (f"{summary['stability_amplification_max']:.3g} at "
                                f"{summary['stability_h_lambda_max']:.3g}")
    if "convergence" in summary:
        c = summary["convergence"]
        summary["convergence_passed"] = (f"{'passed' if c['passed'] else 'FAILED'} (max |Δe| {c['max_abs_de']:.2g} "
                                         f"rad against {c['refinement']['refined']})")
    t = Table(title=title, show_header=True, header_style="bold")
    t.add_column("metric")
    t.add_column("value", justify="right")
    t.add_column("unit")
    short = summary.get("final_time", 0.0) < summary.get("after", 5.0)
    for label, key, unit in rows:
        if key in summary:
            value = _fmt(summary[key])
            if key == "peak_abs_tau_after" and short:
                value = f"n/a (run shorter than {summary.get('after', 5.0):g} s)"
            t.add_row(label, value, unit)
    for k, label in enumerate(summary.get("event_labels", ())):
        t.add_row(f"event E{k + summary.get('index_base', 0)}", label, "")
    for iv in summary.get("intervals", ()):   # runs with events: one row per interval (docs/model.md §12)
        rs = iv["resettle_time_fine"]
        obs = ("observer converged" if not iv["observer_not_converged"] else
               f"observer NOT converged in cluster(s) {', '.join(map(str, iv['observer_not_converged']))}")
        t.add_row(f"interval [{iv['t0']:g}, {iv['t1']:g}) s: {' '.join(iv['changes']) or 'no event'}",
                  f"max|e| {iv['max_abs_e_end']:.3g} at end; within ±{iv['resettle_band_fine']:g} "
                  + (f"{rs:.3g} s after start" if rs is not None else "never") + f"; {obs}"
                  + ("" if iv["assumptions"] == "ok" else f"; assumptions lost: {iv['assumptions']}"), "")
    return t


class _OutDir:
    """The run directory, prepared before any simulation: created, checked writable, locked against a concurrent
    run (an exclusive ``flock`` on the directory itself), and refused if it holds a result unless ``force``.
    :meth:`discard` removes it again if this run created it and wrote nothing."""

    def __init__(self, out: Path, force: bool) -> None:
        import fcntl

        self.out = out
        self.created = False
        self.fd = -1
        try:
            if out.exists() and not out.is_dir():
                raise OSError(f"{out} exists and is not a directory")
            self.created = not out.exists()
            out.mkdir(parents=True, exist_ok=True)
            fd, probe = tempfile.mkstemp(prefix=".tmp-probe-", dir=out)
            os.close(fd)
            os.unlink(probe)
            self.fd = os.open(out, os.O_RDONLY)
        except OSError as exc:
            self.discard()
            _fail(f"--out = {str(out)!r}: cannot write there ({exc.strerror or exc})")
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.discard()
            _fail(f"--out = {str(out)!r}: another cftlab run is writing into this directory; wait for it or "
                  "choose another --out")
        if (out / "result.nc").exists() and not force:
            self.discard()
            _fail(f"--out = {str(out)!r}: the directory already holds a result; pass --force to replace it or "
                  "choose another --out")
        # nothing is deleted here: a --force run replaces the files cftlab wrote only when it has succeeded
        # (_publish), so a run that fails leaves the previous run's files as they were

    def discard(self) -> None:
        """Release the lock; remove the directory if this run created it and it is still empty."""
        self.release()
        if self.created:
            try:
                self.out.rmdir()
            except OSError:
                pass

    def release(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


OUTPUTS_MANIFEST = ".cftlab-outputs.json"


def _write_error(path: Path, exc: BaseException) -> str:
    """One line for a failed write (a full disk: OSError ENOSPC from Python, 'NetCDF: HDF error' from netCDF4)."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    reason = getattr(exc, "strerror", None) or text
    return (f"cannot write {str(path)!r} ({reason}; is the disk full?); nothing was replaced, the previous files "
            "are as they were")


def _check_out(out: Path, what: str = "--out") -> None:
    """Refuse an output directory that cannot be one (a file, under a file, a symbolic link cftlab would follow)
    before anything is computed."""
    p = out
    if p.is_symlink() and not p.is_dir():
        _fail(f"{what} = {str(out)!r}: cannot write there (a symbolic link to something that is not a directory)")
    if p.exists() and not p.is_dir():
        _fail(f"{what} = {str(out)!r}: cannot write there (it exists and is not a directory)")
    for parent in out.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                _fail(f"{what} = {str(out)!r}: cannot write there ({str(parent)!r} is not a directory)")
            break


def _no_symlink(path: Path, what: str) -> None:
    """cftlab never writes through a symbolic link it did not make (a symlinked figures/ would send the files
    elsewhere)."""
    if path.is_symlink():
        _fail(f"{what} = {str(path)!r}: is a symbolic link; cftlab does not write through links it did not make "
              "(remove the link or give --out a real directory)")


def _read_manifest(out: Path) -> list[str]:
    """The files a previous cftlab run wrote into ``out`` (relative names), from its outputs manifest."""
    try:
        data = json.loads((out / OUTPUTS_MANIFEST).read_text())
        files = data.get("files", []) if isinstance(data, dict) else []
        return [f for f in files if isinstance(f, str) and ".." not in Path(f).parts and not Path(f).is_absolute()]
    except (OSError, ValueError):
        return []


def _write_outputs(out: Path, files: dict[str, Any], manifest: bool = False,
                   replaces: Any = lambda name: True) -> None:
    """Write every output to a temporary name first, then rename all: no half-written directory.

    ``files`` maps a name relative to ``out`` (``"figures/fig5.png"`` included) to a writer ``f(tmp_path)``.
    A name is replaced by ``os.replace``, which never follows a symbolic link standing there. A write that
    fails (a full disk, a read-only directory) leaves every previous file as it was and prints one line.
    With ``manifest``, ``out/.cftlab-outputs.json`` lists what cftlab wrote there, and the files the previous
    manifest listed that this run did not write again (its stale figures) are removed when ``replaces(name)``
    says this write stands for them: only regular files cftlab listed, never a link or a file it did not write.
    """
    tmps: list[tuple[str, Path]] = []
    name = ""
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, writer in files.items():
            dest = out / name
            if dest.parent != out:
                if dest.parent.is_symlink():
                    raise _Refused(f"{str(dest.parent)!r} is a symbolic link; cftlab does not write through links")
                dest.parent.mkdir(exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".tmp-{dest.name}-", dir=dest.parent)
            os.close(fd)
            tmps.append((name, Path(tmp)))
            writer(Path(tmp))
            os.chmod(tmp, 0o644)
        old = _read_manifest(out) if manifest else []
        for name, tmp in tmps:
            os.replace(tmp, out / name)
        if manifest:
            kept = [n for n in old if not replaces(n) and n not in files and (out / n).is_file()]
            for name in old:
                p = out / name
                if (name in files or not replaces(name) or p.is_symlink() or not p.is_file()
                        or p.parent.is_symlink()):
                    continue
                p.unlink(missing_ok=True)
                if p.parent != out:
                    try:
                        p.parent.rmdir()   # only when empty
                    except OSError:
                        pass
            fd, tmp = tempfile.mkstemp(prefix=".tmp-manifest-", dir=out)
            os.close(fd)
            tmps.append((OUTPUTS_MANIFEST, Path(tmp)))
            Path(tmp).write_text(json.dumps({"format": "cftlab-outputs/1", "files": sorted([*files, *kept])},
                                                indent=1) + "\n")
            os.chmod(tmp, 0o644)
            os.replace(tmp, out / OUTPUTS_MANIFEST)
    except _Refused as exc:
        _fail(f"--out = {str(out)!r}: {exc}")
    except (OSError, RuntimeError) as exc:  # netCDF4 reports a full disk as RuntimeError('NetCDF: HDF error')
        _fail(_write_error(out / name if name else out, exc))
    finally:
        for _, tmp in tmps:
            tmp.unlink(missing_ok=True)


class _Refused(Exception):
    """An output path cftlab will not write to."""


@app.callback()
def _options(ctx: typer.Context, allow_python: Annotated[bool, typer.Option(
        "--allow-python", help="Allow a scenario to import the Python modules it names (plugins, python "
                               "leaders). Off by default: opening someone else's scenario must not run their code.")
        ] = False) -> None:
    if allow_python:  # for this command only (worker processes inherit it), restored when it ends
        old = os.environ.get("CFTLAB_ALLOW_PYTHON")
        os.environ["CFTLAB_ALLOW_PYTHON"] = "1"

        def restore() -> None:
            if old is None:
                os.environ.pop("CFTLAB_ALLOW_PYTHON", None)
            else:
                os.environ["CFTLAB_ALLOW_PYTHON"] = old

        ctx.call_on_close(restore)


@app.command()
def run(scenario: ScenarioArg = "paper",
        seed: Annotated[int | None, typer.Option(help="Seed of the initial state (default: the scenario's).")] = None,
        out: Annotated[Path | None, typer.Option(help="Output directory (default: runs/<scenario>-seed<seed>).")
                       ] = None,
        dt: Annotated[float | None, typer.Option(help="Integration step (s).")] = None,
        t_end: Annotated[float | None, typer.Option("--t-end", help="Horizon (s).")] = None,
        set_: SetOpt = None,
        figures: Annotated[bool, typer.Option("--figures", help="Also write Figs. 5-11 to DIR/figures.")] = False,
        generate: Annotated[str | None, typer.Option(help=GENERATE_HELP)] = None,
        backend: Annotated[str | None, typer.Option(help="auto or numba (the compiled engine).")] = None,
        stream: Annotated[bool, typer.Option("--stream", help="Write the result chunk by chunk while running "
                                             "(bounded memory) to DIR/result.partial.nc, renamed to DIR/result.nc "
                                             "when complete; an interrupted run leaves a valid partial file.")
                          ] = False,
        force: Annotated[bool, typer.Option("--force", help="Replace a result already in DIR.")] = False,
        convergence: Annotated[bool, typer.Option("--convergence", help="Also rerun with a tighter tolerance "
                                                  "(adaptive) or a halved step and record the changes of every "
                                                  "metric in summary.json.")] = False,
        progress: Annotated[bool, typer.Option(help="Show a progress bar on long runs.")] = True) -> None:
    """Simulate a scenario; write DIR/result.nc and DIR/summary.json and print a summary table.

    Exit codes: 0 done, 2 bad input or an output that cannot be written (nothing written, the previous run's
    files as they were), 3 the simulation diverged (nothing written, or a streamed run's DIR/result.partial.nc
    with status = diverged), 130 interrupted (nothing written). ``--force`` replaces only the files a previous
    cftlab run listed in DIR/.cftlab-outputs.json, and only once this run has succeeded."""
    from .errors import CftlabError, CftlabWarning, SimulationDiverged

    t_start = time.perf_counter()
    out_dir: Path | None = None
    lock: _OutDir | None = None
    partial: Path | None = None

    def failed(msg: str, code: int) -> None:
        if stream and partial is not None and partial.exists():
            from .sweep import _readable

            if _readable(partial):
                from .results import seal_file

                try:   # the partial record is final (status and last_time inside): sealed like a complete one
                    seal_file(partial)
                except (OSError, RuntimeError):
                    pass
                _console(stderr=True).print(f"partial result (status and last_time inside): {partial}")
            else:   # a write that failed half-way: the file cannot be read, so it is not left behind
                partial.unlink(missing_ok=True)
        if lock is not None:
            lock.discard()
        _fail(msg, code)

    try:
        sc = _load_or_generate(scenario, set_, generate)
        ov = {k: v for k, v in (("simulation.dt", dt), ("simulation.t_end", t_end),
                                ("simulation.seed", seed), ("simulation.backend", backend)) if v is not None}
        if ov:
            sc = sc.with_overrides(ov)
        sc.topology().check()
        _warn_questionable(sc)
        from .simulation import simulate

        stem = Path(scenario).stem if scenario.endswith(".toml") else sc.name
        out_dir = out if out is not None else Path("runs") / f"{stem}-seed{sc.simulation.seed}"
        _check_out(out_dir)
        if figures:
            _no_symlink(out_dir / "figures", "--figures directory")
        lock = _OutDir(out_dir, force)
        partial = out_dir / "result.partial.nc"
        if stream:
            _no_symlink(partial, "--stream file")
            _check_stream_size(sc, out_dir)
        import warnings

        with warnings.catch_warnings():
            # the streamed file is read back before it is sealed (below, once complete): no warning about that
            warnings.filterwarnings("ignore", message=r".*has no checksum attribute", category=CftlabWarning)
            res = simulate(sc, sc.simulation.seed, progress=progress, stream_to=partial if stream else None)
    except CftlabError as exc:
        failed(str(exc), 3 if isinstance(exc, SimulationDiverged) else 2)
    except KeyboardInterrupt:
        failed("interrupted; nothing was written" + (" (the partial file is kept when readable)" if stream else ""),
               130)
    except SystemExit as exc:  # a python leader or plugin that calls sys.exit(): not a way to stop cftlab quietly
        failed(f"the scenario's Python code called sys.exit({exc.code!r}) during the simulation; nothing was written",
               2)
    except (OSError, RuntimeError) as exc:   # a streamed run's write failing (a full disk)
        if not stream or (not isinstance(exc, OSError) and not str(exc).startswith("NetCDF")):
            raise
        failed(_write_error(partial or out_dir or Path("."), exc), 2)
    try:
        summ = res.summary()
    except CftlabError as exc:
        failed(str(exc), 2)
    if convergence:
        from .convergence import convergence as check_convergence

        try:
            summ["convergence"] = check_convergence(sc, sc.simulation.seed, progress=progress)
        except CftlabError as exc:
            failed(f"convergence check: {exc}", 3 if isinstance(exc, SimulationDiverged) else 2)
    summ["total_wall_time_s"] = time.perf_counter() - t_start

    def write_json(p: Path) -> None:
        p.write_text(json.dumps(summ, indent=2) + "\n")

    from .results import Result, seal_file, write_netcdf

    files: dict[str, Any] = {"summary.json": write_json}
    if stream:
        res.ds.close()

        def move_partial(p: Path) -> None:
            seal_file(partial)
            os.replace(partial, p)

        files["result.nc"] = move_partial
    else:
        files["result.nc"] = lambda p: write_netcdf(res.ds, p)
    try:
        _write_outputs(out_dir, files, manifest=True,
                       replaces=(lambda n: not n.startswith("figures/")) if figures else (lambda n: True))
    except typer.Exit:
        if stream and partial is not None and partial.exists():
            partial.unlink(missing_ok=True)
        lock.discard()
        raise
    if stream:
        res = Result.load(out_dir / "result.nc", lazy=True)
    con = _console()
    sim = sc.simulation
    how = f"rtol = {sim.rtol:g}" if sim.adaptive else f"dt = {sim.dt:g} s"
    con.print(_summary_table(summ, f"cftlab run {sc.name} (seed {sim.seed}, {sim.integrator}, {how}, "
                                   f"t_end = {sim.t_end:g} s)", res.attrs.get("controller")))
    con.print(f"wrote {out_dir / 'result.nc'} and {out_dir / 'summary.json'} "
              f"(total {time.perf_counter() - t_start:.1f} s)")
    try:
        if figures:
            _figures(res, out_dir, "figures", None, progress, manifest=True)
    finally:
        lock.release()


def _publish_dir(out: Path, render: Any) -> None:
    """``render(tmpdir)`` writes the outputs into a private temporary directory inside ``out``; then every file it
    wrote is renamed into ``out`` (a failure leaves the previous files as they were; no link is followed)."""
    import shutil

    from .errors import CftlabError

    tmpdir = None
    try:
        out.mkdir(parents=True, exist_ok=True)
        tmpdir = Path(tempfile.mkdtemp(prefix=".tmp-out-", dir=out))
        render(tmpdir)
        files = {p.name: (lambda t, src=p: os.replace(src, t)) for p in sorted(tmpdir.iterdir()) if p.is_file()}
        _write_outputs(out, files)
    except CftlabError as exc:
        _fail(str(exc))
    except (OSError, RuntimeError) as exc:
        _fail(_write_error(out, exc))
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)


def _check_seed(seed: int | None, opt: str = "--seed") -> None:
    if seed is not None and not 0 <= seed < 2**63:
        _fail(f"{opt} = {seed}: expected an integer 0 <= seed < 2**63 (the rule of simulation.seed)")


def _check_stream_size(sc: Any, out: Path) -> None:
    """A streamed run is refused up front when even its recorded signals alone (a lower bound of the file: the
    recorded state comes on top) would not fit on the disk of ``out``; beyond 1 GiB the estimate is said."""
    import shutil

    from .engine.assemble import SIGNALS
    from .errors import ConfigError

    s = sc.simulation
    n_records = round(s.t_end / s.record_every) + 1
    need = n_records * sc.graph.n_robots * len(SIGNALS) * sc.dof * 4
    free = shutil.disk_usage(out).free
    if need > free:
        raise ConfigError(f"--stream: the streamed result needs at least {need / 2**30:,.1f} GiB ({n_records:,} "
                          f"recorded times x {sc.graph.n_robots:,} robots), more than the {free / 2**30:,.1f} GiB "
                          f"free under {str(out)!r}; record less often (simulation.record_every)")
    if need > 2**30:
        _console(stderr=True).print(f"streaming at least {need / 2**30:,.1f} GiB to {out / 'result.partial.nc'} "
                                    f"({free / 2**30:,.1f} GiB free)")


def _warn_questionable(sc: Any) -> None:
    """Accepted but probably not meant: one-line warnings (docs/reliability.md, "Questionable")."""
    import warnings

    from .errors import CftlabWarning

    ini = sc.initial
    q = getattr(ini, "q", None)
    if q is not None:
        flat = [abs(float(v)) for row in (q if isinstance(q[0], list) else [q]) for v in row]
        if flat and max(flat) > 4 * math.pi:
            warnings.warn(f"initial.q = {_short(q)}: joint angles of up to {max(flat):g} rad (more than two turns); "
                          "the tracking errors are measured in rad, not modulo 2*pi", CftlabWarning, stacklevel=2)


def _short(v: Any) -> str:
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def _render_figures(res: Any, base: Any, dest: Path) -> tuple[dict[str, Any], Path]:
    """Render the figures into a private temporary directory beside ``dest``; returns name -> writer (moves
    the rendered file to the writer's temporary name)."""
    from .plots import save_figures

    dest.mkdir(parents=True, exist_ok=True)
    tmpdir = Path(tempfile.mkdtemp(prefix=".tmp-render-", dir=dest))
    paths = save_figures(res, tmpdir, baseline=base)
    return {Path(p).name: (lambda t, src=Path(p): os.replace(src, t)) for p in paths}, tmpdir


def _figures(res, root: Path, sub: str, baseline_path: Path | None, progress: bool, fig11: bool = True,
             manifest: bool = False) -> None:
    """Figs. 5-11 of ``res`` into ``root/sub`` (``sub = ""``: into ``root``). Every file is rendered first and then
    renamed into place: a failure leaves the previous figures as they were; no symbolic link is followed."""
    import shutil

    from .errors import CftlabError
    from .results import Result
    from .simulation import simulate

    base = None
    if fig11:
        try:
            if baseline_path is not None:
                base = Result.load(baseline_path)
            else:
                from .config.loader import python_allowed

                mods = res.named_modules()
                if mods and not python_allowed():
                    _fail(f"the result's scenario names the Python module(s) {', '.join(map(repr, mods))}; Fig. 11 "
                          "re-simulates it, which imports them: pass --allow-python to allow that, --baseline "
                          "RESULT, or --no-fig11 (opening a result never imports its code)")
                if mods:
                    _console(stderr=True).print("Fig. 11: importing the Python module(s) "
                                                f"{', '.join(map(repr, mods))} named by the result (--allow-python)")
                sc = res.resimulation_scenario().with_overrides({"controller.kind": "ft-no-compensation"})
                _console(stderr=True).print("Fig. 11: simulating the ft-no-compensation companion run "
                                            f"(same scenario, seed {res.seed})")
                base = simulate(sc, res.seed, progress=progress)
        except CftlabError as exc:
            _fail(str(exc))
    dest = root / sub if sub else root
    _no_symlink(dest, "figures directory")
    tmpdir = None
    try:
        try:
            writers, tmpdir = _render_figures(res, base, root)
        except CftlabError as exc:
            _fail(str(exc))
        except OSError as exc:
            _fail(_write_error(dest, exc))
        files = {(f"{sub}/{n}" if sub else n): w for n, w in writers.items()}
        _write_outputs(root, files, manifest=manifest,
                       replaces=(lambda n: n.startswith(f"{sub}/")) if sub else (lambda n: True))
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)
    _console().print(f"wrote {len(files)} figure files to {dest}")


@app.command("figures")
def figures_cmd(result: Annotated[Path, typer.Argument(help="A result.nc written by 'cftlab run'.")],
                out: Annotated[Path | None, typer.Option(help="Directory for the PNG and PDF files (default: "
                                                         "figures/ next to the result).")] = None,
                baseline: Annotated[Path | None, typer.Option(help="result.nc of the ft-no-compensation run for "
                                                              "Fig. 11 (default: simulate it).")] = None,
                fig11: Annotated[bool, typer.Option(help="Produce Fig. 11 (needs the companion run).")] = True,
                progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True) -> None:
    """Regenerate the paper's Figs. 5-11 from a saved result (PNG and PDF)."""
    from .errors import CftlabError
    from .results import Result

    try:
        res = Result.load(result)
        res.check_variables(("q", "e", "tau", "xtilde", "x0"), "figures")
        res.seed  # noqa: B018 - checks the attribute before anything is drawn
    except CftlabError as exc:
        _fail(str(exc))
    if out is None:   # figures/ next to the result; listed in the run directory's outputs manifest if it has one
        root = result.parent
        _no_symlink(root / "figures", "figures directory")
        _figures(res, root, "figures", baseline, progress, fig11, manifest=(root / OUTPUTS_MANIFEST).is_file())
    else:
        _check_out(out)
        _figures(res, out, "", baseline, progress, fig11)


@app.command()
def animate(result: Annotated[Path, typer.Argument(help="A result.nc written by 'cftlab run'.")],
            out: Annotated[Path, typer.Option(help="Output file (.gif; an .mp4 is added where ffmpeg exists).")
                           ] = Path("formation.gif"),
            fps: Annotated[int, typer.Option(help="Frames per second.")] = 20,
            frames: Annotated[int, typer.Option(help="Number of frames.")] = 150) -> None:
    """Animate the formations moving, with the leaders and the formation outlines."""
    from .errors import CftlabError

    if out.suffix.lower() not in (".gif", ".mp4"):
        _fail(f"--out = {str(out)!r}: expected a .gif or .mp4 file name")
    from .results import Result

    if fps < 1 or frames < 2:
        _fail(f"--fps = {fps}, --frames = {frames}: expected fps >= 1 and frames >= 2")
    _no_symlink(out, "--out")
    _check_out(out.parent, "--out's directory")
    try:
        res = Result.load(result)
        res.check_variables(("q", "x0"), "animate")
        paths = _publish_animation(res, out, fps, frames)
    except CftlabError as exc:
        _fail(str(exc))
    _console().print("wrote " + ", ".join(str(p) for p in paths))


def _publish_animation(res: Any, out: Path, fps: int, frames: int) -> list[Path]:
    """Render the animation into a private temporary directory beside ``out``, then rename the files into place."""
    import shutil

    from .plots import animate as _animate

    out.parent.mkdir(parents=True, exist_ok=True)
    tmpdir = Path(tempfile.mkdtemp(prefix=".tmp-animate-", dir=out.parent))
    try:
        paths = _animate(res, tmpdir / out.name, fps=fps, frames=frames)
        files = {Path(p).name: (lambda t, src=Path(p): os.replace(src, t)) for p in paths}
        _write_outputs(out.parent, files)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    return [out.parent / Path(p).name for p in paths]


@app.command("compare")
def compare_cmd(scenario: ScenarioArg = "paper",
                controllers: Annotated[str, typer.Option(help="Comma-separated controller kinds.")] =
                "hfna,ft-no-compensation,smc-sign,pd-consensus,ntsm",
                seeds: Annotated[str, typer.Option(help="Seeds, e.g. 0-9 or 1,4,7.")] = "0-9",
                record_every: Annotated[float, typer.Option(help="Recording period (s) for the metrics.")] = 0.002,
                set_: SetOpt = None,
                out: Annotated[Path, typer.Option(help="Output directory.")] = Path("runs/compare"),
                progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True) -> None:
    """Compare controllers over seeds (mean ± std): the measured version of the paper's Table 3."""
    from rich.table import Table

    from .compare import compare, parse_seeds, table_rows, write_compare
    from .errors import CftlabError

    _check_out(out)
    try:
        sc = _load(scenario, set_)
        seed_list = parse_seeds(seeds)
        ctr = [c.strip() for c in controllers.split(",") if c.strip()]
        comp = compare(sc, ctr, seed_list, record_every=record_every, progress=progress)
    except CftlabError as exc:
        _fail(str(exc))
    _publish_dir(out, lambda d: write_compare(comp, d))
    t = Table(title=f"{sc.name}: mean ± std over seeds {seeds} ({len(seed_list)} runs per controller)",
              header_style="bold")
    t.add_column("metric")
    for c in ctr:
        t.add_column(c, justify="right")
    for row in table_rows(comp):
        t.add_row(*row)
    con = _console()
    con.print(t)
    con.print(f"wrote {out}/compare.csv, compare_summary.csv, compare.png, compare.pdf")


@app.command()
def check(scenario: ScenarioArg = "paper", set_: SetOpt = None,
          generate: Annotated[str | None, typer.Option(help=GENERATE_HELP)] = None) -> None:
    """Validate a scenario and the graph assumptions (1-2) without simulating."""
    from rich.table import Table

    from .errors import CftlabError

    try:
        sc = _load_or_generate(scenario, set_, generate)
        topo = sc.topology()
        rep = topo.check()
        model = sc.build(check_graph=False)   # the events' intervals are reported below, not refused
        mass_note = _check_mass_matrix(sc, model)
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
    rows = getattr(model.controller, "check_rows", None)   # the controller's own rules, as it states them
    for check, result in rows() if rows is not None else [(f"controller: {c.kind}", "ok (its table is valid)")]:
        t.add_row(check, result)
    t.add_row("observer: m1/n1 > 1 > m2/n2", f"ok ({o.m1 / o.n1:g} > 1 > {o.m2 / o.n2:g})")
    bounds = model.leaders.acceleration_bounds(sc.simulation.t_end)
    shown = ", ".join(f"{b:.4g}" for b in bounds) if len(bounds) <= 10 else \
        f"{len(bounds)} leaders, from {bounds.min():.4g} to {bounds.max():.4g}"
    t.add_row("Assumption 3: leader acceleration bounds", shown)
    tree = getattr(model.plant, "tree", None)
    if tree is not None:
        t.add_row("robot: URDF (masses > 0, inertias PSD with the triangle inequality, limits)",
                  f"ok ({tree.path}: d = {tree.dof}, joints {', '.join(tree.joint_names)}; moving mass "
                  f"{float(tree.mass.sum()):.4g} kg)")
    from .config.build import joint_limit_violations

    lost = []
    if model.events is not None:   # Assumptions 1-2 on every topology interval of the events
        ev = model.events
        for row, msg in zip(ev.describe(), ev.assumptions, strict=True):
            a, b = row["t0"], row["t1"]
            act = [ev.label(j) for j in row["events"]]
            t.add_row(f"events interval [{a:g}, {b:g}) s: {'; '.join(act) or 'no event'}",
                      "Assumptions 1-2 ok" if msg is None else f"[bold yellow]{msg}[/]")
            if msg is not None:
                lost.append(((a, b), msg))
    viol = joint_limit_violations(sc, model)
    if hasattr(model.plant, "joint_limits"):
        t.add_row("references and initial range within the joint limits",
                  "ok" if not viol else "[bold yellow]no[/]: " + "; ".join(viol))
    t.add_row("robots: M(q) positive definite (at q = 0 and the initial draw)", mass_note)
    t.add_row("control", model.sampling.describe() + ("" if model.external is None
                                                        else f"; true plant: {model.external.describe()}"))
    t.add_row("integration", f"{sc.simulation.integrator}, dt = {sc.simulation.dt:g} s, "
              f"t_end = {sc.simulation.t_end:g} s, record every {sc.simulation.record_every:g} s")
    if lost:   # the title does not say "valid" for a run whose graph loses its assumptions on an interval
        t.title = (f"scenario {sc.name} ({sc.source}): Assumptions 1-2 lost on {len(lost)} events interval(s)"
                   + (" (allowed by simulation.allow_assumption_violations)"
                      if sc.simulation.allow_assumption_violations else ""))
    _console().print(t)
    if lost and not sc.simulation.allow_assumption_violations:
        (a, b), msg = lost[0]
        _fail(f"events: on the interval [{a:g}, {b:g}) s the graph loses its assumptions: {msg}; set "
              "simulation.allow_assumption_violations = true to run anyway")


def _check_mass_matrix(sc: Any, model: Any) -> str:
    """Refuse a robot whose mass matrix M(q) is singular (for example a point mass on its joint's axis): the
    closed loop inverts M at every step. Checked at q = 0 and at the initial draw of the scenario's seed."""
    import numpy as np

    from .errors import ScenarioError

    q0 = np.asarray(sc.sample_initial(sc.simulation.seed)[0], dtype=float)
    worst = math.inf
    for q in (np.zeros_like(q0), q0):
        M = np.asarray(model.plant.inertia(q), dtype=float)
        ev = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, -1, -2)))
        lo, hi = ev[..., 0], ev[..., -1]
        rel = np.where(np.isfinite(lo) & np.isfinite(hi) & (hi > 0), lo / np.where(hi > 0, hi, 1.0), -np.inf)
        i = int(np.argmin(rel))
        worst = min(worst, float(rel[i]))
        if not rel[i] > 1e-12:
            label = i + sc.graph.index_base
            raise ScenarioError("robots.true", f"the mass matrix M(q) of robot {label} is singular at q = "
                                f"{np.round(q[i], 4).tolist()} (eigenvalues {lo[i]:.3g} .. {hi[i]:.3g}): a body's "
                                "mass lies on its joint's axis with no rotational inertia, so that joint moves "
                                "nothing; give the body inertia or lock the joint")
    return f"ok (smallest eigenvalue / largest >= {worst:.3g})"


@app.command()
def summary(result: Annotated[Path, typer.Argument(help="A result.nc written by 'cftlab run'.")]) -> None:
    """Print the summary table of a saved result."""
    from .errors import CftlabError
    from .results import Result

    try:
        res = Result.load(result)
        status = str(res.attrs.get("status", "complete"))
        summ = res.summary()
        last, end = (_attr_float(res, "last_time"), _attr_float(res, "t_end")) if status != "complete" else (0, 0)
    except CftlabError as exc:
        _fail(str(exc))
    con = _console()
    if status != "complete":
        con.print(f"[bold red]status: {status}[/] — the run stopped at t = {last:g} s "
                  f"of {end:g} s; the metrics below describe that part only")
    con.print(_summary_table(summ, f"{result} (status {status})", res.attrs.get("controller")))
    if status != "complete":
        raise typer.Exit(4)


def _attr_float(res: Any, name: str) -> float:
    from .errors import ResultError

    v = res.attrs.get(name, 0.0)
    try:
        return float(v)
    except (TypeError, ValueError):
        raise ResultError(f"result: the attribute {name} = {v!r}: expected a number") from None


@app.command()
def bounds(scenario: ScenarioArg, set_: SetOpt = None) -> None:
    """Settling-time bounds T_e, T_l, T_f (docs/model.md §3, §7, §8) under every convention, with their conditions."""
    from rich.table import Table

    from . import bounds as B
    from .errors import CftlabError

    try:
        sc = _load(scenario, set_)
        obs = B.observer_phase(sc)
    except CftlabError as exc:
        _fail(str(exc))
    try:
        reach, slide = B.local_phases(sc)
        times = B.paper_times(sc)
    except CftlabError as exc:   # a controller without HFNA's law: the observer's bound only
        local_note = str(exc)
    else:
        local_note = None
    t = Table(title=f"settling-time bounds of {sc.name}", header_style="bold")
    for col in ("phase", "sigma", "eta", "p", "q", "theta", "classical", "theta-variant", "exact (least)"):
        t.add_column(col, justify="right" if col != "phase" else "left")
    for ph in (obs,) if local_note else (obs, reach, slide):
        try:
            tv = f"{ph.bound('theta'):.4f}"
        except CftlabError:
            tv = "n/a (theta > 1)"
        t.add_row(ph.name, f"{ph.sigma:.4g}", f"{ph.eta:.4g}", f"{ph.p:.4g}", f"{ph.q:.4g}", f"{ph.theta:.4g}",
                  f"{ph.bound('classical'):.4f}", tv, f"{ph.bound('exact'):.4f}")
    con = _console()
    con.print(t)
    if local_note:
        con.print(f"T_e = {obs.bound('classical'):.4f} s (eq. (15)); no local-layer bound: {local_note}")
        return
    t2 = Table(title="T_e, T_l, T_f = T_e + T_l (s)", header_style="bold")
    for col in ("convention", "T_e", "T_l", "T_f", "how"):
        t2.add_column(col)
    how = {"paper": "eta-terms of each local phase (reproduces the printed 0.38 / 9.36 / 9.74)",
           "classical": "both terms of both local phases (Lemma 1)",
           "exact": "least upper bound of each phase (Aldana-Lopez et al. 2019)"}
    for conv, v in times.items():
        t2.add_row(conv, f"{v['T_e']:.4f}", f"{v['T_l']:.4f}", f"{v['T_f']:.4f}", how[conv])
    con.print(t2)
    c, o = sc.controller, sc.observer
    t3 = Table(title="conditions", header_style="bold")
    t3.add_column("condition")
    t3.add_column("needed by")
    t3.add_column("met")
    rows = [
        ("m1/n1 > 1 > m2/n2", "observer (8)", o.m1 / o.n1 > 1 > o.m2 / o.n2),
        ("sigma_min, eta_min > 0", "observer (9)", min(o.sigma) > 0 and min(o.eta) > 0),
        ("theta_1 <= 1", "theta-variant of T_e", obs.theta <= 1),
        ("m3 > n3, m4 < n4 < 2 m4 (odd)", "local layer, NTSM", c.m3 > c.n3 and c.m4 < c.n4 < 2 * c.m4),
        ("m3/n3 >= 1 + m4/n4", "Gamma_i non-singular (docs/model.md §11.2)", c.m3 * c.n4 >= c.n3 * (c.n4 + c.m4)),
        ("theta_2 <= 1", "eq. (27) variant of T_l", reach.theta <= 1),
        ("beta_i >= |K~^T phi|_inf + varpi~_i", "eq. (16)", "not checkable (unknown K~, varpi~)"),
    ]
    for cond, need, ok in rows:
        t3.add_row(cond, need, ok if isinstance(ok, str) else ("yes" if ok else "NO"))
    con.print(t3)


@app.command()
def sweep(scenario: ScenarioArg,
          samples: Annotated[int, typer.Option(help="Initial-state draws per grid point.")] = 8,
          seed: Annotated[int, typer.Option(help="Root seed (numpy SeedSequence).")] = 0,
          set_: Annotated[list[str] | None, typer.Option("--set", help="key.path=v1,v2,... (a grid axis; "
                                                         "one value = a fixed override).")] = None,
          workers: Annotated[int, typer.Option(help="Local worker processes.")] = 1,
          scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address tcp://host:port.")] = None,
          batch: Annotated[int, typer.Option(help="Seeds per vectorised integration.")] = 8,
          out: Annotated[Path, typer.Option(help="Output directory (resumable).")] = Path("runs/sweep"),
          progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True) -> None:
    """Seeded Monte Carlo / parameter sweep; resumes an interrupted sweep with the same arguments."""
    from .errors import CftlabError
    from .sweep import parse_grid, run_sweep

    _check_out(out)
    _check_seed(seed)
    try:
        sc = _load(scenario, None)
        grid = parse_grid(set_ or [])
        fixed = {k: v[0] for k, v in grid if len(v) == 1}
        if fixed:
            sc = sc.with_overrides(fixed)
        grid = [(k, v) for k, v in grid if len(v) > 1]
        info = run_sweep(sc, samples, seed, out, grid=grid, workers=workers, scheduler=scheduler, batch=batch,
                         progress=progress)
    except CftlabError as exc:
        _fail(str(exc))
    rate = info["samples_per_min"]
    _console().print(f"sweep: {info['done']}/{info['total']} samples ({info['failed']} failed), "
                     f"{info['computed']} computed now, {info['skipped']} already done, "
                     f"{info['wall_s']:.1f} s" + (f", {rate:.1f} samples/min" if rate else "")
                     + f"; wrote {out / 'metrics.csv'}"
                     + (f" and {out / 'sweep.nc'}" if (out / "sweep.nc").exists() else
                        " (no sweep.nc: no sample succeeded; the errors are in metrics.csv)"))
    if info["ok"] == 0 and info["total"] > 0:
        raise typer.Exit(3)


@app.command()
def rerun(sweep_dir: Annotated[Path, typer.Argument(help="A sweep output directory.")],
          sample: Annotated[int, typer.Argument(help="Global sample index (metrics.csv 'sample').")],
          out: Annotated[Path | None, typer.Option(help="Write result.nc and summary.json here.")] = None) -> None:
    """Rerun one sample of a sweep alone and print its metrics."""
    from .errors import CftlabError, SimulationDiverged
    from .results import write_netcdf
    from .sweep import rerun as _rerun

    if out is not None:
        _check_out(out)
        if (out / "result.nc").exists():
            _fail(f"--out = {str(out)!r}: the directory already holds a result; choose another --out")

    def announce(mods: list[str]) -> None:
        _console(stderr=True).print(f"rerun: importing the Python module(s) {', '.join(map(repr, mods))} named by "
                                    f"{sweep_dir / 'sweep.json'} (--allow-python)")

    try:
        res = _rerun(sweep_dir, sample, announce=announce)
        summ = res.summary()
    except CftlabError as exc:
        _fail(str(exc), 3 if isinstance(exc, SimulationDiverged) else 2)
    if out is not None:
        _write_outputs(out, {"result.nc": lambda p: write_netcdf(res.ds, p),
                             "summary.json": lambda p: p.write_text(json.dumps(summ, indent=2) + "\n")},
                       manifest=True)
    _console().print(_summary_table(summ, f"sample {sample} of {sweep_dir} (seed {res.seed})",
                                                   res.attrs.get("controller")))


study_app = typer.Typer(help="Studies that test the paper's claims by simulation.", no_args_is_help=True)
app.add_typer(study_app, name="study")


@study_app.command("fixed-time")
def study_fixed_time(scenario: ScenarioArg = "paper",
                     samples: Annotated[int, typer.Option(help="Samples per family and magnitude.")] = 5,
                     k_min: Annotated[int, typer.Option(help="Smallest magnitude exponent k (10^k).")] = -2,
                     k_max: Annotated[int, typer.Option(help="Largest magnitude exponent k.")] = 4,
                     families: Annotated[str, typer.Option(help="observer, tracking, both (comma-separated).")] =
                     "observer,tracking,both",
                     integrator: Annotated[str, typer.Option(
                         help="ros34pw2 (linearly implicit: reaches 10^4), bs3 or dopri5 (explicit, error-controlled), "
                              "or 'scenario' for the scenario's own integrator and step.")] = "ros34pw2",
                     rtol: Annotated[float | None, typer.Option(
                         help="Relative tolerance (atol = rtol / 100; default 1e-4 for ros34pw2, 1e-6 for the "
                              "explicit pairs).")] = None,
                     seed: Annotated[int, typer.Option(help="Root seed.")] = 0,
                     workers: Annotated[int, typer.Option(help="Worker processes (one family x magnitude each).")] = 1,
                     set_: SetOpt = None,
                     out: Annotated[Path, typer.Option(help="Output directory.")] = Path("runs/fixed-time"),
                     progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True) -> None:
    """Settling times against initial magnitudes 10^k per family, with T_e and T_f; prints the verdicts."""
    _check_out(out)
    _check_seed(seed)
    from rich.table import Table

    from .errors import CftlabError
    from .study import fixed_time_study, write_study

    if k_max < k_min:
        _fail(f"--k-max = {k_max}: expected >= --k-min = {k_min}")
    if samples < 1:
        _fail(f"--samples = {samples}: expected >= 1")
    if integrator not in ("ros34pw2", "bs3", "dopri5", "scenario"):
        _fail(f"--integrator = {integrator!r}: expected ros34pw2, bs3, dopri5 or scenario")
    if rtol is None:
        rtol = 1e-4 if integrator == "ros34pw2" else 1e-6
    if not (rtol > 0 and math.isfinite(rtol)):
        _fail(f"--rtol = {rtol}: expected a positive number")
    fams = [f.strip() for f in families.split(",") if f.strip()]
    try:
        sc = _load(scenario, set_)
        st = fixed_time_study(sc, ks=list(range(k_min, k_max + 1)), samples=samples, seed=seed, workers=workers,
                              progress=progress, families=fams,
                              integrator=None if integrator == "scenario" else integrator, rtol=rtol,
                              atol=rtol / 100)
    except CftlabError as exc:
        _fail(str(exc))
    _publish_dir(out, lambda d: write_study(st, d))
    how = f"{st['integrator']}, rtol {st['rtol']:g}" if st["rtol"] else f"{st['integrator']}, dt {st['dt']:g} s"
    t = Table(title=f"fixed-time study of {sc.name} ({samples} samples per point, t_end = "
                    f"{sc.simulation.t_end:g} s, {how})", header_style="bold")
    for col in ("family", "magnitude", "diverged", "observer max (s)", "|e|<0.1 median/max (s)",
                "|e|<0.01 median/max (s)", "not settled", "Δ at rtol/10 (s)"):
        t.add_column(col, justify="right")
    for p in st["per_magnitude"]:
        t.add_row(p["family"], f"1e{p['k']:g}", str(p["diverged"]), _fmt(p["observer_time_max"]),
                  f"{_fmt(p['tracking_time_0_1_median'])} / {_fmt(p['tracking_time_0_1_max'])}",
                  f"{_fmt(p['tracking_time_0_01_median'])} / {_fmt(p['tracking_time_0_01_max'])}",
                  str(p["not_settled_0_1"]), "-" if p["convergence_max_change"] is None
                  else f"{p['convergence_max_change']:.3g}")
    con = _console()
    con.print(t)
    for fam, v in st["verdicts"].items():
        con.print(f"verdict ({fam}): {v}")
    con.print(f"wrote {out}/study.csv, study.json, study.png, study.pdf")


def _floats(opt: str, raw: str) -> list[float]:
    vals = []
    for part in raw.split(","):
        try:
            v = float(part)
        except ValueError:
            _fail(f"{opt} = {raw!r}: {part.strip()!r} is not a number (expected numbers with commas, e.g. 1,10,100)")
        if not math.isfinite(v) or v < 0:
            _fail(f"{opt} = {raw!r}: {part.strip()} is not a finite number >= 0")
        vals.append(v)
    return vals


@study_app.command("learning")
def study_learning(scenario: ScenarioArg = "paper-learning",
                   alpha1: Annotated[str, typer.Option(help="Adaptation rates alpha1, comma-separated.")] =
                   "0.1,1,10,100,1000",
                   beta: Annotated[str, typer.Option(help="Robust gains beta, comma-separated.")] = "1,5,10,20,50",
                   samples: Annotated[int, typer.Option(help="Seeded initial draws per grid point.")] = 3,
                   seed: Annotated[int, typer.Option(help="Root seed.")] = 0,
                   workers: Annotated[int, typer.Option(help="Local worker processes.")] = 1,
                   scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address tcp://host:port.")]
                   = None,
                   set_: SetOpt = None,
                   out: Annotated[Path, typer.Option(help="Output directory (resumable).")] = Path("runs/learning"),
                   progress: Annotated[bool, typer.Option(help="Show progress bars.")] = True) -> None:
    """hfna against ft-no-compensation over alpha1 x beta: heat maps, CSV (resumable, seeded)."""
    _check_out(out)
    _check_seed(seed)
    from rich.table import Table

    from .errors import CftlabError
    from .learning import learning_study

    a1, b = _floats("--alpha1", alpha1), _floats("--beta", beta)
    if samples < 1:
        _fail(f"--samples = {samples}: expected >= 1")
    try:
        sc = _load(scenario, set_)
        res = learning_study(sc, a1, b, samples=samples, seed=seed, out=out, workers=workers, scheduler=scheduler,
                             progress=progress)
    except CftlabError as exc:
        _fail(str(exc))
    t = Table(title=f"learning study of {sc.name} ({samples} seeds per cell; means; e and eps after 5 s)",
              header_style="bold")
    for col in ("beta", "alpha1", "RMS e hfna", "RMS e baseline", "ratio", "peak |tau| hfna", "eps/F hfna",
                "varpi growth", "failed"):
        t.add_column(col, justify="right")
    def f(v: Any) -> str:
        return "-" if v is None else f"{v:.3g}"

    for r in res["table"]:
        t.add_row(f"{r['beta']:g}", f"{r['alpha1']:g}", f(r["hfna_rms_error_after"]), f(r["baseline_rms_error_after"]),
                  f(r["error_ratio"]), f(r["hfna_peak_torque"]), f(r["hfna_eps_ratio"]), f(r["hfna_varpi_growth"]),
                  str(r["hfna_failed"] + r["baseline_failed"]))
    con = _console()
    con.print(t)
    con.print(f"wrote {out}/learning.csv, learning.json, learning.png, learning.pdf (samples in {out}/hfna, "
              f"{out}/ft-no-compensation)")


@study_app.command("robustness")
def study_robustness(scenario: ScenarioArg = "paper",
                     controllers: Annotated[str, typer.Option(help="Controller kinds, comma-separated.")] =
                     "hfna,ft-no-compensation,ntsm,pd-consensus",
                     delay: Annotated[str, typer.Option(help="Communication delays in ms (> 0), comma-separated.")] =
                     "5,10,20,50",
                     noise: Annotated[str, typer.Option(help="Noise std on q in rad (10x on qd), comma-separated.")] =
                     "0.0001,0.001,0.01",
                     loss: Annotated[str, typer.Option(help="Packet-loss probabilities (0 < p < 1), comma-separated.")]
                     = "0.1,0.3,0.5",
                     samples: Annotated[int, typer.Option(help="Seeded initial draws per point.")] = 3,
                     seed: Annotated[int, typer.Option(help="Root seed.")] = 0,
                     t_end: Annotated[float | None, typer.Option(help="Horizon (default: the scenario's).")] = None,
                     workers: Annotated[int, typer.Option(help="Local worker processes.")] = 1,
                     scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address tcp://host:port.")]
                     = None,
                     set_: SetOpt = None,
                     out: Annotated[Path, typer.Option(help="Output directory (resumable).")] = Path("runs/robustness"),
                     progress: Annotated[bool, typer.Option(help="Show progress bars.")] = True) -> None:
    """Delay, noise and packet loss, one at a time, for each controller: final error, settling, chattering."""
    _check_out(out)
    _check_seed(seed)
    from rich.table import Table

    from .errors import CftlabError
    from .robustness import robustness_study

    ctrls = [c.strip() for c in controllers.split(",") if c.strip()]
    d, n, lo = _floats("--delay", delay), _floats("--noise", noise), _floats("--loss", loss)
    if samples < 1:
        _fail(f"--samples = {samples}: expected >= 1")
    try:
        sc = _load(scenario, set_)
        res = robustness_study(sc, ctrls, d, n, lo, samples=samples, seed=seed, out=out, workers=workers,
                               scheduler=scheduler, t_end=t_end, progress=progress)
    except CftlabError as exc:
        _fail(str(exc))
    t = Table(title=f"robustness of {sc.name} ({samples} seeds per point; means)", header_style="bold")
    for col in ("controller", "factor", "value", "final max|e|", "RMS e after 5 s", "within ±0.1 from",
                "chattering", "settled", "failed"):
        t.add_column(col, justify="right")

    def f(v: Any) -> str:
        return "-" if v is None else f"{v:.3g}"

    for r in res["table"]:
        t.add_row(r["controller"], r["factor"], f"{r['value']:g}", f(r["final_max_abs_e"]), f(r["rms_error_after"]),
                  f(r["tracking_time"]), f(r["chattering"]), f"{r['settled']}/{samples}", str(r["failed"]))
    con = _console()
    con.print(t)
    con.print(f"wrote {out}/robustness.csv, robustness.json, robustness.png, robustness.pdf")


@study_app.command("sampling")
def study_sampling(scenario: ScenarioArg = "paper",
                   periods: Annotated[str, typer.Option(help="Controller periods in ms (> 0), comma-separated.")] =
                   "0.1,0.2,0.5,1,2,5,10",
                   samples: Annotated[int, typer.Option(help="Seeded initial draws per period.")] = 3,
                   seed: Annotated[int, typer.Option(help="Root seed.")] = 0,
                   delay: Annotated[bool, typer.Option("--delay", help="Also run every period with one period of "
                                                       "computation delay.")] = False,
                   t_end: Annotated[float | None, typer.Option(help="Horizon (default: the scenario's).")] = None,
                   workers: Annotated[int, typer.Option(help="Local worker processes.")] = 1,
                   scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address tcp://host:port.")]
                   = None,
                   set_: SetOpt = None,
                   out: Annotated[Path, typer.Option(help="Output directory (resumable).")] = Path("runs/sampling"),
                   progress: Annotated[bool, typer.Option(help="Show progress bars.")] = True) -> None:
    """A digital controller at each period (zero-order hold) against the continuous one: error, settling, torque."""
    _check_out(out)
    _check_seed(seed)
    from rich.table import Table

    from .errors import CftlabError
    from .sampling_study import sampling_study

    for part in periods.split(","):
        try:
            if float(part) <= 0:
                _fail(f"--periods = {periods!r}: {part.strip()} is not a period > 0 (in ms; the continuous baseline "
                      "is always run)")
        except ValueError:
            pass   # _floats names it
    ms = _floats("--periods", periods)
    if samples < 1:
        _fail(f"--samples = {samples}: expected >= 1")
    try:
        sc = _load(scenario, set_)
        res = sampling_study(sc, [v / 1000 for v in ms], samples=samples, seed=seed, out=out, delay=delay,
                             workers=workers, scheduler=scheduler, t_end=t_end, progress=progress)
    except CftlabError as exc:
        _fail(str(exc))
    a = f"{res['after']:g} s"
    t = Table(title=f"sampled-data {sc.name} ({samples} seeds per period; means; {res['integrator']} at dt = "
                    f"{res['dt']:g} s, {res['t_end']:g} s)", header_style="bold")
    for col in ("period (ms)", "delay", "final max|e|", f"RMS e after {a}", "within ±0.1 from",
                f"chattering after {a}", "max|tau|", "settled", "failed"):
        t.add_column(col, justify="right")

    def f(v: Any) -> str:
        return "-" if v is None else f"{v:.3g}"

    for r in res["table"]:
        t.add_row("continuous" if r["period_ms"] == 0 else f"{r['period_ms']:g}", "yes" if r["delay"] else "no",
                  f(r["final_max_abs_e"]), f(r["rms_error_after"]), f(r["tracking_time"]), f(r["chattering"]),
                  f(r["peak_torque"]), f"{r['settled']}/{samples}", str(r["failed"]))
    con = _console()
    con.print(t)
    con.print(f"wrote {out}/sampling.csv, sampling.json, sampling.png, sampling.pdf")


@app.command()
def converge(scenario: ScenarioArg = "paper",
             seed: Annotated[int | None, typer.Option(help="Seed (default: the scenario's).")] = None,
             factor: Annotated[float | None, typer.Option(help="Tolerance divisor (adaptive) or step divisor "
                                                          "(fixed step), default 10.")] = None,
             record_every: Annotated[float | None, typer.Option(help="Recording interval of both runs (default "
                                                                "1 ms where it divides the steps).")] = None,
             set_: SetOpt = None,
             out: Annotated[Path | None, typer.Option(help="Write convergence.json here.")] = None,
             progress: Annotated[bool, typer.Option(help="Show progress bars.")] = True) -> None:
    """Rerun with a tighter tolerance or a smaller step: the change of every headline metric and of e(t)."""
    from rich.table import Table

    from .convergence import convergence as check_convergence
    from .errors import CftlabError, SimulationDiverged

    _check_seed(seed)
    if out is not None:
        _check_out(out)
    try:
        sc = _load(scenario, set_)
        res = check_convergence(sc, seed, factor=factor, record_every=record_every, progress=progress)
    except CftlabError as exc:
        _fail(str(exc), 3 if isinstance(exc, SimulationDiverged) else 2)
    ref = res["refinement"]
    t = Table(title=f"convergence of {sc.name} (seed {res['seed']}, {res['integrator']}): {ref['base']} against "
                    f"{ref['refined']}, records every {res['record_every']:g} s", header_style="bold")
    for col in ("metric", "base", "refined", "change", "relative", "ok"):
        t.add_column(col, justify="right" if col != "metric" else "left")
    for r in res["metrics"]:
        t.add_row(r["metric"], _fmt(r["base"]), _fmt(r["refined"]), _fmt(r["abs_change"]),
                  "-" if r["rel_change"] is None else f"{r['rel_change']:.2%}", "yes" if r["passed"] else "NO")
    con = _console()
    con.print(t)
    c = res["cost"]
    con.print(f"max |Δe(t)| = {res['max_abs_de']:.3g} rad (at t = {res['max_abs_de_at']:g} s); wall time "
              f"{c['base_wall_s']:.2f} s vs {c['refined_wall_s']:.2f} s; criteria: {res['criteria']}")
    con.print("passed" if res["passed"] else "FAILED: " + "; ".join(res["reasons"]))
    if out is not None:
        _write_outputs(out, {"convergence.json": lambda p: p.write_text(json.dumps(res, indent=2) + "\n")})
        con.print(f"wrote {out / 'convergence.json'}")


MAX_CLAIM_SAMPLES = 100_000


def _read_claims(path: Path) -> dict[str, Any]:
    """A stored ``cftlab claims --json`` file, checked (one line naming the file and what is wrong)."""
    try:
        res = json.loads(path.read_text())
    except FileNotFoundError:
        _fail(f"--from = {str(path)!r}: no such file")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        _fail(f"--from = {str(path)!r}: not a readable JSON file ({str(exc).splitlines()[0]})")
    if not isinstance(res, dict) or res.get("format") != "cftlab-claims/1" or not isinstance(res.get("records"), list):
        _fail(f"--from = {str(path)!r}: format = {res.get('format') if isinstance(res, dict) else None!r}, expected "
              "'cftlab-claims/1' (the file cftlab claims --json writes)")
    return res


def _claims_table(res: dict[str, Any]):
    from rich.table import Table

    t = Table(title=f"the paper's claims over {res['samples']} samples per regime (root seed {res['seed']}; "
                    f"{res['interval']} intervals; reproduced when the lower end >= {res['threshold']:g})",
              header_style="bold")
    for col in ("claim", "regime", "baseline", "measured", "k/N [95 % CI]", "verdict"):
        t.add_column(col)
    from rich.markup import escape

    from .claims import _cell_rate, _measured, _verdict_cell

    for r in res["records"]:
        v = _verdict_cell(r).replace("**", "")
        style = {"reproduced": "green", "holds by design": "yellow", "inconclusive": "yellow"}.get(r["verdict"], "red")
        t.add_row(escape(r["claim"]), r["regime"], escape(r["baseline"] or "-"), escape(_measured(r)),
                  _cell_rate(r), f"[{style}]{escape(v)}[/]")
    return t


@app.command()
def claims(samples: Annotated[int, typer.Option(help="Samples of the uncertainty per regime (N).")] = 200,
           seed: Annotated[int, typer.Option(help="Root seed of the samples.")] = 0,
           workers: Annotated[int, typer.Option(help="Local worker processes.")] = 1,
           scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address tcp://host:port.")] = None,
           out: Annotated[Path, typer.Option(help="Sweep directories, one per regime (resumable).")]
           = Path("runs/claims"),
           json_: Annotated[Path | None, typer.Option("--json", help="Write the records as JSON here.")] = None,
           markdown: Annotated[bool, typer.Option(help="Print the table as Markdown (docs/claims.md).")] = False,
           compact: Annotated[bool, typer.Option(help="With --markdown: claim, regime, baseline, k/N and verdict "
                                                 "only (README.md).")] = False,
           from_: Annotated[Path | None, typer.Option("--from", help="Print a stored --json file instead of "
                                                      "running.")] = None,
           sizes: Annotated[str | None, typer.Option(help="Also run the success rate against the uncertainty's "
                                                     "size at these uncertainty.scale values, e.g. 0.5,1,1.5 "
                                                     "(writes OUT/sizes.json and OUT/claims_sizes.png).")] = None,
           size_samples: Annotated[int, typer.Option(help="Samples per size and regime for --sizes.")] = 40,
           progress: Annotated[bool, typer.Option(help="Show progress bars.")] = False) -> None:
    """The paper's claims (Figs. 5-11, text) in the paper and paper-learning regimes, as success rates over N
    samples of each scenario's [uncertainty] with 95 % intervals; honest labels (docs/claims.md)."""
    from .errors import CftlabError

    if from_ is not None:
        res = _read_claims(from_)
    else:
        for opt, v in (("--samples", samples), ("--size-samples", size_samples)):
            if not 1 <= v <= MAX_CLAIM_SAMPLES:
                _fail(f"{opt} = {v}: expected 1 <= samples <= {MAX_CLAIM_SAMPLES:,} (each sample is about ten "
                      "simulations)")
        _check_seed(seed)
        if workers < 1:
            _fail(f"--workers = {workers}: expected >= 1")
        _check_out(out)
        if json_ is not None:
            _check_out(json_.parent, "--json")
            if json_.is_dir():
                _fail(f"--json = {str(json_)!r}: is a directory; expected a file name")
        size_list = _floats("--sizes", sizes) if sizes else None
        from .claims import claims_by_size, claims_table, plot_sizes

        try:
            if scheduler:
                from .sweep import check_scheduler

                check_scheduler(scheduler)
            res = claims_table(samples, seed, out, workers=workers, scheduler=scheduler, progress=progress)
            if size_list:
                sz = claims_by_size(size_list, size_samples, seed, out / "sizes", workers=workers,
                                    scheduler=scheduler, progress=progress)
                fig = plot_sizes(sz)
                _write_outputs(out, {"sizes.json": lambda p: p.write_text(json.dumps(sz, indent=1) + "\n"),
                                     "claims_sizes.png": lambda p: fig.savefig(p, dpi=130, format="png")})
        except CftlabError as exc:
            _fail(str(exc))
        if json_ is not None:
            _write_outputs(json_.parent, {json_.name: lambda p: p.write_text(json.dumps(res, indent=1) + "\n")})
    from .claims import CRITERIA
    from .claims import markdown as to_markdown

    if markdown:
        typer.echo(to_markdown(res, compact=compact))
        return
    con = _console()
    con.print(_claims_table(res))
    con.print("criteria: " + "; ".join(f"{k}: {v}" for k, v in CRITERIA.items()))


@app.command()
def view(result: Annotated[Path, typer.Argument(help="A result.nc written by 'cftlab run'.")],
         port: Annotated[int, typer.Option(help="Port to serve on (0: a free one).")] = 8080,
         host: Annotated[str, typer.Option(help="Address to listen on: 127.0.0.1 is this machine only; 0.0.0.0 "
                                                "every interface (anyone who reaches it sees the scene).")]
         = "127.0.0.1",
         screenshot: Annotated[Path | None, typer.Option(help="Render one frame in headless Chromium into this "
                                                         ".png file and exit (no server left running).")] = None,
         time_: Annotated[float | None, typer.Option("--time", help="Time (s) to show (default: the start).")]
         = None,
         size: Annotated[str, typer.Option(help="Screenshot size in pixels, WIDTHxHEIGHT.")] = "1280x800") -> None:
    """The run as an interactive 3-D scene in the browser (arms, slots, leaders, estimates, a time slider with
    the events), or one frame of it as a PNG (--screenshot). Needs the viewer extra."""
    from .errors import CftlabError
    from .results import Result

    try:
        from .view import find_chromium, require_viser, scene_data

        require_viser()
        if not 0 <= port <= 65535:
            _fail(f"--port = {port}: expected a port number 0..65535 (0: a free one)")
        m = re.fullmatch(r"(\d+)[xX](\d+)", size.strip())
        if m is None or not (64 <= int(m.group(1)) <= 8192 and 64 <= int(m.group(2)) <= 8192):
            _fail(f"--size = {size!r}: expected WIDTHxHEIGHT in pixels, each 64..8192 (e.g. 1280x800)")
        width, height = int(m.group(1)), int(m.group(2))
        if time_ is not None and not math.isfinite(time_):
            _fail(f"--time = {time_}: expected a finite time in seconds")
        if screenshot is not None:
            if screenshot.suffix.lower() != ".png":
                _fail(f"--screenshot = {str(screenshot)!r}: expected a .png file name")
            _no_symlink(screenshot, "--screenshot")
            _check_out(screenshot.parent, "--screenshot's directory")
            find_chromium()
        res = Result.load(result, lazy=True)
        data = scene_data(res)
        t0, t1 = data.span
        if time_ is not None and not (t0 - 1e-9 <= time_ <= t1 + 1e-9):
            _fail(f"--time = {time_:g}: outside the run [{t0:g}, {t1:g}] s")
    except CftlabError as exc:
        _fail(str(exc))
    con = _console()
    if screenshot is not None:
        from .view import screenshot as render

        try:
            png = render(data, screenshot, time_, width, height, write=lambda out, png: _write_outputs(
                out.parent, {out.name: lambda p: p.write_bytes(png)}))
        except CftlabError as exc:
            _fail(str(exc))
        shown = data.times[data.frame(time_ if time_ is not None else t0)]
        con.print(f"wrote {screenshot} ({width}x{height}, t = {shown:g} s, {len(png) // 1024} KiB)")
        return
    from .view import serve

    if host not in ("127.0.0.1", "localhost", "::1"):
        _console(stderr=True).print(f"[yellow]warning:[/] --host = {host}: the scene is served to every machine that "
                                    "can reach this address", markup=True, highlight=False, soft_wrap=True)

    def announce(url: str) -> None:
        con.print(f"serving the 3-D view of {result} at {url} (Ctrl-C stops)", soft_wrap=True)
        sys.stdout.flush()

    try:
        serve(data, host, port, time_, announce=announce)
    except CftlabError as exc:
        _fail(str(exc))
    con.print("stopped; the port is released")


@app.command()
def scenarios() -> None:
    """List the packaged scenarios."""
    from .config import load_scenario, packaged_scenarios

    for name in packaged_scenarios():
        _console().print(f"{name}: {load_scenario(name).description}")


def _one_line_warning(message: Any, category: type[Warning], filename: str, lineno: int, file: Any = None,
                      line: str | None = None) -> None:
    """cftlab's warnings as ``warning: <text>`` on stderr; others as Python prints them."""
    import warnings

    from .errors import CftlabWarning

    if issubclass(category, CftlabWarning):
        _console(stderr=True).print(f"[yellow]warning:[/] {message}", highlight=False, soft_wrap=True)
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


# Commands that never use Dask. xarray imports dask when it builds its first Dataset (only to test whether the
# arrays are dask arrays; 0.8 s) and dask.distributed in to_netcdf (to choose a file lock; 0.6 s), which was more
# than half of a warm `cftlab run paper`. For these commands the two are hidden from xarray (a None entry in
# sys.modules makes importlib report them missing), unless --allow-python lets a scenario's own modules run,
# which may want them. sweep, rerun, study and claims keep Dask.
NO_DASK_COMMANDS = frozenset({"run", "check", "figures", "animate", "compare", "summary", "bounds", "converge",
                              "scenarios", "view"})


def _hide_dask(argv: list[str]) -> None:
    cmd = next((a for a in argv[1:] if not a.startswith("-")), None)
    if cmd in NO_DASK_COMMANDS and "--allow-python" not in argv and not os.environ.get("CFTLAB_ALLOW_PYTHON"):
        for name in ("dask", "distributed"):
            if name not in sys.modules:
                sys.modules[name] = None  # type: ignore[assignment]


def main(argv: list[str] | None = None, standalone_mode: bool = True) -> int:
    """Entry point of the ``cftlab`` script: runs the command line and exits with its code.

    ``standalone_mode=False`` (tests) returns the exit code instead of exiting and lets an unexpected exception
    propagate. In the script, an exception that is not one of cftlab's one-line errors (a bug) prints one line
    naming it (``CFTLAB_DEBUG=1`` shows the traceback) and exits 1; Ctrl-C exits 130 with one line.
    """
    import atexit
    import gc
    import warnings

    # The cyclic garbage collector walked the objects numba, llvmlite, pydantic and xarray create while they
    # are imported (numba's typing registries: thousands of templates), and again at exit: a warm
    # `cftlab run paper` spent 0.165 s in the interpreter's last collections after its last line, and about
    # 0.1 s in collections during its imports. A command makes few cycles, so it collects rarely (the first
    # generation after 50,000 allocations instead of 700), and at exit, when everything is written and
    # closed, the collector is told the objects stay (the OS frees the memory).
    threshold = gc.get_threshold()
    gc.set_threshold(50_000, 20, 100)
    atexit.register(gc.freeze)
    try:   # Typer >= 0.2x vendors Click as typer._click; its exceptions are those classes
        from typer._click.exceptions import ClickException
        from typer.core import Abort
    except ImportError:  # pragma: no cover - older Typer on Click
        from click.exceptions import Abort, ClickException

    import logging

    warnings.showwarning = _one_line_warning
    # yourdfpy logs its parser's errors (a URDF that is not XML) before cftlab turns them into its one line
    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
    args = list(sys.argv[1:] if argv is None else argv)
    if standalone_mode:   # not in a test process, where other tests use Dask
        _hide_dask(["cftlab", *args])
    try:
        try:
            rv = app(args=args, prog_name="cftlab", standalone_mode=False)
        except ClickException as exc:  # usage errors: rich-formatted as typer does, exit 2
            from typer import rich_utils

            rich_utils.rich_format_error(exc)
            rv = exc.exit_code
        except (Abort, KeyboardInterrupt):
            _console(stderr=True).print("[bold red]error:[/] interrupted", markup=True)
            rv = 130
        except Exception as exc:  # a bug: one line, not a traceback (CFTLAB_DEBUG=1 shows it)
            import errno

            write_error = ((isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT,
                                                                       errno.EROFS))
                           or (isinstance(exc, RuntimeError) and str(exc).startswith("NetCDF: HDF error")))
            if write_error and os.environ.get("CFTLAB_DEBUG") != "1":   # a full disk in any command: one line
                from rich.markup import escape

                where = Path(getattr(exc, "filename", None) or ".")
                _console(stderr=True).print(f"[bold red]error:[/] {escape(_write_error(where, exc))}", markup=True,
                                            soft_wrap=True)
                return _exit(2, standalone_mode)
            if not standalone_mode or os.environ.get("CFTLAB_DEBUG") == "1":
                raise
            from rich.markup import escape

            first = str(exc).splitlines()[0] if str(exc) else ""
            _console(stderr=True).print(f"[bold red]error:[/] internal error ({type(exc).__name__}: "
                                        f"{escape(first[:300])}); please report it "
                                        "(CFTLAB_DEBUG=1 shows the traceback)",
                                        markup=True, soft_wrap=True)
            rv = 1
    finally:
        gc.set_threshold(*threshold)
    return _exit(rv if isinstance(rv, int) else 0, standalone_mode)


def _exit(code: int, standalone_mode: bool) -> int:
    if standalone_mode:
        sys.stdout.flush()
        sys.exit(code)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
