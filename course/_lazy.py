"""Names imported on first use, so that ``import course.registration`` does not import scipy.

``eigh = deferred("scipy.linalg", "eigh")`` at the top of a module stands for ``from scipy.linalg
import eigh``: the functions that use ``eigh`` read exactly as with the plain import, and scipy
(≈1 s of imports: linalg, optimize, spatial) is imported the first time one of them runs. A process
that only needs the surfaces' closed forms (a grading kernel for exercise 01, the grader collecting
its checks) never imports it.
"""

from __future__ import annotations

import importlib


class deferred:  # noqa: N801 - used like the name it stands for
    """``name`` of ``module``, imported when it is first called or one of its attributes is read."""

    __slots__ = ("_module", "_name", "_target")

    def __init__(self, module: str, name: str) -> None:
        object.__setattr__(self, "_module", module)
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_target", None)

    def resolve(self):
        """The real object (imported now if it was not yet)."""
        target = self._target
        if target is None:
            target = getattr(importlib.import_module(self._module), self._name)
            object.__setattr__(self, "_target", target)
        return target

    def __call__(self, *args, **kwargs):
        return self.resolve()(*args, **kwargs)

    def __getattr__(self, attr: str):
        return getattr(self.resolve(), attr)

    def __instancecheck__(self, obj) -> bool:
        return isinstance(obj, self.resolve())

    def __repr__(self) -> str:
        state = "imported" if self._target is not None else "imported on first use"
        return f"<{self._module}.{self._name}, {state}>"
