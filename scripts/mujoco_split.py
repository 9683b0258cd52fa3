"""Where MuJoCo's step goes: replays a logged trial (`hyq run ... --out DIR`: DIR/log.csv,
the state and torques of every 1 ms step) through the same libmujoco (its Python wheel),
setting each step's state and torques and calling mj_step, and prints one JSON object: per
model variant the wall time per step (the fastest of `--passes` passes, the variants in
turn within each pass) and its ratio to the shipped model's in the same pass (the median
over the passes: the VM's speed drifts between passes), the Newton
solver's mean iterations and contacts, and, for the shipped model, the share of the step in
each of MuJoCo's own timers (collision, constraint building and solving, kinematics, ...).

    python scripts/mujoco_split.py out/run --scene models/hyq/scenes/gap.xml

The wall time includes Python's cost of setting the state (a few us, the same for every
variant); the timers' shares are of MuJoCo's own STEP timer.
"""
from __future__ import annotations

import argparse
import csv
import json
import pathlib
import sys
import time

import mujoco
import numpy as np

LEGS, JOINTS = ["LF", "RF", "LH", "RH"], ["HAA", "HFE", "KFE"]
QPOS = ["base_x", "base_y", "base_z", "base_qw", "base_qx", "base_qy", "base_qz"] + [f"q_{l}_{j}" for l in LEGS for j in JOINTS]
QVEL = ["base_vx", "base_vy", "base_vz", "base_wx", "base_wy", "base_wz"] + [f"qd_{l}_{j}" for l in LEGS for j in JOINTS]
TAU = [f"tau_{l}_{j}" for l in LEGS for j in JOINTS]
TIMERS = {"collision": mujoco.mjtTimer.mjTIMER_POS_COLLISION, "constraint building": mujoco.mjtTimer.mjTIMER_POS_MAKE,
          "constraint solving": mujoco.mjtTimer.mjTIMER_CONSTRAINT, "kinematics": mujoco.mjtTimer.mjTIMER_POS_KINEMATICS,
          "inertia": mujoco.mjtTimer.mjTIMER_POS_INERTIA, "velocity": mujoco.mjtTimer.mjTIMER_VELOCITY,
          "actuation": mujoco.mjtTimer.mjTIMER_ACTUATION, "integration": mujoco.mjtTimer.mjTIMER_ADVANCE}


def shipped(m):
    pass


def impratio(r):
    def edit(m):
        m.opt.impratio = r
    return edit


def feet_and_shins_only(m):
    """Only the feet and shins meet the terrain (the trunk and thighs pass through it)."""
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if m.geom_bodyid[g] != 0 and m.geom_contype[g] and not name.endswith(("_foot", "_shin")):
            m.geom_contype[g] = m.geom_conaffinity[g] = 0


def no_contacts(m):
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT


VARIANTS = [("shipped (condim 3, elliptic, impratio 100)", shipped), ("impratio 10", impratio(10.0)),
            ("impratio 1", impratio(1.0)), ("only feet and shins collide", feet_and_shins_only),
            ("no contacts (a floor on the cost)", no_contacts)]


def load(log: pathlib.Path):
    with open(log) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        sys.exit(f"{log}: no rows")
    missing = [c for c in QPOS + QVEL + TAU if c not in rows[0]]
    if missing:
        sys.exit(f"{log}: not a hyq run log (missing {', '.join(missing[:3])} ...)")
    return [np.array([[float(r[c]) for c in cols] for r in rows]) for cols in (QPOS, QVEL, TAU)]


def replay(scene: str, variants, q, v, tau, passes: int) -> dict:
    """Every variant once per pass, in turn, so that a VM slowing down or speeding up over
    the run weighs on all of them alike; each keeps its fastest pass."""
    models = []
    for _, edit in variants:
        m = mujoco.MjModel.from_xml_path(scene)
        edit(m)
        models.append((m, mujoco.MjData(m)))
    times = [[] for _ in models]
    iterations, contacts = [[] for _ in models], [[] for _ in models]
    for p in range(passes):
        for i, (m, d) in enumerate(models):
            mujoco.mj_resetData(m, d)
            t0 = time.perf_counter()
            for k in range(len(q)):
                d.qpos[:], d.qvel[:], d.ctrl[:] = q[k], v[k], tau[k]
                mujoco.mj_step(m, d)
                if p == 0:
                    iterations[i].append(d.solver_niter[0])
                    contacts[i].append(d.ncon)
            times[i].append((time.perf_counter() - t0) / len(q) * 1e6)
    out = {}
    for i, (name, _) in enumerate(variants):
        d = models[i][1]
        step = d.timer[mujoco.mjtTimer.mjTIMER_STEP].duration
        shares = {k: d.timer[t].duration / step for k, t in TIMERS.items()} if step > 0 else {}
        # Against the first (shipped) variant in the same pass: this VM's speed drifts by tens
        # of percent over minutes, so the ratio within a pass is the figure to compare.
        ratio = float(np.median([t / s for t, s in zip(times[i], times[0])]))
        out[name] = {"step_us": min(times[i]), "step_us_passes": times[i], "to_shipped": ratio,
                     "solver_iterations_mean": float(np.mean(iterations[i])),
                     "contacts_mean": float(np.mean(contacts[i])), "timer_shares": shares}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=pathlib.Path, help="a `hyq run --out` folder (its log.csv)")
    ap.add_argument("--scene", default="models/hyq/scenes/gap.xml", help="the run's MJCF scene")
    ap.add_argument("--passes", type=int, default=9)
    a = ap.parse_args(argv)
    q, v, tau = load(a.run / "log.csv")
    out = {"steps": len(q), "mujoco": mujoco.__version__,
           "passes": a.passes, "variants": replay(a.scene, VARIANTS, q, v, tau, a.passes)}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
