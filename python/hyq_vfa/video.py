"""A video of a run, rendered from its log by MuJoCo's own offscreen renderer (EGL, no
display): a chase camera following the trunk, with the depth camera's view inset.

    python -m hyq_vfa.video out/run/log.csv --scene gap --out out/run/video.mp4
                            [--fps 20] [--width 800] [--height 448] [--title TEXT]

The log is the CSV `hyq run` writes (base pose, joint angles, the FMU's outputs); the
robot is posed from it frame by frame, so the video shows the run as simulated. `.mp4`
is written with imageio's ffmpeg, `.gif` with Pillow.
"""
from __future__ import annotations

import argparse
import math
import os
import pathlib
import sys

# EGL before mujoco is imported: software rendering through Mesa, no display needed.
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image, ImageDraw  # noqa: E402
from hyq_vfa.cli import positive_float, positive_int

ROOT = pathlib.Path(__file__).resolve().parents[2]
LEGS = ["LF", "RF", "LH", "RH"]
JOINTS = [f"{leg}_{j}" for leg in LEGS for j in ("HAA", "HFE", "KFE")]

# The depth camera as crates/sim/src/camera.rs mounts it (CameraParams::default): 0.55 m
# ahead of the trunk's centre, pitched 35 deg down, 45 deg vertical field, 0.5-3.5 m.
DEPTH_MOUNT = np.array([0.55, 0.0, 0.0])
DEPTH_PITCH = math.radians(35.0)
DEPTH_FOVY = 45.0
DEPTH_RANGE = (0.5, 3.5)


def scene_file(scene: str) -> pathlib.Path:
    p = pathlib.Path(scene)
    return p if p.suffix == ".xml" else ROOT / "models" / "hyq" / "scenes" / f"{scene}.xml"


def read_log(path: pathlib.Path) -> dict[str, np.ndarray]:
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[0] == 0:
        raise ValueError(f"{path} has no rows")
    return {name: data[:, i] for i, name in enumerate(header)}


def quat_matrix(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


def free_camera(cam: mujoco.MjvCamera, eye: np.ndarray, forward: np.ndarray, distance: float = 1.0) -> None:
    """Point MuJoCo's free camera from `eye` along `forward` (no roll)."""
    f = forward / np.linalg.norm(forward)
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = eye + distance * f
    cam.distance = distance
    cam.azimuth = math.degrees(math.atan2(f[1], f[0]))
    cam.elevation = math.degrees(math.asin(np.clip(f[2], -1.0, 1.0)))


def colour_depth(depth: np.ndarray) -> np.ndarray:
    """Near dark blue to far yellow; outside the sensor's range black (no return)."""
    from matplotlib import colormaps

    lo, hi = DEPTH_RANGE
    valid = (depth >= lo) & (depth <= hi)
    rgb = (colormaps["viridis"](np.clip((depth - lo) / (hi - lo), 0, 1))[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def render(log: dict[str, np.ndarray], scene: str, fps: float, size: tuple[int, int], title: str):
    """Yield the video's frames (H x W x 3 uint8)."""
    model = mujoco.MjModel.from_xml_path(str(scene_file(scene)))
    data = mujoco.MjData(model)
    width, height = size
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    qadr = [model.joint(j).qposadr[0] for j in JOINTS]
    chase = mujoco.Renderer(model, height, width)
    inset_w, inset_h = width // 3, width // 4
    eye = mujoco.Renderer(model, inset_h, inset_w)
    eye.enable_depth_rendering()
    cam, depth_cam = mujoco.MjvCamera(), mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    # From behind and to the right of the trunk, looking ahead along +x.
    cam.distance, cam.azimuth, cam.elevation = 2.8, 45.0, -20.0
    t = log["time"]
    try:
        for k in range(int(t[-1] * fps) + 1):
            i = min(int(np.searchsorted(t, k / fps)), len(t) - 1)
            data.qpos[0:3] = [log[f"base_{a}"][i] for a in "xyz"]
            data.qpos[3:7] = [log[f"base_q{a}"][i] for a in "wxyz"]
            data.qpos[qadr] = [log[f"q_{j}"][i] for j in JOINTS]
            mujoco.mj_forward(model, data)
            cam.lookat[:] = data.qpos[0:3]
            chase.update_scene(data, cam)
            frame = chase.render().copy()
            rot = quat_matrix(data.qpos[3:7])
            lens = data.qpos[0:3] + rot @ DEPTH_MOUNT
            axis = rot @ np.array([math.cos(DEPTH_PITCH), 0.0, -math.sin(DEPTH_PITCH)])
            free_camera(depth_cam, lens, axis)
            fovy = model.vis.global_.fovy
            model.vis.global_.fovy = DEPTH_FOVY
            eye.update_scene(data, depth_cam)
            inset = colour_depth(eye.render())
            model.vis.global_.fovy = fovy
            frame[8:8 + inset_h, width - inset_w - 8:width - 8] = inset
            img = Image.fromarray(frame)
            draw = ImageDraw.Draw(img)
            draw.rectangle([width - inset_w - 9, 7, width - 8, 8 + inset_h], outline=(255, 255, 255))
            draw.text((width - inset_w - 8, 10 + inset_h), "depth camera (0.5 m blue - 3.5 m yellow)", fill=(255, 255, 255))
            draw.text((10, 10), f"{title}  t = {t[i]:5.2f} s", fill=(255, 255, 255))
            yield np.asarray(img)
    finally:
        chase.close()
        eye.close()


def write(frames, out: pathlib.Path, fps: float) -> int:
    out.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    if out.suffix == ".gif":
        images = [Image.fromarray(f) for f in frames]
        n = len(images)
        if n:
            images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    else:
        import imageio.v2 as imageio

        with imageio.get_writer(out, fps=fps, codec="libx264", quality=6, macro_block_size=16) as w:
            for f in frames:
                w.append_data(f)
                n += 1
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log", type=pathlib.Path, help="the run's log.csv")
    ap.add_argument("--scene", required=True, help="flat, step, gap or an MJCF path")
    ap.add_argument("--out", type=pathlib.Path, required=True, help=".mp4 or .gif")
    ap.add_argument("--fps", type=positive_float, default=20.0)
    ap.add_argument("--width", type=positive_int, default=800)
    ap.add_argument("--height", type=positive_int, default=448)
    ap.add_argument("--title", default="")
    a = ap.parse_args(argv)
    if not a.log.is_file():
        print(f"video: no log {a.log}", file=sys.stderr)
        return 2
    if not scene_file(a.scene).is_file():
        print(f"video: no scene {scene_file(a.scene)}", file=sys.stderr)
        return 2
    if a.out.suffix not in (".mp4", ".gif"):
        print(f"video: {a.out} must end in .mp4 or .gif", file=sys.stderr)
        return 2
    try:
        n = write(render(read_log(a.log), a.scene, a.fps, (a.width, a.height), a.title), a.out, a.fps)
    except Exception as e:  # a video that cannot be made is reported, with its reason
        print(f"video: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    # The writer can fail without raising (ffmpeg's exit, no frame at all): the file says.
    if n == 0 or not a.out.is_file() or a.out.stat().st_size == 0:
        print(f"video: {a.out} was not written ({n} frames rendered)", file=sys.stderr)
        return 1
    print(f"video: {n} frames -> {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
