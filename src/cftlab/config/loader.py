"""Loading scenarios: packaged names or TOML files, ``--set key.path=value`` overrides, one-line errors.

Every error names the key path, the value and the rule: pydantic's errors are reduced to their first
problem, and a part's :class:`~cftlab.errors.RuleError` gets the path of the table it was raised in.
"""

from __future__ import annotations

import contextlib
import copy
import sys
import tomllib
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ..errors import RuleError, ScenarioError

__all__ = ["apply_overrides", "from_dict", "load_scenario", "named_modules", "packaged_scenarios", "parse_override"]


def python_allowed(flag: bool | None = False) -> bool:
    """May a scenario import the Python modules it names? Only with ``allow_python=True``, ``--allow-python`` or
    ``CFTLAB_ALLOW_PYTHON=1``. ``flag=None`` marks a scenario read from data (a result file, a sweep manifest):
    never, whatever the environment says. A python leader's target needs the opt-in even when its module is
    already imported (``builtins:input`` or ``sys:exit`` would otherwise run); a plugin this process has already
    imported is not imported again (no code runs), so it needs none."""
    import os

    if flag is None:
        return False
    return flag or os.environ.get("CFTLAB_ALLOW_PYTHON") == "1"


def check_importable(key: str, module: str, allow: bool | None) -> None:
    """Refuse to import (or call into) ``module`` named by a scenario unless allowed (see :func:`python_allowed`)."""
    if python_allowed(allow):
        return
    if allow is None:
        raise ScenarioError(key, f"= {module!r}: this scenario was read from a data file (a result or a sweep "
                            "manifest), which never imports or runs the Python code it names")
    raise ScenarioError(key, f"= {module!r}: the scenario asks to import and run this Python code; "
                        "allow it with --allow-python (CLI), allow_python=True (Python) or CFTLAB_ALLOW_PYTHON=1")


def named_modules(data: dict[str, Any]) -> list[str]:
    """The Python modules a raw scenario mapping names (``plugins`` and the ``python`` leaders' targets)."""
    mods: list[str] = []
    plugins = data.get("plugins", [])
    if isinstance(plugins, list):
        mods += [p for p in plugins if isinstance(p, str)]
    leaders = data.get("leaders", [])
    for lc in leaders if isinstance(leaders, list) else ():
        if isinstance(lc, dict) and lc.get("kind") == "python" and isinstance(lc.get("target"), str):
            mods.append(lc["target"].partition(":")[0])
    return list(dict.fromkeys(mods))


@contextlib.contextmanager
def scenario_path(base_dir: str | Path | None) -> Iterator[None]:
    """Put the scenario file's folder first on ``sys.path`` while the modules it names are imported, so that a
    ``plugins`` module or a ``python`` leader's module next to the scenario file is found before any other."""
    if base_dir is None:
        yield
        return
    entry = str(base_dir)
    sys.path.insert(0, entry)
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            sys.path.remove(entry)


def from_dict(data: dict[str, Any], source: str = "<memory>", allow_python: bool | None = False,
              base_dir: str | Path | None = None) -> Any:
    """Validate a raw mapping into a scenario (schema, then the cross-table rules).

    Parameters
    ----------
    data : dict
        The scenario's tables, as ``tomllib`` reads them.
    source : str
        Where it came from (named in error messages).
    allow_python : bool or None
        Let the scenario import the modules it names (``plugins``, ``python`` leaders); ``None`` for a scenario
        read from data, which never imports them (its plugins must then be imported already for the kinds they
        register to validate).
    base_dir : path, optional
        The scenario file's folder: modules named by the scenario are looked for there first, and a
        ``plugins`` entry that is a path (``"./my_controller.py"``) is relative to it (default: the working
        directory). :func:`load_scenario` sets it for a file.
    """
    from .schema import scenario_model

    base = Path(base_dir).resolve() if base_dir is not None else None
    if isinstance(data.get("plugins"), list):
        data = {**data, "plugins": list(data["plugins"])}   # paths are made absolute in the copy
    _import_plugins(data, allow_python, base)
    _check_extras(data)
    model = scenario_model()
    try:
        sc = model.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc, source) from None
    sc._source = source
    sc._allow_python = allow_python
    sc._base_dir = str(base) if base is not None else None
    _fit_joint_defaults(sc)
    bad = sc.cross_check()
    if bad:
        raise ScenarioError(*bad[0])
    return sc


