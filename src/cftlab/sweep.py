"""Seeded Monte Carlo and parameter sweeps: local processes by default, a Dask cluster on request.

A sweep is ``samples`` initial-state draws at every point of a parameter grid (the Cartesian product
of ``--set key=v1,v2,...``). Sample ``k`` uses the seed ``SeedSequence(seed).spawn(samples)[k]``
reduced to a 63-bit integer (stored), the same at every grid point (paired comparisons); global sample
index = ``point * samples + k``. Samples run in fixed chunks of ``batch`` seeds of one grid point
(one vectorised integration each), so the numbers do not depend on the number of workers, on the
scheduler, or on interruptions.

Output directory::

    sweep.json            manifest (scenario, grid, samples, seed, batch): a restart must match it
    samples/NNNNNN.nc     one finished sample (written atomically), or NNNNNN.failed.json
    metrics.csv           one row per sample: index, grid values, seed, status, metrics, error
    sweep.nc              every finished sample along a ``sample`` dimension

With ``summarize`` (a module-level function ``Dataset -> dict``), each worker reduces its samples to that
dictionary at full recorded resolution and stores ``samples/NNNNNN.json`` instead of the trajectory; there
is then no ``sweep.nc`` (``cftlab study learning`` works this way). With ``task`` (a module-level function
``(Scenario, seed) -> dict``) the worker calls it once per sample instead of integrating the scenario itself:
a task may run several simulations of its own per sample (``cftlab claims`` draws a model perturbation from
the seed and runs every controller variant on it); its dictionary is stored the same way.

A sweep that is interrupted and started again with the same arguments skips finished samples.
"""

from __future__ import annotations

import csv
import itertools
import json
import os
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError

__all__ = ["SweepPlan", "check_scheduler", "manifest_checksum", "parse_grid", "read_manifest", "rerun", "run_sweep",
           "sample_seeds", "seal_manifest"]

MANIFEST = "cftlab-sweep/1"


def _split_top(raw: str) -> list[str]:
    """Split on commas that are not inside brackets or quotes."""
    out, depth, cur, quote = [], 0, [], ""
    for ch in raw:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = ""
            continue
        if ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur))
    return [s.strip() for s in out]


def parse_grid(items: Iterable[str]) -> list[tuple[str, list[Any]]]:
    """``["a.b=1,2", "c=[0,1]"]`` -> ``[("a.b", [1, 2]), ("c", [[0, 1]])]`` (values read as TOML)."""
    from .config import parse_override

    grid: list[tuple[str, list[Any]]] = []
    for item in items:
        key, _, raw = item.partition("=")
        if not _:
            raise ConfigError(f"--set {item!r}: expected key.path=v1,v2,...")
        vals = [parse_override(f"{key}={v}")[1] for v in _split_top(raw)]
        if any(k == key.strip() for k, _ in grid):
            raise ConfigError(f"--set: key {key.strip()!r} is given twice")
        grid.append((key.strip(), vals))
    return grid


def sample_seeds(seed: int, samples: int) -> list[int]:
    """Per-sample integer seeds from ``numpy.random.SeedSequence(seed).spawn(samples)`` (63 bits each)."""
    if samples < 1:
        raise ConfigError(f"samples = {samples}: expected >= 1")
    return [int(c.generate_state(1, np.uint64)[0] >> np.uint64(1)) for c in np.random.SeedSequence(seed).spawn(samples)]


@dataclass
class SweepPlan:
    """What a sweep computes; equal plans give equal numbers."""

    scenario_toml: str
    samples: int
    seed: int
    grid: list[tuple[str, list[Any]]] = field(default_factory=list)
    batch: int = 8
    store: str = "datasets"   # or "metrics:<module>:<function>" (run_sweep's summarize), "task:<module>:<function>"

    def __post_init__(self) -> None:
        if self.batch < 1:
            raise ConfigError(f"batch = {self.batch}: expected >= 1")
        self.seeds = sample_seeds(self.seed, self.samples)

    @property
    def points(self) -> list[dict[str, Any]]:
        keys = [k for k, _ in self.grid]
        return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in self.grid))]

    @property
    def n_total(self) -> int:
        return len(self.points) * self.samples

    def chunks(self) -> list[tuple[int, list[int]]]:
        """``(point, [global sample indices])`` in fixed blocks of ``batch``."""
        out = []
        for p in range(len(self.points)):
            for start in range(0, self.samples, self.batch):
                ks = range(start, min(start + self.batch, self.samples))
                out.append((p, [p * self.samples + k for k in ks]))
        return out

    def manifest(self) -> dict[str, Any]:
        return {"format": MANIFEST, "scenario_toml": self.scenario_toml, "samples": self.samples,
                "seed": self.seed, "grid": [[k, v] for k, v in self.grid], "batch": self.batch,
                "sample_seeds": self.seeds, "store": self.store}


