"""The ``paper`` loop written by hand on fmpy's ``FMU2Slave``: what a user writes in ten minutes.

The same three FMUs as ``adcosim run paper`` (Reference, AdaptiveController, Manipulator),
instantiated with fmpy's high-level ``FMU2Slave``; at every communication point: get the
reference's outputs, set them and the plant's state into the controller, get its torques, put
them through the paper's dead-zones in Python, set them into the plant, append the row to a
list; then ``doStep`` every FMU. The side of the ratio "adcosim master / hand-written fmpy
loop" in ``benchmarks/run_all.py``.

Usage::

    python benchmarks/fmpy_loop.py [--fmus build/fmus] [--stop 20] [--step 1e-3]
"""

import argparse
import shutil
import sys
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmu_src.deadzone import PAPER_CHANNELS  # noqa: E402
from loop_grid import communication_points  # noqa: E402

REF_OUT = ("yd1", "yd2", "yd1_dot", "yd2_dot", "yd1_ddot", "yd2_ddot")
PLANT_OUT = ("q1", "q2", "qd1", "qd2")
CTRL_OUT = ("v1", "v2", "e1", "e2", "s1", "s2", "W_hat1", "W_hat2")


def _open(path, name):
    md = read_model_description(str(path))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    directory = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=directory,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, refs, directory


def simulate(fmus, stop, step):
    """Rows (t, plant outputs, yd1, yd2, controller outputs, u1, u2) of the paper's loop."""
    ref, rr, d1 = _open(fmus["Reference"], "reference")
    ctrl, cr, d2 = _open(fmus["AdaptiveController"], "controller")
    plant, pr, d3 = _open(fmus["Manipulator"], "plant")
    ref_out = [rr[n] for n in REF_OUT]
    plant_out = [pr[n] for n in PLANT_OUT]
    ctrl_in = [cr[n] for n in PLANT_OUT + REF_OUT]
    ctrl_out = [cr[n] for n in CTRL_OUT]
    plant_in = [pr["u1"], pr["u2"]]
    dz1, dz2 = PAPER_CHANNELS
    rows = []
    for t, last in communication_points(stop, step):
        yd = ref.getReal(ref_out)
        q = plant.getReal(plant_out)
        ctrl.setReal(ctrl_in, q + yd)
        out = ctrl.getReal(ctrl_out)
        u = [dz1(out[0]), dz2(out[1])]
        plant.setReal(plant_in, u)
        rows.append([t, *q, yd[0], yd[1], *out, *u])
        if last:
            break
        for fmu in (ref, ctrl, plant):
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
    for fmu, directory in ((ref, d1), (ctrl, d2), (plant, d3)):
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(directory, ignore_errors=True)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", default="build/fmus")
    parser.add_argument("--stop", type=float, default=20.0)
    parser.add_argument("--step", type=float, default=1e-3)
    args = parser.parse_args(argv)
    fmus = {p.stem: p for p in Path(args.fmus).glob("*.fmu")}
    tic = time.perf_counter()
    rows = simulate(fmus, args.stop, args.step)
    print(f"{len(rows)} rows in {time.perf_counter() - tic:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
