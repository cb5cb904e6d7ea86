"""The code FMU Reference carries (adcosim build b53d4ca88871bec1); see docs/ARCHITECTURE.md."""

from importlib import import_module as _import_module

_import_module(__name__ + '.fmu_shell')
_import_module(__name__ + '.fmu_shell.slave')
_import_module(__name__ + '.fmu_shell.units')
_import_module(__name__ + '.fmu_src')
_import_module(__name__ + '.fmu_src.errors')
_import_module(__name__ + '.fmu_src.reference')
_import_module(__name__ + '.pythonfmu')