def _scenario_for(scenario_toml: str, point: dict[str, Any], allow_python: bool = False):
    import tomllib

    from .config import Scenario

    sc = Scenario.from_dict(tomllib.loads(scenario_toml), source="sweep", allow_python=allow_python)
    return sc.with_overrides(point) if point else sc


def _summarizer(store: str) -> Callable[[Any], dict[str, Any]] | None:
    if store == "datasets":
        return None
    import importlib

    _, mod, fn = store.split(":")
    return getattr(importlib.import_module(mod), fn)


def _run_chunk(scenario_toml: str, point: dict[str, Any], seeds: list[int], indices: list[int],
               allow_python: bool = False, store: str = "datasets") -> list[tuple[int, str, Any]]:
    """Worker: one batched integration; returns ``(index, "ok", Dataset or metrics dict)`` or
    ``(index, "failed", message)``.

    A divergence fails only the sample that diverged (the others are run again without it).
    """
    if store.startswith("task:"):
        return _run_task_chunk(scenario_toml, point, seeds, indices, allow_python, store)
    from .simulation import simulate_batch_tolerant

    summarize = _summarizer(store)
    res = simulate_batch_tolerant(_scenario_for(scenario_toml, point, allow_python), seeds, progress=False)
    out = []
    for idx, seed in zip(indices, seeds, strict=True):
        r = res[seed]
        if isinstance(r, str):
            out.append((idx, "failed", r))
        elif summarize is not None:
            out.append((idx, "ok", summarize(r.ds)))
        else:
            r.ds.attrs["sample"] = idx
            out.append((idx, "ok", r.ds))
    return out


def _run_task_chunk(scenario_toml: str, point: dict[str, Any], seeds: list[int], indices: list[int],
                    allow_python: bool, store: str) -> list[tuple[int, str, Any]]:
    """Worker of a ``task`` sweep: ``task(scenario, seed)`` per sample; a cftlab error (a diverged run, a
    perturbation outside a rule) fails that sample only, with its one-line message."""
    import importlib

    from .errors import CftlabError

    _, mod, fn = store.split(":")
    task = getattr(importlib.import_module(mod), fn)
    sc = _scenario_for(scenario_toml, point, allow_python)
    out: list[tuple[int, str, Any]] = []
    for idx, seed in zip(indices, seeds, strict=True):
        try:
            out.append((idx, "ok", task(sc, seed)))
        except CftlabError as exc:
            out.append((idx, "failed", str(exc)))
    return out


