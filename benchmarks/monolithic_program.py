"""The ``paper`` closed loop as a plain pure-Python program: what a user writes without adcosim.

The same cores the FMUs wrap (``fmu_src``: reference, adaptive law, paper dead-zones,
manipulator with its internal delays), the same sampled-data Gauss-Seidel loop as
``adcosim run paper`` (MODEL.md §7: at ``t_k`` reference -> controller -> dead-zone -> plant
outputs, record, then every core advances by ``H``), rows appended to a list and written as
CSV (``repr`` of each float, the same columns as ``adcosim run paper``). No FMI, no scenario
file, no checks: the floor against which the whole ``adcosim run paper --no-plots`` process is
measured (``benchmarks/run_all.py``).

Usage::

    python benchmarks/monolithic_program.py [--stop 20] [--step 1e-3] [--out result.csv]
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmu_src.controllers import AdaptiveLaw, AdaptiveParams  # noqa: E402
from fmu_src.deadzone import PAPER_CHANNELS  # noqa: E402
from fmu_src.plant import ManipulatorParams, ManipulatorPlant  # noqa: E402
from fmu_src.reference import Reference  # noqa: E402
from loop_grid import communication_points  # noqa: E402

COLUMNS = ("time", "plant.q1", "plant.q2", "plant.qd1", "plant.qd2", "reference.yd1",
           "reference.yd2", "controller.v1", "controller.v2", "controller.e1", "controller.e2",
           "controller.s1", "controller.s2", "controller.W_hat1", "controller.W_hat2",
           "plant.u1", "plant.u2")


def simulate(stop, step):
    """Rows ``COLUMNS`` of the paper's loop from 0 to ``stop`` [s] at step ``step`` [s]."""
    reference = Reference()
    law = AdaptiveLaw(AdaptiveParams())
    plant = ManipulatorPlant(ManipulatorParams())
    dz1, dz2 = PAPER_CHANNELS
    rows = []
    for t, last in communication_points(stop, step):
        yd = reference.outputs(t)
        q = plant.outputs
        x = (*q, *yd)
        out = law.output(x)
        u = (dz1(out[0]), dz2(out[1]))
        rows.append((t, *q, yd[0], yd[1], *out, *u))
        if last:
            break
        law.update(x, step)
        plant.do_step(step, u)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop", type=float, default=20.0)
    parser.add_argument("--step", type=float, default=1e-3)
    parser.add_argument("--out", default="monolithic_program.csv")
    args = parser.parse_args(argv)
    rows = simulate(args.stop, args.step)
    with open(args.out, "w") as f:
        f.write(",".join(COLUMNS) + "\n")
        f.writelines(",".join(map(repr, row)) + "\n" for row in rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
