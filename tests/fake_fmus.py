"""Model-description-only FMUs (no binaries) for validating scenarios without a build.

They declare the variables of the adcosim contract (docs/ARCHITECTURE.md) closely enough
for :func:`orchestration.scenario.load.load_scenario`, which reads only model descriptions.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

INPUTS = ("q1", "q2", "qd1", "qd2", "yd1", "yd2", "yd1_dot", "yd2_dot", "yd1_ddot", "yd2_ddot")

MODELS = {
    "Reference": dict(inputs=(), outputs={o: None for o in
                      ("yd1", "yd2", "yd1_dot", "yd2_dot", "yd1_ddot", "yd2_ddot")},
                      parameters={"A1": ("Real", "1.0"), "omega1": ("Real", "1.0")}),
    "AdaptiveController": dict(
        inputs=INPUTS,
        outputs={"v1": INPUTS, "v2": INPUTS, "e1": ("q1", "yd1"), "e2": ("q2", "yd2"),
                 "s1": INPUTS, "s2": INPUTS, "W_hat1": (), "W_hat2": ()},
        parameters={"lambda1": ("Real", "10.0"), "alpha": ("Real", "14.0")}),
    "PDController": dict(inputs=INPUTS, outputs={"v1": INPUTS, "v2": INPUTS,
                                                 "e1": ("q1", "yd1"), "e2": ("q2", "yd2")},
                         parameters={"Kp1": ("Real", "45.0")}),
    "NeuralController": dict(inputs=INPUTS, outputs={"v1": INPUTS, "v2": INPUTS,
                                                     "e1": ("q1",), "e2": ("q2",)},
                             parameters={"n_hidden": ("Integer", "10")}),
    "Manipulator": dict(inputs=("u1", "u2", "q1_del", "q2_del", "qd1_del", "qd2_del"),
                        outputs={o: () for o in ("q1", "q2", "qd1", "qd2")},
                        parameters={"m1": ("Real", "6.0"),
                                    "delay_source": ("String", "internal")}),
    "DeadZone": dict(inputs=("v1", "v2"), outputs={"u1": ("v1",), "u2": ("v2",)},
                     parameters={"b1l": ("Real", "-0.5"), "g1l": ("String", "")}),
}


def _xml(name: str, spec: dict) -> str:
    rows, index = [], {}

    def add(var, causality, kind, variability, start=None):
        index[var] = len(rows) + 1
        attr = f' start="{start}"' if start is not None else ""
        initial = ' initial="calculated"' if causality == "output" else ""
        rows.append(f'<ScalarVariable name="{var}" valueReference="{len(rows)}" '
                    f'causality="{causality}" variability="{variability}"{initial}>'
                    f'<{kind}{attr}/></ScalarVariable>')

    for var in spec["inputs"]:
        add(var, "input", "Real", "continuous", "0.0")
    for var in spec["outputs"]:
        add(var, "output", "Real", "continuous")
    for var, (kind, start) in spec["parameters"].items():
        add(var, "parameter", kind, "fixed", start)
    unknowns = "".join(
        f'<Unknown index="{index[o]}" dependencies="{" ".join(str(index[d]) for d in deps)}"/>'
        if deps is not None else f'<Unknown index="{index[o]}"/>'
        for o, deps in spec["outputs"].items())
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{{fake-{name}}}"
  variableNamingConvention="flat">
<CoSimulation modelIdentifier="{name}" canGetAndSetFMUstate="true"/>
<ModelVariables>{"".join(rows)}</ModelVariables>
<ModelStructure>{"<Outputs>" + unknowns + "</Outputs>" if unknowns else ""}</ModelStructure>
</fmiModelDescription>
"""


def make_fake_fmus(directory) -> dict[str, Path]:
    """Write ``<identifier>.fmu`` (model description only) for each contract model."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, spec in MODELS.items():
        path = directory / f"{name}.fmu"
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("modelDescription.xml", _xml(name, spec))
        paths[name] = path
    return paths
