"""fmpy's private attributes that ``orchestration.cosim.fmi`` relies on, checked by name.

:func:`orchestration.cosim.fmi.fmpy_function` reads ``FMU2Slave._functions`` (fmpy's ctypes
functions with argument types, from fmpy 0.3.26; before, the same objects on ``FMU2Slave.dll``:
``.ci/run`` runs this test in a second environment with the lowest fmpy pyproject.toml allows)
and :func:`orchestration.cosim.fmi.fmpy_library` reads ``FMU2Slave.dll`` (the loaded library,
for the raw hot-path functions). If fmpy renames either, this test says so before anything
else breaks in a less readable way.
"""

import ctypes

import fmpy
import pytest
from fmpy import extract
from fmpy.fmi2 import FMU2Slave

from orchestration.cosim.fmi import fmpy_function, fmpy_library
from orchestration.cosim.model_description import model_description
from orchestration.cosim.pythonfmu_runtime import release_pythonfmu_runtime

pytestmark = pytest.mark.fmu

USED = ("fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
        "fmi2ExitInitializationMode", "fmi2SetReal", "fmi2SetInteger", "fmi2SetString",
        "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
        "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate", "fmi2Terminate", "fmi2FreeInstance")


def test_fmpy_private_attributes_are_where_fmi_reads_them(built_fmus, tmp_path):
    path = built_fmus["Reference"]
    md = model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "x")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="probe")
    try:
        fmu.instantiate()
        for name in USED:
            try:
                function = fmpy_function(fmu, name)
            except (AttributeError, KeyError, TypeError) as exc:
                pytest.fail(f"fmpy {fmpy.__version__} changed FMU2Slave._functions "
                            f"({exc!r}): update orchestration.cosim.fmi.fmpy_function")
            assert callable(function) and function.argtypes, name  # fmpy's argument types: conversions
        try:
            library = fmpy_library(fmu)
        except AttributeError as exc:
            pytest.fail(f"fmpy {fmpy.__version__} changed FMU2Slave.dll ({exc!r}): update "
                        "orchestration.cosim.fmi.fmpy_library")
        assert isinstance(library, ctypes.CDLL)
        assert callable(library["fmi2DoStep"]) and callable(library["fmi2GetReal"])
    finally:
        release_pythonfmu_runtime(fmu.dll)
        fmu.freeInstance()
