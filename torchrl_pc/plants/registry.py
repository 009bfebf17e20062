"""Every named plant, and your own by import path.

:data:`PLANTS` maps a catalogue name to its factory: the LTI catalogue
(:mod:`torchrl_pc.plants.catalogue`) and the nonlinear processes
(:mod:`torchrl_pc.plants.nonlinear_catalogue`). :func:`build_plant` builds one by name or
from ``"package.module:factory"``, a callable of yours returning an
:class:`~torchrl_pc.plants.lti.LTIPlant` or a
:class:`~torchrl_pc.plants.nonlinear.NonlinearPlant` (``plant.model`` in a recipe).
"""

from __future__ import annotations

import importlib

from torchrl_pc.plants.catalogue import LTI_PLANTS
from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant
from torchrl_pc.plants.nonlinear_catalogue import NONLINEAR_PLANTS
from torchrl_pc.validation import ValidationError

__all__ = ["PLANTS", "make_plant", "import_model", "build_plant"]

#: Catalogue of named plants: name -> factory.
PLANTS = {**LTI_PLANTS, **NONLINEAR_PLANTS}


def make_plant(name: str, **kwargs):
    """Build a catalogue plant by name (see :data:`PLANTS`).

    Examples
    --------
    >>> make_plant("cstr").n_x, make_plant("fopdt").input_delay
    (2, [3])
    """
    try:
        factory = PLANTS[name]
    except KeyError:
        raise ValidationError(
            f"unknown plant {name!r}; the catalogue has {sorted(PLANTS)}"
        ) from None
    return factory(**kwargs)


def import_model(path: str, *, key: str = "plant.model"):
    """The factory ``"package.module:name"`` names (a callable returning a plant), with a
    ``ValueError`` naming ``key`` when it does not import or is not callable."""
    if not isinstance(path, str) or path.count(":") != 1 or not all(path.split(":")):
        raise ValidationError(
            f"{key}={path!r}: give 'package.module:factory', a callable that returns an "
            "LTIPlant or a NonlinearPlant"
        )
    module, name = path.split(":")
    try:
        factory = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise ValidationError(
            f"{key}={path!r} does not import: {type(err).__name__}: {err}"
        ) from None
    if not callable(factory):
        raise ValidationError(f"{key}={path!r} is a {type(factory).__name__}, not a factory")
    return factory


def build_plant(source: str, kwargs: dict | None = None, *, key: str = "plant.model"):
    """A plant from a catalogue name or a ``"module:factory"`` path, called with
    ``kwargs``; its origin is kept as ``plant.source`` (``{"factory", "kwargs"}``) so a
    run directory can rebuild it."""
    kwargs = dict(kwargs or {})
    if ":" in source:
        plant = import_model(source, key=key)(**kwargs)
    else:
        plant = make_plant(source, **kwargs)
    if not isinstance(plant, (LTIPlant, NonlinearPlant)):
        raise ValidationError(
            f"{key}={source!r} returned a {type(plant).__name__}; a factory must return an "
            "LTIPlant or a NonlinearPlant"
        )
    plant.source = {"factory": source, "kwargs": kwargs}
    return plant
