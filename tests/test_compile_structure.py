"""How a kernel is put together (docs/design.md, "What a kernel costs to compile"): each entry point's machine
code is made once (calls between entry points go through pointer cells, engine/farcall.py), and a law is compiled
once and inlined by LLVM (engine/inlining.py), except a law that calls one of its arguments, which numba inlines.

These tests read the LLVM modules numba keeps for linking (also present for an entry loaded from the cache), so
they hold whether this process compiled the kernel or loaded it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numba as nb
import numpy as np
import pytest

import cftlab as cft
from cftlab.engine import codegen, farcall, inlining
from cftlab.engine.part import law


def _paper_kernel():
    cft.simulate("paper", t_end=0.01, progress=False)
    mods = [m for name, m in codegen._LOADED.items() if "loop_d2" in name]
    assert mods, "the paper kernel was not composed"
    return mods[-1]


def _defined(dispatcher) -> list[str]:
    """The functions an entry point's library defines (its module for linking)."""
    (cres,) = dispatcher.overloads.values()
    return [f.name for f in cres.library._get_module_for_linking().functions if not f.is_declaration]


def test_each_entry_point_is_made_once_and_laws_are_inlined():
    k = _paper_kernel()
    stage = _defined(k.local_stage)
    steps = _defined(k._far_local_steps_core)   # the block loop as compiled code calls it: no Python wrapper
    serial = _defined(k.run_serial_core)
    assert not any(n.startswith("_ZN7cpython") for n in steps)
    # the entry points that only compiled code called in this run were not compiled for Python
    assert not k.local_steps_core.overloads and not k.obs_steps.overloads
    # the stage is defined in its own library only: the loops call it through a pointer, they do not link it
    assert any("local_stage" in n for n in stage)
    for callers in (steps, serial):
        assert not any("local_stage" in n for n in callers), callers
    assert not any("local_steps_core" in n or "obs_steps" in n for n in serial), serial
    # every law of the stage is inlined: no definition of HFNA's law, the robot's terms or the observer is left
    for mangled in ("4hfna7control", "4hfna5lanes", "8two_link4mass", "6linalg9spd_solve"):
        assert not any(mangled in n for n in stage), (mangled, stage)


def test_a_far_call_goes_through_a_named_cell_filled_with_the_callee():
    k = _paper_kernel()
    (argtys,) = k.local_stage.overloads.keys()
    sym = farcall._symbol(k.__name__, "local_stage", argtys)
    assert sym in farcall._CELLS
    (cres,) = k.local_stage.overloads.values()
    assert farcall._CELLS[sym].value == cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name) != 0


def test_far_calls_compose_and_cache_across_processes(tmp_path):
    """A caller that calls an entry point by pointer compiles, caches, and runs again from the cache in a new
    process (its reload hook loads the callee before its own code), with the same result."""
    mod = tmp_path / "farmod.py"
    mod.write_text(textwrap.dedent("""
        import numba as nb
        import numpy as np
        from cftlab.engine.farcall import far

        @nb.njit(cache=True)
        def callee(x, a, flag):
            s = 0.0
            for i in range(x.shape[0]):
                s += x[i] * a
            return s if flag else -s

        far_callee = far(__name__, "callee")

        @nb.njit(cache=True)
        def caller(x):
            return far_callee(x, 2.0, np.bool_(True)) + far_callee(x, 1.0, False)
    """))
    code = ("import sys, numpy as np; sys.path.insert(0, sys.argv[1]); import farmod; "
            "print(farmod.caller(np.arange(4.0)), sum(farmod.caller.stats.cache_hits.values()))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    runs = [subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, env=env,
                           check=True).stdout.split() for _ in range(2)]
    assert runs[0] == ["6.0", "0"]       # 2 (0 + 1 + 2 + 3) - (0 + 1 + 2 + 3), compiled
    assert runs[1] == ["6.0", "1"]       # the same, loaded from the cache


def test_a_law_is_compiled_once_and_marked_for_llvm():
    @law
    def twice(x, out):
        for j in range(out.shape[0]):
            out[j] = 2.0 * x[j]

    @nb.njit
    def user(x, out):
        twice(x, out)
        twice(out, out)

    x, out = np.arange(3.0), np.zeros(3)
    user(x, out)
    np.testing.assert_array_equal(out, 4.0 * x)
    assert "inline" not in twice.targetoptions          # not numba's IR inlining
    (cres,) = twice.overloads.values()                   # one compile for the two call sites
    assert getattr(cres.library, inlining._MARK, False)
    linked = cres.library._get_module_for_linking()
    assert any("alwaysinline" in str(a) for f in linked.functions if not f.is_declaration for a in f.attributes)
    # the caller holds no call to the law: LLVM inlined both sites
    (ucres,) = user.overloads.values()
    assert not any("twice" in f.name for f in ucres.library._get_module_for_linking().functions
                   if not f.is_declaration)


def test_a_law_that_calls_an_argument_is_inlined_by_numba():
    @law
    def apply(f, x):
        return f(x)

    @law
    def plain(x):
        return x + 1.0

    assert inlining.calls_a_parameter(apply.py_func) and not inlining.calls_a_parameter(plain.py_func)
    assert apply.targetoptions.get("inline") == "always"
    assert "inline" not in plain.targetoptions


def test_the_inlining_switch():
    """``CFTLAB_INLINE=numba`` inlines every law at numba's IR level; a value that is neither is one line on
    stderr, and the default is kept."""
    code = "from cftlab.engine import inlining; from cftlab.model import powers; print(inlining.MODE, " \
           "powers.smooth.targetoptions.get('inline'))"
    out = {}
    for v in ("numba", "llvm", "fast"):
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**os.environ, "CFTLAB_INLINE": v})
        out[v] = (r.stdout.split(), r.stderr.strip())
    assert out["numba"] == (["numba", "always"], "")
    assert out["llvm"] == (["llvm", "None"], "")
    assert out["fast"] == (["llvm", "None"], "cftlab: CFTLAB_INLINE = 'fast': expected 'llvm' or 'numba'; using 'llvm'")


@pytest.mark.parametrize("bad", ["ir!", 2])
def test_law_refuses_an_unknown_inline_option(bad):
    with pytest.raises(ValueError, match="expected True, False or 'ir'"):
        law(lambda x: x, inline=bad)
