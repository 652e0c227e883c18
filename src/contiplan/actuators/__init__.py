"""Actuator space: tendon, chamber and extension positions of configurations, and back.

See :class:`ActuatorMap` and docs/actuators.md.
"""

from contiplan.actuators.map import ActuatorMap, LimitArrays

__all__ = ["ActuatorMap", "LimitArrays"]
