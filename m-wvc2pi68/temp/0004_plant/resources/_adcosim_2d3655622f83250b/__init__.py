"""The code FMU Manipulator carries (adcosim build 2d3655622f83250b); see docs/ARCHITECTURE.md."""

from importlib import import_module as _import_module

_import_module(__name__ + '.fmu_shell')
_import_module(__name__ + '.fmu_shell.plant')
_import_module(__name__ + '.fmu_shell.slave')
_import_module(__name__ + '.fmu_shell.units')
_import_module(__name__ + '.fmu_src')
_import_module(__name__ + '.fmu_src.delay')
_import_module(__name__ + '.fmu_src.errors')
_import_module(__name__ + '.fmu_src.grid')
_import_module(__name__ + '.fmu_src.integrate')
_import_module(__name__ + '.fmu_src.plant')
_import_module(__name__ + '.fmu_src.stepping')
_import_module(__name__ + '.pythonfmu')
