"""A study (`hyq study FILE`, studies/*.toml) run on Dask: the same trials, the same rows.

    python -m hyq_vfa.study studies/gap.toml --dask local --workers 2
    python -m hyq_vfa.study studies/gap.toml --dask tcp://scheduler:8786 --trials 1000

Workers need nothing but Python with dask: the client packs a bundle (the `hyq` runner,
libmujoco, the packaged FMU, the robot model) and a worker plugin unpacks it into each
worker's own directory; a task runs a chunk of trials through the bundle's runner
(`hyq study FILE --worker`, one trial per line) in a process group of its own that dies
with its trial (PR_SET_PDEATHSIG) and is killed past the time-out. Trial k's sample
depends only on (seed, k), so the rows equal those of `hyq study` on this machine.

The output folder is the one `hyq study` uses: `hyq study --report` checks and records the
study before the first trial (a study that cannot run stops there, exit 1) and writes the
Parquet rows, the summary and the plots after the last; rows.jsonl gets each row as its
chunk ends, and a rerun goes on where the last one stopped (rows done are not rerun).
"""
from __future__ import annotations

import argparse
import contextlib
import ctypes
import hashlib
import io
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import threading
import zipfile

from distributed.diagnostics.plugin import WorkerPlugin
from hyq_vfa.cli import Refused, positive_float, positive_int

ROOT = pathlib.Path(__file__).resolve().parents[2]
HYQ = ROOT / "target" / "release" / "hyq"
FMU = ROOT / "target" / "fmu" / "hyq_vfa.fmu"


def bundle_bytes(root: pathlib.Path = ROOT) -> bytes:
    """The runner and what it reads, as a zip: bin/hyq, lib/libmujoco.so*, hyq_vfa.fmu,
    models/hyq (the robot and the shared world; studies generate their scenes)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(root / "target" / "release" / "hyq", "bin/hyq")
        z.write(root / "target" / "fmu" / "hyq_vfa.fmu", "hyq_vfa.fmu")
        for lib in sorted((root / ".mujoco").glob("libmujoco.so*")):
            z.write(lib.resolve(), f"lib/{lib.name}")
        models = root / "models" / "hyq"
        for f in sorted(models.rglob("*")):
            if f.is_file():
                z.write(f, f"models/hyq/{f.relative_to(models)}")
    return buf.getvalue()


class Bundle(WorkerPlugin):
    """A Dask worker plugin: unpacks the bundle into the worker's local directory."""

    name = "hyq-bundle"

    def __init__(self, data: bytes):
        self.data = data
        self.digest = hashlib.sha256(data).hexdigest()[:16]

    def setup(self, worker):
        target = pathlib.Path(worker.local_directory) / f"hyq-{self.digest}"
        if not (target / "bin" / "hyq").is_file():
            tmp = pathlib.Path(tempfile.mkdtemp(dir=worker.local_directory))
            with zipfile.ZipFile(io.BytesIO(self.data)) as z:
                z.extractall(tmp)
            (tmp / "bin" / "hyq").chmod(0o755)
            tmp.rename(target)

    def teardown(self, worker):
        pass


def bundle_env(bundle: pathlib.Path) -> dict:
    """The environment for the bundle's `hyq`: its libmujoco first, no checkout's paths."""
    env = {k: v for k, v in os.environ.items() if k not in ("HYQ_ROOT", "HYQ_FMU")}
    env["LD_LIBRARY_PATH"] = str(bundle / "lib") + os.pathsep + env.get("LD_LIBRARY_PATH", "")
    return env


@contextlib.contextmanager
def dask_client(dask: str, workers: int = 2, cluster_kwargs: dict | None = None):
    """A client of the Dask scheduler at address `dask`, or of a LocalCluster of `workers`
    processes ('local'), closed on leaving. A scheduler it cannot reach within dask's
    connect time-out (distributed.comm.timeouts.connect, 30 s) is Refused."""
    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, **(cluster_kwargs or {})) \
        if dask == "local" else None
    try:
        try:
            client = Client(cluster if cluster else dask)
        except (OSError, ValueError, TypeError) as e:  # unreachable, or not an address
            raise Refused(f"--dask {dask}: {e}") from None
        try:
            yield client
        finally:
            client.close()
    finally:
        if cluster:
            cluster.close()


