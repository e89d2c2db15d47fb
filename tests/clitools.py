"""Running the real command line in tests.

:func:`cli` calls :func:`cftlab.cli.main` with ``standalone_mode=False`` in this process: the exit code is returned
as the script would exit with it, and an exception that is not one of cftlab's one-line errors propagates (the
test fails with it) instead of being swallowed as Typer's ``CliRunner`` does. :func:`script` runs the installed
``cftlab`` console script in a subprocess (the entry point exactly as a user starts it).
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

SCRIPT = Path(sys.executable).with_name("cftlab")


@dataclass
class Outcome:
    code: int
    out: str
    err: str

    @property
    def text(self) -> str:
        """stdout and stderr with whitespace runs collapsed (Rich wraps nothing: soft_wrap)."""
        return " ".join((self.out + "\n" + self.err).split())

    @property
    def errors(self) -> list[str]:
        """The lines of stderr that are errors (warnings and progress lines left out)."""
        return [ln for ln in self.err.splitlines() if ln.startswith("error:")]

    def one_line_error(self) -> str:
        """The single error line; fails when there is none or more than one."""
        errs = self.errors
        assert len(errs) == 1, f"expected exactly one error line, got {errs!r} (stderr {self.err!r})"
        assert "Traceback" not in self.err
        return errs[0]


@contextlib.contextmanager
def _env(env: dict[str, str] | None):
    old = {k: os.environ.get(k) for k in (env or {})}
    os.environ.update(env or {})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def cli(args: list[str], cwd: Path | None = None, env: dict[str, str] | None = None) -> Outcome:
    """``cftlab ARGS`` through ``main(args, standalone_mode=False)`` in this process."""
    from cftlab.cli import main

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    with _env({"COLUMNS": "300", **(env or {})}), warnings.catch_warnings():
        warnings.simplefilter("always")
        if cwd is not None:
            os.chdir(cwd)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(list(args), standalone_mode=False)
        finally:
            os.chdir(here)
    return Outcome(code, out.getvalue(), err.getvalue())


def script(args: list[str], cwd: Path | None = None, env: dict[str, str] | None = None,
           preexec_fn=None, timeout: float = 900) -> Outcome:
    """``cftlab ARGS`` as a subprocess of the installed console script."""
    assert SCRIPT.is_file(), f"the console script {SCRIPT} is not installed (pip install -e .)"
    full = {k: v for k, v in os.environ.items() if k != "CFTLAB_DEBUG"}
    full.update({"COLUMNS": "300", **(env or {})})
    r = subprocess.run([str(SCRIPT), *args], cwd=cwd, env=full, capture_output=True, text=True, timeout=timeout,
                       preexec_fn=preexec_fn)
    return Outcome(r.returncode, r.stdout, r.stderr)


def tree(root: Path) -> dict[str, bytes | None]:
    """Every path below ``root`` with its content (None for a directory, the link target for a link)."""
    out: dict[str, bytes | None] = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = b"-> " + os.readlink(p).encode()
        elif p.is_dir():
            out[rel] = None
        else:
            out[rel] = p.read_bytes()
    return out


PROBE = """
import os, pathlib
pathlib.Path(os.environ["CFTLAB_PROBE_MARKER"]).write_text("imported")
raise RuntimeError("the probe module was imported")
"""


def make_probe(tmp_path: Path, monkeypatch, name: str = "cftlab_probe_mod") -> Path:
    """A module ``name`` that exists and records its import (a marker file appears), then raises; importable in
    this process and in subprocesses. Returns the marker's path."""
    (tmp_path / f"{name}.py").write_text(PROBE)
    marker = tmp_path / f"{name}.imported"
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("CFTLAB_PROBE_MARKER", str(marker))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    monkeypatch.delenv("CFTLAB_ALLOW_PYTHON", raising=False)
    sys.modules.pop(name, None)
    return marker
