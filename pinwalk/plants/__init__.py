"""Walkable plants behind one protocol (:class:`~pinwalk.plants.base.Plant`)."""

from __future__ import annotations

import importlib

from pinwalk.errors import ParameterError, check_choice
from pinwalk.plants.base import InitialState, Measurement, Plant, Wrench

__all__ = ["InitialState", "Measurement", "Plant", "Wrench", "PLANTS", "make_plant"]

#: command-line name -> "module:Class" (imported lazily: the robot pulls in Pinocchio)
PLANTS = {
    "swm": "pinwalk.plants.swm:SwmPlant",
    "cwm": "pinwalk.plants.cwm:CwmPlant",
    "torso": "pinwalk.plants.torso:TorsoWalker",
    "robot": "pinwalk.plants.robot:RobotPlant",
}


def make_plant(name: str, **kwargs) -> Plant:
    """Instantiate a plant by its command-line name; unknown names list the available ones."""
    check_choice("plant", name, PLANTS)
    mod, cls = PLANTS[name].split(":")
    try:
        klass = getattr(importlib.import_module(mod), cls)
    except ModuleNotFoundError as e:  # a plant of a later milestone
        raise ParameterError(f"plant {name!r} is not available in this build ({e.name})") from e
    return klass(**kwargs)