EXTRAS = {"example-robot-data:": ("example-robot-data", "arms")}   # URDF prefix -> (distribution, extra)


def _check_extras(data: dict[str, Any]) -> None:
    """A URDF path of an optional package (``example-robot-data:...``) needs that package: one line naming the
    extra that installs it."""
    import importlib.metadata as im

    robots = data.get("robots")
    if not isinstance(robots, dict):
        return
    for which in ("true", "nominal"):
        tab = robots.get(which)
        urdf = tab.get("urdf") if isinstance(tab, dict) else None
        if not isinstance(urdf, str):
            continue
        for prefix, (dist, extra) in EXTRAS.items():
            if urdf.startswith(prefix):
                try:
                    im.distribution(dist)
                except im.PackageNotFoundError:
                    raise ScenarioError(f"robots.{which}.urdf", f"= {urdf!r}: needs the package {dist}, which is not "
                                        f"installed; install the {extra} extra: pip install \"cftlab[{extra}]\""
                                        ) from None


def disturbance_default(name: str, d: int) -> list[float]:
    """The default disturbance for d joints: the paper's d(t) = -0.1 col(cos t, sin t), continued over the joints
    (joint k: amplitude -0.1, frequency 1 rad/s, phase 0 for odd k and -pi/2 for even k, counting from 1)."""
    import math

    return {"amplitude": [-0.1] * d, "omega": [1.0] * d,
            "phase": [0.0 if k % 2 == 0 else -math.pi / 2 for k in range(d)]}[name]


def _fit_joint_defaults(sc: Any) -> None:
    """Defaults that depend on the number of joints follow it: a disturbance key the file does not set gets one
    value per joint of the scenario's robot (the defaults of the part's Config are the paper's two joints)."""
    dist = sc.disturbance
    if dist.kind == "none":
        return
    try:
        d = sc.dof
    except Exception:   # an unknown robot model: cross_check and the schema name it
        return
    for name in ("amplitude", "omega", "phase"):
        if name not in dist.model_fields_set and len(getattr(dist, name)) != d:
            setattr(dist, name, disturbance_default(name, d))


def is_plugin_path(name: str) -> bool:
    """A ``plugins`` entry is a file path when it ends in ``.py`` or holds a path separator."""
    return name.endswith(".py") or "/" in name or "\\" in name


def _import_plugins(data: dict[str, Any], allow: bool | None, base: Path | None = None) -> None:
    """Import the modules listed in ``plugins`` (they register their parts) before the schema is built.

    An entry is a module name (looked for in the scenario's folder first, then on ``sys.path``) or a path to a
    ``.py`` file, relative to the scenario's folder. A path, and a module name found as a file in the scenario's
    folder, are written back as an absolute path, so the stored scenario loads from anywhere (a sweep's worker
    processes, a result file's ``scenario_toml``)."""
    import importlib

    plugins = data.get("plugins", [])
    if not isinstance(plugins, list) or not all(isinstance(p, str) for p in plugins):
        raise ScenarioError("plugins", f"= {_short(plugins)}: expected a list of module names or .py file paths")
    for k, name in enumerate(plugins):
        key = f"plugins.{k}"
        if allow is None or name in sys.modules:   # nothing is imported: no code runs
            continue   # (data: the kinds of an already-imported plugin validate; the others are unknown kinds)
        beside = base / f"{name}.py" if base is not None and name.isidentifier() else None
        if is_plugin_path(name) or (beside is not None and beside.is_file() and name not in sys.modules):
            path = (base or Path.cwd()) / Path(name if is_plugin_path(name) else f"{name}.py").expanduser()
            path = path.resolve()
            data["plugins"][k] = str(path)
            _import_file(key, name, path, allow)
            continue
        check_importable(key, name, allow)
        try:
            with scenario_path(base):
                importlib.import_module(name)
        except Exception as exc:
            raise ScenarioError(key, f"= {name!r}: cannot import ({type(exc).__name__}: {exc})") from None


