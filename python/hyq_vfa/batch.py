"""Monte-Carlo batches of closed-loop trials: each trial is one seeded `hyq run`
(the Rust harness: FMU + MuJoCo), run in parallel on this machine or on a Dask cluster.
A trial that fails (crash, error, time-out) is a row with its failure, never the end of
the batch.

    python -m hyq_vfa.batch --trials 20 --scene gap --vx 0.5 --duration 15 --correction 2
    python -m hyq_vfa.batch --trials 200 --dask tcp://scheduler:8786 ...   # a cluster
    python -m hyq_vfa.batch --trials 8 --dask local --workers 2 ...        # Dask on this machine

On a cluster every worker needs this repository (built: target/release/hyq and the
packaged FMU) at the same path, e.g. on a shared file system.
Writes OUT/trials.jsonl (one row per trial) and OUT/summary.json.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import pathlib
import subprocess
import sys

from tqdm import tqdm

ROOT = pathlib.Path(__file__).resolve().parents[2]
HYQ = ROOT / "target" / "release" / "hyq"


def trial(seed: int, args: dict) -> dict:
    """One seeded run of the harness; its JSON summary, or the failure."""
    try:
        # Inside the try: bad arguments fail this trial, not the batch.
        cmd = [str(HYQ), "run", "--json", "--seed", str(seed), "--scene", args["scene"],
               "--duration", str(args["duration"]), "--vx", str(args["vx"]),
               "--out", str(pathlib.Path(args["out"]) / f"seed{seed}"),
               "--set", f"correction.mode={args['correction']}"]
        if args.get("push"):
            cmd += ["--push", args["push"]]
        # The map's source, as `hyq run` takes it (its default: the camera).
        if args.get("perception"):
            cmd += ["--perception", args["perception"], "--perception-noise", str(args.get("perception_noise", 1.0)),
                    "--drift", str(args.get("drift", 1.0))]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=args["timeout"], cwd=ROOT)
        if r.returncode != 0:
            return {"seed": seed, "failure": (r.stderr.strip() or f"exit code {r.returncode}")[-500:]}
        return json.loads(r.stdout.strip().splitlines()[-1])
    except Exception as e:  # bad arguments, time-out, unreadable output, missing binary
        return {"seed": seed, "failure": f"{type(e).__name__}: {e}"}


def summarize(rows: list[dict]) -> dict:
    ok = [r for r in rows if not r.get("failure")]
    crossed = [r for r in ok if r.get("crossed") is not None]
    return {
        "trials": len(rows),
        "failures": len(rows) - len(ok),
        # A trial that failed to run is a failure, never a fall.
        "falls": sum(1 for r in ok if r.get("fell") is True),
        "crossed": sum(1 for r in crossed if r["crossed"]) if crossed else None,
        "speed_mean": sum(r["speed_mean"] for r in ok) / len(ok) if ok else None,
        "seeds": sorted(r["seed"] for r in rows),
    }


def run_batch(seeds, args: dict, dask: str | None = None, workers: int = 2) -> list[dict]:
    rows = []
    if dask:
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True) if dask == "local" else None
        client = Client(cluster if cluster else dask)
        try:
            futures = [client.submit(trial, s, args, pure=False) for s in seeds]
            for f in tqdm(as_completed(futures), total=len(futures), desc="trials", file=sys.stderr):
                try:
                    rows.append(f.result())
                except Exception as e:  # a worker lost mid-trial
                    rows.append({"seed": seeds[futures.index(f)], "failure": f"{type(e).__name__}: {e}"})
        finally:
            client.close()
            if cluster:
                cluster.close()
    else:
        with cf.ThreadPoolExecutor(max_workers=workers) as pool:  # each trial is its own process
            futures = {pool.submit(trial, s, args): s for s in seeds}
            for f in tqdm(cf.as_completed(futures), total=len(futures), desc="trials", file=sys.stderr):
                rows.append(f.result())
    return sorted(rows, key=lambda r: r["seed"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--scene", default="gap")
    ap.add_argument("--vx", type=float, default=0.5)
    ap.add_argument("--duration", type=float, default=15.0)
    ap.add_argument("--correction", type=int, default=0, help="0 off, 1 CNN, 2 heuristics")
    ap.add_argument("--push", help="T,FX,FY,FZ,DURATION")
    ap.add_argument("--timeout", type=float, default=600.0, help="per trial, s")
    ap.add_argument("--perception", choices=["camera", "exact"], default="camera",
                    help="the map's source: the robot's depth camera and its own map, or the exact terrain")
    ap.add_argument("--perception-noise", type=float, default=1.0, help="camera noise, x nominal")
    ap.add_argument("--drift", type=float, default=1.0, help="pose-estimate drift, x nominal")
    ap.add_argument("--dask", help="scheduler address, or 'local' for a LocalCluster; default: a local pool")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "out" / "batch"))
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    a = ap.parse_args(argv)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    args = {k: getattr(a, k) for k in ("scene", "vx", "duration", "correction", "push", "timeout", "perception",
                                       "perception_noise", "drift")}
    args["out"] = str(out)
    print(f"{a.trials} trials from seed {a.seed} ({'dask ' + a.dask if a.dask else 'local pool'})", file=sys.stderr)
    rows = run_batch(list(range(a.seed, a.seed + a.trials)), args, a.dask, a.workers)
    (out / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    s = summarize(rows)
    (out / "summary.json").write_text(json.dumps(s, indent=2))
    print(json.dumps(s) if a.json else "\n".join(f"{k:<12} {v}" for k, v in s.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
