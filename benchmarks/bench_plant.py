"""Cost of one plant communication step (H = 1 ms, max_step = 1 ms: one RK4 step).

Three layers, each doing the same work per step — set ``u1, u2``, step, read ``q1..qd2``:

``core``
    :class:`fmu_src.plant.ManipulatorPlant` alone.
``slave``
    The ``Manipulator`` slave class in-process (``set_real``, ``do_step``, ``get_real``),
    as pythonfmu's runtime calls it, without the runtime.
``fmu``
    The built FMU through fmpy's raw ctypes functions with preallocated arrays (so fmpy's
    list conversions are not measured): ``fmi2SetReal``, ``fmi2DoStep``, ``fmi2GetReal``.

Targets: core <= 40 us per step; the FMI round trip adds <= 15 us per FMU per step.

Usage::

    python benchmarks/bench_plant.py [--steps N] [--repeat R] [--fmu PATH]

Without ``--fmu`` the Manipulator FMU is built into a temporary directory.
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
H = 1e-3


def _u(k):
    """A varying input torque, N.m (so nothing is cached across steps)."""
    return 1.0 + 1e-3 * (k % 7), -0.5 + 1e-3 * (k % 5)


def bench_core(steps):
    from fmu_src.plant import ManipulatorParams, ManipulatorPlant

    plant = ManipulatorPlant(ManipulatorParams(max_step=H))
    t0 = time.perf_counter()
    for k in range(steps):
        plant.do_step(H, _u(k))
        plant.outputs
    return (time.perf_counter() - t0) / steps


def bench_slave(steps):
    sys.path.insert(0, str(ROOT / "plant_fmu"))
    from adcosim_manipulator import Manipulator

    slave = Manipulator(instance_name="bench")
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    u_vrs = [slave.vr_of("u1"), slave.vr_of("u2")]
    y_vrs = [slave.vr_of(n) for n in ("q1", "q2", "qd1", "qd2")]
    set_real, get_real, do_step = slave.set_real, slave.get_real, slave.do_step
    t0 = time.perf_counter()
    for k in range(steps):
        set_real(u_vrs, list(_u(k)))
        do_step(k * H, H)
        get_real(y_vrs)
    return (time.perf_counter() - t0) / steps


def bench_fmu(steps, fmu_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference
    from orchestration.cosim.pythonfmu_runtime import release_pythonfmu_runtime

    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    c = fmu.component
    set_real = fmu._functions["fmi2SetReal"]
    get_real = fmu._functions["fmi2GetReal"]
    do_step = fmu._functions["fmi2DoStep"]
    u_vrs = (fmi2ValueReference * 2)(vr["u1"], vr["u2"])
    u_val = (fmi2Real * 2)()
    y_vrs = (fmi2ValueReference * 4)(*(vr[n] for n in ("q1", "q2", "qd1", "qd2")))
    y_val = (fmi2Real * 4)()
    status = 0
    t0 = time.perf_counter()
    for k in range(steps):
        u_val[0], u_val[1] = _u(k)
        status |= set_real(c, u_vrs, 2, u_val)
        status |= do_step(c, k * H, H, 1)
        status |= get_real(c, y_vrs, 4, y_val)
    elapsed = (time.perf_counter() - t0) / steps
    fmu.terminate()
    release_pythonfmu_runtime(fmu.dll)
    fmu.freeInstance()
    if status:
        raise RuntimeError(f"an FMI call returned status bits {status}")
    return elapsed


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000,
                        help="steps per measurement (open loop: keep the run under ~10 s of model time)")
    parser.add_argument("--repeat", type=int, default=5, help="measurements per layer (best is kept)")
    parser.add_argument("--fmu", type=Path, help="a built Manipulator.fmu (default: build one)")
    args = parser.parse_args(argv)

    sys.path.insert(0, str(ROOT))
    with tempfile.TemporaryDirectory(prefix="adcosim-bench-") as tmp:
        fmu_path = args.fmu
        if fmu_path is None:
            from orchestration.build import build_fmus

            fmu_path = build_fmus(tmp, ["Manipulator"])["Manipulator"]
        layers = {
            "core": lambda: bench_core(args.steps),
            "slave": lambda: bench_slave(args.steps),
            "fmu": lambda: bench_fmu(args.steps, fmu_path),
        }
        results = {name: float("inf") for name in layers}
        for _ in range(args.repeat):  # interleaved, so a noisy moment hits all layers alike
            for name, run in layers.items():
                results[name] = min(results[name], run())
    core = results["core"]
    print(f"plant step, H = {H * 1e3:g} ms, max_step = {H * 1e3:g} ms, {args.steps} steps, best of {args.repeat}")
    print(f"{'layer':<8}{'us/step':>10}{'x core':>9}{'added us':>10}")
    for name, seconds in results.items():
        print(f"{name:<8}{seconds * 1e6:>10.2f}{seconds / core:>9.2f}{(seconds - core) * 1e6:>10.2f}")
    ok_core = core <= 40e-6
    ok_fmi = results["fmu"] - core <= 15e-6
    print(f"targets: core <= 40 us: {'ok' if ok_core else 'MISSED'}; "
          f"FMI round trip <= 15 us: {'ok' if ok_fmi else 'MISSED'}")
    return 0 if ok_core and ok_fmi else 1


if __name__ == "__main__":
    sys.exit(main())
