"""The trial in OSP libcosim: the plant and the controller FMU as two local slaves of one
fixed-step execution, every connection made by name from the two variable tables (as
hyq_trial.ssp lists them), the default experiment's start values set, and the trial's
verdicts read at the end.

Usage: python -m hyq_vfa.cosim [--stop-time 15] [--json]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from fmpy import read_model_description

from .trial_fmu import CONTROLLER, PARAMETERS, PLANT, connections, report

ROOT = Path(__file__).resolve().parents[2]
STEP_NS = 1_000_000  # 1 ms


def run(controller_fmu: Path, plant_fmu: Path, stop_time: float) -> dict:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    mds = {CONTROLLER: read_model_description(str(controller_fmu)), PLANT: read_model_description(str(plant_fmu))}
    ex = CosimExecution.from_step_size(step_size=STEP_NS)
    index = {CONTROLLER: ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(controller_fmu), instance_name=CONTROLLER)),
             PLANT: ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(plant_fmu), instance_name=PLANT))}
    wired = 0
    for src, va, dst, vb in connections(mds[CONTROLLER], mds[PLANT]):
        connect = ex.connect_real_variables if va.type == "Real" else ex.connect_boolean_variables
        if connect(index[src], va.valueReference, index[dst], vb.valueReference) < 0:
            raise RuntimeError(f"libcosim refused the connection {src}.{va.name} -> {dst}.{vb.name}")
        wired += 1
    by_name = {c: {v.name: v for v in md.modelVariables} for c, md in mds.items()}
    for component, name, start, _ in PARAMETERS:
        v = by_name[component][name]
        setter = {"Real": ex.real_initial_value, "Integer": ex.integer_initial_value, "Boolean": ex.boolean_initial_value,
                  "String": ex.string_initial_value}[v.type]
        setter(index[component], v.valueReference, start)
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    wall = time.perf_counter()
    if not ex.simulate_until(target_time=int(round(stop_time * 1e9))):
        raise RuntimeError("libcosim stopped before the end (see its log)")
    wall = time.perf_counter() - wall
    p = by_name[PLANT]
    x, y, z, distance = obs.last_real_values(slave_index=index[PLANT], variable_references=[p[n].valueReference for n in ("base.position.x", "base.position.y", "base.position.z", "trial.distance")])
    fell, crossed = obs.last_boolean_values(slave_index=index[PLANT], variable_references=[p["trial.fell"].valueReference, p["trial.crossed"].valueReference])
    return {"master": "libcosim", "connections": wired, "stop_time": stop_time, "x": x, "y": y, "z": z, "distance": distance,
            "fell": bool(fell), "crossed": bool(crossed), "wall_seconds": wall, "realtime_factor": stop_time / wall}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--controller", type=Path, default=ROOT / "target/fmu/hyq_vfa.fmu")
    p.add_argument("--plant", type=Path, default=ROOT / "target/fmu/hyq_plant.fmu")
    p.add_argument("--stop-time", type=float, default=15.0)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    report(run(a.controller, a.plant, a.stop_time), a.json)


if __name__ == "__main__":
    main()
