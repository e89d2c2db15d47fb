"""The kernel cache (engine/codegen.py, engine/compose.py): a key that covers exactly the code a kernel reaches,
one cache per configuration, entries that are checked before use and never executed, a fallback for an unusable
directory, and a visible compile.

Each test composes a one-function module (real code with a placeholder law, like engine/loop.py) in its own
cache directory and a fresh process where the on-disk state
matters, so that nothing here depends on the suite's shared cache or takes a paper kernel's compile.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cftlab.engine.codegen import code_digest

TEMPLATE = textwrap.dedent('''\
    from cftlab.engine.compose import entry, unbound

    law = unbound


    @entry()
    def entry_point(x):
        return law(x) + 1.0
''')

LAW_V1 = textwrap.dedent('''\
    import numba as nb

    SCALE = 2.0

    @nb.njit(inline="always")
    def law(x):
        """Version one."""
        return x * SCALE

    def unrelated():
        return 1
''')


def _write_module(tmp: Path, name: str, text: str) -> None:
    (tmp / f"{name}.py").write_text(text)


def _digest_of(tmp: Path, name: str, text: str) -> str:
    """code_digest of module ``name``'s law in a fresh process (no stale imports)."""
    _write_module(tmp, name, text)
    code = f"import sys; sys.path.insert(0, {str(tmp)!r}); import {name} as m; " \
           f"from cftlab.engine.codegen import code_digest; print(code_digest({{'law': m.law}}))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def test_key_ignores_docstrings_comments_and_unrelated_code_and_follows_called_code(tmp_path: Path) -> None:
    base = _digest_of(tmp_path, "lawmod_a", LAW_V1)
    doc = LAW_V1.replace('"""Version one."""', '"""Version one, better documented."""')
    comment = LAW_V1.replace("    SCALE = 2.0", "    SCALE = 2.0   # a comment").replace("def unrelated():\n"
                                                                                        "        return 1",
                                                                                        "def unrelated():\n"
                                                                                        "        return 2")
    # the same code under one module name: docstring, comment and an unrelated function change nothing
    d_doc = _digest_of(tmp_path, "lawmod_a", doc)
    d_comment = _digest_of(tmp_path, "lawmod_a", comment)
    assert d_doc == base
    assert d_comment == base
    # a constant the law reads, and the law's own code, change the key
    assert _digest_of(tmp_path, "lawmod_a", LAW_V1.replace("SCALE = 2.0", "SCALE = 3.0")) != base
    assert _digest_of(tmp_path, "lawmod_a", LAW_V1.replace("return x * SCALE", "return x * SCALE + 1.0")) != base


def test_key_follows_a_helper_module_the_law_imports(tmp_path: Path) -> None:
    (tmp_path / "helpmod.py").write_text("import numba as nb\n\n@nb.njit(inline='always')\ndef twice(x):\n"
                                         "    return 2.0 * x\n")
    law = ("import numba as nb\nimport helpmod\n\n@nb.njit(inline='always')\ndef law(x):\n"
           "    return helpmod.twice(x)\n")
    base = _digest_of(tmp_path, "lawmod_c", law)
    (tmp_path / "helpmod.py").write_text("import numba as nb\n\n@nb.njit(inline='always')\ndef twice(x):\n"
                                         "    return 3.0 * x\n")
    assert _digest_of(tmp_path, "lawmod_c", law) != base


def test_digest_is_deterministic_in_process() -> None:
    from cftlab.model.local import hfna

    assert code_digest({"ctrl": hfna.control}) == code_digest({"ctrl": hfna.control})
    assert code_digest({"ctrl": hfna.control}) != code_digest({"ctrl": hfna.lanes})


RUN = textwrap.dedent('''\
    import sys
    sys.path.insert(0, {tmp!r})
    from cftlab.engine.codegen import compile_seconds
    from cftlab.engine.compose import compose
    import lawmod_k, tmod_k
    m = compose(tmod_k, {{"law": lawmod_k.law}}, "t", label="a test kernel")
    print("value", m.entry_point(1.5))
    print("compile_s", compile_seconds())
    print("dir", m.__cache_dir__)
''')


def _run(tmp: Path, cache: Path, scale: str = "2.0", **env: str) -> subprocess.CompletedProcess[str]:
    (tmp / "lawmod_k.py").write_text("import numba as nb\n\n@nb.njit(inline='always')\ndef law(x):\n"
                                     f"    return {scale} * x\n")
    (tmp / "tmod_k.py").write_text(TEMPLATE)
    script = tmp / "run_kernel.py"
    script.write_text(RUN.format(tmp=str(tmp)))
    e = {**os.environ, "CFTLAB_CACHE_DIR": str(cache), "CFTLAB_CACHE_SECRET": "a-test-secret-of-enough-length",
         "CFTLAB_COMPILE_NOTICE": "1", **env}
    # the limit catches a hang, not a slow machine
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=e, timeout=3600)


