"""Loading scenarios: packaged names or TOML files, ``--set key.path=value`` overrides, one-line errors.

Every error names the key path, the value and the rule: pydantic's errors are reduced to their first
problem, and a part's :class:`~cftlab.errors.RuleError` gets the path of the table it was raised in.
"""

from __future__ import annotations

import copy
import tomllib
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


def from_dict(data: dict[str, Any], source: str = "<memory>", allow_python: bool | None = False) -> Any:
    """Validate a raw mapping into a scenario (schema, then the cross-table rules).

    ``allow_python``: let the scenario import the modules it names (``plugins``, ``python`` leaders); ``None``
    for a scenario read from data, which never imports them (its plugins must then be imported already for the
    kinds they register to validate).
    """
    from .schema import scenario_model

    _import_plugins(data, allow_python)
    model = scenario_model()
    try:
        sc = model.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc, source) from None
    sc._source = source
    sc._allow_python = allow_python
    bad = sc.cross_check()
    if bad:
        raise ScenarioError(*bad[0])
    return sc


def _import_plugins(data: dict[str, Any], allow: bool | None) -> None:
    """Import the modules listed in ``plugins`` (they register their parts) before the schema is built."""
    import importlib

    plugins = data.get("plugins", [])
    if not isinstance(plugins, list) or not all(isinstance(p, str) for p in plugins):
        raise ScenarioError("plugins", f"= {_short(plugins)}: expected a list of module names")
    import sys

    for k, name in enumerate(plugins):
        if allow is None or name in sys.modules:   # nothing is imported: no code runs
            continue   # (data: the kinds of an already-imported plugin validate; the others are unknown kinds)
        check_importable(f"plugins.{k}", name, allow)
        try:
            importlib.import_module(name)
        except Exception as exc:
            raise ScenarioError(f"plugins.{k}", f"= {name!r}: cannot import ({type(exc).__name__}: {exc})") from None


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
    if overrides:
        data = apply_overrides(data, overrides)
    return from_dict(data, source=source, allow_python=allow_python)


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


def apply_overrides(data: dict[str, Any], overrides: list[str] | dict[str, Any]) -> dict[str, Any]:
    """Return a deep copy of ``data`` with each override set (key paths with dots, list indices as numbers)."""
    out = copy.deepcopy(data)
    items = ([parse_override(s) for s in overrides] if isinstance(overrides, list)
             else [(k.split("."), v) for k, v in overrides.items()])
    for path, value in items:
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
