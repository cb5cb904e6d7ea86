"""The code FMU AdaptiveController carries (adcosim build 42e25f38a8a897e6); see docs/ARCHITECTURE.md."""

from importlib import import_module as _import_module

_import_module(__name__ + '.fmu_shell')
_import_module(__name__ + '.fmu_shell.law')
_import_module(__name__ + '.fmu_shell.slave')
_import_module(__name__ + '.fmu_shell.units')
_import_module(__name__ + '.fmu_src')
_import_module(__name__ + '.fmu_src.controllers')
_import_module(__name__ + '.fmu_src.errors')
_import_module(__name__ + '.fmu_src.expressions')
_import_module(__name__ + '.fmu_src.general')
_import_module(__name__ + '.fmu_src.sampled')
_import_module(__name__ + '.pythonfmu')
