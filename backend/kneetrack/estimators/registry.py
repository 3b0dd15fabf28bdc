"""The registry of knee-angle estimators, which everything that offers a choice of method reads.

``pipeline.process`` runs ``get(method)``; the command line's ``--method`` choices, the service's
``Method`` schema, its routes' enums and checks and ``GET /api/methods`` (the dashboard's list)
come from ``names()`` / ``registered()`` / ``default()``.

A new estimator is one module that defines a class following ``kneetrack.estimators.base.Estimator``
and calls ``register(TheEstimator())`` at import, plus its module's line in ``BUILT_IN`` below.
"""

from __future__ import annotations

import importlib

from kneetrack.errors import InputError
from kneetrack.estimators.base import Estimator, check_estimator

# The estimators' modules, imported (and so registered) the first time the registry is read, in
# the order the choices are listed.
BUILT_IN = (
    "kneetrack.estimators.fusion.adapter",
    "kneetrack.estimators.paper",
)
DEFAULT = "fusion"  # the method used when none is chosen

_registered: dict[str, Estimator] = {}
_loaded = False


def register(estimator: Estimator) -> Estimator:
    """Add an estimator (an instance following the protocol); returns it. A second estimator
    with a name already taken is a programming error (ValueError)."""
    check_estimator(estimator)
    known = _registered.get(estimator.name)
    if known is not None and type(known) is not type(estimator):
        raise ValueError(f"an estimator named {estimator.name!r} is already registered ({known!r})")
    _registered[estimator.name] = estimator
    return estimator


def _load_built_in() -> None:
    global _loaded
    if not _loaded:
        _loaded = True  # before the imports: a module that reads the registry while it loads sees no loop
        for module in BUILT_IN:
            importlib.import_module(module)


def registered() -> tuple[Estimator, ...]:
    """Every estimator, in the order they are offered: the default first, then as registered."""
    _load_built_in()
    return tuple(sorted(_registered.values(), key=lambda e: e.name != DEFAULT))


def names() -> tuple[str, ...]:
    """The methods' names, as the user types them."""
    return tuple(e.name for e in registered())


def default() -> str:
    """The name of the method used when none is chosen."""
    return DEFAULT


def choices_text() -> str:
    """The methods for a message: "'fusion' (default) or 'paper'"."""
    quoted = [f"'{n}' (default)" if n == default() else f"'{n}'" for n in names()]
    return quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]


def get(name: str) -> Estimator:
    """The estimator called ``name``; an unknown name is an InputError that lists the known ones."""
    _load_built_in()
    try:
        return _registered[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown method {name!r}; use {choices_text()}.") from None