def _import_file(key: str, name: str, path: Path, allow: bool | None) -> None:
    """Import the plugin file ``path`` as the module named by its stem (once per process)."""
    import importlib.util

    mod_name = path.stem
    if not path.is_file():
        raise ScenarioError(key, f"= {name!r}: no such file ({path}); a plugin path is relative to the scenario "
                            "file's folder")
    if path.suffix != ".py" or not mod_name.isidentifier():
        raise ScenarioError(key, f"= {name!r}: expected a .py file whose name is a Python identifier")
    loaded = sys.modules.get(mod_name)
    if loaded is not None:
        if Path(getattr(loaded, "__file__", "") or "").resolve() == path:
            return
        raise ScenarioError(key, f"= {name!r}: a different module named {mod_name!r} is already imported "
                            f"(from {getattr(loaded, '__file__', None)}); rename the file")
    check_importable(key, name, allow)
    spec = importlib.util.spec_from_file_location(mod_name, path)
    if spec is None or spec.loader is None:   # pragma: no cover - a .py file always has a loader
        raise ScenarioError(key, f"= {name!r}: cannot import")
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    try:
        with scenario_path(path.parent):
            spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[mod_name]
        raise ScenarioError(key, f"= {name!r}: cannot import ({type(exc).__name__}: {exc})") from None


def _union_tags() -> set[str]:
    """The discriminator tags pydantic puts in an error's location (leader kinds, registered ones included,
    and event kinds): they are not keys of the file."""
    from .. import registry
    from ..model.events import EVENT_KINDS

    events = {c.model_fields["kind"].annotation.__args__[0] for c in EVENT_KINDS}
    return set(registry.LEADERS) | events


def _clean_loc(loc: tuple[Any, ...]) -> str:
    """Key path of a pydantic error location, without union-member tags."""
    parts: list[str] = []
    tags = _union_tags()
    for i, p in enumerate(loc):
        p = str(p)
        if i > 0 and str(loc[i - 1]).isdigit() and p in tags:
            continue
        if not (p.isidentifier() or p.isdigit()):
            continue
        parts.append(p)
    return ".".join(parts)


