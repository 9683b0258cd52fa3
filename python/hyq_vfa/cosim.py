"""The trial in OSP libcosim: by default libcosim's own SSP reader runs hyq_trial_packed.ssp
(the two FMUs, the map as the one String map.packed, the default experiment's bindings).
With --map reals the two FMUs are local slaves of one fixed-step execution, connected as
hyq_trial.ssp lists them, the map as 5,123 Real connections, made one by one (libcosim's
SSP reader keeps both components, with all their connectors, in every connection: that
SSP does not fit in memory). The trial's verdicts are read at the end.

Usage: python -m hyq_vfa.cosim [--stop-time 15] [--map packed|reals] [--json]
"""

from __future__ import annotations

import argparse
import time
import sys
from pathlib import Path

from fmpy import read_model_description

from .trial_fmu import CONTROLLER, PARAMETERS, PLANT, connections, report
from hyq_vfa.cli import existing_file, positive_float

ROOT = Path(__file__).resolve().parents[2]
FMUS = ROOT / "target/fmu"
STEP_NS = 1_000_000  # 1 ms
VERDICTS_REAL = ("base.position.x", "base.position.y", "base.position.z", "trial.distance")
VERDICTS_BOOLEAN = ("trial.fell", "trial.crossed")
#: The controller's word on its last template per leg: a map reached it (an unknown map has no safe cell).
SAFE = tuple(f"leg.{leg}.safe" for leg in ("LF", "RF", "LH", "RH"))


def _execution_from_ssp(ssp: Path):
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimExecution import CosimExecution

    try:
        ex = CosimExecution.from_ssp_file(ssp_path=str(ssp), step_size=STEP_NS)
    except AssertionError:  # libcosimpy's way of saying the load failed; libcosim kept the reason
        raise RuntimeError(f"libcosim could not load {ssp}: {get_last_error_message()}") from None
    if ex.num_slaves() != 2:
        raise RuntimeError(f"{ssp} has {ex.num_slaves()} components, not the controller and the plant")
    index = {i.name.decode(): i.index for i in ex.slave_infos()}
    names = {c: {v.name.decode(): v.reference for v in ex.slave_variables(index[c])} for c in (CONTROLLER, PLANT)}
    return ex, index, names, sum(1 for _ in _ssp_connections(ssp))


def _ssp_connections(ssp: Path):
    from fmpy.ssp.ssd import get_connections, read_ssd

    return get_connections(read_ssd(str(ssp)).system)


def _execution_wired(controller_fmu: Path, plant_fmu: Path, wiring: str):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    mds = {CONTROLLER: read_model_description(str(controller_fmu)), PLANT: read_model_description(str(plant_fmu))}
    ex = CosimExecution.from_step_size(step_size=STEP_NS)
    index = {CONTROLLER: ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(controller_fmu), instance_name=CONTROLLER)),
             PLANT: ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(plant_fmu), instance_name=PLANT))}
    connect = {"Real": ex.connect_real_variables, "Boolean": ex.connect_boolean_variables, "String": ex.connect_string_variables}
    wired = 0
    for src, va, dst, vb in connections(mds[CONTROLLER], mds[PLANT], wiring):
        if connect[va.type](index[src], va.valueReference, index[dst], vb.valueReference) < 0:
            raise RuntimeError(f"libcosim refused the connection {src}.{va.name} -> {dst}.{vb.name}")
        wired += 1
    by_name = {c: {v.name: v for v in md.modelVariables} for c, md in mds.items()}
    for component, name, start, _ in PARAMETERS:
        v = by_name[component][name]
        setter = {"Real": ex.real_initial_value, "Integer": ex.integer_initial_value, "Boolean": ex.boolean_initial_value,
                  "String": ex.string_initial_value}[v.type]
        setter(index[component], v.valueReference, start)
    names = {c: {n: v.valueReference for n, v in vs.items()} for c, vs in by_name.items()}
    return ex, index, names, wired


def run(controller_fmu: Path = FMUS / "hyq_vfa.fmu", plant_fmu: Path = FMUS / "hyq_plant.fmu", stop_time: float = 15.0,
        wiring: str = "packed", ssp: Path | None = None) -> dict:
    """The trial to `stop_time`: from `ssp` (default hyq_trial_packed.ssp) with the packed
    map, or wired here with `wiring` "reals"."""
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    if wiring == "packed":
        ssp = ssp or FMUS / "hyq_trial_packed.ssp"
        ex, index, names, wired = _execution_from_ssp(ssp)
        master = "libcosim (SSP, packed map)"
    elif wiring == "reals":
        ex, index, names, wired = _execution_wired(controller_fmu, plant_fmu, wiring)
        master = "libcosim (map as Reals)"
    else:
        raise ValueError(f"wiring {wiring!r} is neither 'packed' nor 'reals'")
    end = int(round(stop_time * 1e9))
    wall = time.perf_counter()
    # libcosim's last-value observer reads every variable of both FMUs after every step (the
    # map's 5,123 Reals on each side; about half the run's time), so it joins for the last step.
    if not ex.simulate_until(target_time=max(end - STEP_NS, 0)):
        raise RuntimeError("libcosim stopped before the end (see its log)")
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    if not ex.simulate_until(target_time=end):
        raise RuntimeError("libcosim stopped before the end (see its log)")
    wall = time.perf_counter() - wall
    p = names[PLANT]
    x, y, z, distance = obs.last_real_values(slave_index=index[PLANT], variable_references=[p[n] for n in VERDICTS_REAL])
    fell, crossed = obs.last_boolean_values(slave_index=index[PLANT], variable_references=[p[n] for n in VERDICTS_BOOLEAN])
    safe = obs.last_boolean_values(slave_index=index[CONTROLLER], variable_references=[names[CONTROLLER][n] for n in SAFE])
    return {"master": master, "connections": wired, "stop_time": stop_time, "x": x, "y": y, "z": z, "distance": distance,
            "fell": bool(fell), "crossed": bool(crossed), "safe": [bool(v) for v in safe], "wall_seconds": wall,
            "realtime_factor": stop_time / wall}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--controller", type=existing_file, default=FMUS / "hyq_vfa.fmu", help="with --map reals")
    p.add_argument("--plant", type=existing_file, default=FMUS / "hyq_plant.fmu", help="with --map reals")
    p.add_argument("--ssp", type=existing_file, default=FMUS / "hyq_trial_packed.ssp", help="with --map packed")
    p.add_argument("--map", choices=["packed", "reals"], default="packed",
                   help="the map as map.packed through libcosim's SSP reader, or as 5,123 Real connections")
    p.add_argument("--stop-time", type=positive_float, default=15.0)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    try:
        report(run(a.controller, a.plant, a.stop_time, a.map, a.ssp), a.json)
    except RuntimeError as e:  # what libcosim refused, with its reason
        sys.exit(f"cosim: {e}")


if __name__ == "__main__":
    main()