def _atomic_write(path: Path, writer: Callable[[Path], None]) -> None:
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
    os.close(fd)
    try:
        writer(Path(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def mean_of(rows: list[dict[str, Any]], key: str) -> float | None:
    """Mean of ``key`` over the rows of a sweep's metrics table where it has a value (None: none has)."""
    v = [float(r[key]) for r in rows if r.get(key) not in (None, "")]
    return float(sum(v) / len(v)) if v else None


def write_study(res: dict[str, Any], out: Path, stem: str, plot: Callable[[dict[str, Any]], Any]) -> None:
    """The outputs of a study built on sweeps: ``stem.csv`` (``res["table"]``, one row per dict), ``stem.json``
    (``res``) and ``stem.png`` / ``stem.pdf`` (``plot(res)``), each written atomically."""
    import csv

    table = res["table"]

    def write_csv(p: Path) -> None:
        with p.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(table[0]))
            w.writeheader()
            for r in table:
                w.writerow({k: ("" if v is None else v) for k, v in r.items()})

    _atomic_write(out / f"{stem}.csv", write_csv)
    _atomic_write(out / f"{stem}.json", lambda p: p.write_text(json.dumps(res, indent=1) + "\n"))
    fig = plot(res)
    _atomic_write(out / f"{stem}.png", lambda p: fig.savefig(p, dpi=130, format="png"))
    _atomic_write(out / f"{stem}.pdf", lambda p: fig.savefig(p, format="pdf"))


def _write_sealed(ds: Any, path: Path) -> None:
    """Write ``ds`` to ``path`` as NetCDF with its ``checksum`` attribute (cftlab.results.seal_file), as a result
    file is: ``summary`` of a sample file then verifies it instead of warning."""
    from .results import seal_file

    ds.to_netcdf(path, engine="netcdf4")
    seal_file(path)


def _sample_path(out: Path, idx: int, failed: bool = False, metrics: bool = False) -> Path:
    return out / "samples" / (f"{idx:06d}.failed.json" if failed else f"{idx:06d}.json" if metrics else
                              f"{idx:06d}.nc")


def _readable(path: Path) -> bool:
    """True when ``path`` opens as a NetCDF file with a time axis (not truncated or damaged)."""
    try:
        import netCDF4

        with netCDF4.Dataset(path) as nc:
            return "time" in nc.dimensions
    except Exception:
        return False


def _done(out: Path, idx: int) -> bool:
    return (_sample_path(out, idx).exists() or _sample_path(out, idx, True).exists()
            or _sample_path(out, idx, metrics=True).exists())


def run_sweep(scenario: Any, samples: int, seed: int, out: str | os.PathLike[str], *,
              grid: Sequence[tuple[str, list[Any]]] | None = None, workers: int = 1, scheduler: str | None = None,
              batch: int = 8, progress: bool = True, max_chunks: int | None = None,
              summarize: Callable[[Any], dict[str, Any]] | None = None,
              task: Callable[[Any, int], dict[str, Any]] | None = None) -> dict[str, Any]:
    """Run (or resume) a sweep; see the module docstring for the layout of ``out``.

    Parameters
    ----------
    scenario : Scenario or str
        Base scenario (grid overrides are applied on top of it).
    samples, seed : int
        Initial-state draws per grid point and the root seed.
    grid : list of (key, values)
        Parameter grid (Cartesian product); see :func:`parse_grid`.
    workers : int
        Local worker processes (1 = in this process).
    scheduler : str, optional
        ``tcp://host:port`` of a Dask distributed scheduler (needs the ``dask`` extra).
    batch : int
        Seeds per vectorised integration.
    max_chunks : int, optional
        Stop after this many chunks (for tests of interruption).
    summarize : callable, optional
        A module-level function ``Dataset -> dict`` of JSON numbers: store its value per sample instead of
        the trajectory (see the module docstring).
    task : callable, optional
        A module-level function ``(Scenario, seed) -> dict`` of JSON numbers run once per sample instead of the
        scenario's own integration (not with ``summarize``); stored like ``summarize``'s dictionary.

    Returns
    -------
    dict
        ``{"done": n, "failed": n, "computed": n, "skipped": n, "wall_s": t, "samples_per_min": r}``.
    """
    from .config import load_scenario

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    grid = list(grid or [])
    for key, vals in grid:  # validate every grid point before anything runs
        for v in vals:
            sc.with_overrides({key: v})
    store = "datasets"
    if summarize is not None and task is not None:
        raise ConfigError("run_sweep: give summarize or task, not both")
    for what, fn in (("summarize", summarize), ("task", task)):
        if fn is None:
            continue
        store = f"{'metrics' if what == 'summarize' else 'task'}:{fn.__module__}:{fn.__qualname__}"
        if "." in fn.__qualname__ or fn.__module__ == "__main__":
            raise ConfigError(f"{what} = {fn.__qualname__}: expected a module-level function of an "
                              "importable module (workers import it by name)")
    plan = SweepPlan(sc.to_toml(), samples, seed, grid, batch, store)
    for p in plan.points:
        sc.with_overrides(p) if p else sc
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out = {str(out)!r}: cannot write there (it exists and is not a directory)")
    man_path = out / "sweep.json"
    man = plan.manifest()
    if man_path.exists() or man_path.is_symlink():  # resume: the directory must hold this very sweep
        old = read_manifest(out)
        for k in man:
            if old.get(k, "datasets" if k == "store" else None) != man[k]:  # "store" is newer than format 1
                raise ConfigError(f"sweep directory {str(out)!r} holds a different sweep ({k!r} differs); "
                                  "use another --out or the same arguments")
    client = None
    if scheduler:  # connect before anything is written: an unreachable scheduler leaves nothing behind
        check_scheduler(scheduler)
        try:
            from dask.distributed import Client
        except ImportError as exc:  # pragma: no cover - depends on the extra
            raise ConfigError("--scheduler needs Dask: pip install 'cftlab[dask]'") from exc
        try:
            client = Client(scheduler, timeout="5s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler = {scheduler!r}: cannot connect ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else 'no answer'})") from None
    if (out / "samples").is_symlink():
        raise ConfigError(f"--out = {str(out)!r}: samples/ is a symbolic link; cftlab does not write through links it "
                          "did not make")
    (out / "samples").mkdir(parents=True, exist_ok=True)
    lock_fd = _lock(out)
    try:
        return _run_locked(out, plan, client, workers, progress, max_chunks, scenario, samples, man_path, man)
    finally:
        os.close(lock_fd)


def _lock(out: Path) -> int:
    """An exclusive ``flock`` on the sweep directory: a second sweep into it is refused (it would compute the
    same samples again, and its clean-up of temporary files could delete the other's)."""
    import fcntl

    fd = os.open(out, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise ConfigError(f"--out = {str(out)!r}: another sweep is writing into this directory; wait for it or "
                          "choose another --out") from None
    return fd


def _run_locked(out: Path, plan: SweepPlan, client: Any, workers: int, progress: bool, max_chunks: int | None,
                scenario: Any, samples: int, man_path: Path, man: dict[str, Any]) -> dict[str, Any]:
    store = plan.store
    for stale in (out / "samples").glob(".tmp-*"):  # left by a process killed while writing
        stale.unlink(missing_ok=True)
    for f in (out / "samples").glob("*.nc"):  # a damaged sample file is computed again
        if not _readable(f):
            f.unlink(missing_ok=True)
    for f in (out / "samples").glob("[0-9]*[0-9].json"):
        try:
            json.loads(f.read_text())
        except (ValueError, OSError):
            f.unlink(missing_ok=True)
    if not man_path.exists():
        _atomic_write(man_path, lambda p: p.write_text(json.dumps(seal_manifest(man), indent=1)))
    points = plan.points
    todo = [(p, ix) for p, ix in plan.chunks() if not all(_done(out, i) for i in ix)]
    if max_chunks is not None:
        todo = todo[:max_chunks]
    skipped = sum(1 for i in range(plan.n_total) if _done(out, i))  # samples, not chunks, already done
    n_done, n_failed, n_computed = skipped, 0, 0
    t0 = time.perf_counter()
    bar = _SweepBar(plan.n_total, skipped, progress)

    def handle(results: list[tuple[int, str, Any]]) -> None:
        nonlocal n_done, n_failed, n_computed
        for idx, status, payload in results:
            if _done(out, idx):
                continue
            if status == "ok" and isinstance(payload, dict):
                _atomic_write(_sample_path(out, idx, metrics=True),
                              lambda p, m=payload: p.write_text(json.dumps(m)))
            elif status == "ok":
                _atomic_write(_sample_path(out, idx), lambda p, ds=payload: _write_sealed(ds, p))
            else:
                _atomic_write(_sample_path(out, idx, True),
                              lambda p, m=payload: p.write_text(json.dumps({"error": m})))
                n_failed += 1
            n_done += 1
            n_computed += 1
        bar.update(n_done, n_failed, n_computed, time.perf_counter() - t0)

    allow = bool(getattr(scenario, "_allow_python", False))
    args = [(plan.scenario_toml, points[p], [plan.seeds[i % samples] for i in ix], ix, allow, store)
            for p, ix in todo]
    try:
        if client is not None:
            from dask.distributed import as_completed

            with client:
                futs = [client.submit(_run_chunk, *a, pure=False) for a in args]
                for fut in as_completed(futs):
                    handle(fut.result())
        elif workers > 1 and len(args) > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor
            from concurrent.futures import as_completed as cf_completed

            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
                futs = [pool.submit(_run_chunk, *a) for a in args]
                for fut in cf_completed(futs):
                    handle(fut.result())
        else:
            for a in args:
                handle(_run_chunk(*a))
    finally:
        bar.close()
    _write_tables(out, plan)
    wall = time.perf_counter() - t0
    n_ok = sum(1 for i in range(plan.n_total)
               if _sample_path(out, i).exists() or _sample_path(out, i, metrics=True).exists())
    n_fail_all = sum(1 for i in range(plan.n_total) if _sample_path(out, i, True).exists())
    return {"total": plan.n_total, "done": n_ok + n_fail_all, "ok": n_ok, "failed": n_fail_all,
            "computed": n_computed, "skipped": skipped, "wall_s": wall,
            "samples_per_min": (60.0 * n_computed / wall) if wall > 0 and n_computed else None}


class _SweepBar:
    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.bar = Progress(TextColumn("[bold]sweep"), BarColumn(), MofNCompleteColumn(),
                                TextColumn("failed {task.fields[failed]}"), TextColumn("{task.fields[rate]}"),
                                TimeElapsedColumn(), console=Console(stderr=True))
            self.bar.start()
            self.task = self.bar.add_task("sweep", total=total, completed=done, failed=0, rate="")

    def update(self, done: int, failed: int, computed: int, wall: float) -> None:
        if self.bar is not None:
            rate = f"{60 * computed / wall:.1f} samples/min" if wall > 0 else ""
            self.bar.update(self.task, completed=done, failed=failed, rate=rate)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _metric_row(ds) -> dict[str, Any]:
    from .results import Result

    s = Result(ds).summary()
    skip = ("scenario", "integrator", "dt", "n_robots", "seed", "status", "wall_time_s")
    return {k: v for k, v in s.items() if k not in skip}


def _write_tables(out: Path, plan: SweepPlan) -> None:
    """Rebuild ``metrics.csv`` and ``sweep.nc`` from the per-sample files."""
    import xarray as xr

    rows: list[dict[str, Any]] = []
    dsets = []
    keys = [k for k, _ in plan.grid]
    points = plan.points
    for idx in range(plan.n_total):
        p, k = divmod(idx, plan.samples)
        base = {"sample": idx, **{key: json.dumps(points[p][key]) for key in keys},
                "seed": plan.seeds[k]}
        okp, fp, mp = _sample_path(out, idx), _sample_path(out, idx, True), _sample_path(out, idx, metrics=True)
        if mp.exists():
            rows.append({**base, "status": "ok", **json.loads(mp.read_text()), "error": ""})
        elif okp.exists():
            with xr.open_dataset(okp, engine="netcdf4") as ds:
                ds = ds.load()
            rows.append({**base, "status": "ok", **_metric_row(ds), "error": ""})
            ds = ds.drop_vars([v for v in ("q_initial", "qd_initial") if v not in ds])
            ds = ds.expand_dims(sample=[idx])
            ds["seed"] = ("sample", [plan.seeds[k]])
            for key in keys:
                v = points[p][key]
                num = isinstance(v, int | float) and not isinstance(v, bool)
                ds[f"grid:{key}"] = ("sample", [v if num else json.dumps(v)])  # numbers stay numbers
            dsets.append(ds)
        elif fp.exists():
            rows.append({**base, "status": "failed", "error": json.loads(fp.read_text())["error"]})
    fields: list[str] = []
    for r in rows:
        for f in r:
            if f not in fields:
                fields.append(f)

    def write_csv(path: Path) -> None:
        with path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=fields, restval="")
            w.writeheader()
            for r in rows:
                w.writerow({k: ("" if v is None else v) for k, v in r.items()})

    _atomic_write(out / "metrics.csv", write_csv)
    if dsets:
        combined = xr.concat(dsets, dim="sample", combine_attrs="drop_conflicts")
        combined.attrs.update({"format": "cftlab-sweep-result/1", "sweep_seed": plan.seed,
                               "samples_per_point": plan.samples, "grid": json.dumps(plan.grid),
                               "base_scenario_toml": plan.scenario_toml})
        _atomic_write(out / "sweep.nc", lambda p: _write_sealed(combined, p))


SCHEMES = ("tcp", "tls", "ucx", "inproc", "ws", "wss")


def check_scheduler(address: str) -> None:
    """Refuse a Dask scheduler address that is not ``scheme://host:port`` with a known scheme (one line)."""
    from urllib.parse import urlsplit

    try:
        u = urlsplit(address)
        port = u.port
    except ValueError:
        u, port = None, None
    if u is None or u.scheme not in SCHEMES or not u.hostname or (port is None and u.scheme != "inproc"):
        raise ConfigError(f"--scheduler = {address!r}: expected a Dask scheduler address scheme://host:port with "
                          f"scheme one of {', '.join(SCHEMES)} (e.g. tcp://127.0.0.1:8786)")


def manifest_checksum(man: dict[str, Any]) -> str:
    """``"sha256:<hex>"`` of a manifest's content (every key but ``checksum``, as canonical JSON)."""
    import hashlib

    body = {k: v for k, v in man.items() if k != "checksum"}
    return "sha256:" + hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def seal_manifest(man: dict[str, Any]) -> dict[str, Any]:
    """The manifest with its ``checksum`` (verified by :func:`read_manifest`)."""
    return {**{k: v for k, v in man.items() if k != "checksum"}, "checksum": manifest_checksum(man)}


def read_manifest(out: str | os.PathLike[str]) -> dict[str, Any]:
    """``out/sweep.json``, checked: a missing, truncated or hand-edited manifest raises a one-line ConfigError."""
    path = Path(out) / "sweep.json"
    where = f"sweep manifest {str(path)!r}"
    if not path.exists():
        raise ConfigError(f"{where} does not exist (not a sweep directory?)")
    if path.is_symlink() or not path.is_file():
        raise ConfigError(f"{where} is not a regular file")
    try:
        man = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"{where} is not valid JSON ({str(exc).splitlines()[0]}); it is damaged or partial: "
                          "remove the directory (or sweep.json) and start the sweep again") from None
    if not isinstance(man, dict) or man.get("format") != MANIFEST:
        fmt = man.get("format") if isinstance(man, dict) else None
        raise ConfigError(f"{where}: format = {fmt!r}, expected {MANIFEST!r} (not a cftlab sweep)")
    if "checksum" in man and man["checksum"] != manifest_checksum(man):   # manifests before checksums have none
        raise ConfigError(f"{where}: checksum = {str(man['checksum'])[:20]!r}...: the content does not match the "
                          "checksum cftlab stored when it wrote the manifest (damaged, or edited afterwards)")
    rules = {"scenario_toml": str, "samples": int, "seed": int, "grid": list, "batch": int}
    for key, typ in rules.items():
        v = man.get(key)
        if not isinstance(v, typ) or isinstance(v, bool):
            raise ConfigError(f"{where}: {key} = {str(v)[:40]!r}: expected a {typ.__name__} (damaged or edited)")
    if not 1 <= man["samples"] <= 10**7 or not 1 <= man["batch"] or not 0 <= man["seed"] < 2**63:
        raise ConfigError(f"{where}: samples = {man['samples']}, batch = {man['batch']}, seed = {man['seed']}: "
                          "expected 1 <= samples <= 10**7, batch >= 1, 0 <= seed < 2**63")
    for item in man["grid"]:
        if not (isinstance(item, list) and len(item) == 2 and isinstance(item[0], str) and isinstance(item[1], list)
                and item[1]):
            raise ConfigError(f"{where}: grid item {str(item)[:40]!r}: expected [key, [values...]]")
    if not isinstance(man.get("store", "datasets"), str):
        raise ConfigError(f"{where}: store = {man.get('store')!r}: expected a string")
    return man


