"""The code FMU DeadZone carries (adcosim build b6d37481312b8820); see docs/ARCHITECTURE.md."""

from importlib import import_module as _import_module

_import_module(__name__ + '.fmu_shell')
_import_module(__name__ + '.fmu_shell.slave')
_import_module(__name__ + '.fmu_shell.units')
_import_module(__name__ + '.fmu_src')
_import_module(__name__ + '.fmu_src.deadzone')
_import_module(__name__ + '.fmu_src.errors')
_import_module(__name__ + '.fmu_src.expressions')
_import_module(__name__ + '.pythonfmu')
