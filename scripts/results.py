"""Renders docs/RESULTS.md from the raw outputs scripts/results.sh leaves in OUT.

    python scripts/results.py out/results > docs/RESULTS.md

Every figure printed here is read from a file a command wrote; a section whose files are
missing says which section of scripts/results.sh makes them.
"""
from __future__ import annotations

import json
import pathlib
import statistics
import sys


def load(path: pathlib.Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def missing(section: str) -> str:
    return f"*Not measured in this build of the document: `bash scripts/results.sh {section}`.*\n"


def table(header: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out) + "\n"


def f(x, digits=3):
    return "-" if x is None else f"{x:.{digits}f}"


def machine(out: pathlib.Path) -> str:
    p = out / "machine.txt"
    if not p.exists():
        return missing("machine")
    facts = dict(line.split(": ", 1) for line in p.read_text().splitlines() if ": " in line)
    return ("Measured on: " + ", ".join(f"{k} {v}" for k, v in facts.items())
            + ". Timings are one core's unless said otherwise.\n")


def rate_cell(r: dict | None, counted: str) -> str:
    """A rate of the runs that ran with its Wilson 95 % interval, where the summary has it
    (batches from before it did show the count alone)."""
    if not r or not r.get("n"):
        return counted
    return f'{r["successes"]}/{r["n"]} ({r["rate"] * 100:.0f} % [{r["low"] * 100:.0f}, {r["high"] * 100:.0f}])'


def batch_row(label: str, s: dict) -> list:
    crossed = "-" if s.get("crossed") is None else rate_cell(s.get("crossed_rate"), f'{s["crossed"]}/{s["runs"]}')
    no_fall = rate_cell(s.get("no_fall_rate"), f'{s["runs"] - s["falls"] - s["failures"]}/{s["runs"]}')
    return [label, s["runs"], no_fall, crossed, s["failures"], f(s["speed_mean"]),
            f(s["speed_error_max_pct"], 1), f(s["drift_max"]), f(s["trunk_height_dev_max"]),
            f(s["roll_max_deg"], 2), f(s["pitch_max_deg"], 2)]


BATCH_HEADER = ["", "runs", "no fall", "crossed", "failed to run", "speed mean (m/s)", "speed error max (%)",
                "drift max (m/s)", "height dev max (m)", "roll max (deg)", "pitch max (deg)"]


def demo(out: pathlib.Path) -> str:
    d = load(out / "demo" / "results.json")
    if d is None:
        return missing("demo")
    rows = [batch_row(r["correction"], r["summary"]) for r in d]
    s = d[0]["summary"]
    seen = ("the map HyQ builds with its depth camera (the default; the exact map's figures are in the next "
            "section)" if s.get("map_rmse_m_mean") is not None else "the exact map")
    text = (f"`hyq demo --seeds {s['runs']}` (what `scripts/demo.sh` runs), with {seen}: the {s['scene']} course "
            "(15 cm pallet of 90 cm, 10 cm gap, 15 cm beam of 30 cm, across the path), trot at "
            f"{s['command'][0]} m/s for 15 s; seeds perturb the start (x, y within 2 cm, yaw within 3 deg). "
            "A fall is the trunk below 0.3 m over the terrain or tilted past 45 deg; the maxima include "
            "fallen runs. Rates are of the runs that ran, with their Wilson 95 % intervals.\n\n")
    text += table(["correction"] + BATCH_HEADER[1:], [r[0:1] + r[1:] for r in rows])
    text += "\n![runs that crossed](results/demo_crossed.png)\n"
    for m in ["off", "cnn"]:
        if (pathlib.Path("docs/results") / f"demo_{m}_feet_side.png").exists():
            text += f"\n`{m}`, seed 0, the feet over the terrain: ![feet {m}](results/demo_{m}_feet_side.png)\n"
    return text


def trot(out: pathlib.Path) -> str:
    index = out / "trot" / "index.txt"
    if not index.exists():
        return missing("trot")
    rows = []
    for line in index.read_text().splitlines():
        name, args = line.split("|", 1)
        s = load(out / "trot" / f"{name}.json")
        if s is not None:
            rows.append(batch_row(f"`hyq run {args}`", s))
    return ("The blind trot (`--set correction.mode=0`), each a seeded batch; metrics after the first 2 s. "
            "\"height dev\" is the trunk's height over the terrain directly below it against the target, "
            "so it is large on the obstacle scenes by construction. With `--seeds` a push starts at a "
            "seeded time within one gait period after its T.\n\n"
            + table(["command"] + BATCH_HEADER[1:], rows))


def stand(out: pathlib.Path) -> str:
    s, p, g = (load(out / f"{n}.json") for n in ("stand", "stand_push", "gap_one"))
    if s is None:
        return missing("stand")
    text = (f"`hyq run --scene flat --duration 10 --json` (dropped from 0.65 m, metrics after 1 s): "
            f"{'a fall' if s['fell'] else 'no fall'}, trunk height target {s['trunk_height_target']:.3f} m, "
            f"min / mean / max {s['trunk_height_min']:.4f} / {s['trunk_height_mean']:.4f} / "
            f"{s['trunk_height_max']:.4f} m, roll max {s['roll_max_deg']:.2f} deg, pitch max "
            f"{s['pitch_max_deg']:.2f} deg, real-time factor {s['realtime_factor']:.1f} (FMU, MuJoCo, map, "
            "CSV log and plots on one core).\n")
    if p is not None:
        text += (f"\n`hyq run --scene flat --duration 6 --push 2,0,300,0,0.1 --json` (300 N sideways for 0.1 s): "
                 f"{'a fall' if p['fell'] else 'no fall'}, height {p['trunk_height_min']:.4f}-"
                 f"{p['trunk_height_max']:.4f} m, roll max {p['roll_max_deg']:.2f} deg.\n")
    if g is not None:
        text += (f"\n`hyq run --scene gap --vx 0.5 --duration 10 --json` (CNN): real-time factor "
                 f"{g['realtime_factor']:.1f}.\n")
    return text


def templates(out: pathlib.Path) -> str:
    d = load(out / "label.json")
    if d is None:
        return missing("templates")
    rej = sorted(d["rejected_share"].items(), key=lambda kv: -kv[1])
    text = (f"`hyq templates generate --count {d['count']} --seed 1` then `hyq templates label --json`: "
            f"{100 * d['safe_share']:.1f} % of templates have a safe cell, {100 * d['centre_share']:.1f} % keep "
            f"the centre, mean correction {100 * d['mean_correction_m']:.1f} cm. Share of cells rejected by "
            + ", ".join(f"{k.replace('_', ' ')} {v:.3f}" for k, v in rej) + ".\n\n")
    rows = [[k, v["count"], f(100 * v["safe_share"], 1), f(100 * v["centre_share"], 1)]
            for k, v in sorted(d["per_terrain"].items())]
    return text + table(["terrain", "templates", "with a safe cell (%)", "keep the centre (%)"], rows)


def evaluate(out: pathlib.Path) -> str:
    held, fresh = load(out / "evaluate.json"), load(out / "evaluate_fresh99.json")
    if held is None:
        return missing("evaluate")
    rows = []
    for label, e in [("held-out half of the training dataset (`hyq evaluate`)", held),
                     ("fresh simulation run, seed 99 (`hyq templates collect --count 3000 --seed 99`, "
                      "then `hyq evaluate --templates`)", fresh)]:
        if e is None:
            continue
        s = e["sets"][0]
        g = s["fmu_vs_candle"]
        rows.append([label, s["count"], f(s["optimal_pct"], 2), f(s["safe_pct"], 2), f(s["missed_pct"], 2),
                     f(g["best_same_pct"], 1), f"{g['max_abs_diff']:.1e}"])
    rows.append(["the paper", 6343, "~85", "~99", "", "", ""])
    return (f"The shipped network `{held['arch']}` ({held['macs']:,} multiply-accumulates per template). "
            "Optimal: the chosen cell is the heuristics' optimal one; safe: it is one of their safe cells; "
            "missed: no cell predicted safe though one was. \"FMU = full pass\" is the share of templates on "
            "which the FMU's cell-by-cell choice equals the choice from all 225 cells' scores; the last column "
            "is the largest difference between the FMU's scores and candle's.\n\n"
            + table(["templates", "count", "optimal %", "safe %", "missed %", "FMU = full pass (%)",
                     "FMU vs candle"], rows))


def bench(out: pathlib.Path) -> str:
    p = out / "bench.jsonl"
    if not p.exists():
        return missing("bench")
    runs = [json.loads(line) for line in p.read_text().splitlines() if line.strip()]
    if not runs:
        return missing("bench")
    med = lambda k: statistics.median(r[k] for r in runs if k in r)
    rng = lambda k, d=1: f"{med(k):.{d}f} ({min(r[k] for r in runs):.{d}f}-{max(r[k] for r in runs):.{d}f})"
    r0 = runs[0]
    best = lambda k: rng(k) if k in r0 else "-"
    rows = [["heuristics (the reference)", rng("heuristic_us_median"), "-", rng("heuristic_us_max"), "-"]]
    if "heuristic_fast_us_median" in r0:
        rows.append(["heuristics (fast, exact)", rng("heuristic_fast_us_median"), rng("heuristic_fast_us_p99"),
                     rng("heuristic_fast_us_max"), best("heuristic_fast_us_best_max")])
    rows.append([f"CNN `{r0['cnn_arch']}`, the FMU's choice", rng("cnn_us_median", 2), rng("cnn_us_p99", 2),
                 rng("cnn_us_max", 1), best("cnn_us_best_max")])
    rows.append(["CNN, full pass over all 225 cells", rng("cnn_all_cells_us_median", 2),
                 rng("cnn_all_cells_us_p99", 2), "-", "-"])
    text = (f"`hyq bench --json`, {len(runs)} runs ({r0['count']} generated templates, seed {r0['seed']}, one "
            f"core, SIMD path `{r0['simd']}`); each cell: the median over the runs (range). Microseconds per "
            "template. \"max\": the slowest single timing; \"best max\": the slowest template at its fastest of 5 "
            "passes (the evaluator's worst case without the interruptions of a shared VM, which a single timing "
            "takes in).\n\n"
            + table(["evaluator", "median (us)", "p99 (us)", "max (us)", "best max (us)"], rows))
    text += (f"\nThe CNN's choice is {med('speedup_median'):.0f}x faster than the reference heuristics at the "
             f"median; four legs at its p99 use {med('four_legs_p99_pct_of_4ms'):.2f} % of the 4 ms command "
             "period. The paper: CNN 72-100 us, heuristics 0.1-20 ms per template.\n")
    return text


def dostep(out: pathlib.Path) -> str:
    p = out / "dostep.txt"
    if not p.exists() or not p.read_text().strip():
        return missing("dostep")
    rows = []
    for line in p.read_text().splitlines():
        name, rest = line.split(": do_step_us ", 1)
        w = rest.split()
        rows.append([name, w[1], w[3], w[5]])
    return ("`cargo bench -p hyq_vfa --bench do_step`: fmi2DoStep through the C ABI (set inputs, step, get 12 "
            "torques), 100,000 single calls after criterion's run. The trot's tail is the ticks on which two "
            "swing legs' templates are judged.\n\n"
            + table(["case", "median (us)", "p99 (us)", "max (us)"], rows))


def batch(out: pathlib.Path) -> str:
    s = load(out / "batch.json")
    if s is None:
        return missing("batch")
    crossed = "-" if s.get("crossed") is None else rate_cell(s.get("crossed_rate"), str(s["crossed"]))
    no_fall = rate_cell(s.get("no_fall_rate"), "-")
    return ("`python -m hyq_vfa.batch --trials 10 --scene gap --vx 0.5 --duration 15 --correction 1 --dask local "
            "--workers 2 --json`: seeded `hyq run` trials on a Dask LocalCluster of 2 workers, which the client ships the "
            "runner, libmujoco, the FMU and the robot with its scenes. Rates are of the trials that ran, with their "
            "Wilson 95 % intervals.\n\n"
            + table(["trials", "crossed", "no fall", "falls", "failed to run", "mean speed (m/s)"],
                    [[s["trials"], crossed, no_fall, s["falls"], s["failures"], f(s["speed_mean"])]]))


def swing(out: pathlib.Path) -> str:
    d = out / "swing"
    diffs = [(label, load(d / f"diff_{n}.json")) for label, n in
             [("2,000 generated (bench)", "bench"), ("held-out half", "heldout"), ("fresh simulation, seed 99", "fresh99")]]
    if not any(x for _, x in diffs):
        return missing("swing")
    text = ("The heuristics judge the paper's nominal swing (an arc with its apex at mid-swing) by default; "
            "`--judged-swing flown` makes them judge the swing the controller flies (`hyq_locomotion::swing`). "
            "Label differences (`scripts/label_diff.py`):\n\n")
    rows = []
    for label, x in diffs:
        if x is None:
            continue
        pc = x["per_criterion"]
        rows.append([label, x["templates"], f(pc["frontal_collision"]["a_pct"], 2) + " -> " + f(pc["frontal_collision"]["b_pct"], 2),
                     f(pc["frontal_collision"]["differs_pct"], 2), f(x["safe_differs_pct"], 2), f(x["optimal_differs_pct"], 2)])
    text += table(["templates", "count", "frontal collision cells, arc -> flown (%)", "frontal verdict differs (%)",
                   "safe verdict differs (%)", "optimal cell differs (%)"], rows)
    rows = []
    for label, n in [("off", "gap_arc_m0"), ("heuristics, arc", "gap_arc_m2"), ("heuristics, flown", "gap_flown_m2"),
                     ("CNN, arc (shipped)", "gap_arc_m1"), ("CNN trained on flown labels", "gap_flown_m1")]:
        s = load(d / f"{n}.json")
        if s is not None:
            rows.append(batch_row(label, s))
    if rows:
        text += ("\nThe gap course, `hyq run --scene gap --vx 0.5 --duration 15 --seeds 20 --set correction.mode=M`, "
                 "with the shipped FMU and with one packaged with the flown network (`hyq package --weights`):\n\n"
                 + table(["judge"] + BATCH_HEADER[1:], rows))
    rows = []
    for label, n in [("flown network, its held-out half", "eval_flown_heldout"), ("flown network, fresh seed 99", "eval_flown_fresh99"),
                     ("shipped (arc) network, fresh seed 99", "eval_arc_fresh99")]:
        e = load(d / f"{n}.json")
        if e is not None:
            st = e["sets"][0]
            rows.append([label, st["count"], f(st["optimal_pct"], 2), f(st["safe_pct"], 2)])
    if rows:
        text += ("\nA network trained the shipped way on flown labels (`hyq dataset/train --judged-swing flown`), "
                 "each judged against labels of its own swing:\n\n" + table(["network, templates", "count", "optimal %", "safe %"], rows))
    return text


CAMERA_CONFIGS = [("n1_d1", 1, 1), ("n2_d1", 2, 1), ("n1_d2", 1, 2), ("n2_d2", 2, 2),
                  ("n0_d1", 0, 1), ("n4_d1", 4, 1), ("n1_d0", 1, 0), ("n1_d4", 1, 4)]
MODES = [("off", "off"), ("heuristic", "heuristics"), ("cnn", "CNN")]


def camera(out: pathlib.Path) -> str:
    d = out / "camera"
    runs = {name: load(d / name / "results.json") for name, *_ in [("exact",)] + CAMERA_CONFIGS}
    if not any(runs.values()):
        return missing("camera")
    text = ("`hyq demo --seeds 50 --perception camera --perception-noise K --drift K'` (the map HyQ builds with its "
            "depth camera, placed with its drifting pose estimate; K, K' are multiples of the nominal sensor noise "
            "and drift, README \"Perception\"), against `hyq demo --seeds 50` (the exact map): the gap course at "
            "0.5 m/s for 15 s, seeds 0-49 (the same start poses in every row). Map error and unknown share are "
            "over the swing legs' templates (`map_rmse_m`, `unknown_share`).\n\n")
    rows = []
    for name, n, k in [("exact", None, None)] + CAMERA_CONFIGS:
        r = runs.get(name)
        if r is None:
            continue
        label = "exact map" if n is None else f"camera, noise x{n}, drift x{k}"
        for key, mode in MODES:
            s = next((x["summary"] for x in r if x["correction"] == key), None)
            if s is None:
                continue
            rmse = s.get("map_rmse_m_mean")
            unknown = s.get("unknown_share_mean")
            rows.append([label, mode, f'{s["crossed"]}/{s["runs"]}', s["falls"] - s["failures"], s["failures"],
                         f(s["roll_max_deg"], 1), "-" if rmse is None else f(rmse * 1000, 1),
                         "-" if unknown is None else f(unknown * 100, 1)])
    text += table(["map", "correction", "crossed", "falls", "failed to run", "roll max (deg)", "map RMSE (mm)",
                   "unknown template cells (%)"], rows)
    text += ("\nWithout correction the controller does not use the map, so `off` runs once, at the nominal camera "
             "(`--modes heuristic,cnn` elsewhere).\n")
    text += curves(runs)
    return text


def curves(runs: dict) -> str:
    """Success against the noise scale (drift x1) and the drift scale (noise x1), per mode."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def rate(name, key):
        r = runs.get(name)
        s = r and next((x["summary"] for x in r if x["correction"] == key), None)
        return None if not s else 100.0 * s["crossed"] / max(s["runs"], 1)

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    drawn = False
    for ax, axis, label in [(axes[0], 1, "sensor noise (x nominal), drift x1"), (axes[1], 2, "pose drift (x nominal), noise x1")]:
        for key, mode in MODES:
            pts = sorted((c[axis], rate(c[0], key)) for c in CAMERA_CONFIGS
                         if c[3 - axis] == 1 and rate(c[0], key) is not None)
            if pts:
                drawn = True
                ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=mode)
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("runs that crossed (%)")
    axes[0].legend()
    fig.suptitle("The gap course with the camera's map, 50 seeds per point")
    fig.tight_layout()
    if not drawn:
        plt.close(fig)
        return ""
    fig.savefig("docs/results/camera_noise_drift.png", dpi=110)
    plt.close(fig)
    return "\n![success against noise and drift](results/camera_noise_drift.png)\n"


def camera_figures(out: pathlib.Path) -> str:
    d = out / "camera_figures"
    depth = load(d / "depth.json")
    runs = [(mode, load(d / f"m{m}.json")) for m, mode in [(0, "no correction"), (2, "heuristics"), (1, "CNN")]]
    if depth is None and not any(r for _, r in runs):
        return missing("camera_figures")
    text = ""
    if depth is not None:
        text += (f"`hyq camera --scene gap --x 0`: one frame of the depth camera ({depth['columns']} x {depth['rows']} "
                 f"rays, the sensor's full grid; the loop casts one ray per 12 x 12 pixels) from the start pose: "
                 f"{100 * depth['terrain_share']:.1f} % terrain, {100 * depth['robot_share']:.1f} % the robot, "
                 f"{100 * depth['missing_share']:.1f} % no return (grazing angles, depth edges, out of range).\n\n"
                 "![depth image](results/camera_depth.png)\n\n")
    rows = [[mode, r["crossed"], f(r["roll_max_deg"], 1), f(r["map_rmse_m"] * 1000, 1), f(r["unknown_share"] * 100, 1)]
            for mode, r in runs if r is not None]
    if rows:
        text += ("`hyq run --scene gap --vx 0.5 --duration 15 --seed 0 --perception camera --set correction.mode=M --video`: "
                 "the paper's Fig. 4 for our robot, the map it built (read through its pose estimate), each foot's "
                 "nominal (hollow) and corrected (filled) footholds at touchdown and the feet's paths; and a video "
                 "of the CNN's run (chase camera, the depth camera's view inset; MuJoCo's offscreen renderer).\n\n"
                 + table(["correction", "crossed", "roll max (deg)", "map RMSE (mm)", "unknown template cells (%)"], rows))
        for m, mode in [(1, "CNN"), (0, "no correction")]:
            if (pathlib.Path("docs/results") / f"camera_map_m{m}.png").exists():
                text += f"\n{mode}: ![map {mode}](results/camera_map_m{m}.png)\n"
        if (pathlib.Path("docs/results") / "camera_cnn_seed0.mp4").exists():
            text += "\nVideo: [results/camera_cnn_seed0.mp4](results/camera_cnn_seed0.mp4)\n"
    return text


def camera_speed(out: pathlib.Path) -> str:
    d = out / "camera_speed"
    def rows_of(name):
        p = d / f"{name}.jsonl"
        return [json.loads(line) for line in p.read_text().splitlines() if line.strip()] if p.exists() else []
    exact, cam = rows_of("exact"), rows_of("camera")
    if not exact and not cam:
        return missing("camera_speed")
    text = ("`hyq run --scene gap --vx 0.5 --duration 10 --seed 0 [--perception camera] --json`, 3 runs each, one "
            "core: the real-time factor (simulated over wall time) and where the loop's wall time went "
            "(`time_split`, medians over the runs, ms per simulated second; MuJoCo step is mj_step alone; the rest is "
            "the loop's own bookkeeping: reading the plant's state, the trace, the swing and map audits, the log).\n\n")
    rows = []
    parts = ["camera_s", "mapping_s", "window_s", "fmu_s", "physics_s"]
    for label, runs in [("exact map", exact), ("camera", cam)]:
        if not runs:
            continue
        med = lambda g: statistics.median(g(r) for r in runs)
        wall = med(lambda r: r["simulated"] / r["realtime_factor"])
        per = lambda x: f(1000 * x / runs[0]["simulated"], 1)
        split = [per(med(lambda r, k=k: r["time_split"][k])) for k in parts]
        other = wall - sum(med(lambda r, k=k: r["time_split"][k]) for k in parts)
        rows.append([label, f(med(lambda r: r["realtime_factor"]), 1), per(wall)] + split + [per(other)])
    text += table(["map", "real-time factor", "wall (ms/s)", "camera rays, noise", "mapping", "map window",
                   "FMU", "MuJoCo step", "rest"], rows)
    return text


def masters(out: pathlib.Path) -> str:
    d = out / "masters"
    rows = []
    for label, name, command in [
        ("built-in plant (reference)", "builtin", "hyq run --scene gap --vx 0.5 --duration 15 --perception exact --json"),
        ("`hyq run --plant fmu`", "plant_fmu", "hyq run --scene gap --vx 0.5 --duration 15 --plant fmu --perception exact --json"),
        ("OSP libcosim, its SSP reader on `hyq_trial_packed.ssp` (the map as `map.packed`)", "libcosim", "python -m hyq_vfa.cosim --stop-time 15 --json"),
        ("OSP libcosim, 2 local slaves, the map as 5,123 Real connections", "libcosim_reals", "python -m hyq_vfa.cosim --map reals --stop-time 15 --json"),
        ("`fmpy simulate` of the container FMU (the map as `map.packed`)", "container", "python -m hyq_vfa.trial_fmu --simulate 15"),
        ("`fmpy simulate` of a container with the map as Reals", "container_reals", "python -m hyq_vfa.trial_fmu --map reals --out F; ... --simulate 15 --out F"),
        ("the Python loop (both FMUs through fmpy)", "python", "python -m hyq_vfa.closed_loop --scene gap --vx 0.5 --duration 15 --perception exact --json"),
        ("fmpy's SSP master (`fmpy.ssp`) on `hyq_trial.ssp`, 10 s", "fmpy_ssp", "python -m hyq_vfa.ssp --stop-time 10 --json"),
    ]:
        r = load(d / f"{name}.json")
        if r is None:
            continue
        # hyq run's summary and the Python masters' share these keys.
        crossed, fell, rtf = r["crossed"], r["fell"], r["realtime_factor"]
        rows.append([label, "yes" if crossed else "no", "yes" if fell else "no", f(r["x"], 4) if "x" in r else "-", f(rtf, 2), f"`{command}`"])
    if not rows:
        return missing("masters")
    load_path = d / "loadavg.txt"
    loadavg = " / ".join(l.split()[0] for l in load_path.read_text().splitlines()) if load_path.exists() else "?"
    return ("The whole trial, HyQ's plant as `hyq_plant.fmu` and the controller `hyq_vfa.fmu`, in FMI masters: the gap "
            "course at 0.5 m/s with the CNN, 15 s from the keyframe. Real-time factors are simulated over wall-clock time, "
            "taken on the shared 2-core machine with other jobs running (1-minute load average " + loadavg + " at the "
            "section's start / end; so they are low bounds, not the machine's speed); libcosim's and the container's "
            "include neither their set-up nor the FMUs' loading. A master pays per connection and step: the map's "
            "5,123 values (origin, yaw, heights) as Real connections, or as the one String `map.packed` (the same "
            "doubles in base64, decoded by the controller only when the text changes). x: the trunk's final x, m, where the master reports it (the "
            "same wiring's two masters and both wirings of one master take the same steps; libcosim and the container "
            "hand values on in different orders).\n\n"
            + table(["master", "crossed", "fell", "x (m)", "real-time factor", "command"], rows)
            + "\nfmpy's SSP master gives every connected input 0.0 before it has read any output: the controller answers "
              "that first step with zero torques and fmi2Warning (no robot state yet), and the SSP's parameter bindings "
              "(the default experiment) are handed to it by `hyq_vfa.ssp`, since fmpy reads them but does not apply "
              "them by itself; it moves Reals, Integers and Booleans only, so it runs `hyq_trial.ssp` (the map as Reals). "
              "libcosim's SSP reader runs `hyq_trial_packed.ssp`; on `hyq_trial.ssp` it grew past 9 GB of memory in its "
              "set-up (it keeps both components, with all their connectors, in each of the 5,176 connections), so the "
              "Reals row wires the two FMUs one connection at a time.\n")


def heuristics(out: pathlib.Path) -> str:
    d = out / "heuristics"
    check = load(d / "check.json")
    runs = [json.loads(line) for line in (d / "bench.jsonl").read_text().splitlines() if line.strip()] \
        if (d / "bench.jsonl").exists() else []
    if check is None and not runs:
        return missing("heuristics")
    text = ("The reference heuristics (`hyq_foothold::heuristics`) solve the leg's inverse kinematics and sample "
            "the swing and the shin anew for every cell. `hyq_foothold::fast` gives the same verdicts from tables "
            "built once (about a second): the arc's samples and square roots per cell (exact: the same "
            "floating-point operations), the leg's poses 1 cm apart in height as certificates for reachability "
            "and the shin (near a column, the shin drawn between its tabulated ends and tested with its spheres "
            "shrunk and grown by how far it may stray), the reference's own code where a certificate does not "
            "decide, and for the choice alone the cells nearest first with an early exit, a disk with a known "
            "failing cell skipped, and a cell beyond the joint limits or outside the leg's reach shell ruled out "
            "without a pose. The FMU's mode 2 and the labels use it. The reference's inverse kinematics bounds "
            "its steps (0.5 rad per joint): unbounded, near HAA's axis it spun joints by whole turns and judged "
            "reachable cells out of reach, chaotically within a millimetre of height.\n\n")
    if check is not None:
        rows = []
        for x in check["sources"]:
            n = max(x["templates"], 1)
            rows.append([x["source"], f'{x["templates"]:,}', f'{x["cells"]:,}', x["differing_cells"],
                         x["differing_optimal"], x["differing_choice"], f(1e6 * x["reference_s"] / n, 0),
                         f(1e6 * x["fast_s"] / n, 0), f(1e6 * x["fast_choice_s"] / n, 1)])
        rows.append(["all", f'{check["templates"]:,}', f'{check["cells"]:,}', check["differing_cells"],
                     check["differing_optimal"], check["differing_choice"], "", "", ""])
        text += (f"**Equality.** `hyq templates check --per-kind 14000 --seed 1 target/cnn/collected.safetensors` "
                 f"(judging the {check['judged_swing']}): every cell's verdict, criterion by criterion, the safe mask, "
                 "the optimum of the full verdict and the nearest-first choice, fast against reference. Times: mean "
                 "per template over both cores, the machine shared with other jobs (indicative only; the bench "
                 "below times one core).\n\n"
                 + table(["templates", "count", "cells", "cells differing", "optima differing", "choices differing",
                          "reference (us)", "fast, every cell (us)", "fast, choice (us)"], rows))
    if runs:
        med = lambda k: statistics.median(r[k] for r in runs)
        rng = lambda k, dg=1: f"{med(k):.{dg}f} ({min(r[k] for r in runs):.{dg}f}-{max(r[k] for r in runs):.{dg}f})"
        r0 = runs[0]
        best_max = lambda k: rng(k) if k in r0 else "-"
        rows = [["reference heuristics, every cell (the paper's comparison)", rng("heuristic_us_median"), "-", rng("heuristic_us_max"), "-", "-"],
                ["fast exact heuristics, the choice (FMU mode 2)", rng("heuristic_fast_us_median", 2), rng("heuristic_fast_us_p99"), rng("heuristic_fast_us_max"), rng("heuristic_fast_us_best_p99"), best_max("heuristic_fast_us_best_max")],
                ["fast exact heuristics, every cell (the labels)", rng("heuristic_fast_all_cells_us_median"), rng("heuristic_fast_all_cells_us_p99"), "-", "-", "-"],
                [f"CNN `{r0['cnn_arch']}`, the choice (FMU mode 1)", rng("cnn_us_median", 2), rng("cnn_us_p99", 2), rng("cnn_us_max"), rng("cnn_us_best_p99", 2), best_max("cnn_us_best_max")],
                ["CNN, every cell", rng("cnn_all_cells_us_median", 2), rng("cnn_all_cells_us_p99", 2), "-", "-", "-"]]
        text += (f"\n**Speed.** `hyq bench --json`, {len(runs)} runs of {r0['count']} generated templates (seed "
                 f"{r0['seed']}), one core of the 2-core machine, SIMD `{r0['simd']}`: each cell the "
                 "median over the runs (range). \"best p99\", \"best max\": per template the fastest of 5 passes, then "
                 "the p99 or the slowest (what the evaluator costs without the interruptions of a shared machine).\n\n"
                 + table(["evaluator", "median (us)", "p99 (us)", "max (us)", "best p99 (us)", "best max (us)"], rows))
        fast_med, fast_max = med("heuristic_fast_us_median"), med("heuristic_fast_us_max")
        fast_best_max = med("heuristic_fast_us_best_max") if "heuristic_fast_us_best_max" in r0 else float("nan")
        text += ("\n| comparison | CNN speedup at the median | at p99 |\n|---|---|---|\n"
                 f"| the paper's: CNN against the full reference heuristics | {med('speedup_median'):.0f}x | - |\n"
                 f"| ours: CNN against the fast exact heuristics (both the choice) | {med('speedup_over_fast_median'):.1f}x | {med('speedup_over_fast_p99'):.1f}x |\n"
                 f"\nTargets for the fast heuristics' choice: median at most 20 us ({fast_med:.1f}: "
                 f"{'met' if fast_med <= 20 else 'not met'}), max at most 100 us (the slowest template at its fastest "
                 f"pass {fast_best_max:.0f}: {'met' if fast_best_max <= 100 else 'not met'}; the slowest single timing "
                 f"{fast_max:.0f}, {'within' if fast_max <= 100 else 'past'} it, takes the machine's interruptions in. "
                 "The tail is templates with tall obstacles or steps down near the leg's reach and no safe cell, where "
                 "every cell is judged and the reference's inverse kinematics still decides a few).\n")
    labels = [load(d / f"label_{h}.json") for h in ("train", "test")]
    if all(labels):
        n, sec = sum(x["count"] for x in labels), sum(x["seconds"] for x in labels)
        text += (f"\n**Labelling.** `hyq templates label` on both halves of the CNN's dataset: {n:,} templates in "
                 f"{sec:.1f} s (both cores, shared machine), every cell the reference's verdict.\n")
    index = d / "runs.txt"
    if index.exists():
        entries = [line.split("|") for line in index.read_text().splitlines() if line.strip()]
        names = {"gap_exact": "gap course, exact map", "gap_camera1": "gap course, camera map, noise x1",
                 "gap_camera2": "gap course, camera map, noise x2", "tilted_exact": "tilted course (not generated), exact map",
                 "tilted_camera1": "tilted course, camera map, noise x1"}
        modes = {"0": "off", "1": "CNN", "2": "heuristics (fast exact)"}
        rows, crossed = [], {}
        for name, wall, opts in entries:
            cond, m = name.rsplit("_m", 1)
            s = load(d / f"{name}.json")
            if s is None:
                continue
            crossed[(cond, m)] = s.get("crossed") or 0
            rmse = s.get("map_rmse_m_mean")
            rows.append([names.get(cond, cond), modes.get(m, m), f'{s["crossed"]}/{s["runs"]}', f'{s["falls"]}',
                         f(s["speed_mean"]), f(s["realtime_factor_mean"], 1), f(float(wall), 0),
                         "-" if rmse is None else f(1000 * rmse, 1)])
        text += ("\n**What the CNN still buys.** `hyq run OPTS --vx 0.5 --duration 15 --seeds 10 --set "
                 "correction.mode=M --json`, OPTS `--scene gap` or `--scene models/hyq/scenes/tilted.xml` (ramps of "
                 "6 deg and slabs rolled 8 deg with 4 cm gaps between them: sloped and tilted surfaces, which the "
                 "template generator never draws), with `--perception camera --perception-noise K` for the "
                 "robot's own noisy map. Wall time: the batch of 10 on 2 shared cores (`scripts/results.sh`).\n\n"
                 + table(["course and map", "correction", "crossed", "falls", "speed (m/s)", "realtime factor",
                          "wall (s)", "map RMSE (mm)"], rows))
        conds = sorted({c for c, _ in crossed})
        better = [c for c in conds if crossed.get((c, "1"), 0) > crossed.get((c, "2"), 0)]
        worse = [c for c in conds if crossed.get((c, "1"), 0) < crossed.get((c, "2"), 0)]
        verdict = ("nothing but speed: on no course and map did the CNN cross more often than the exact heuristics"
                   if not better else "more than speed on " + ", ".join(names.get(c, c) for c in better))
        if worse:
            verdict += "; the heuristics crossed more often on " + ", ".join(names.get(c, c) for c in worse)
        text += f"\nBy these runs the CNN buys {verdict}."
        rt = {(c, m): load(d / f"{c}_m{m}.json") for c in conds for m in ("1", "2")}
        pairs = [(c, rt[(c, "1")]["realtime_factor_mean"], rt[(c, "2")]["realtime_factor_mean"]) for c in conds
                 if rt[(c, "1")] and rt[(c, "2")]]
        if pairs:
            text += (" Simulated seconds per wall second (realtime factor), CNN against fast heuristics: "
                     + ", ".join(f"{names.get(c, c)} {a:.1f} vs {b:.1f}" for c, a, b in pairs)
                     + " (on a shared machine; the evaluators are a small part of a step either way).")
        text += "\n"
    return text


STUDIES = [("gap", "the paper's gap course, its dimensions varied: gap 5-20 cm, obstacles 10-20 cm, beam 20-40 cm, "
            "speed 0.3-0.8 m/s"),
           ("stones", "stepping stones: rows of five square stones 20-35 cm wide, 10-20 cm high, cracks of 5-15 cm "
            "down to the ground, 4-6 rows, 0.3-0.7 m/s"),
           ("stairs", "stairs up to a landing and down: 2-4 steps of 5-12 cm rise and 25-40 cm run, landing "
            "0.6-1.0 m, 0.4-0.7 m/s"),
           ("mixed", "every family, with the course yawed up to 15 deg to the start heading, friction 0.5-1.0, a "
            "payload of 0-10 kg 20 cm fore or aft, joint friction up to 1 N m, 0.4-0.7 m/s")]


def pct(r: dict) -> str:
    return f'{100 * r["rate"]:.1f} [{100 * r["low"]:.1f}, {100 * r["high"]:.1f}]'


def studies(out: pathlib.Path) -> str:
    found = [(n, what, load(out / "studies" / n / "summary.json")) for n, what in STUDIES]
    if not any(s for _, _, s in found):
        return missing("studies")
    text = ("`hyq study studies/NAME.toml` (`bash scripts/results.sh studies`): trial k's course, robot, command "
            "and start are drawn from (seed, k) alone and run in each correction mode, so the modes meet the same "
            "samples. Success is crossing the course (the trunk past its far end) without a fall, within 1.5 times "
            "the time the course takes at the commanded speed; \"stalled\" is neither. Rates are over the trials "
            "that ran, with Wilson 95 % intervals; a trial that failed to run is counted apart, never as a fall. "
            "The paired test is the exact McNemar test on the trials both modes ran. The start pose varies as in "
            "`hyq run --seeds` (x, y within 2 cm, yaw within 3 deg). The files ask for 500 trials; each table says "
            "how many were run (`--resume` extends a study).\n\n")
    for n, what, s in found:
        text += f"### {n}: {what}\n\n"
        if s is None:
            text += missing("studies")
            continue
        text += f"`hyq study studies/{n}.toml --trials {s['trials']}`, seed {s['seed']}: {s['trials']} trials per mode.\n\n"
        text += table(["mode", "trials", "crossed", "fell", "stalled", "failed to run", "success % [95 % CI]", "mean speed (m/s)"],
                      [[m["mode"], m["rows"], m["crossed"], m["fell"], m["stalled"], m["failed"], pct(m["success"]),
                        f(m["speed_mean"])] for m in s["modes"]])
        if s["comparisons"]:
            text += "\n" + table(["pair", "paired trials", "only the first crossed", "only the second crossed", "exact McNemar p"],
                                 [[f'{c["first"]} vs {c["second"]}', c["pairs"], c["only_first"], c["only_second"],
                                   f'{c["p_value"]:.3g}'] for c in s["comparisons"]])
        plots = sorted(pathlib.Path("docs/results").glob(f"study_{n}_success_*.png"))
        if plots:
            text += "\nSuccess against each sampled factor (6 bins, Wilson 95 % intervals): " + " ".join(
                f"![{p.stem}](results/{p.name})" for p in plots) + "\n"
        text += "\n"
    return text


def depth_source(out: pathlib.Path) -> str:
    x = load(out / "depth_source.json")
    if x is None:
        return missing("depth_source")
    return ("`python scripts/depth_source.py --repeats 50`: the camera's depth from `mj_multiRay` (the rays the loop "
            f"casts) against MuJoCo's offscreen depth rendering ({x['renderer']}, software: no GPU here), median ms "
            "per frame from the start pose of the gap course. The loop casts rays: cheaper at its 53 x 40 grid, and "
            "each ray names the geom it hit, which tells the robot's own legs from the terrain without a second "
            "(segmentation) pass; the renderer needs a GL context the FMU and the parallel trials would have to "
            "carry.\n\n"
            + table(["grid", "mj_multiRay (ms)", "offscreen depth render (ms)"],
                    [[f"{c} x {r}", f(x[f"multiray_{c}x{r}_ms"], 2), f(x[f"render_{c}x{r}_ms"], 2)]
                     for c, r in [(53, 40), (640, 480)]]))


FLIPFLOP_ROWS = [("gap", "gap course, exact map"), ("camera", "gap course, camera"),
                 ("camera_noise2", "gap course, camera at twice the noise"), ("flat", "flat"), ("step", "step"),
                 ("tilted", "tilted (ramps, rolled slabs)")]


def flipflop_runs(d: pathlib.Path, group: str, mode: int) -> tuple[list[dict], list[str]]:
    """The runs of one row (its batches pooled) and their commands, from index.txt."""
    index = d / "index.txt"
    runs, commands = [], []
    if not index.exists():
        return runs, commands
    for line in index.read_text().splitlines():
        name, args = line.split("|", 1)
        if name.split("_m")[0] != group or f"correction.mode={mode}" not in args:
            continue
        p = d / name / "runs.jsonl"
        if p.exists():
            runs += [json.loads(x) for x in p.read_text().splitlines() if x.strip()]
            commands.append(args)
    return runs, commands


FLIPFLOP_HEADER = ["", "runs", "falls", "crossed", "roll >= 10 deg", "roll max (deg)", "switches / swing", "switches max",
                   "jumps / swing", "jumps max", "landing error mean (mm)", "landing error max (mm)"]


def flipflop_row(label: str, runs: list[dict]) -> list:
    ok = [r for r in runs if r.get("failure") is None]
    standing = [r for r in ok if not r["fell"] and r.get("swings")]
    swings = sum(r["swings"] for r in standing)
    pooled = lambda k: sum((r.get(k) or 0.0) * r["swings"] for r in standing) / swings if swings else None
    top = lambda k: max((r[k] for r in standing if r.get(k) is not None), default=None)
    crossed = [r for r in runs if r.get("crossed") is not None]
    counted = all(r.get("switches_per_swing_mean") is not None for r in standing)
    return [label, len(runs), sum(r["fell"] for r in runs), f"{sum(bool(r['crossed']) for r in crossed)}/{len(crossed)}" if crossed else "-",
            sum(1 for r in ok if r["roll_max_deg"] is None or r["roll_max_deg"] >= 10.0),
            f(max((r["roll_max_deg"] for r in ok if r["roll_max_deg"] is not None), default=None), 2),
            f(pooled("switches_per_swing_mean"), 3) if counted else "-", f(top("switches_per_swing_max"), 0) if counted else "-",
            f(pooled("jumps_per_swing_mean"), 3), f(top("jumps_per_swing_max"), 0),
            f((pooled("landing_error_mean_m") or 0) * 1000, 1) if swings else "-", f((top("landing_error_max_m") or 0) * 1000, 1) if swings else "-"]


def flipflop_plot(rows: list[list], path: pathlib.Path, tags=(("before", "#d62728"), ("after", "#1f77b4"))) -> bool:
    """Jumps per swing and runs tilted past 10 deg, one bar per tag (before against after, or more), per row of the table."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    labels = sorted({r[0].rsplit(", ", 1)[0] for r in rows}, key=[r[0].rsplit(", ", 1)[0] for r in rows].index)
    value = lambda label, tag, col: next((float(r[col]) for r in rows if r[0] == f"{label}, {tag}" and r[col] != "-"), 0.0)
    fig, axes = plt.subplots(1, 2, figsize=(12, 0.5 * len(labels) + 1.8))
    for ax, col, title in [(axes[0], 8, "jumps of the correction > 4 cm per swing"), (axes[1], 4, "runs with roll >= 10 deg")]:
        y = range(len(labels))
        h = 0.8 / len(tags)
        for k, (tag, colour) in enumerate(tags):
            ax.barh([i + h * (k + 0.5) - 0.4 for i in y], [value(l, tag, col) for l in labels], height=h, color=colour, label=tag)
        ax.set_yticks(list(y), labels, fontsize=8)
        ax.invert_yaxis()
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def flipflop(out: pathlib.Path) -> str:
    d = out / "flipflop"
    if not (d / "after" / "index.txt").exists() and not (d / "before" / "index.txt").exists():
        return missing("flipflop")
    commit = (d / "before" / "commit.txt").read_text().strip() if (d / "before" / "commit.txt").exists() else "unknown"
    before = (d / "before" / "index.txt").exists()
    text = ("A swing keeps the cell it aims at while that cell stays safe, unless another safe cell is nearer the "
            "nominal foothold by more than 4 cm (before mid-swing; after it, only a target turned unsafe is replaced), "
            "and switches only if the filtered target is within 1 cm of the new cell one foot lag (the swing PD's "
            "27 ms) before touchdown and the foot lands on a safe cell (README, \"Continuous correction that does not flip-flop\"). "
            + (f"*Before*: the FMU built at commit `{commit[:12]}` (each 4 ms evaluation chose afresh); *after*: this checkout's. " if before else
               "*After*: this checkout's FMU. The *before* rows (the FMU built at commit `5d8de66`, where each 4 ms evaluation chose "
               "afresh) were not run again for this rendering (that FMU has no `correction.safety_margin`, which the camera's "
               "runs now set); the document at commit `7ff18af` has them beside the after rows of commit `fe44cd5` "
               "(`git show 7ff18af:docs/RESULTS.md`): with the exact map 25 (CNN) and 27 (heuristics) of the gap's 500 runs "
               "rolled past 10 deg before, none after, and the correction jumped 0.28 times per swing before, 0.064 after. ")
            + "Each row is "
            "`hyq run ... --duration 10 --vx 0.5 --no-logs --json` with the seeds and options given below it; the gap's "
            "500 seeds ran as five batches of 100 (`--seeds 100 --seed 1000`, `1100`, ... `1400`), pooled here. "
            "Metrics after the first 2 s. Roll >= 10 deg counts runs (fallen or not) that tilted that far. "
            "Switches: the FMU's `leg.<LEG>.correction.switches` at touchdown (the before FMU has no such output); "
            "jumps: changes of the correction (corrected minus nominal foothold) by more than 4 cm in one 1 ms step, "
            "from the outputs of either FMU; landing error: horizontal distance from the foot at touchdown to the "
            "target its swing last had. Switches, jumps and landing errors are pooled over the swings of the runs "
            "that did not fall (a fallen robot's feet land anywhere).\n\n")
    header = FLIPFLOP_HEADER
    rows, commands = [], []
    for group, label in FLIPFLOP_ROWS:
        for mode, evaluator in [(1, "CNN"), (2, "heuristics")]:
            for tag in ["before", "after"]:
                runs, cmds = flipflop_runs(d / tag, group, mode)
                if runs:
                    rows.append(flipflop_row(f"{label}, {evaluator}, {tag}", runs))
                    if tag == "after" or not commands or cmds[0] not in commands:
                        commands += [c for c in cmds if c not in commands]
    text += table(header, rows)
    tags = tuple(t for t in (("before", "#d62728"), ("after", "#1f77b4")) if any(r[0].endswith(", " + t[0]) for r in rows))
    if flipflop_plot(rows, pathlib.Path("docs/results") / "flipflop.png", tags):
        text += "\n![switches and tilts" + (" before and after" if before else "") + "](results/flipflop.png)\n"
    text += "\nCommands" + (" (with `HYQ_FMU` set to the before or after FMU)" if before else "") + ":\n\n" + "\n".join(f"- `hyq run {c} --no-logs --json`" for c in commands) + "\n"
    return text

def indexed_runs(d: pathlib.Path):
    """The runs of a section that lists them in d/index.txt (NAME|ARGS): (name, args, runs)."""
    for line in (d / "index.txt").read_text().splitlines():
        name, args = line.split("|", 1)
        p = d / name / "runs.jsonl"
        if p.exists():
            yield name, args, [json.loads(x) for x in p.read_text().splitlines() if x.strip()]


def camera_start(out: pathlib.Path) -> str:
    d = out / "camera_start"
    if not (d / "index.txt").exists():
        return missing("camera_start")
    text = ("The front camera meets the ground only about 0.9 m ahead of the trunk, so on a cold start the hind feet "
            "walk their first metre on cells the map never holds, and their templates have nothing safe to choose "
            "(the corrector falls back to the nominal foothold, blind). By default the camera's map assumes the "
            "ground the robot starts on, flat at its feet, from 15 cm behind the hind feet to where the camera's "
            "view meets the ground and 15 cm beyond the feet either side (README, \"Perception\"); `--cold-start` "
            "leaves it unknown. Each row: `hyq run ... --no-logs --json` on the gap course at 0.5 m/s (at the camera's "
            "safety margin, \"The safety margin with the camera's map\"), over seeds "
            "1000-1099 for 10 s or seeds 0-99 for 15 s (the demo's length), the same seeds (start poses, camera noise "
            "and drift) for both starts; columns as in "
            "\"Continuous correction without flip-flopping\" (metrics after the first 2 s).\n\n")
    header = FLIPFLOP_HEADER
    rows, commands = [], []
    for name, args, runs in indexed_runs(d):
        start, noise, mode = name.split("_")
        course = "15 s, seeds 0-99, camera at noise x1" if noise == "long" else f"10 s, seeds 1000-1099, camera at noise x{noise[1:]}"
        label = f"{course}, {'CNN' if mode == 'm1' else 'heuristics'}, {'ground assumed' if start == 'assumed' else 'cold start'}"
        rows.append(flipflop_row(label, runs))
        commands.append(args)
    order = lambda r: (r[0].rsplit(", ", 1)[0], r[0].endswith("assumed"))
    rows.sort(key=order)
    text += table(header, rows)
    if flipflop_plot(rows, pathlib.Path("docs/results") / "camera_start.png", (("cold start", "#d62728"), ("ground assumed", "#1f77b4"))):
        text += "\n![switches and tilts, cold start against the ground assumed](results/camera_start.png)\n"
    text += "\nCommands:\n\n" + "\n".join(f"- `hyq run {c} --no-logs --json`" for c in commands) + "\n"
    return text


MARGINS = (("4 cm", "#d62728"), ("5 cm", "#ff7f0e"), ("6 cm", "#1f77b4"), ("8 cm", "#7f7f7f"))


def margin(out: pathlib.Path) -> str:
    d = out / "margin"
    if not (d / "index.txt").exists():
        return missing("margin")
    text = ("The safety margin is how the paper meets the map's errors: a foothold counts as safe only if every cell "
            "within the margin passes every criterion. The controller's is the FMU parameter `correction.safety_margin`; "
            "its start value is the heuristics' own 4 cm, and the camera's runs set 6 cm (README, \"Perception\"). "
            "Each row of the first table: `hyq run ... --no-logs --json` on the gap course at 0.5 m/s with the margin "
            "given, over seeds 1000-1099 for 10 s or seeds 0-99 for 15 s, the same seeds (start poses, camera noise and "
            "drift) at every margin; columns as in \"Continuous correction without flip-flopping\" (metrics after the "
            "first 2 s).\n\n")
    rows, commands = [], []
    for name, args, runs in indexed_runs(d):
        kind, noise, mode, cm = name.split("_")
        if kind == "exact":
            course = "10 s, seeds 1000-1099, exact map"
        elif noise == "long":
            course = "15 s, seeds 0-99, camera at noise x1"
        else:
            course = f"10 s, seeds 1000-1099, camera at noise x{noise[1:]}"
        rows.append(flipflop_row(f"{course}, {'CNN' if mode == 'm1' else 'heuristics'}, {cm} cm", runs))
        commands.append(args)
    rows.sort(key=lambda r: (r[0].rsplit(", ", 1)[0], float(r[0].rsplit(", ", 1)[1].split()[0])))
    text += table(FLIPFLOP_HEADER, rows)
    if flipflop_plot(rows, pathlib.Path("docs/results") / "margin.png", MARGINS):
        text += "\n![switches and tilts at each margin](results/margin.png)\n"
    totals = {}
    for r in rows:
        key = ("exact" if "exact" in r[0] else "camera", r[0].rsplit(", ", 1)[1])
        runs, falls, tilted = totals.get(key, (0, 0, 0))
        totals[key] = (runs + r[1], falls + r[2], tilted + r[4])
    text += ("\nIn all, per map and margin (runs, falls, runs with roll >= 10 deg): "
             + "; ".join(f"{k[0]} {k[1]}: {v[0]}, {v[1]}, {v[2]}" for k, v in sorted(totals.items())) + ".\n")
    text += "\nCommands:\n\n" + "\n".join(f"- `hyq run {c} --no-logs --json`" for c in commands) + "\n"
    studies = []
    for fam in ("gap", "stones", "stairs", "mixed"):
        for p in ("exact", "camera"):
            for cm in ("4", "6"):
                s = load(d / f"study_{fam}_{p}_{cm}.json")
                if s is None:
                    continue
                by = {m["mode"]: m for m in s["modes"]}
                studies.append([fam, "exact map" if p == "exact" else "camera", f"{cm} cm"]
                               + [x for m in ("cnn", "heuristic")
                                  for x in ((pct(by[m]["success"]), by[m]["fell"], by[m]["failed"]) if m in by else ("-",) * 3)])
    if studies:
        text += ("\nThe shipped studies' families (`studies/NAME.toml`, 100 trials instead of 500, the CNN and the "
                 "heuristics), with either map at either margin (`[perception] mode`, `safety_margin`; the files "
                 "`bash scripts/results.sh margin` writes beside its output). The same 100 samples in every row of a "
                 "family:\n\n")
        text += table(["family", "map", "margin", "CNN success % [95 % CI]", "CNN falls", "CNN failed to run",
                       "heuristics success % [95 % CI]", "heuristics falls", "heuristics failed to run"], studies)
    return text


def studybench(out: pathlib.Path) -> str:
    rows = []
    for n, label in [("bench", "exact map"), ("bench_camera", "depth camera")]:
        runs = []
        for k in (1, 2, 3):
            s, wall = load(out / "studies" / f"{n}.run{k}.json"), out / "studies" / f"{n}.run{k}.wall"
            if s is not None and wall.exists():
                runs.append((float(wall.read_text().strip()), s))
        if not runs:
            continue
        runs.sort(key=lambda r: r[0])
        wall, s = runs[len(runs) // 2]
        rows.append([label, s["trials"], f(wall, 2), ", ".join(f(w, 2) for w, _ in runs), f(s["startup_s_mean"] * 1000, 1),
                     f(s["scene_s_mean"] * 1000, 1), f(s["loop_step_us_mean"], 1), f(s["physics_step_us_mean"], 1),
                     f(s["loop_to_physics"], 2)])
    if not rows:
        return missing("studybench")
    return ("`hyq study studies/bench.toml` and `studies/bench_camera.toml` (`bash scripts/results.sh studybench`): "
            "seeded 10 s trials of the paper's gap course with the CNN on 2 workers, each study run three times; the "
            "median run is shown, with every run's wall time. Set-up is the wall time before "
            "the first step (scene generation and compilation, then the loop's: FMU reset and initialisation, the "
            "exact terrain grid); the per-step figures split the loop's wall time into MuJoCo's own step (mj_step alone, timed on "
            "the trajectory the loop drives) and the rest (FMU step, map window, reading the plant's state, the trace). Wall-clock "
            "figures depend on the machine's load and this VM's speed at the time, which varies by tens of percent.\n\n"
            + table(["map", "trials", "study wall, median (s)", "the three runs (s)", "set-up (ms)", "of it scene (ms)",
                     "loop step (us)", "MuJoCo step (us)", "loop / MuJoCo"], rows))


def contact(out: pathlib.Path) -> str:
    rows = []
    for n, label in [("contact_condim6", "condim 6, elliptic"), ("contact_condim4", "condim 4, elliptic"),
                     ("contact_condim3", "condim 3, elliptic (shipped)"), ("contact_condim3_pyramidal", "condim 3, pyramidal"),
                     ("contact_condim3_impratio10", "condim 3, elliptic, impratio 10"),
                     ("contact_condim3_impratio1", "condim 3, elliptic, impratio 1")]:
        s = load(out / "contact" / f"{n}.json")
        if s is None:
            continue
        m = s["modes"][0]
        wall = (out / "contact" / f"{n}.wall").read_text().strip() if (out / "contact" / f"{n}.wall").exists() else "-"
        rows.append([label, m["rows"], m["crossed"], m["fell"], wall, f(s["physics_step_us_mean"], 1), f(s["loop_step_us_mean"], 1),
                     f(s["loop_to_physics"], 2), f(s.get("slip_mean_mm"), 1), f(s.get("slip_max_mm"), 1),
                     f(s.get("heading_drift_deg_max"), 1)])
    if not rows:
        return missing("contact")
    return ("The feet's contact model, reviewed (`bash scripts/results.sh contact`: `hyq study studies/contact_*.toml`, "
            "the bench's 100 seeded 10 s gap trials with the CNN on 2 workers, the feet's condim, the friction cone "
            "and MuJoCo's impratio (the shipped model: 100) set by the study's `[contact]`). Slip: per stance of at least 0.1 s after the first 2 s, the horizontal "
            "travel of the foot's centre from the first to the last sample in contact (a rolling foot moves its centre "
            "too), averaged over the stances of a trial, then over the trials (mean), or the largest (max). Heading: the "
            "trunk's largest turn from its heading at 2 s (the command holds it). Wall-clock figures depend on the "
            "machine's load at the time.\n\n"
            + table(["contact model", "trials", "crossed", "fell", "study wall (s)", "MuJoCo step (us)", "loop step (us)",
                     "loop / MuJoCo", "slip per stance, mean (mm)", "slip per stance, max (mm)", "heading turn, max (deg)"],
                    rows)
            + contact_edges(out) + contact_split(out))


def contact_split(out: pathlib.Path) -> str:
    d = load(out / "contact" / "mujoco_split.json")
    if d is None:
        return ""
    v = d["variants"]
    rows = [[name, f(x["step_us"], 1), f(x.get("to_shipped"), 2), f(x["solver_iterations_mean"], 2), f(x["contacts_mean"], 2)]
            for name, x in v.items()]
    shipped = next(iter(v.values()))
    shares = ", ".join(f"{k} {100 * x:.0f} %" for k, x in sorted(shipped["timer_shares"].items(), key=lambda kv: -kv[1]))
    return ("\n\nWhere MuJoCo's step goes (`python scripts/mujoco_split.py`: the gap course's trial at seed 1000 with the "
            f"CNN, logged by `hyq run` and replayed through MuJoCo {d['mujoco']}'s Python wheel, the same libmujoco, "
            f"{d['steps']} steps, each step's state and torques set before mj_step; the fastest of {d.get('passes', 3)} passes, "
            "the models in turn within each, which includes Python's few microseconds of setting the state; this VM's speed "
            "drifts by tens of percent over minutes, so the ratio to the shipped model within a pass is the figure to compare). With the shipped model, MuJoCo's own timers "
            f"give: {shares} of its step.\n\n"
            + table(["model", "step (us, replayed, fastest pass)", "to the shipped model's (median over the passes)",
                     "Newton iterations, mean", "contacts, mean"], rows))


def contact_edges(out: pathlib.Path) -> str:
    rows = []
    for n, label in [("contact_stairs_condim6", "condim 6, elliptic"), ("contact_stairs_condim3", "condim 3, elliptic (shipped)"),
                     ("contact_stairs_impratio10", "condim 3, elliptic, impratio 10"),
                     ("contact_stairs_impratio1", "condim 3, elliptic, impratio 1")]:
        s = load(out / "contact" / f"{n}.json")
        if s is None:
            continue
        for m in s["modes"]:
            ok = m["success"]
            rows.append([label, m["mode"], m["rows"], m["crossed"], m["fell"], m["stalled"], m["failed"],
                         f"{100 * ok['rate']:.1f} [{100 * ok['low']:.1f}, {100 * ok['high']:.1f}]"])
    if not rows:
        return ""
    return ("\n\nWhere feet meet edges: `studies/contact_stairs_{condim6,condim3,impratio10,impratio1}.toml`, the stairs study's first 100 samples "
            "(2-4 steps of 5-12 cm up to a landing and down, 0.4-0.7 m/s), blind and with the CNN, at each model; the "
            "same samples in every row. Success with Wilson 95 % intervals.\n\n"
            + table(["contact model", "mode", "trials", "crossed", "fell", "stalled", "failed to run", "success % [95 % CI]"], rows))


# (title, renderer, the section of scripts/results.sh that makes its files)
SECTIONS = [
    ("The gap course (the main job)", demo, "demo"),
    ("The gap course with the robot's own map", camera, "camera"),
    ("What the camera sees and the map HyQ builds", camera_figures, "camera_figures"),
    ("Speed with the camera", camera_speed, "camera_speed"),
    ("Depth by rays or by rendering", depth_source, "depth_source"),
    ("Continuous correction without flip-flopping", flipflop, "flipflop"),
    ("The ground the robot starts on", camera_start, "camera_start"),
    ("The safety margin with the camera's map", margin, "margin"),
    ("The trot, blind", trot, "trot"),
    ("Standing and speed", stand, "stand"),
    ("Templates and heuristics", templates, "templates"),
    ("The CNN's accuracy", evaluate, "evaluate"),
    ("Time per template", bench, "bench"),
    ("The heuristics at their best, and what the CNN buys", heuristics, "heuristics"),
    ("fmi2DoStep cost", dostep, "dostep"),
    ("Monte-Carlo batch on Dask", batch, "batch"),
    ("Monte-Carlo studies", studies, "studies"),
    ("Study speed", studybench, "studybench"),
    ("The feet's contact model", contact, "contact"),
    ("Which swing the heuristics judge", swing, "swing"),
    ("The trial in FMI masters", masters, "masters"),
]


def previous_sections(path: pathlib.Path) -> tuple[str, dict[str, str]]:
    """The document as committed: its measured-on line and each section's text by title, so
    that a section whose raw output is not on this machine (out/results/ is not kept in
    git) keeps what it showed instead of being dropped."""
    try:
        text = path.read_text()
    except OSError:
        return "", {}
    chunks = text.split("\n## ")
    measured = next((line + "\n" for line in chunks[0].splitlines() if line.startswith("Measured on: ")), "")
    sections = {}
    for chunk in chunks[1:]:
        title, _, body = chunk.partition("\n")
        sections[title.strip()] = body.strip("\n") + "\n"
    return measured, sections


def main(argv: list[str]) -> int:
    out = pathlib.Path(argv[1] if len(argv) > 1 else "out/results")
    measured, kept = previous_sections(pathlib.Path(argv[2]) if len(argv) > 2 else pathlib.Path("docs/RESULTS.md"))
    here = machine(out)
    parts = ["# Results\n",
             "Written by `bash scripts/results.sh`, which reruns every command named here and renders this "
             "page from their output (`scripts/results.py`); edit neither by hand. The README says what each "
             "command does. A section whose raw output was not on the machine that rendered the page keeps "
             "the text it had, with the commit it ran at.\n",
             measured if here == missing("machine") and measured else here]
    for title, render, section in SECTIONS:
        parts.append(f"## {title}\n")
        body = render(out)
        if body == missing(section) and title in kept:
            parts.append(kept[title])
            continue
        commit = out / f"{section}.commit"
        if commit.exists():
            parts.append(f"*`results.sh {section}` ran at commit `{commit.read_text().strip()}`.*\n")
        parts.append(body)
    sys.stdout.write("\n".join(parts))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
