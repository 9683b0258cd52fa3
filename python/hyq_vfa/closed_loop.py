"""Closed loop in Python: the hyq_vfa FMU (through fmpy) drives MuJoCo HyQ (through the
mujoco wheel), one physics step per FMU step, the same exchange as `hyq run`.

    python -m hyq_vfa.closed_loop --scene flat --duration 10 [--vx 0.5] [--correction 2]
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

import mujoco
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = pathlib.Path(__file__).resolve().parents[2]
DEFAULT_FMU = ROOT / "target" / "fmu" / "hyq_vfa.fmu"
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


def scene_path(scene: str) -> pathlib.Path:
    p = pathlib.Path(scene)
    return p if p.suffix == ".xml" else ROOT / "models" / "hyq" / "scenes" / f"{scene}.xml"


class Plant:
    """MuJoCo HyQ: state in the FMU's conventions, torques in, pushes."""

    def __init__(self, scene: str):
        self.model = mujoco.MjModel.from_xml_path(str(scene_path(scene)))
        self.data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, self.data, 0)
        mujoco.mj_forward(self.model, self.data)
        self.qadr = [self.model.joint(j).qposadr[0] for j in JOINTS]
        self.dadr = [self.model.joint(j).dofadr[0] for j in JOINTS]
        self.act = [self.model.actuator(j).id for j in JOINTS]
        self.feet = [self.model.geom(f"{leg}_foot").id for leg in LEGS]
        self.trunk = self.model.body("trunk").id

    def state(self) -> np.ndarray:
        d = self.data
        # Free joint: linear velocity in the world frame, angular velocity in the body frame.
        return np.concatenate([d.qpos[0:7], d.qvel[0:6], d.qpos[self.qadr], d.qvel[self.dadr]])

    def contacts(self) -> list[bool]:
        touching = set()
        for c in self.data.contact[: self.data.ncon]:
            touching.update((int(c.geom[0]), int(c.geom[1])))
        return [g in touching for g in self.feet]

    def step(self, torques: np.ndarray, push: np.ndarray) -> None:
        self.data.ctrl[self.act] = torques
        self.data.xfrc_applied[self.trunk, :3] = push
        mujoco.mj_step(self.model, self.data)
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            raise RuntimeError(f"the simulation diverged at t = {self.data.time:.3f} s")


class Terrain:
    """The scene's static terrain as a height grid (world frame, 1 cm), computed from its
    box geoms on the grid the Rust harness scans with MuJoCo's rays (crates/sim/src/
    perception.rs, `exact_scan`): the same extent and the same grid points, so the two agree
    on which side of a box's edge a point on it lies. The robot-centred elevation map the
    FMU takes is sampled from it."""

    RES = 0.01

    def __init__(self, model, y=(-3.0, 3.0)):
        boxes = [g for g in range(model.ngeom)
                 if model.geom_bodyid[g] == 0 and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX]
        # The harness's extent: past the last obstacle (and at least 8 m) by 4 m.
        end = max([model.geom_pos[g][0] + model.geom_size[g][0] for g in boxes], default=0.0)
        x = (-3.0, max(end, 8.0) + 4.0)
        self.x0, self.y0 = x[0], y[0]
        # Grid points as the harness computes them, first + index * resolution: numpy's arange
        # rounds differently, which moves the points that lie on the boxes' edges across them.
        xs = x[0] + np.arange(round((x[1] - x[0]) / self.RES) + 1) * self.RES
        ys = y[0] + np.arange(round((y[1] - y[0]) / self.RES) + 1) * self.RES
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        h = np.zeros_like(gx)  # the ground plane
        for g in boxes:
            pos, size = model.geom_pos[g], model.geom_size[g]
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[g])
            r = rot.reshape(3, 3)
            # Grid points in the box frame (boxes here are only yawed).
            dx, dy = gx - pos[0], gy - pos[1]
            lx = np.abs(r[0, 0] * dx + r[1, 0] * dy)
            ly = np.abs(r[0, 1] * dx + r[1, 1] * dy)
            inside = (lx <= size[0]) & (ly <= size[1])
            h = np.where(inside, np.maximum(h, pos[2] + size[2]), h)
        self.h = h

    def sample(self, px, py):
        """Bilinear heights at world points, as the harness's map samples them (a weight of
        1e-9 or less is the rounding of a point on a grid line and is left out); NaN outside
        the grid or next to an unknown point."""
        fx, fy = (px - self.x0) / self.RES, (py - self.y0) / self.RES
        i0, j0 = np.floor(fx), np.floor(fy)
        ti, tj = fx - i0, fy - j0
        total, unknown = np.zeros(np.shape(fx)), np.zeros(np.shape(fx), dtype=bool)
        for di, wi in ((0, 1 - ti), (1, ti)):
            for dj, wj in ((0, 1 - tj), (1, tj)):
                w = wi * wj
                used = w > 1e-9
                i, j = i0 + di, j0 + dj
                inside = (i >= 0) & (j >= 0) & (i < self.h.shape[0]) & (j < self.h.shape[1])
                hv = self.h[np.clip(i, 0, self.h.shape[0] - 1).astype(int), np.clip(j, 0, self.h.shape[1] - 1).astype(int)]
                unknown |= used & ~(inside & np.isfinite(hv))
                total = total + np.where(used, w * hv, 0.0)
        return np.where(unknown, np.nan, total)


MAP_ROWS, MAP_COLS, MAP_RES, MAP_LOOK_AHEAD = 80, 64, 0.02, 0.25
MAP_NAMES = (["map.origin.x", "map.origin.y", "map.yaw"]
             + [f"map.height[{r},{c}]" for r in range(1, MAP_ROWS + 1) for c in range(1, MAP_COLS + 1)])


