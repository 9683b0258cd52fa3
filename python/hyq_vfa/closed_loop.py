"""Closed loop in Python: the controller FMU drives the plant FMU (MuJoCo HyQ, the terrain and
the map: `hyq_plant.fmu`), both through fmpy, in the exchange order of `hyq run --plant fmu`
(the map every 20 ms, then state -> controller step -> torques -> plant step). Nothing of the
plant is re-implemented here: the fall, the crossing and the trunk's height over the terrain
are the plant FMU's own outputs, the definitions every front end shares.

    python -m hyq_vfa.closed_loop --scene flat --duration 10 [--vx 0.5] [--correction 1]
                                  [--push T,FX,FY,FZ,DUR] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import pathlib
import shutil
import sys
import time

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2Boolean, fmi2Real, fmi2ValueReference
from hyq_vfa.cli import existing_file, positive_float

ROOT = pathlib.Path(__file__).resolve().parents[2]
DEFAULT_FMU = ROOT / "target" / "fmu" / "hyq_vfa.fmu"
DEFAULT_PLANT = ROOT / "target" / "fmu" / "hyq_plant.fmu"
LEGS = ["LF", "RF", "LH", "RH"]
JOINTS = [f"{leg}_{j}" for leg in LEGS for j in ("HAA", "HFE", "KFE")]

STATE_NAMES = (
    [f"base.position.{a}" for a in "xyz"]
    + [f"base.orientation.{a}" for a in "wxyz"]
    + [f"base.velocity.{a}" for a in "xyz"]
    + [f"base.angular_velocity.{a}" for a in "xyz"]
    + [f"joint.{j}.position" for j in JOINTS]
    + [f"joint.{j}.velocity" for j in JOINTS]
)
MAP_NAMES = (["map.origin.x", "map.origin.y", "map.yaw"]
             + [f"map.height[{r},{c}]" for r in range(1, 81) for c in range(1, 65)])
#: The plant's map refresh period in physics steps (as the Rust harness sends it).
MAP_PERIOD_STEPS = 20
#: The controller's correction.safety_margin with the camera's map, m, as `hyq run` sets it
#: (hyq_sim::perception::CAMERA_SAFETY_MARGIN, which says why); the exact map keeps the FMU's.
CAMERA_SAFETY_MARGIN = 0.06


class Slave:
    """An FMU instance with its variables by name."""

    def __init__(self, path: pathlib.Path, name: str):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.unzipdir = extract(str(path))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)

    def vrs(self, names):
        return [self.vr[n] for n in names]

    def free(self, instantiated: bool):
        if instantiated:
            self.fmu.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


class Link:
    """Variables of one FMU fed to the variables of the same names of another, through one
    fixed ctypes buffer: no Python list of the 5,123 map values on every transfer."""

    def __init__(self, src: Slave, dst: Slave, names, boolean=False):
        n = len(names)
        self.src, self.dst, self.n = src.fmu, dst.fmu, n
        self.src_vr = (fmi2ValueReference * n)(*src.vrs(names))
        self.dst_vr = (fmi2ValueReference * n)(*dst.vrs(names))
        self.values = ((fmi2Boolean if boolean else fmi2Real) * n)()
        self.get, self.set = ("fmi2GetBoolean", "fmi2SetBoolean") if boolean else ("fmi2GetReal", "fmi2SetReal")

    def read(self):
        """The source's values into the buffer (fmpy raises on an error status)."""
        getattr(self.src, self.get)(self.src.component, self.src_vr, self.n, self.values)
        return self.values

    def write(self):
        getattr(self.dst, self.set)(self.dst.component, self.dst_vr, self.n, self.values)

    def transfer(self):
        self.read()
        self.write()