def _value(p: subprocess.CompletedProcess[str]) -> str:
    assert p.returncode == 0, p.stderr
    return next(ln for ln in p.stdout.splitlines() if ln.startswith("value")).split()[1]


def test_a_cold_compile_is_announced_on_a_non_terminal_stdout_and_a_warm_load_is_silent(tmp_path: Path) -> None:
    quiet = _run(tmp_path, tmp_path / "quiet-cache", CFTLAB_COMPILE_NOTICE="0")
    assert _value(quiet) == "4.0" and "compiling" not in quiet.stdout
    cache = tmp_path / "cache"
    cold = _run(tmp_path, cache)
    assert _value(cold) == "4.0"
    lines = cold.stdout.splitlines()
    where = next(ln for ln in lines if ln.startswith("dir")).split(maxsplit=1)[1]
    assert lines[0] == f"compiling the kernel for a test kernel (once; cached in {where})"
    assert Path(where).parent == cache
    assert lines[1].startswith("  compiled entry_point in ") and lines[1].endswith(" s")
    assert float(next(ln for ln in lines if ln.startswith("compile_s")).split()[1]) > 0
    warm = _run(tmp_path, cache)
    assert _value(warm) == "4.0"
    assert "compiling" not in warm.stdout and warm.stderr == ""
    assert float(next(ln for ln in warm.stdout.splitlines() if ln.startswith("compile_s")).split()[1]) == 0.0


def test_each_configuration_has_its_own_entries_and_the_cache_holds_no_source(tmp_path: Path) -> None:
    """Two configurations of one module (the same code, another law bound) in one cache: each compiles once into
    its own directory and each process loads its own (numba's own locators key by the source file, which the two
    share: a configuration would load the other's machine code). The cache holds numba's tagged entries only."""
    cache = tmp_path / "cache"
    assert _value(_run(tmp_path, cache, scale="2.0")) == "4.0"
    three = _run(tmp_path, cache, scale="3.0")
    assert _value(three) == "5.5" and "compiling the kernel" in three.stdout
    again = _run(tmp_path, cache, scale="2.0")
    assert _value(again) == "4.0" and "compiling" not in again.stdout
    dirs = sorted(p for p in cache.iterdir() if p.is_dir())
    assert len(dirs) == 2 and all(p.name.startswith("t_") for p in dirs)
    assert {f.suffix for d in dirs for f in d.iterdir()} == {".nbi", ".nbc"}


@pytest.mark.parametrize("damage", ["truncate", "random", "foreign"])
def test_a_damaged_numba_entry_is_never_unpickled_and_compiles_again(tmp_path: Path, damage: str) -> None:
    cache = tmp_path / "cache"
    _value(_run(tmp_path, cache))
    entries = sorted(cache.glob("t_*/*.nb[ic]"))
    assert {e.suffix for e in entries} == {".nbi", ".nbc"}
    for e in entries:
        raw = e.read_bytes()
        if damage == "truncate":
            e.write_bytes(raw[: len(raw) // 2])
        elif damage == "random":
            e.write_bytes(os.urandom(len(raw)))
        else:   # a valid numba pickle that runs code when loaded, without our tag
            import pickle

            class Boom:
                def __reduce__(self):
                    return (open, (str(tmp_path / "pwned"), "w"))
            e.write_bytes(pickle.dumps(numba_version()) + pickle.dumps(Boom()))
    p = _run(tmp_path, cache)
    assert _value(p) == "4.0"
    assert not (tmp_path / "pwned").exists()
    assert "failed its check" in p.stderr and "Traceback" not in p.stderr
    assert "compiling the kernel for a test kernel" in p.stdout
    # and the entries written again are good: the next process loads them silently
    again = _run(tmp_path, cache)
    assert _value(again) == "4.0" and again.stderr == "" and "compiling" not in again.stdout


def numba_version() -> str:
    import numba

    return numba.__version__


def test_entries_written_under_another_secret_compile_again(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    _value(_run(tmp_path, cache))
    p = _run(tmp_path, cache, CFTLAB_CACHE_SECRET="another-secret-of-enough-length")
    assert _value(p) == "4.0"
    assert "failed its check" in p.stderr and "compiling the kernel" in p.stdout


def test_an_unusable_cache_directory_falls_back_to_a_temporary_one(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    p = _run(tmp_path, blocker / "kernels")
    assert _value(p) == "4.0"
    assert p.stderr.count("\n") == 1
    assert f"kernel cache directory {blocker / 'kernels'} is not usable" in p.stderr
    f = Path(next(ln for ln in p.stdout.splitlines() if ln.startswith("dir")).split(maxsplit=1)[1])
    assert f.parent.name.startswith("cftlab-kernels-") and blocker.read_text() == "not a directory"


def test_key_covers_a_laws_compile_options() -> None:
    import numba as nb

    def f(x):
        return x

    a = nb.njit(inline="always")(f)
    b = nb.njit(forceinline=True, _nrt=False)(f)
    assert code_digest({"law": a}) != code_digest({"law": b})
