"""Generated, disk-cached numba modules.

The engine composes a kernel per configuration as Python source (see :mod:`cftlab.engine.assemble`). The
source is written to a content-addressed file in the kernel cache directory and imported from there, with
the part laws injected as module globals; numba's ``cache=True`` then stores the machine code beside it,
so any later process (a sweep worker, a Dask worker, the next ``cftlab run``) loads it without compiling.

The file name hashes the generated source, the numba version and the source files of every module whose
laws are inlined (cftlab's ``model/`` and ``engine/``, plus the files of user-registered parts), so editing a
law never reuses stale machine code. ``CFTLAB_CACHE_DIR`` overrides the directory (default ``~/.cache/cftlab/kernels``).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = ["cache_dir", "load_module"]

_LOADED: dict[str, ModuleType] = {}


def cache_dir() -> Path:
    """Directory of the generated kernels and their numba cache."""
    root = os.environ.get("CFTLAB_CACHE_DIR")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "cftlab" / "kernels"


@cache
def _package_digest() -> str:
    import numba

    h = hashlib.sha256(numba.__version__.encode())
    root = Path(__file__).resolve().parents[1]
    # the kernels inline code from the model parts and the engine only; other modules cannot change them
    for p in sorted([*(root / "model").rglob("*.py"), *(root / "engine").rglob("*.py"),
                     *(root / "engine").glob("*.tmpl")]):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _file_digest(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_module(hint: str, source: str, namespace: dict[str, Any]) -> ModuleType:
    """Import the generated ``source`` with ``namespace`` injected as globals; cached per process and on disk.

    ``namespace`` maps the names the source uses to the law functions; the files defining those laws
    enter the content hash.
    """
    h = hashlib.sha256(source.encode())
    h.update(hint.encode())
    h.update(_package_digest().encode())
    files = set()
    for name in sorted(namespace):
        py = getattr(namespace[name], "py_func", namespace[name])
        h.update(f"{name}={getattr(py, '__module__', '')}.{getattr(py, '__qualname__', repr(py))}".encode())
        mod = sys.modules.get(getattr(py, "__module__", ""), None)
        f = getattr(mod, "__file__", None)
        if f and "cftlab" not in Path(f).parts:
            files.add(f)
    for f in sorted(files):
        h.update(_file_digest(f).encode())
    key = h.hexdigest()[:20]
    if key in _LOADED:
        return _LOADED[key]
    d = cache_dir()
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{hint}_{key}.py"
    if not path.exists():
        fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(source)
        os.replace(tmp, path)
    name = f"cftlab_kernel_{hint}_{key}"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    module.__dict__.update(namespace)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    _LOADED[key] = module
    return module
