"""Simulation results as a self-describing xarray Dataset saved to NetCDF.

Dimensions: ``time`` (s), ``robot`` (labels as in the scenario), ``axis`` (joint 1..d), ``neuron``,
``leader`` (one per cluster). Variables (all SI units, radians): ``q, qd`` joint state; ``xhat, vhat,
ahat`` observer estimates; ``xtilde, vtilde, atilde`` observer errors (estimate - own leader);
``e, ed`` tracking errors ``q - r - x0`` and ``qd - v0``; ``e_hat, ed_hat`` local errors; ``s`` the
sliding vector; ``tau, tau1, tau2`` the commanded torques; ``psi`` the torque after the deadzone;
``F`` the lumped uncertainty and ``eps`` the NN approximation error (Fig. 10); ``Khat`` the RBF
weights, ``varpi`` the adaptive bound; ``x0, v0, a0`` the leaders; ``offsets``, ``cluster`` static.
Attributes: ``scenario_toml`` (the full resolved scenario), ``seed``, ``integrator``, ``dt``,
``record_every``, ``t_end``, ``cftlab_version``, ``graph_convention``, ``status`` and ``last_time``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ResultError

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["Result", "file_checksum", "seal_file", "verify_file", "write_netcdf"]

FORMAT = "cftlab-result/1"


INTEGRATION_ATTRS = ("rtol", "atol", "steps_accepted", "steps_rejected", "step_min", "step_max", "rhs_evaluations",
                     "stiff_stretches", "stiff_since", "stability_amplification_max", "stability_h_lambda_max",
                     "stability_checked_at")


class Result:
    """One simulated run. ``result.ds`` is the Dataset; ``result["e"]`` indexes it."""

    def __init__(self, ds: xr.Dataset) -> None:
        self.ds = ds

    def __getitem__(self, key: str) -> xr.DataArray:
        return self.ds[key]

    @property
    def attrs(self) -> dict[str, Any]:
        return dict(self.ds.attrs)

    @property
    def seed(self) -> int:
        """The run's seed (``ResultError`` when the attribute is missing or not a non-negative integer)."""
        v = self.ds.attrs.get("seed")
        try:
            if isinstance(v, float | np.floating) and not float(v).is_integer():
                raise ValueError
            s = int(v)  # type: ignore[arg-type]
            if isinstance(v, str | bytes) or s < 0 or s >= 2**63:
                raise ValueError
        except (TypeError, ValueError, OverflowError):
            shown = v.item() if isinstance(v, np.generic) else v
            raise ResultError(f"result: the attribute seed = {shown!r}: expected an integer 0 <= seed < "
                              "2**63") from None
        return s

    @property
    def time(self) -> np.ndarray:
        return self.ds["time"].values

    def _scenario_data(self) -> dict[str, Any]:
        import tomllib

        text = self.ds.attrs.get("scenario_toml")
        if not isinstance(text, str) or not text.strip():
            raise ResultError("result: the attribute scenario_toml is missing or empty, so the scenario of this run "
                              "is unknown")
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ResultError(f"result: the attribute scenario_toml is not valid TOML ({exc})") from None

    @property
    def scenario(self):
        """The resolved :class:`~cftlab.config.Scenario` this result was produced from. Read as data: it never
        imports or runs the Python code it names (plugins, python leaders), whatever the opt-in says."""
        from .config import Scenario

        return Scenario.from_dict(self._scenario_data(), source="result", allow_python=None)

    def resimulation_scenario(self):
        """The stored scenario for simulating it again: it may import the Python modules it names (see
        :meth:`named_modules`) only with the opt-in (``--allow-python`` or ``CFTLAB_ALLOW_PYTHON=1``), which the
        caller should announce naming them; without it such a scenario is refused with a one-line error."""
        from .config import Scenario
        from .config.loader import python_allowed

        return Scenario.from_dict(self._scenario_data(), source="result", allow_python=python_allowed())

    def named_modules(self) -> list[str]:
        """The Python modules the stored scenario names (plugins, python leaders); re-simulating imports them."""
        from .config.loader import named_modules

        try:
            return named_modules(self._scenario_data())
        except ResultError:
            return []

    def check_variables(self, names: tuple[str, ...], what: str) -> None:
        """Raise :class:`ResultError` naming the first of ``names`` missing from the file (needed for ``what``)."""
        for n in names:
            if n not in self.ds:
                raise ResultError(f"result: variable {n!r} is missing; {what} needs it (a file from another tool, "
                                  "or written by hand?)")

    def summary(self, **kwargs: Any) -> dict[str, Any]:
        """Headline metrics (:func:`cftlab.metrics.summary`) plus the run's identity."""
        from .metrics import summary

        try:
            dt = float(self.ds.attrs.get("dt"))  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ResultError(f"result: the attribute dt = {self.ds.attrs.get('dt')!r}: expected a number") from None
        out = {"scenario": self.ds.attrs.get("scenario_name"), "seed": self.seed,
               "integrator": self.ds.attrs.get("integrator"), "dt": dt,
               "n_robots": int(self.ds.sizes["robot"]), "status": self.ds.attrs.get("status")}
        out.update(summary(self.ds, **kwargs))
        for k in ("wall_time_s", "compile_time_s"):   # the simulation's own time, and the kernel's compile apart
            if k in self.ds.attrs:
                out[k] = float(self.ds.attrs[k])
        from .plots import joint_units

        out["joint_unit"] = ", ".join(dict.fromkeys(joint_units(self)))
        for k in INTEGRATION_ATTRS:  # adaptive step statistics, or the fixed step's stability check
            if k in self.ds.attrs:
                v = self.ds.attrs[k]
                out[k] = v.item() if hasattr(v, "item") else v
        return out

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write NetCDF atomically (a temporary file renamed into place: never a half-written file)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".nc", dir=path.parent)
        os.close(fd)
        try:
            write_netcdf(self.ds, Path(tmp))
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str], lazy: bool = False, verify: bool = True) -> Result:
        """Read a result written by :meth:`save` or by a streamed run.

        ``lazy=False`` loads everything into memory and closes the file; ``lazy=True`` keeps the file
        open and reads variables on access (bounded memory for large streamed runs). ``verify`` checks the
        file's ``checksum`` attribute (:func:`file_checksum`): a file whose variables or attributes changed after
        cftlab wrote it raises :class:`ResultError`; a file without one (an interrupted streamed run's partial
        file, a file from before checksums) is read with a :class:`~cftlab.errors.CftlabWarning`.
        """
        path = Path(path)
        if path.is_dir():
            hint = " (try DIR/result.nc)" if (path / "result.nc").is_file() else ""
            raise ResultError(f"result file {str(path)!r} is a directory; expected a result.nc file{hint}")
        if not path.is_file():
            raise ResultError(f"result file {str(path)!r} does not exist")
        try:
            if lazy:
                import xarray as xr

                ds = xr.open_dataset(path, engine="netcdf4")
            else:
                import xarray as xr

                with xr.open_dataset(path, engine="netcdf4") as ds:
                    ds = ds.load()
        except (OSError, ValueError, RuntimeError, KeyError, IndexError, TypeError, AttributeError) as exc:
            raise ResultError(f"result file {str(path)!r} is not a readable NetCDF file "
                              f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
        if ds.attrs.get("format") != FORMAT:
            ds.close()
            raise ResultError(f"result file {str(path)!r} is not a cftlab result (format attribute "
                              f"{ds.attrs.get('format')!r}, expected {FORMAT!r})")
        if verify:
            try:
                verify_file(path)
            except ResultError:
                ds.close()
                raise
        return cls(ds)

    def __repr__(self) -> str:
        a = self.ds.attrs
        return (f"Result(scenario={a.get('scenario_name')!r}, seed={a.get('seed')}, "
                f"robots={self.ds.sizes.get('robot')}, t=[0, {float(self.time[-1]):g}] s)")


CHECKSUM_ATTR = "checksum"


def file_checksum(path: str | os.PathLike[str]) -> str:
    """``"sha256:<hex>"`` over a NetCDF file's content as stored: every variable (sorted by name: its name,
    dtype, shape, raw bytes without masking or scaling, and its attributes) and every global attribute except
    ``checksum`` itself. Read in slices of the first dimension (bounded memory for large streamed files)."""
    import hashlib

    import netCDF4

    h = hashlib.sha256()

    def attrs(obj: Any) -> None:
        for k in sorted(obj.ncattrs()):
            if obj is nc and k == CHECKSUM_ATTR:
                continue
            v = obj.getncattr(k)
            h.update(f"attr {k}={np.asarray(v).dtype.str}:".encode())
            h.update(v.encode() if isinstance(v, str) else np.ascontiguousarray(v).tobytes())

    with netCDF4.Dataset(path) as nc:
        nc.set_auto_maskandscale(False)
        attrs(nc)
        for name in sorted(nc.variables):
            var = nc.variables[name]
            h.update(f"var {name} {var.dtype} {var.shape}".encode())
            attrs(var)
            if var.ndim == 0:
                h.update(np.ascontiguousarray(var[...]).tobytes())
                continue
            step = max(1, (64 << 20) // max(1, int(np.prod(var.shape[1:], dtype=np.int64)) * 8))
            for a in range(0, var.shape[0], step):
                block = var[a:a + step]
                if var.dtype == str or block.dtype == object:
                    h.update("\x00".join(map(str, np.asarray(block).ravel())).encode())
                else:
                    h.update(np.ascontiguousarray(block).tobytes())
    return "sha256:" + h.hexdigest()


def seal_file(path: str | os.PathLike[str]) -> str:
    """Store :func:`file_checksum` of ``path`` in its ``checksum`` attribute (in place); returns it."""
    import netCDF4

    value = file_checksum(path)
    with netCDF4.Dataset(path, "r+") as nc:
        nc.setncattr(CHECKSUM_ATTR, value)
    return value


def verify_file(path: str | os.PathLike[str]) -> bool:
    """True when the file's ``checksum`` attribute matches its content; False (with a one-line
    :class:`~cftlab.errors.CftlabWarning`) when it has none; :class:`ResultError` when it does not match."""
    import warnings

    import netCDF4

    from .errors import CftlabWarning

    try:
        with netCDF4.Dataset(path) as nc:
            stored = nc.getncattr(CHECKSUM_ATTR) if CHECKSUM_ATTR in nc.ncattrs() else None
        actual = file_checksum(path) if stored is not None else None
    except (OSError, RuntimeError, ValueError, KeyError, IndexError, TypeError, AttributeError) as exc:
        raise ResultError(f"result file {str(path)!r} is not a readable NetCDF file ({exc})") from None
    if stored is None:
        warnings.warn(f"result file {str(path)!r} has no checksum attribute (an interrupted streamed run, or a "
                      "file written before checksums or by another tool): its content is not verified",
                      CftlabWarning, stacklevel=2)
        return False
    if stored != actual:
        raise ResultError(f"result file {str(path)!r}: checksum = {str(stored)[:20]!r}...: the variables do not "
                          "match the checksum cftlab stored when it wrote the file (damaged, or edited afterwards)")
    return True


def write_netcdf(ds: xr.Dataset, path: Path) -> None:
    """``ds.to_netcdf(path)`` followed by :func:`seal_file` (the checksum of what was written)."""
    ds = ds.copy(deep=False)
    ds.attrs.pop(CHECKSUM_ATTR, None)
    ds.to_netcdf(path, engine="netcdf4")
    seal_file(path)