def rerun(out: str | os.PathLike[str], index: int, announce: Callable[[list[str]], None] | None = None):
    """Rerun one sample of a finished or partial sweep alone; returns its :class:`~cftlab.results.Result`.

    The manifest is data: if its scenario names Python modules (plugins, python leaders), rerunning imports
    them, which needs the opt-in (``--allow-python`` or ``CFTLAB_ALLOW_PYTHON=1``); ``announce(modules)`` is
    called before they are imported.
    """
    import tomllib

    from .config.loader import named_modules, python_allowed
    from .simulation import simulate

    man = read_manifest(out)
    try:
        data = tomllib.loads(man["scenario_toml"])
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"sweep manifest {str(Path(out) / 'sweep.json')!r}: scenario_toml is not valid TOML "
                          f"({exc})") from None
    mods = named_modules(data)
    if mods and not python_allowed():
        raise ConfigError(f"sweep manifest {str(Path(out) / 'sweep.json')!r} names the Python module(s) "
                          f"{', '.join(map(repr, mods))}; rerunning imports and runs them: pass --allow-python "
                          "(CLI) or set CFTLAB_ALLOW_PYTHON=1 if you trust this sweep")
    plan = SweepPlan(man["scenario_toml"], man["samples"], man["seed"], [(k, v) for k, v in man["grid"]],
                     man["batch"], man.get("store", "datasets"))
    if not 0 <= index < plan.n_total:
        raise ConfigError(f"sample = {index}: expected 0..{plan.n_total - 1}")
    p, k = divmod(index, plan.samples)
    if plan.store.startswith("task:"):   # a task's sample is several runs of its own, not one of this scenario
        fn = plan.store.split(":", 1)[1].replace(":", ".")
        raise ConfigError(f"sample = {index}: {str(out)!r} is a sweep of the task {fn} (seed {plan.seeds[k]}), whose "
                          "sample is several runs on a system it draws, not one run of the stored scenario; "
                          "cftlab.claims.perturbation(scenario, seed) gives that system")
    if mods and announce is not None:
        announce(mods)
    sc = _scenario_for(plan.scenario_toml, plan.points[p], allow_python=bool(mods))
    return simulate(sc, plan.seeds[k], progress=False)