def roll_pitch(q) -> tuple[float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return roll, pitch


def run(fmu_path=DEFAULT_FMU, scene="flat", duration=10.0, push=None, settle=None,
        vx=0.0, trot=False, correction=1, plant_path=DEFAULT_PLANT, record=False,
        perception="camera", perception_noise=1.0, drift=1.0, seed=0, safety_margin=None) -> dict:
    """One trial. `settle` defaults as `hyq run`'s (1 s standing, 2 s trotting); `correction`
    defaults as the FMU's (1, the CNN); `perception` as `hyq run`'s (the camera, noise and
    drift at their nominal scale, seeded by `seed`; "exact" for the exact map); `safety_margin`
    (m) the controller's, by default the one the map asks for (the FMU's own with the exact
    map, CAMERA_SAFETY_MARGIN with the camera's). With `record`, the result's "path" holds the trunk's
    position fed to the controller at every step (an N x 3 array)."""
    trot = trot or vx != 0.0
    settle = (2.0 if trot else 1.0) if settle is None else settle
    controller, plant = Slave(fmu_path, "hyq"), Slave(plant_path, "plant")
    dt = float(plant.md.defaultExperiment.stepSize)
    state = Link(plant, controller, STATE_NAMES)
    contacts = Link(plant, controller, [f"contact.{l}" for l in LEGS], boolean=True)
    world = Link(plant, controller, MAP_NAMES)
    torques = Link(controller, plant, [f"joint.{j}.torque" for j in JOINTS])
    push_in = plant.vrs([f"push.force.{a}" for a in "xyz"])
    correction_vr = controller.vrs([f"leg.{leg}.correction.{a}" for leg in LEGS for a in "xy"])
    verdict_vr = plant.vrs(["trial.fell", "trial.crossed"])
    height_vr = plant.vrs(["trial.trunk_height"])
    steps = int(round(duration / dt))
    # Where the last step ends: a duration that is not whole steps would have it end past the
    # stop time, which an FMU refuses.
    stop_time = steps * dt
    path = np.full((steps, 3), np.nan) if record else None
    heights, rolls, pitches, speeds = [], [], [], []
    failure, target, max_correction, fell, crossed, time_s, x = None, math.nan, 0.0, True, False, 0.0, math.nan
    instantiated = []
    wall = time.perf_counter()
    try:
        p, c = plant.fmu, controller.fmu
        p.instantiate()
        instantiated.append(plant)
        p.setupExperiment(startTime=0.0, stopTime=stop_time)
        p.enterInitializationMode()
        # A shipped scene's name or an MJCF file (the plant FMU says which it cannot load).
        p.setString(plant.vrs(["scene"]), [scene])
        if perception not in ("exact", "camera"):
            raise ValueError(f"perception must be exact or camera, not {perception!r}")
        p.setInteger(plant.vrs(["perception.mode", "perception.seed"]), [int(perception == "camera"), seed])
        p.setReal(plant.vrs(["perception.noise", "perception.drift"]), [perception_noise, drift])
        p.exitInitializationMode()
        c.instantiate()
        instantiated.append(controller)
        c.setupExperiment(startTime=0.0, stopTime=stop_time)
        c.enterInitializationMode()
        c.setInteger(controller.vrs(["correction.mode"]), [correction])
        if safety_margin is None and perception == "camera":
            safety_margin = CAMERA_SAFETY_MARGIN
        if safety_margin is not None:
            c.setReal(controller.vrs(["correction.safety_margin"]), [safety_margin])
        s = state.read()
        state.write()
        contacts.transfer()
        c.setReal(controller.vrs(["command.velocity.x", "command.velocity.y", "command.yaw_rate"]), [vx, 0.0, 0.0])
        c.setBoolean(controller.vrs(["command.trot"]), [trot])
        c.exitInitializationMode()
        target = c.getReal(controller.vrs(["trunk_height"]))[0]
        for k in range(steps):
            t = k * dt
            on = push is not None and push[0] <= t < push[0] + push[4]
            p.setReal(push_in, list(push[1:4]) if on else [0.0, 0.0, 0.0])
            if k % MAP_PERIOD_STEPS == 0:
                world.transfer()
            if record:
                path[k] = s[0:3]
            state.write()
            contacts.transfer()
            c.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
            if correction and k % MAP_PERIOD_STEPS == 0:
                max_correction = max(max_correction, max(abs(v) for v in c.getReal(correction_vr)))
            torques.transfer()
            p.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
            time_s += dt  # summed as MuJoCo sums its clock
            s = state.read()
            if time_s >= settle:
                heights.append(p.getReal(height_vr)[0])
                r, pi = roll_pitch(s[3:7])
                rolls.append(abs(r))
                pitches.append(abs(pi))
                yaw = math.atan2(2 * (s[3] * s[6] + s[4] * s[5]), 1 - 2 * (s[5] ** 2 + s[6] ** 2))
                speeds.append(math.cos(yaw) * s[7] + math.sin(yaw) * s[8])
        fell, crossed = (bool(b) for b in p.getBoolean(verdict_vr))
        x = s[0]
        c.terminate()
        p.terminate()
    except Exception as e:  # a failed trial is a result, not a crash
        failure = str(e)
    finally:
        for s in (controller, plant):
            s.free(s in instantiated)
    wall = time.perf_counter() - wall
    h = np.array(heights) if heights else np.array([math.nan])
    result = {
        "scene": scene, "duration": duration, "simulated": time_s, "fell": fell and failure is None,
        "failure": failure, "crossed": crossed and failure is None,
        "trunk_height_target": target,
        "trunk_height_min": float(np.min(h)), "trunk_height_mean": float(np.mean(h)),
        "trunk_height_max": float(np.max(h)),
        "roll_max_deg": math.degrees(max(rolls, default=math.nan)),
        "pitch_max_deg": math.degrees(max(pitches, default=math.nan)),
        "speed_mean": float(np.mean(speeds)) if speeds else math.nan,
        "distance": float(x),
        "max_correction": max_correction,
        "realtime_factor": time_s / wall,
    }
    if record:
        result["path"] = path
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmu", type=existing_file, default=str(DEFAULT_FMU))
    ap.add_argument("--plant", type=existing_file, default=str(DEFAULT_PLANT), help="the plant FMU")
    ap.add_argument("--scene", default="flat", help="a shipped scene (flat, step, gap) or an MJCF file that includes HyQ")
    ap.add_argument("--duration", type=positive_float, default=10.0)
    ap.add_argument("--push", help="T,FX,FY,FZ,DURATION")
    ap.add_argument("--vx", type=float, default=0.0, help="forward velocity command, m/s (trots)")
    ap.add_argument("--trot", action="store_true", help="trot even at zero command")
    ap.add_argument("--correction", type=int, default=1, help="0 off, 1 CNN (the FMU's default), 2 heuristics")
    ap.add_argument("--perception", choices=["camera", "exact"], default="camera",
                    help="the map's source: the robot's depth camera and its own map, or the exact terrain")
    ap.add_argument("--perception-noise", type=float, default=1.0, help="camera noise, x nominal")
    ap.add_argument("--drift", type=float, default=1.0, help="pose-estimate drift, x nominal")
    ap.add_argument("--seed", type=int, default=0, help="seed of the camera's noise and the drift")
    ap.add_argument("--safety-margin", type=float, help="the controller's correction.safety_margin, m "
                    f"(default: the FMU's with the exact map, {CAMERA_SAFETY_MARGIN} with the camera's)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    push = None
    if a.push:
        push = [float(x) for x in a.push.split(",")]
        if len(push) != 5:
            ap.error("--push needs T,FX,FY,FZ,DURATION")
    r = run(a.fmu, a.scene, a.duration, push, vx=a.vx, trot=a.trot, correction=a.correction, plant_path=pathlib.Path(a.plant),
            perception=a.perception, perception_noise=a.perception_noise, drift=a.drift, seed=a.seed,
            safety_margin=a.safety_margin)
    if a.json:
        # JSON has no NaN: what was not measured is null, as `hyq run --json` writes it.
        print(json.dumps({k: None if isinstance(v, float) and v != v else v for k, v in r.items()}))
    else:
        for k, v in r.items():
            print(f"{k:<22} {v}")
    return 1 if r["failure"] else 0


if __name__ == "__main__":
    sys.exit(main())
