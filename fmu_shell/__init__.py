"""Shared FMI 2.0 boilerplate of the adcosim slaves (see :mod:`fmu_shell.slave`).

``AdcosimSlave`` and the units are imported on first use (PEP 562): a command that only reads
design constants (:mod:`fmu_shell.design`) does not load pythonfmu."""

__all__ = ["AdcosimSlave", "BASE_UNITS", "unit_definitions"]


def __getattr__(name):
    if name == "AdcosimSlave":
        from .slave import AdcosimSlave

        return AdcosimSlave
    if name in ("BASE_UNITS", "unit_definitions"):
        from . import units

        return getattr(units, name)
    raise AttributeError(f"module 'fmu_shell' has no attribute {name!r}")
