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

__all__ = ["Result"]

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
        return int(self.ds.attrs["seed"])

    @property
    def time(self) -> np.ndarray:
        return self.ds["time"].values

    @property
    def scenario(self):
        """The resolved :class:`~cftlab.config.Scenario` this result was produced from."""
        import tomllib

        from .config import Scenario

        text = self.ds.attrs.get("scenario_toml")
        if not isinstance(text, str) or not text.strip():
            raise ResultError("result: the attribute scenario_toml is missing or empty, so the scenario of this run "
                              "is unknown")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ResultError(f"result: the attribute scenario_toml is not valid TOML ({exc})") from None
        # never imports code named by the file (plugins, python leaders) unless this process already has it
        return Scenario.from_dict(data, source="result")

    def check_variables(self, names: tuple[str, ...], what: str) -> None:
        """Raise :class:`ResultError` naming the first of ``names`` missing from the file (needed for ``what``)."""
        for n in names:
            if n not in self.ds:
                raise ResultError(f"result: variable {n!r} is missing; {what} needs it (a file from another tool, "
                                  "or written by hand?)")

    def summary(self, **kwargs: Any) -> dict[str, Any]:
        """Headline metrics (:func:`cftlab.metrics.summary`) plus the run's identity."""
        from .metrics import summary

        out = {"scenario": self.ds.attrs.get("scenario_name"), "seed": self.seed,
               "integrator": self.ds.attrs.get("integrator"), "dt": float(self.ds.attrs.get("dt")),
               "n_robots": int(self.ds.sizes["robot"]), "status": self.ds.attrs.get("status")}
        out.update(summary(self.ds, **kwargs))
        if "wall_time_s" in self.ds.attrs:
            out["wall_time_s"] = float(self.ds.attrs["wall_time_s"])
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
            self.ds.to_netcdf(tmp, engine="netcdf4")
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str], lazy: bool = False) -> Result:
        """Read a result written by :meth:`save` or by a streamed run.

        ``lazy=False`` loads everything into memory and closes the file; ``lazy=True`` keeps the file
        open and reads variables on access (bounded memory for large streamed runs).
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
        except (OSError, ValueError) as exc:
            raise ResultError(f"result file {str(path)!r} is not a readable NetCDF file ({exc})") from None
        if ds.attrs.get("format") != FORMAT:
            raise ResultError(f"result file {str(path)!r} is not a cftlab result (format attribute "
                              f"{ds.attrs.get('format')!r}, expected {FORMAT!r})")
        return cls(ds)

    def __repr__(self) -> str:
        a = self.ds.attrs
        return (f"Result(scenario={a.get('scenario_name')!r}, seed={a.get('seed')}, "
                f"robots={self.ds.sizes.get('robot')}, t=[0, {float(self.time[-1]):g}] s)")
