"""The loader's fast path: fmi2GetReal/SetReal/DoStep call the adcosim slave without pythonfmu's
runtime, through the FMU's C interface (``orchestration/packaging/loader.c``), and behave as the
runtime does: same numbers, same statuses, the slave's messages under the same logging rule."""

import subprocess
import sys

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from test_fmus import H, Loaded, live_slaves

pytestmark = pytest.mark.fmu

FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 2, 3


def test_the_loader_takes_the_slave_it_instantiates(built_fmus):
    plant = Loaded(built_fmus["Manipulator"], "taken").initialize()
    assert sys.modules["_adcosim_loader"].constructed == {}  # handed over, not left behind
    plant.run(0, 5)
    plant.close()
    assert live_slaves("taken") == []


def test_a_python_exception_is_fatal_with_the_slave_message_first(built_fmus):
    dz = Loaded(built_fmus["DeadZone"], "dzf").initialize(g1r="(v - 0.5) / (v - 1)")
    dz.fmu.setReal([dz.vr["v1"]], [1.0])
    with pytest.raises(FMICallException) as info:
        dz.fmu.getReal([dz.vr["u1"]])
    assert info.value.status == 4  # fmi2Fatal, as pythonfmu's runtime
    errors = [(s, m) for s, m in dz.messages if s >= 3]
    assert errors[0][0] == 3 and "cannot evaluate the outputs" in errors[0][1]
    assert errors[1][0] == 4 and errors[1][1].startswith("Fatal py exception encountered: [getReal]")
    assert "ZeroDivisionError" in errors[1][1]
    dz.free()
    assert live_slaves("dzf") == []  # our references are dropped, the slave freed once


def test_a_refused_step_is_discard_with_the_status_queries_answered(built_fmus):
    plant = Loaded(built_fmus["Manipulator"], "refused").initialize()
    plant.run(0, 3)
    assert plant.fmu.getRealStatus(FMI2_LAST_SUCCESSFUL_TIME) == pytest.approx(3 * H, abs=1e-15)
    assert plant.fmu.getBooleanStatus(FMI2_TERMINATED) == 0
    plant.fmu.setReal([plant.vr["u1"]], [float("inf")])
    with pytest.raises(FMICallException) as info:
        plant.fmu.doStep(3 * H, H)
    assert info.value.status == 2  # fmi2Discard
    assert plant.fmu.getRealStatus(FMI2_LAST_SUCCESSFUL_TIME) == 3 * H
    assert plant.fmu.getBooleanStatus(FMI2_TERMINATED) == 1
    plant.close()


def test_debug_logging_categories_filter_the_slave_messages(built_fmus):
    plant = Loaded(built_fmus["Manipulator"], "cats").initialize()
    plant.fmu.setDebugLogging(True, ["logStatusWarning"])  # our messages have no category
    plant.fmu.setReal([plant.vr["u1"]], [float("nan")])
    with pytest.raises(FMICallException):
        plant.fmu.doStep(0.0, H)
    assert [m for s, m in plant.messages if s == 2] == []
    plant.fmu.setDebugLogging(False, [])
    plant.close()
    plant = Loaded(built_fmus["Manipulator"], "cats2").initialize()
    plant.fmu.setDebugLogging(True, [])
    plant.fmu.setReal([plant.vr["u1"]], [1.7e308])  # finite: the state overflows
    with pytest.raises(FMICallException):
        plant.fmu.doStep(0.0, H)
    assert ", variable qd1, value inf" in [m for s, m in plant.messages if s == 2][0]
    plant.close()


def test_reset_hands_the_new_slave_over(built_fmus):
    ctrl = Loaded(built_fmus["AdaptiveController"], "reset").initialize()
    first = ctrl.run(0, 20)
    ctrl.fmu.reset()
    assert sys.modules["_adcosim_loader"].constructed == {}
    assert len(live_slaves("reset")) == 1  # the runtime's new slave; the old one is freed
    ctrl.initialize()
    assert ctrl.run(0, 20) == first
    ctrl.close()
    assert live_slaves("reset") == []


RUN = """
import sys
from orchestration.hosts.execution import build_cosimulation
from orchestration.scenario.load import load_scenario
sim = build_cosimulation(load_scenario("paper-deadzone-fmu", ["simulation.stop=0.5"], fmus=sys.argv[1]))
sys.stdout.buffer.write(sim.run().values.tobytes())
"""


def test_fast_path_and_runtime_give_the_same_run_bit_for_bit(built_fmus, tmp_path):
    """``ADCOSIM_NO_FAST_PATH`` sends every call to pythonfmu's runtime: the two paths agree."""
    import os

    fmus = str(next(iter(built_fmus.values())).parent)
    runs = {}
    for fast in (True, False):
        env = {k: v for k, v in os.environ.items() if k != "ADCOSIM_NO_FAST_PATH"}
        if not fast:
            env["ADCOSIM_NO_FAST_PATH"] = "1"
        out = subprocess.run([sys.executable, "-c", RUN, fmus], env=env, capture_output=True, timeout=300)
        assert out.returncode == 0, out.stderr.decode()[-2000:]
        runs[fast] = np.frombuffer(out.stdout)
    assert runs[True].size > 1000 and runs[True].tobytes() == runs[False].tobytes()
