"""Packages whose public names are imported from their modules when first used (PEP 562).

`lvdiffusor.diffusion` and `lvdiffusor.evaluation` list each public name and the module that
defines it in `_EXPORTS`; importing the package then runs none of those modules, so a stage's
code dependencies (dvc.yaml) are the modules it uses, not the whole package
(tests/test_declarations.py reads `_EXPORTS`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, exports: Mapping[str, str],
                 namespace: dict[str, Any]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """Returns the `__getattr__` and `__dir__` of `package`, whose globals are `namespace`: a name of
    `exports` is imported from `package.<module>` at its first lookup, then kept as a global."""

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value  # the next lookup is an ordinary attribute
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *exports})

    return __getattr__, __dir__
