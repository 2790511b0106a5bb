"""Controllers as plug-ins (docs/controllers.md).

Each controller is one module declaring its parameters, states and equations
(:mod:`dcmg.controllers.base`); :data:`CONTROLLERS` maps each name of ``controller.type`` to its
:class:`ControllerType`, and :func:`register_controller` adds a user's own. The model
(:mod:`dcmg.model`) composes the network with one controller per DG.
"""

from __future__ import annotations

from . import nested_functions
from .base import Assembly, ControllerType, Part, State
from .nested import current_set_point, integration_error
from .params import Band, Param
from .registry import CONTROLLERS, PARAMS, register_controller, used_by
from .settings import Controller, make_controller

__all__ = ["CONTROLLERS", "PARAMS", "Assembly", "Band", "Controller", "ControllerType", "Param",
           "Part", "State", "current_set_point", "integration_error", "make_controller",
           "nested_functions", "register_controller", "used_by"]