def _first_error(exc: ValidationError, source: str) -> ScenarioError:
    errs = exc.errors(include_url=False)
    keys = list(dict.fromkeys(_clean_loc(e["loc"]) for e in errs))
    e = errs[0]
    key = _clean_loc(e["loc"])
    more = f" (and {len(keys) - 1} more problem{'s' if len(keys) > 2 else ''})" if len(keys) > 1 else ""
    err = e.get("ctx", {}).get("error") if isinstance(e.get("ctx"), dict) else None
    if isinstance(err, RuleError):
        full = f"{key}.{err.key}" if key else err.key
        return ScenarioError(full, f"{err.message}{more} (in {source})")
    if e["type"] == "value_error" and err is not None:
        return ScenarioError(key or "<root>", f"{err}{more} (in {source})")
    msg = e["msg"]
    if e["type"] == "extra_forbidden":
        msg = "unknown key (not part of the scenario schema)"
    elif e["type"] == "missing":
        msg = "required key is missing"
    elif key.endswith("rbf.width"):
        msg = "expected a number > 0 or 'haykin'"
    shown = "" if e["type"] == "missing" else f"= {_short(e.get('input'))}: "
    hint = ""
    if key.startswith("leaders.") and e["type"] in ("missing", "extra_forbidden"):
        hint = ("; to switch a leader's kind, set its whole table, e.g. --set 'leaders.0={kind = \"sinusoid\", "
                "amplitude = [1.0], omega = [0.5]}'")
    return ScenarioError(key or "<root>", f"{shown}{msg}{more}{hint} (in {source})")


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def packaged_scenarios() -> list[str]:
    """Names of the scenarios shipped with cftlab."""
    root = resources.files("cftlab") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path, overrides: list[str] | dict[str, Any] | None = None, *,
                  allow_python: bool = False) -> Any:
    """Load a packaged scenario by name (``"paper"``) or a TOML file by path, then apply overrides.

    ``allow_python=True`` lets the scenario import the Python modules it names (``plugins``, ``python``
    leaders); without it such a scenario is refused with a one-line error (a python leader also when its module
    is already imported; a plugin already imported by this process is not imported again, so it is fine).
    """
    text, source = _read(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("", f"{source}: not valid TOML ({exc})") from None
    base = None if source.startswith("packaged:") else Path(source).resolve().parent
    if overrides:
        keys = overrides if isinstance(overrides, dict) else [parse_override(o)[0] for o in overrides]
        if any(".".join(k) == "controller.kind" if isinstance(k, list) else k == "controller.kind" for k in keys):
            # a kind switch needs the kinds that the plugins register (those of the file and of the overrides)
            first = apply_overrides(data, overrides)
            if isinstance(first.get("plugins", []), list):
                _import_plugins({**first, "plugins": list(first.get("plugins", []))}, allow_python, base)
        data = apply_overrides(data, overrides)
    return from_dict(data, source=source, allow_python=allow_python, base_dir=base)


def _read(name_or_path: str | Path) -> tuple[str, str]:
    p = Path(name_or_path)
    if p.is_dir():
        raise ScenarioError("", f"scenario {str(p)!r} is a directory; expected a .toml file or a packaged name")
    if p.suffix == ".toml" or p.exists() or "/" in str(name_or_path):
        if not p.is_file():
            raise ScenarioError("", f"scenario file {str(p)!r} does not exist")
        try:
            return p.read_text(), str(p)
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError("", f"scenario file {str(p)!r} cannot be read ({exc})") from None
    name = str(name_or_path)
    avail = packaged_scenarios()
    if name not in avail:
        raise ScenarioError("", f"scenario {name!r}: no packaged scenario of that name and no such file "
                            f"(packaged: {', '.join(avail)})")
    return (resources.files("cftlab") / "scenarios" / f"{name}.toml").read_text(), f"packaged:{name}"


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"a.b.2=value"`` -> ``(["a", "b", "2"], value)`` with the value read as a TOML value (else a string)."""
    if "=" not in item:
        raise ScenarioError("--set", f"{item!r}: expected key.path=value")
    key, _, raw = item.partition("=")
    key = key.strip()
    if not key or any(not p for p in key.split(".")):
        raise ScenarioError("--set", f"{item!r}: empty key path")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.split("."), value


def _replaces_own_key(data: dict[str, Any], path: list[str]) -> None:
    """The kind's own keys may be written at the top level of ``[controller]`` or in its sub-table; an override
    of one form replaces the value given in the other (which would otherwise be given twice)."""
    from .. import registry

    c = data.get("controller")
    if len(path) < 2 or path[0] != "controller" or not isinstance(c, dict):
        return
    spec = registry.CONTROLLERS.get(c.get("kind", "hfna"))
    tab = spec.table if spec is not None and spec.config is not None else None
    if not tab or tab in spec.config.model_fields:
        return
    sub = c.get(tab)
    if len(path) >= 3 and path[1] == tab:
        c.pop(path[2], None)
    elif len(path) >= 2 and isinstance(sub, dict):
        sub.pop(path[1], None)


def apply_overrides(data: dict[str, Any], overrides: list[str] | dict[str, Any]) -> dict[str, Any]:
    """Return a deep copy of ``data`` with each override set (key paths with dots, list indices as numbers).

    ``controller.kind`` is set first and switches the controller table to that kind without losing the old kind's
    keys (:func:`cftlab.config.schema.switch_controller`); the other overrides then apply to the switched table."""
    from .schema import switch_controller

    out = copy.deepcopy(data)
    items = ([parse_override(s) for s in overrides] if isinstance(overrides, list)
             else [(k.split("."), v) for k, v in overrides.items()])
    kinds = [(p, v) for p, v in items if p == ["controller", "kind"]]
    for _, value in kinds:
        if isinstance(out.get("controller", {}), dict) and isinstance(value, str):
            out["controller"] = switch_controller(out.get("controller", {}), value)
    for path, value in items:
        if path == ["controller", "kind"] and isinstance(out.get("controller"), dict) and isinstance(value, str):
            continue
        _replaces_own_key(out, path)
        cur: Any = out
        for i, part in enumerate(path):
            last = i == len(path) - 1
            where = ".".join(path[: i + 1])
            if isinstance(cur, list):
                if not part.isdigit() or int(part) >= len(cur):
                    raise ScenarioError(where, f"list index {part!r} out of range (length {len(cur)})")
                if last:
                    cur[int(part)] = value
                else:
                    cur = cur[int(part)]
            elif isinstance(cur, dict):
                if last:
                    cur[part] = value
                else:
                    cur = cur.setdefault(part, {})
            else:
                raise ScenarioError(where, f"cannot set a key inside a value of type {type(cur).__name__}")
    return out
