"""Shared FMI 2.0 boilerplate of the adcosim slaves (see :mod:`fmu_shell.slave`)."""

from .slave import AdcosimSlave, check_finite
from .units import BASE_UNITS, unit_definitions

__all__ = ["AdcosimSlave", "check_finite", "BASE_UNITS", "unit_definitions"]
