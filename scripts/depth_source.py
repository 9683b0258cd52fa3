"""Times the two ways MuJoCo can give the depth camera its depth, in one process on one
core: mj_multiRay through the loop's pixel grid, and the offscreen renderer's depth
buffer (EGL, Mesa's software rasteriser here: the machines have no GPU).

    python scripts/depth_source.py [--repeats 50] > depth_source.json
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
# crates/sim/src/camera.rs, CameraParams::default: 58 x 45 deg, 640 x 480, one ray per 12 x 12.
FOV = (math.radians(58.0), math.radians(45.0))
PITCH = math.radians(35.0)


def rays(cols: int, rows: int) -> np.ndarray:
    """Unit directions (world, trunk level) through a cols x rows grid, pitched down."""
    fx, fy = (cols / 2) / math.tan(FOV[0] / 2), (rows / 2) / math.tan(FOV[1] / 2)
    u, v = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    d = np.stack([np.ones_like(u), (cols / 2 - u) / fx, (rows / 2 - v) / fy], axis=-1).reshape(-1, 3)
    c, s = math.cos(PITCH), math.sin(PITCH)
    d = d @ np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]]).T
    return (d / np.linalg.norm(d, axis=1, keepdims=True)).ravel()


def median_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=50)
    a = ap.parse_args()
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models/hyq/scenes/gap.xml"))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    trunk = d.body("trunk")
    lens = trunk.xpos + trunk.xmat.reshape(3, 3) @ np.array([0.55, 0.0, 0.0])
    out = {}
    for cols, rows in [(53, 40), (640, 480)]:
        vec = rays(cols, rows)
        n = cols * rows
        geomid = np.zeros(n, np.int32)
        dist = np.zeros(n)
        # Geom group 0 (terrain) and 1 (the robot), as the loop casts.
        group = np.array([1, 1, 0, 0, 0, 0], np.uint8)
        ms = median_ms(lambda: mujoco.mj_multiRay(m, d, lens, vec, group, 1, -1, geomid, dist, None, n, 10.0), a.repeats)
        out[f"multiray_{cols}x{rows}_ms"] = ms
        r = mujoco.Renderer(m, rows, cols)
        r.enable_depth_rendering()
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        f = vec.reshape(-1, 3)[n // 2 + cols // 2]
        cam.lookat[:] = lens + f
        cam.distance = 1.0
        cam.azimuth = math.degrees(math.atan2(f[1], f[0]))
        cam.elevation = math.degrees(math.asin(f[2]))

        def render():
            r.update_scene(d, cam)
            r.render()

        out[f"render_{cols}x{rows}_ms"] = median_ms(render, a.repeats)
        r.close()
    out["renderer"] = "EGL (Mesa)"
    print(json.dumps(out))


if __name__ == "__main__":
    main()
