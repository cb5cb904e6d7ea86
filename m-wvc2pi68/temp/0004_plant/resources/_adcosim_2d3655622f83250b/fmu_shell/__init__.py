"""Shared FMI 2.0 boilerplate of the adcosim slaves (see :mod:`fmu_shell.slave`)."""

from .slave import AdcosimSlave
from .units import BASE_UNITS, unit_definitions

__all__ = ["AdcosimSlave", "BASE_UNITS", "unit_definitions"]
