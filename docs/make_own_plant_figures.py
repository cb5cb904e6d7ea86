"""Regenerate the figures of docs/OWN_PLANT.md: ``python docs/make_own_plant_figures.py [FMU_DIR]``.

Runs the built-in scenarios three-axes, three-axes-pd and chain3 (20 s each) and writes
``docs/figures/three_axes_tracking_error.png`` and ``docs/figures/chain3_tracking_error.png``;
prints the measured errors quoted in the docs.
"""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestration.cosim.execution import run  # noqa: E402
from orchestration.outputs.plots import plot_channels  # noqa: E402
from orchestration.outputs import folder  # noqa: E402
from orchestration.studies.export import load  # noqa: E402


def main(fmu_dir="build/fmus"):
    figures = ROOT / "docs" / "figures"
    folder.set_force(True)  # the checked-in figures are this script's to replace (principle 15: asked for)
    runs = {}
    for name in ("three-axes", "three-axes-pd", "chain3"):
        runs[name] = run(load(name, fmu_dir=fmu_dir))
        result = runs[name]
        m = sum(1 for n in result.names if n.startswith("controller.e"))
        late = result.time >= result.time[-1] - 5.0
        errors = [float(np.max(np.abs(result[f"controller.e{i}"][late]))) for i in range(1, m + 1)]
        rms = [float(np.sqrt(np.mean(result[f"controller.e{i}"] ** 2))) for i in range(1, m + 1)]
        print(f"{name}: max |e_i| over the last 5 s = {[round(e, 4) for e in errors]}, RMS e_i = {[round(r, 4) for r in rms]}")
    plot_channels({"controller A (adaptive)": runs["three-axes"], "PD": runs["three-axes-pd"]},
                  figures / "three_axes_tracking_error.png", 3,
                  title="three coupled axes (m = 3, n = 2): tracking errors")
    plot_channels({"controller A (adaptive)": runs["chain3"]}, figures / "chain3_tracking_error.png", 2,
                  title="third-order chain (m = 2, n = 3): tracking errors")


if __name__ == "__main__":
    main(*sys.argv[1:])
