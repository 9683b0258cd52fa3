"""hyq_trial.fmu: the controller and the plant FMU as one FMI 2.0 container FMU (fmpy's
container_fmu), generated from the two FMUs' variable tables: every plant output feeds the
controller input of the same name, every controller torque the plant input of the same name;
the map as the one String map.packed (--map reals: as its 5,123 Reals).

The container exposes the trunk's path (base.position.x/y/z) and the trial's verdicts as
outputs, and the default experiment's settings (the gap course at 0.5 m/s with the CNN) as
parameters, so that

    fmpy simulate target/fmu/hyq_trial.fmu --stop-time 15 --output-interval 0.01

trots the gap course. Usage: python -m hyq_vfa.trial_fmu [--out target/fmu/hyq_trial.fmu]   (build it)
       python -m hyq_vfa.trial_fmu --simulate 15                  (run it, one JSON line)
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import tempfile
import time
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.container_fmu import Configuration
from fmpy.container_fmu.cli import create_container_fmu
from fmpy.container_fmu.config import Component, Connection
from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unknown
from hyq_vfa.cli import positive_float

ROOT = Path(__file__).resolve().parents[2]

CONTROLLER = "controller"
PLANT = "plant"
STEP = 0.001
STOP_TIME = 15.0

#: Container outputs: (plant variable, its name in the container).
OUTPUTS = ["base.position.x", "base.position.y", "base.position.z", "trial.distance",
           "trial.trunk_height", "trial.fell", "trial.crossed"]

#: Container parameters: (component, variable, start, variability): the default experiment.
PARAMETERS = [
    (CONTROLLER, "command.velocity.x", 0.5, "tunable"),
    (CONTROLLER, "command.trot", True, "tunable"),
    (CONTROLLER, "correction.mode", 1, "tunable"),
    (PLANT, "scene", "gap", "fixed"),
]


def carries(wiring: str, v) -> bool:
    """Whether a connection of `v` belongs to `wiring`: the map as its Reals ("reals") or as
    the one String map.packed ("packed"), as hyq_trial.ssp and hyq_trial_packed.ssp have it."""
    if wiring == "reals":
        return v.name != "map.packed"
    if wiring == "packed":
        return not (v.type == "Real" and v.name.startswith("map."))
    raise ValueError(f"wiring {wiring!r} is neither 'reals' nor 'packed'")


def connections(controller, plant, wiring: str = "reals"):
    """(from component, from variable, to component, to variable) for every connection by name."""
    pairs = []
    for (src, src_md), (dst, dst_md) in [((PLANT, plant), (CONTROLLER, controller)), ((CONTROLLER, controller), (PLANT, plant))]:
        inputs = {v.name: v for v in dst_md.modelVariables if v.causality == "input" and carries(wiring, v)}
        for v in src_md.modelVariables:
            if v.causality == "output" and v.name in inputs and inputs[v.name].type == v.type:
                pairs.append((src, v, dst, inputs[v.name]))
    return pairs


def build(controller_fmu: Path, plant_fmu: Path, out: Path, wiring: str = "packed") -> Path:
    controller = read_model_description(str(controller_fmu))
    plant = read_model_description(str(plant_fmu))
    components = {CONTROLLER: Component(name=CONTROLLER, filename=controller_fmu, modelDescription=controller),
                  PLANT: Component(name=PLANT, filename=plant_fmu, modelDescription=plant)}
    by_name = {CONTROLLER: {v.name: v for v in controller.modelVariables}, PLANT: {v.name: v for v in plant.modelVariables}}

    md = ModelDescription()
    md.fmiVersion = "2.0"
    md.modelName = "hyq_trial"
    md.description = "HyQ trotting the gap course: hyq_plant.fmu and hyq_vfa.fmu in one container"
    md.generationTool = "python -m hyq_vfa.trial_fmu"
    md.coSimulation = CoSimulation()
    md.coSimulation.modelIdentifier = "container_fmu"
    md.coSimulation.fixedInternalStepSize = STEP
    md.defaultExperiment = DefaultExperiment()
    md.defaultExperiment.startTime = "0"
    md.defaultExperiment.stopTime = str(STOP_TIME)
    md.defaultExperiment.stepSize = str(STEP)
    mappings = {}
    for component, name, start, variability in PARAMETERS:
        inner = by_name[component][name]
        v = ModelVariable(type=inner.type, variability=variability, causality="parameter", name=name,
                          description=inner.description)
        v.initial = "exact"
        v.start = {bool: lambda s: "true" if s else "false"}.get(type(start), str)(start)
        md.modelVariables.append(v)
        mappings[v] = [(components[component], inner)]
    for name in OUTPUTS:
        inner = by_name[PLANT][name]
        v = ModelVariable(type=inner.type, variability=inner.variability, causality="output", name=name,
                          description=inner.description)
        md.modelVariables.append(v)
        md.outputs.append(Unknown(variable=v))
        md.initialUnknowns.append(Unknown(variable=v))
        mappings[v] = [(components[PLANT], inner)]
    links = [Connection(startElement=components[a], startConnectors=[va], endElement=components[b], endConnectors=[vb])
             for a, va, b, vb in connections(controller, plant, wiring)]
    # The GUID names the two FMUs it was made of.
    digest = hashlib.sha256((controller.guid + plant.guid).encode()).hexdigest()
    md.guid = "{%s-%s-%s-%s-%s}" % (digest[:8], digest[8:12], digest[12:16], digest[16:20], digest[20:32])
    md.instantiationToken = md.guid
    config = Configuration(parallelDoStep=False, modelDescription=md, components=list(components.values()),
                           connections=links, variableMappings=mappings)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_suffix(".fmu.partial")
    with tempfile.TemporaryDirectory(prefix="hyq_trial ") as unzipdir:
        create_container_fmu(config, Path(unzipdir), partial)
    _fix_container(partial)
    partial.replace(out)
    return out


def _fix_container(fmu: Path):
    """Two mismatches between fmpy 0.3.32's container writer and its container binary:
    the connections' types are written with FMI 2 names (Real, Integer), which the binary
    does not read (Float64, Int32, as the variables' types are written); and the binary
    keeps value reference 0 for the time (FMI 3), reading variable k at value reference
    k + 1, while the writer numbers them from 0."""
    names = {"Real": "Float64", "Integer": "Int32"}
    with zipfile.ZipFile(fmu) as z:
        entries = [(i, z.read(i)) for i in z.infolist()]
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in entries:
            if info.filename == "resources/container.json":
                config = json.loads(data)
                for c in config["connections"]:
                    c["variableType"] = names.get(c["variableType"], c["variableType"])
                data = json.dumps(config).encode()
            elif info.filename == "modelDescription.xml":
                data = re.sub(rb'valueReference="(\d+)"', lambda m: b'valueReference="%d"' % (int(m.group(1)) + 1), data)
            z.writestr(info, data)


def simulate(fmu: Path, stop_time: float) -> dict:
    """Run the container FMU as `fmpy simulate` does (output interval 10 ms); the trial's end."""
    from fmpy import simulate_fmu

    wall = time.perf_counter()
    r = simulate_fmu(str(fmu), stop_time=stop_time, output_interval=0.01)
    wall = time.perf_counter() - wall
    return {"master": "fmpy simulate (container FMU)", "stop_time": stop_time, "x": float(r["base.position.x"][-1]),
            "y": float(r["base.position.y"][-1]), "z": float(r["base.position.z"][-1]), "distance": float(r["trial.distance"][-1]),
            "fell": bool(r["trial.fell"].any()), "crossed": bool(r["trial.crossed"][-1]), "wall_seconds": wall,
            "realtime_factor": stop_time / wall}


def report(r: dict, as_json: bool) -> None:
    """A master's result: one JSON line, or a key per line."""
    print(json.dumps(r) if as_json else "\n".join(f"{k:<16} {v}" for k, v in r.items()))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--controller", type=Path, default=ROOT / "target/fmu/hyq_vfa.fmu")
    p.add_argument("--plant", type=Path, default=ROOT / "target/fmu/hyq_plant.fmu")
    p.add_argument("--out", type=Path, default=ROOT / "target/fmu/hyq_trial.fmu")
    p.add_argument("--simulate", type=positive_float, metavar="STOP_TIME", help="run the container FMU (--out) instead of building it")
    p.add_argument("--map", choices=["packed", "reals"], default="packed", help="the map as map.packed or as its 5,123 Reals")
    a = p.parse_args(argv)
    if a.simulate is not None:
        print(json.dumps(simulate(a.out, a.simulate)))
        return
    for f in (a.controller, a.plant):
        if not f.is_file():
            p.error(f"{f} is missing: run `hyq package` first")
    print(build(a.controller, a.plant, a.out, a.map))


if __name__ == "__main__":
    main()
