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
that have no row yet) and OUT/summary.json. Exits 2 before the first trial on a scene that
does not exist or a folder of another batch, 1 when no trial ran.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import pathlib
import subprocess
import sys
import tempfile

from tqdm import tqdm

from hyq_vfa.study import Bundle, _die_with_parent, bundle_bytes, bundle_env, kill_group
from hyq_vfa.cli import positive_float, positive_int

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


def summarize(rows: list[dict]) -> dict:
    ok = [r for r in rows if not r.get("failure")]
    crossed = [r for r in ok if r.get("crossed") is not None]
    return {
        "trials": len(rows),
        "failures": len(rows) - len(ok),
        # A trial that failed to run is a failure, never a fall.
        "falls": sum(1 for r in ok if r.get("fell") is True),
        "crossed": sum(1 for r in crossed if r["crossed"]) if crossed else None,
        # Over the runs with a speed (a run no longer than its settle time has none).
        "speed_mean": sum(speeds) / len(speeds) if (speeds := [r["speed_mean"] for r in ok if r.get("speed_mean") is not None]) else None,
        "seeds": sorted(r["seed"] for r in rows),
    }


def run_batch(seeds, args: dict, dask: str | None = None, workers: int = 2, on_row=None) -> list[dict]:
    """The rows of the seeds' trials, sorted by seed; `on_row(row)` as each ends."""
    rows = []

    def done(row):
        rows.append(row)
        if on_row:
            on_row(row)

    if dask:
        import cloudpickle
        from dask.distributed import Client, LocalCluster, as_completed

        import hyq_vfa.batch as me
        import hyq_vfa.study as study

        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True) if dask == "local" else None
        client = Client(cluster if cluster else dask)
        try:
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
        finally:
            client.close()
            if cluster:
                cluster.close()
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
    out = pathlib.Path(a.out)
    args = {k: getattr(a, k) for k in ("scene", "vx", "duration", "correction", "push", "timeout", "perception",
                                       "perception_noise", "drift")}
    args["out"] = str(out)
    # A batch that cannot run stops before its first trial.
    if not scene_exists(a.scene):
        shipped = sorted(p.stem for p in (ROOT / "models" / "hyq" / "scenes").glob("*.xml") if p.stem != "world")
        print(f"batch: no scene {a.scene!r} (a shipped scene, {', '.join(shipped)}, or an MJCF file)", file=sys.stderr)
        return 2
    record = {k: args[k] for k in IDENTITY}
    out.mkdir(parents=True, exist_ok=True)
    recorded = out / "batch.json"
    if recorded.exists():
        before = json.loads(recorded.read_text())
        if {k: before.get(k) for k in IDENTITY} != record:
            differs = ", ".join(f"{k} {before.get(k)!r} there, {record[k]!r} here" for k in IDENTITY if before.get(k) != record[k])
            print(f"batch: {out} holds another batch ({differs}); choose another --out", file=sys.stderr)
            return 2
    else:
        recorded.write_text(json.dumps({**record, "argv": list(sys.argv[1:] if argv is None else argv)}, indent=2))
    # The rows of an earlier run into this folder (a line cut short by a kill is dropped, and
    # its seed runs again).
    journal = out / "trials.jsonl"
    previous = []
    for line in journal.read_text().splitlines() if journal.exists() else []:
        try:
            previous.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    journal.write_text("".join(json.dumps(r) + "\n" for r in previous))
    wanted = range(a.seed, a.seed + a.trials)
    have = {r["seed"] for r in previous}
    seeds = [k for k in wanted if k not in have]
    print(f"{a.trials} trials from seed {a.seed}, {a.trials - len(seeds)} done before "
          f"({'dask ' + a.dask if a.dask else 'local pool'})", file=sys.stderr)
    with journal.open("a") as j:
        def keep(row):
            j.write(json.dumps(row) + "\n")
            j.flush()

        rows = run_batch(seeds, args, a.dask, a.workers, on_row=keep)
    rows = sorted([r for r in previous if r["seed"] in wanted] + rows, key=lambda r: r["seed"])
    s = {**record, **summarize(rows)}
    (out / "summary.json").write_text(json.dumps(s, indent=2))
    print(json.dumps(s) if a.json else "\n".join(f"{k:<16} {v}" for k, v in s.items()))
    if rows and all(r.get("failure") for r in rows):
        print(f"batch: no trial ran; the first failure: {rows[0]['failure']}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
