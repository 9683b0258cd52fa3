"""hyq_trial.ssp in fmpy's own SSP master (fmpy.ssp.simulate_ssp): the SSP's two FMUs, every
connection it lists, and its parameter bindings (the default experiment: the gap course at
0.5 m/s with the CNN), which fmpy reads but applies only when they are handed to it.

fmpy's master gives every connected input 0.0 before the first output has been read: the
controller answers that first step with zero torques and fmi2Warning (no robot state yet),
then trots with the plant's outputs one communication step late, as in libcosim.

Usage: python -m hyq_vfa.ssp [--stop-time 10] [--step 0.001] [--json]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import Parameter, ParameterSet, find_components, read_ssd

from .trial_fmu import report
from hyq_vfa.cli import existing_file, positive_float

ROOT = Path(__file__).resolve().parents[2]
SSP = ROOT / "target/fmu/hyq_trial.ssp"


def bindings(ssp: Path) -> ParameterSet:
    """The SSP's parameter bindings as one set, named component.variable as fmpy's master
    expects, with values of their declared types (fmpy would read 'false' as true)."""
    ssd = read_ssd(str(ssp))
    out = ParameterSet(name="bindings")
    for component in find_components(ssd.system):
        for binding in component.parameterBindings:
            for values in binding.parameterValues:
                for p in values.parameters:
                    if p.type == "String":
                        # fmpy's master sets no String (the plant's scene): the binding
                        # names the plant's default scene, which it keeps.
                        continue
                    value = {"Real": float, "Integer": int}.get(p.type, lambda v: str(v).strip().lower() in ("true", "1"))(p.value)
                    out.parameters.append(Parameter(name=f"{component.name}.{p.name}", type=p.type, value=value))
    return out


def run(ssp: Path, stop_time: float, step: float) -> dict:
    wall = time.perf_counter()
    r = simulate_ssp(str(ssp), stop_time=stop_time, step_size=step, parameter_set=bindings(ssp))
    wall = time.perf_counter() - wall
    last = r[-1]
    fell = bool(r["plant.trial.fell"].any())
    return {"master": "fmpy.ssp", "stop_time": stop_time, "steps": len(r),
            "x": float(last["plant.base.position.x"]), "y": float(last["plant.base.position.y"]),
            "z": float(last["plant.base.position.z"]), "fell": fell, "crossed": bool(last["plant.trial.crossed"]),
            "wall_seconds": wall, "realtime_factor": stop_time / wall}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ssp", type=existing_file, default=SSP)
    p.add_argument("--stop-time", type=positive_float, default=10.0)
    p.add_argument("--step", type=positive_float, default=0.001)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    report(run(a.ssp, a.stop_time, a.step), a.json)


if __name__ == "__main__":
    main()
