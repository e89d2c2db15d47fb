"""The part contract: validated configuration, named parameters, declared state, a compiled law.

Every model part of cftlab (leader, observer, local controller, RBF network, actuator, disturbance,
robot) lives in one file that holds

* its configuration, a pydantic model whose validators are the *only* place its rules are checked;
* its named, typed parameters, a :class:`typing.NamedTuple` built by :meth:`Part.params` (numba passes a
  NamedTuple by value, fields are read by name: ``P.sigma0``);
* the state blocks it declares (:attr:`Part.blocks`, per robot);
* its law: module-level functions decorated with :func:`law`, written in the subset of Python that numba
  compiles. The engine (:mod:`cftlab.engine.assemble`) generates one kernel per configuration that calls
  these laws; :func:`law` asks numba to inline them at the IR level, so the hot loop is one compiled
  function with no calls (and no array reference counting) per robot.

See ``docs/model.md`` for the equations and ``docs/howto/extending.md`` for the extension contract.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numba as nb
from pydantic import BaseModel, ConfigDict

__all__ = ["Config", "Part", "law"]


def law(fn: Callable[..., Any] | None = None, *, inline: bool = True, nrt: bool = True) -> Any:
    """Mark ``fn`` as a part law: a numba function inlined into the generated kernel.

    ``error_model="numpy"``: a division by zero gives inf/nan (caught by the divergence check) instead
    of raising inside compiled code. ``@law(inline=False)`` keeps a long law (a URDF arm's tree algorithms)
    a separate compiled function, cached on disk, that the kernel calls: inlining it at every call site
    multiplies compile time, while a call costs little next to the law's own work. Such a law runs with numba's
    reference counting on, so, unlike an inlined law, it may allocate its own work arrays; with ``nrt=False`` it
    runs without (it may not allocate), and a call then costs no atomic reference counts on its array arguments.
    """
    if fn is None:
        return lambda f: law(f, inline=inline, nrt=nrt)
    if inline:
        return nb.njit(inline="always", nogil=True, error_model="numpy")(fn)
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
