"""The part contract: validated configuration, named parameters, declared state, a compiled law.

Every model part of cftlab (leader, observer, local controller, RBF network, actuator, disturbance,
robot) lives in one file that holds

* its configuration, a pydantic model whose validators are the *only* place its rules are checked;
* its named, typed parameters, a :class:`typing.NamedTuple` built by :meth:`Part.params` (numba passes a
  NamedTuple by value, fields are read by name: ``P.sigma0``);
* the state blocks it declares (:attr:`Part.blocks`, per robot);
* its law: module-level functions decorated with :func:`law`, written in the subset of Python that numba
  compiles. The engine (:mod:`cftlab.engine.assemble`) composes one kernel per configuration that calls
  these laws; :func:`law` compiles each once and has LLVM inline it where it is called
  (:mod:`cftlab.engine.inlining`), so the hot loop has no calls (and no array reference counting) per robot.

See ``docs/model.md`` for the equations and ``docs/howto/extending.md`` for the extension contract.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numba as nb
from pydantic import BaseModel, ConfigDict

from . import inlining

__all__ = ["Config", "Part", "law"]


def law(fn: Callable[..., Any] | None = None, *, inline: bool | str = True, nrt: bool = True) -> Any:
    """Mark ``fn`` as a part law: a numba function that the kernel calls.

    ``error_model="numpy"``: a division by zero gives inf/nan (caught by the divergence check) instead of raising
    inside compiled code.

    ``inline=True`` (the default): numba compiles the law once per signature and LLVM inlines it into every caller
    (:mod:`cftlab.engine.inlining`), so a law costs the compile of one function however many sites
    call it. A law that calls one of its arguments (a function passed in, such as ``trig`` in
    :func:`cftlab.model.trig.lane_features`) is inlined by numba at the IR level instead (``inline="ir"``, chosen
    automatically): a function passed to a compiled call would be a run-time address, which no cache can hold.
    ``CFTLAB_INLINE=numba`` in the environment (read at import) inlines every law at the IR level, as the engine did
    before: a longer cold compile and a faster run (the numbers: docs/design.md, "What a kernel costs to
    compile").

    ``inline=False`` keeps a long law (a URDF arm's tree algorithms) a separate compiled function, cached on disk,
    that the kernel calls: a call costs little next to the law's own work. Such a law runs with numba's reference
    counting on, so, unlike an inlined law, it may allocate its own work arrays; with ``nrt=False`` it runs without
    (it may not allocate), and a call then costs no atomic reference counts on its array arguments.
    """
    if fn is None:
        return lambda f: law(f, inline=inline, nrt=nrt)
    if inline == "ir" or (inline is True and (inlining.MODE == "numba" or inlining.calls_a_parameter(fn))):
        return nb.njit(inline="always", nogil=True, error_model="numpy", no_cfunc_wrapper=True)(fn)
    if inline is True:
        return nb.njit(nogil=True, error_model="numpy", no_cfunc_wrapper=True, pipeline_class=inlining.LawCompiler)(fn)
    if inline is not False:
        raise ValueError(f"law(inline={inline!r}): expected True, False or 'ir'")
    # _nrt=True explicitly: numba compiles a callee with its caller's flags where the callee leaves one unset, and
    # the kernel loops run with _nrt=False; without it, a law compiled first from a loop (a fresh cache, e.g. a new
    # checkout) could not allocate its work arrays (the URDF arms' np.empty) and the kernel would not compile
    return nb.njit(nogil=True, error_model="numpy", cache=True, _nrt=nrt)(fn)


class Config(BaseModel):
    """Base of every part configuration: unknown keys are errors, types are strict."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=False)


class Part:
    """Base class of a model part.

    Subclasses set :attr:`Config` (the pydantic configuration class) and :attr:`laws` (names of the
    module-level law functions the engine may call, mapped to those functions), and implement
    :meth:`params`. ``blocks`` lists the per-robot state blocks ``(name, shape)`` the part adds to the
    closed loop (empty for stateless parts).
    """

    Config: ClassVar[type[Config]]
    laws: ClassVar[dict[str, Any]] = {}
    blocks: tuple[tuple[str, tuple[int, ...]], ...] = ()

    def params(self) -> Any:
        """The NamedTuple of named parameters handed to the laws."""
        raise NotImplementedError
