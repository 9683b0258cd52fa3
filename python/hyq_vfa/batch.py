"""Monte-Carlo batches of closed-loop trials: each trial is one seeded `hyq run`
(the Rust harness: FMU + MuJoCo), run in parallel on this machine or on a Dask cluster.
A trial that fails (crash, error, time-out) is a row with its failure, never the end of
the batch, and never a fall.

    python -m hyq_vfa.batch --trials 20 --scene gap --vx 0.5 --duration 15 --correction 2
    python -m hyq_vfa.batch --trials 200 --dask tcp://scheduler:8786 ...   # a cluster
    python -m hyq_vfa.batch --trials 8 --dask local --workers 2 ...        # Dask on this machine

On Dask the workers need only Python with dask: the client ships them the runner,
libmujoco, the FMU and the robot with its shipped scenes (`hyq_vfa.study`'s bundle); a scene
given as an MJCF file must be at the same path on the workers. Each trial's `hyq` runs in a
process group of its own that dies with its worker and is killed past `--timeout`.

Writes OUT/batch.json (what the batch runs: scene, command, correction, perception; a folder
refuses another batch), OUT/trials.jsonl (one row per trial, appended as each ends: a batch
killed half-way keeps what it finished, and a rerun into the same folder runs only the seeds
that have no row yet; a damaged row before whole ones is refused, a last one cut short
dropped) and OUT/summary.json: counts, and the no-fall and crossed rates over the trials
that ran with their Wilson 95 % intervals, as `hyq run --seeds` gives them. Exits 2 before
the first trial on a scene that does not exist, a folder of another batch or with a damaged
row, or a Dask scheduler it cannot reach; 1 when no trial ran.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import json
import math
import pathlib
import subprocess
import sys
import tempfile

from tqdm import tqdm

from hyq_vfa.study import Bundle, _die_with_parent, bundle_bytes, bundle_env, dask_client, kill_group
from hyq_vfa.cli import Refused, positive_float, positive_int

ROOT = pathlib.Path(__file__).resolve().parents[2]
HYQ = ROOT / "target" / "release" / "hyq"
# What makes two batches the same (the folder's batch.json): not the seeds, which a rerun
# extends, nor the time-out.
IDENTITY = ("scene", "vx", "duration", "correction", "push", "perception", "perception_noise", "drift")


def trial(seed: int, args: dict, bundle: str | None = None) -> dict:
    """One seeded run of the harness (this checkout's, or a shipped bundle's); its JSON
    summary, or the failure."""
    try:
        # Inside the try: bad arguments fail this trial, not the batch.
        root = pathlib.Path(bundle) if bundle else ROOT
        cmd = [str(root / "bin" / "hyq" if bundle else HYQ), "run", "--json", "--seed", str(seed), "--scene", args["scene"],
               "--duration", str(args["duration"]), "--vx", str(args["vx"]),
               "--out", str(pathlib.Path(args["out"]) / f"seed{seed}"),
               "--set", f"correction.mode={args['correction']}"]
        if args.get("push"):
            cmd += ["--push", args["push"]]
        # The map's source, as `hyq run` takes it (its default: the camera).
        if args.get("perception"):
            cmd += ["--perception", args["perception"], "--perception-noise", str(args.get("perception_noise", 1.0)),
                    "--drift", str(args.get("drift", 1.0))]
        env = None
        if bundle:
            cmd += ["--root", str(root), "--fmu", str(root / "hyq_vfa.fmu")]
            env = bundle_env(root)
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                                cwd=tempfile.gettempdir() if bundle else ROOT, preexec_fn=_die_with_parent)
        try:
            out, err = proc.communicate(timeout=args["timeout"])
        except subprocess.TimeoutExpired:
            kill_group(proc)
            return {"seed": seed, "failure": f"timed out after {args['timeout']:.0f} s"}
        if proc.returncode != 0:
            return {"seed": seed, "failure": (err.strip() or f"exit code {proc.returncode}")[-500:]}
        return json.loads(out.strip().splitlines()[-1])
    except Exception as e:  # bad arguments, unreadable output, missing binary
        return {"seed": seed, "failure": f"{type(e).__name__}: {e}"}


def shipped_trial(seed: int, args: dict, digest: str) -> dict:
    """A Dask task: the trial through the bundle the worker plugin unpacked."""
    from distributed import get_worker

    bundle = pathlib.Path(get_worker().local_directory) / f"hyq-{digest}"
    if not (bundle / "bin" / "hyq").is_file():
        return {"seed": seed, "failure": f"this worker has no bundle {digest}"}
    return trial(seed, args, str(bundle))


# z of a two-sided 95 % interval (hyq_sim::study::stats::Z95).
Z95 = 1.959963984540054


def wilson(successes: int, n: int) -> dict:
    """A success rate with its Wilson score 95 % interval, the fields of the Rust side's
    `Rate` (hyq_sim::study::stats::wilson); over no trial the rate is unknown (None, as
    the Rust JSON writes it)."""
    if n == 0:
        return {"successes": successes, "n": 0, "rate": None, "low": None, "high": None}
    p, z2 = successes / n, Z95 * Z95
    denom = 1 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    return {"successes": successes, "n": n, "rate": p, "low": max(centre - half, 0.0), "high": min(centre + half, 1.0)}


def rate_text(r: dict) -> str:
    """A rate as the Rust tables show it: "88.0 % [84.9, 90.6]" (the interval in %)."""
    if r["rate"] is None:
        return f"- (none of {r['n']} trials ran)"
    return f"{100 * r['rate']:.1f} % [{100 * r['low']:.1f}, {100 * r['high']:.1f}] ({r['successes']} of {r['n']})"


def summarize(rows: list[dict]) -> dict:
    ok = [r for r in rows if not r.get("failure")]
    crossed = [r for r in ok if r.get("crossed") is not None]
    # A trial that failed to run is a failure, never a fall.
    falls = sum(1 for r in ok if r.get("fell") is True)
    return {
        "trials": len(rows),
        "failures": len(rows) - len(ok),
        "falls": falls,
        "crossed": sum(1 for r in crossed if r["crossed"]) if crossed else None,
        # The rates over the trials that ran, as `hyq run --seeds` gives them (no crossed
        # rate without a course).
        "no_fall_rate": wilson(len(ok) - falls, len(ok)),
        "crossed_rate": wilson(sum(1 for r in crossed if r["crossed"]), len(ok)) if crossed else None,
        # Over the runs with a speed (a run no longer than its settle time has none).
        "speed_mean": sum(speeds) / len(speeds) if (speeds := [r["speed_mean"] for r in ok if r.get("speed_mean") is not None]) else None,
        "seeds": sorted(r["seed"] for r in rows),
    }


def run_batch(seeds, args: dict, dask: str | None = None, workers: int = 2, on_row=None, client=None) -> list[dict]:
    """The rows of the seeds' trials, sorted by seed; `on_row(row)` as each ends. On Dask
    with `client`, else on a client of `dask` (a scheduler it cannot reach is Refused)."""
    if dask and client is None:
        with dask_client(dask, workers) as client:
            return run_batch(seeds, args, dask, workers, on_row, client)
    rows = []

    def done(row):
        rows.append(row)
        if on_row:
            on_row(row)

    if client is not None:
        import cloudpickle
        from dask.distributed import as_completed

        import hyq_vfa.batch as me
        import hyq_vfa.study as study

        # Workers need not have this package: its functions travel by value.
        cloudpickle.register_pickle_by_value(me)
        cloudpickle.register_pickle_by_value(study)
        bundle = Bundle(bundle_bytes())
        client.register_plugin(bundle)
        futures = {client.submit(shipped_trial, s, args, bundle.digest, pure=False, retries=1): s for s in seeds}
        for f in tqdm(as_completed(futures), total=len(futures), desc="trials", file=sys.stderr):
            try:
                done(f.result())
            except Exception as e:  # the trial's worker was lost twice
                done({"seed": futures[f], "failure": f"{type(e).__name__}: {e}"})
    else:
        with cf.ThreadPoolExecutor(max_workers=workers) as pool:  # each trial is its own process
            futures = {pool.submit(trial, s, args): s for s in seeds}
            for f in tqdm(cf.as_completed(futures), total=len(futures), desc="trials", file=sys.stderr):
                done(f.result())
    return sorted(rows, key=lambda r: r["seed"])


def scene_exists(scene: str) -> bool:
    """As `hyq run` finds it: a shipped scene by name, or an MJCF file."""
    if scene.endswith(".xml"):
        return pathlib.Path(scene).is_file()
    return (ROOT / "models" / "hyq" / "scenes" / f"{scene}.xml").is_file()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=positive_int, default=10)
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--scene", default="gap")
    ap.add_argument("--vx", type=float, default=0.5)
    ap.add_argument("--duration", type=positive_float, default=15.0)
    ap.add_argument("--correction", type=int, default=0, help="0 off, 1 CNN, 2 heuristics")
    ap.add_argument("--push", help="T,FX,FY,FZ,DURATION")
    ap.add_argument("--timeout", type=positive_float, default=600.0, help="per trial, s")
    ap.add_argument("--perception", choices=["camera", "exact"], default="camera",
                    help="the map's source: the robot's depth camera and its own map, or the exact terrain")
    ap.add_argument("--perception-noise", type=float, default=1.0, help="camera noise, x nominal")
    ap.add_argument("--drift", type=float, default=1.0, help="pose-estimate drift, x nominal")
    ap.add_argument("--dask", help="scheduler address, or 'local' for a LocalCluster; default: a local pool")
    ap.add_argument("--workers", type=positive_int, default=2)
    ap.add_argument("--out", default=str(ROOT / "out" / "batch"))
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    a = ap.parse_args(argv)
    try:
        return run(a, list(sys.argv[1:] if argv is None else argv))
    except Refused as e:
        print(f"batch: {e}", file=sys.stderr)
        return 2


def read_rows(journal: pathlib.Path) -> tuple[list[dict], int]:
    """The rows of an earlier run into the folder and how many bytes of the journal they
    fill. Only the last line can be cut by a kill: it is left out (its seed runs again); a
    bad line before whole rows is damage, which dropping would lose, so it is Refused."""
    text = journal.read_bytes() if journal.exists() else b""
    lines = [line + b"\n" for line in text.split(b"\n")]
    lines[-1] = lines[-1][:-1]  # what follows the last newline: b"" when the file ends whole
    if not lines[-1]:
        lines.pop()
    rows, kept = [], 0
    for n, line in enumerate(lines, 1):
        try:
            row = json.loads(line)
            why = None if isinstance(row, dict) and isinstance(row.get("seed"), int) else "no seed"
        except ValueError as e:  # not JSON, or not UTF-8
            why = str(e)
        if why is None and line.endswith(b"\n"):
            rows.append(row)
            kept += len(line)
        elif n < len(lines):
            raise Refused(f"{journal} line {n}: not a row ({why or 'no newline'}); the rows after it are whole: "
                          "mend or remove that line")
    return rows, kept


def run(a, argv: list) -> int:
    """The batch of the parsed arguments `a` (`argv` as given, for the record)."""
    out = pathlib.Path(a.out)
    args = {k: getattr(a, k) for k in ("scene", "vx", "duration", "correction", "push", "timeout", "perception",
                                       "perception_noise", "drift")}
    args["out"] = str(out)
    # A batch that cannot run stops before its first trial, and before it writes anything.
    if not scene_exists(a.scene):
        shipped = sorted(p.stem for p in (ROOT / "models" / "hyq" / "scenes").glob("*.xml") if p.stem != "world")
        raise Refused(f"no scene {a.scene!r} (a shipped scene, {', '.join(shipped)}, or an MJCF file)")
    record = {k: args[k] for k in IDENTITY}
    recorded = out / "batch.json"
    if recorded.exists():
        try:
            before = json.loads(recorded.read_text())
        except ValueError as e:
            raise Refused(f"{recorded} is not a batch's record ({e}); choose another --out")
        if {k: before.get(k) for k in IDENTITY} != record:
            differs = ", ".join(f"{k} {before.get(k)!r} there, {record[k]!r} here" for k in IDENTITY if before.get(k) != record[k])
            raise Refused(f"{out} holds another batch ({differs}); choose another --out")
    journal = out / "trials.jsonl"
    previous, kept = read_rows(journal)
    wanted = range(a.seed, a.seed + a.trials)
    have = {r["seed"] for r in previous}
    seeds = [k for k in wanted if k not in have]
    with dask_client(a.dask, a.workers) if a.dask else contextlib.nullcontext() as client:
        out.mkdir(parents=True, exist_ok=True)
        if not recorded.exists():
            recorded.write_text(json.dumps({**record, "argv": argv}, indent=2))
        if journal.exists() and journal.stat().st_size > kept:
            print(f"{journal}: dropping a cut last row ({journal.stat().st_size - kept} bytes)", file=sys.stderr)
            with journal.open("r+b") as j:  # the whole rows, as they were
                j.truncate(kept)
        print(f"{a.trials} trials from seed {a.seed}, {a.trials - len(seeds)} done before "
              f"({'dask ' + a.dask if a.dask else 'local pool'})", file=sys.stderr)
        with journal.open("a") as j:
            def keep(row):
                j.write(json.dumps(row) + "\n")
                j.flush()

            rows = run_batch(seeds, args, a.dask, a.workers, on_row=keep, client=client)
    rows = sorted([r for r in previous if r["seed"] in wanted] + rows, key=lambda r: r["seed"])
    s = {**record, **summarize(rows)}
    (out / "summary.json").write_text(json.dumps(s, indent=2))
    shown = {k: rate_text(v) if k.endswith("_rate") and v else v for k, v in s.items()}
    print(json.dumps(s) if a.json else "\n".join(f"{k:<16} {v}" for k, v in shown.items()))
    if rows and all(r.get("failure") for r in rows):
        print(f"batch: no trial ran; the first failure: {rows[0]['failure']}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
