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


def batch_row(label: str, s: dict) -> list:
    crossed = "-" if s.get("crossed") is None else f'{s["crossed"]}/{s["runs"]}'
    return [label, s["runs"], f'{s["runs"] - s["falls"] - s["failures"]}/{s["runs"]}', crossed, s["failures"], f(s["speed_mean"]),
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
    text = (f"`hyq demo --seeds {s['runs']}` (what `scripts/demo.sh` runs): the {s['scene']} course "
            "(15 cm pallet of 90 cm, 10 cm gap, 15 cm beam of 30 cm, across the path), trot at "
            f"{s['command'][0]} m/s for 15 s; seeds perturb the start (x, y within 2 cm, yaw within 3 deg). "
            "A fall is the trunk below 0.3 m over the terrain or tilted past 45 deg; the maxima include "
            "fallen runs.\n\n")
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
    rows = [["heuristics (the reference)", rng("heuristic_us_median"), "-", rng("heuristic_us_max")]]
    if "heuristic_fast_us_median" in r0:
        rows.append(["heuristics (fast, exact)", rng("heuristic_fast_us_median"), rng("heuristic_fast_us_p99"),
                     rng("heuristic_fast_us_max")])
    rows.append([f"CNN `{r0['cnn_arch']}`, the FMU's choice", rng("cnn_us_median", 2), rng("cnn_us_p99", 2),
                 rng("cnn_us_max", 1)])
    rows.append(["CNN, full pass over all 225 cells", rng("cnn_all_cells_us_median", 2),
                 rng("cnn_all_cells_us_p99", 2), "-"])
    text = (f"`hyq bench --json`, {len(runs)} runs ({r0['count']} generated templates, seed {r0['seed']}, one "
            f"core, SIMD path `{r0['simd']}`); each cell: the median over the runs (range). Microseconds per "
            "template.\n\n"
            + table(["evaluator", "median (us)", "p99 (us)", "max (us)"], rows))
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
    crossed = "-" if s.get("crossed") is None else s["crossed"]
    return ("`python -m hyq_vfa.batch --trials 10 --scene gap --vx 0.5 --duration 15 --correction 1 --dask local "
            "--workers 2 --json`: seeded `hyq run` trials on a Dask LocalCluster of 2 workers.\n\n"
            + table(["trials", "crossed", "falls", "failed to run", "mean speed (m/s)"],
                    [[s["trials"], crossed, s["falls"], s["failures"], f(s["speed_mean"])]]))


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


def studybench(out: pathlib.Path) -> str:
    rows = []
    for n, label in [("bench", "exact map"), ("bench_camera", "depth camera")]:
        s = load(out / "studies" / f"{n}.json")
        if s is None:
            continue
        wall = (out / "studies" / f"{n}.wall").read_text().strip() if (out / "studies" / f"{n}.wall").exists() else "-"
        rows.append([label, s["trials"], wall, f(s["startup_s_mean"] * 1000, 1), f(s["scene_s_mean"] * 1000, 1),
                     f(s["loop_step_us_mean"], 1), f(s["physics_step_us_mean"], 1), f(s["loop_to_physics"], 2)])
    if not rows:
        return missing("studybench")
    return ("`hyq study studies/bench.toml` and `studies/bench_camera.toml` (`bash scripts/results.sh studybench`): "
            "seeded 10 s trials of the paper's gap course with the CNN on 2 workers. Set-up is the wall time before "
            "the first step (scene generation and compilation, then the loop's: FMU reset and initialisation, the "
            "exact terrain grid); the per-step figures split the loop's wall time into MuJoCo's own step (mj_step on "
            "the trajectory the loop drives) and the rest (FMU step, map, I/O). Wall-clock figures depend on the "
            "machine's load at the time.\n\n"
            + table(["map", "trials", "study wall (s)", "set-up (ms)", "of it scene (ms)", "loop step (us)",
                     "MuJoCo step (us)", "loop / MuJoCo"], rows))


SECTIONS = [
    ("The gap course (the main job)", demo),
    ("The trot, blind", trot),
    ("Standing and speed", stand),
    ("Templates and heuristics", templates),
    ("The CNN's accuracy", evaluate),
    ("Time per template", bench),
    ("fmi2DoStep cost", dostep),
    ("Monte-Carlo batch on Dask", batch),
    ("Monte-Carlo studies", studies),
    ("Study speed", studybench),
    ("Which swing the heuristics judge", swing),
]


def main(argv: list[str]) -> int:
    out = pathlib.Path(argv[1] if len(argv) > 1 else "out/results")
    parts = ["# Results\n",
             "Written by `bash scripts/results.sh`, which reruns every command named here and renders this "
             "page from their output (`scripts/results.py`); edit neither by hand. The README says what each "
             "command does.\n",
             machine(out)]
    for title, render in SECTIONS:
        parts.append(f"## {title}\n")
        parts.append(render(out))
    sys.stdout.write("\n".join(parts))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