def robot_map(terrain: Terrain, position, quat) -> list[float]:
    """The FMU's map inputs: centred on the trunk, aligned with its heading."""
    w, x, y, z = quat
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    c, s = math.cos(yaw), math.sin(yaw)
    # Centred MAP_LOOK_AHEAD ahead of the trunk, as the Rust harness does.
    hx, hy = (MAP_ROWS - 1) * MAP_RES / 2 - MAP_LOOK_AHEAD, (MAP_COLS - 1) * MAP_RES / 2
    ox = position[0] - (c * hx - s * hy)
    oy = position[1] - (s * hx + c * hy)
    r, k = np.meshgrid(np.arange(MAP_ROWS) * MAP_RES, np.arange(MAP_COLS) * MAP_RES, indexing="ij")
    heights = terrain.sample(ox + c * r - s * k, oy + s * r + c * k)
    return [ox, oy, yaw] + heights.ravel().tolist()


def roll_pitch(q) -> tuple[float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return roll, pitch


def run(fmu_path=DEFAULT_FMU, scene="flat", duration=10.0, push=None, settle=1.0,
        vx=0.0, trot=False, correction=0) -> dict:
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(str(fmu_path))
    plant = Plant(scene)
    dt = plant.model.opt.timestep
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="hyq")
    state_vr = [vr[n] for n in STATE_NAMES]
    contact_vr = [vr[f"contact.{leg}"] for leg in LEGS]
    torque_vr = [vr[f"joint.{j}.torque"] for j in JOINTS]
    map_vr = [vr[n] for n in MAP_NAMES]
    correction_vr = [vr[f"leg.{leg}.correction.{a}"] for leg in LEGS for a in "xy"]
    terrain = Terrain(plant.model)
    trot = trot or vx != 0.0
    max_correction = 0.0
    heights, grounds, rolls, pitches = [], [], [], []
    failure = None
    wall = time.perf_counter()
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0, stopTime=duration)
        fmu.enterInitializationMode()
        fmu.setInteger([vr["correction.mode"]], [correction])
        fmu.setReal([vr["command.velocity.x"]], [vx])
        fmu.setBoolean([vr["command.trot"]], [trot])
        fmu.setReal(state_vr, list(plant.state()))
        fmu.setReal(map_vr, robot_map(terrain, plant.data.qpos[0:3], plant.data.qpos[3:7]))
        fmu.exitInitializationMode()
        target = fmu.getReal([vr["trunk_height"]])[0]
        for k in range(int(round(duration / dt))):
            t = k * dt
            f = np.zeros(3)
            if push is not None and push[0] <= t < push[0] + push[4]:
                f = np.array(push[1:4])
            if k % 20 == 0:  # the map at 50 Hz, as the Rust harness sends it
                fmu.setReal(map_vr, robot_map(terrain, plant.data.qpos[0:3], plant.data.qpos[3:7]))
            fmu.setReal(state_vr, list(plant.state()))
            fmu.setBoolean(contact_vr, plant.contacts())
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
            if correction and k % 20 == 0:
                max_correction = max(max_correction, max(abs(c) for c in fmu.getReal(correction_vr)))
            plant.step(np.array(fmu.getReal(torque_vr)), f)
            if plant.data.time >= settle:
                base = plant.data.qpos
                heights.append(base[2])
                grounds.append(float(terrain.sample(np.array([base[0]]), np.array([base[1]]))[0]))
                r, p = roll_pitch(base[3:7])
                rolls.append(abs(r))
                pitches.append(abs(p))
        fmu.terminate()
    except Exception as e:  # a failed trial is a result, not a crash
        failure = str(e)
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)
    wall = time.perf_counter() - wall
    h = np.array(heights) if heights else np.array([math.nan])
    fell = failure is not None or bool(np.any(h - np.array(grounds) < 0.3)) if heights else True
    return {
        "scene": scene, "duration": duration, "fell": fell, "failure": failure,
        "trunk_height_target": target if failure is None else math.nan,
        "trunk_height_min": float(np.min(h)), "trunk_height_mean": float(np.mean(h)),
        "trunk_height_max": float(np.max(h)),
        "roll_max_deg": math.degrees(max(rolls, default=math.nan)),
        "pitch_max_deg": math.degrees(max(pitches, default=math.nan)),
        "distance": float(plant.data.qpos[0]),
        "max_correction": max_correction,
        "realtime_factor": plant.data.time / wall,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmu", default=str(DEFAULT_FMU))
    ap.add_argument("--scene", default="flat", help="flat, step, gap or an MJCF path")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--push", help="T,FX,FY,FZ,DURATION")
    ap.add_argument("--vx", type=float, default=0.0, help="forward velocity command, m/s (trots)")
    ap.add_argument("--trot", action="store_true", help="trot even at zero command")
    ap.add_argument("--correction", type=int, default=0, help="0 off, 1 CNN, 2 heuristics")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    push = None
    if a.push:
        push = [float(x) for x in a.push.split(",")]
        if len(push) != 5:
            ap.error("--push needs T,FX,FY,FZ,DURATION")
    r = run(a.fmu, a.scene, a.duration, push, vx=a.vx, trot=a.trot, correction=a.correction)
    if a.json:
        print(json.dumps(r))
    else:
        for k, v in r.items():
            print(f"{k:<22} {v}")
    return 1 if r["failure"] else 0


if __name__ == "__main__":
    sys.exit(main())