def kill_group(proc) -> None:
    """Kill a child started with `_die_with_parent` and everything it started, and reap it."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def _die_with_parent():
    """In the child before exec: a process group of its own, SIGKILL when the parent dies."""
    os.setpgrp()
    libc = ctypes.CDLL(None, use_errno=True)
    PR_SET_PDEATHSIG = 1
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


class Runner:
    """The bundle's `hyq study --worker`: one trial per request, restarted after a crash or
    a time-out (its whole process group killed)."""

    def __init__(self, bundle: pathlib.Path, study_file: pathlib.Path, trials: int):
        self.cmd = [str(bundle / "bin" / "hyq"), "--root", str(bundle), "study", str(study_file), "--worker",
                    "--trials", str(trials), "--fmu", str(bundle / "hyq_vfa.fmu")]
        self.env = bundle_env(bundle)
        self.proc = None

    def _start(self):
        self.proc = subprocess.Popen(self.cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=self.env, cwd=tempfile.gettempdir(), preexec_fn=_die_with_parent)
        self.stderr = []
        threading.Thread(target=self._drain_stderr, args=(self.proc,), daemon=True).start()

    def _drain_stderr(self, proc):
        for line in proc.stderr:
            self.stderr = (self.stderr + [line.strip()])[-5:]

    def kill(self):
        if self.proc is not None:
            kill_group(self.proc)
            self.proc = None

    def run(self, k: int, mode: str, timeout: float) -> str | None:
        """The row of trial k in mode (the runner's JSON line, kept verbatim so that its
        numbers stay the runner's), or None with self.why set."""
        if self.proc is None:
            self._start()
        result: list = []
        try:
            self.proc.stdin.write(f"{k} {mode}\n")
            self.proc.stdin.flush()
        except OSError as e:
            self.why = f"the worker took no trial: {e}"
            self.kill()
            return None
        reader = threading.Thread(target=lambda: result.append(self.proc.stdout.readline()), daemon=True)
        reader.start()
        reader.join(timeout)
        if reader.is_alive():
            self.kill()
            self.why = f"timed out after {timeout:.0f} s"
            return None
        line = result[0] if result else ""
        if not line:
            self.proc.wait()
            self.why = f"the trial's process died: exit status {self.proc.returncode}: {' | '.join(self.stderr)}"
            self.proc = None
            return None
        return line.strip()

    def close(self):
        if self.proc is not None:
            self.proc.stdin.close()
            self.proc.wait()
            self.proc = None


def run_chunk(digest: str, study_text: str, trials: int, jobs: list, timeout: float) -> dict:
    """A Dask task: the rows of (trial, mode) jobs through the worker's bundle (a job that
    fails to run is marked with its reason), and where the bundle was."""
    from distributed import get_worker

    bundle = pathlib.Path(get_worker().local_directory) / f"hyq-{digest}"
    if not (bundle / "bin" / "hyq").is_file():
        raise RuntimeError(f"this worker has no bundle {digest}")
    with tempfile.TemporaryDirectory() as d:
        study_file = pathlib.Path(d) / "study.toml"
        study_file.write_text(study_text)
        runner = Runner(bundle, study_file, trials)
        rows = []
        try:
            for k, mode in jobs:
                row = runner.run(k, mode, timeout)
                rows.append(row if row is not None else {"trial": k, "mode": mode, "failed": runner.why})
        finally:
            runner.kill()
    return {"bundle": str(bundle), "rows": rows}


def report(study: pathlib.Path, out: pathlib.Path, trials: int | None) -> dict:
    """`hyq study --report`: check and record the study, summarise the rows there."""
    cmd = [str(HYQ), "study", str(study), "--out", str(out), "--resume", "--report", "--json"]
    if trials:
        cmd += ["--trials", str(trials)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"hyq study: {r.stderr.strip()}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def run_study(study: pathlib.Path, out: pathlib.Path, dask: str, workers: int = 2, trials: int | None = None,
              chunk: int = 4, timeout: float = 600.0, cluster_kwargs: dict | None = None) -> dict:
    from dask.distributed import as_completed

    out.mkdir(parents=True, exist_ok=True)
    first = report(study, out, trials)  # stops here on a study that cannot run
    n = first["trials"]
    modes = [m["mode"] for m in first["modes"]]
    rows_path = out / "rows.jsonl"
    done = set()
    for line in rows_path.read_text().splitlines() if rows_path.exists() else []:
        r = json.loads(line)
        done.add((r["trial"], r["mode"]))
    jobs = [(k, m) for k in range(n) for m in modes if (k, m) not in done]
    chunks = [jobs[i:i + chunk] for i in range(0, len(jobs), chunk)]
    print(f"study {first['study']}: {len(jobs)} trial runs to do in {len(chunks)} tasks on dask {dask}", file=sys.stderr)
    with dask_client(dask, workers, cluster_kwargs) as client:
        import cloudpickle
        import hyq_vfa.study as me

        # Workers need not have this package: its functions travel by value.
        cloudpickle.register_pickle_by_value(me)
        bundle = Bundle(bundle_bytes())
        client.register_plugin(bundle)
        text = study.read_text()
        bundles = set()
        futures = {client.submit(run_chunk, bundle.digest, text, n, c, timeout, pure=False, retries=1): c for c in chunks}
        from tqdm import tqdm

        with rows_path.open("a") as journal:
            for f in tqdm(as_completed(futures), total=len(futures), desc="tasks", file=sys.stderr):
                try:
                    result = f.result()
                    bundles.add(result["bundle"])
                    got = result["rows"]
                except Exception as e:  # the task's worker was lost twice
                    got = [{"trial": k, "mode": m, "failed": f"{type(e).__name__}: {e}"} for k, m in futures[f]]
                lost = failed_rows(study, n, [(r["trial"], r["mode"], r["failed"]) for r in got if isinstance(r, dict)])
                for line in [r for r in got if isinstance(r, str)] + lost:
                    journal.write(line + "\n")
                journal.flush()
    return {**report(study, out, trials), "bundles": sorted(bundles)}


def failed_rows(study: pathlib.Path, trials: int, failures: list) -> list:
    """The study's own rows (JSON lines) for runs that produced none (the sample's factors,
    outcome failed, the reason), from the local runner; no trial is run."""
    if not failures:
        return []
    lines = "".join(f"{k} {m} failed {' '.join(str(why).split())}\n" for k, m, why in failures)
    r = subprocess.run([str(HYQ), "study", str(study), "--worker", "--trials", str(trials)], input=lines,
                       capture_output=True, text=True, check=True)
    return r.stdout.splitlines()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study", type=pathlib.Path)
    ap.add_argument("--dask", required=True, help="scheduler address, or 'local' for a LocalCluster")
    ap.add_argument("--workers", type=positive_int, default=2, help="worker processes of a local cluster")
    ap.add_argument("--trials", type=positive_int)
    ap.add_argument("--chunk", type=positive_int, default=4, help="trial runs per task")
    ap.add_argument("--timeout", type=positive_float, default=600.0, help="per trial run, s")
    ap.add_argument("--out", type=pathlib.Path)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    name = a.study.stem
    out = a.out or ROOT / "out" / "study" / name
    try:
        s = run_study(a.study, out, a.dask, a.workers, a.trials, a.chunk, a.timeout)
    except Refused as e:
        print(f"study: {e}", file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(s))
    else:
        print((out / "summary.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
