"""The FMU in fmpy: validation, simulation without a plant, the Python closed loop and its
map against the Rust harness's, and batches on Dask."""
import json
import os
import pathlib
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from hyq_vfa import closed_loop

FMU = closed_loop.DEFAULT_FMU
ROOT = closed_loop.ROOT


@pytest.fixture(scope="module", autouse=True)
def packaged():
    """The packaged FMU holds the library cargo built last and the current resources."""
    assert FMU.is_file(), f"{FMU} missing: scripts/test.sh builds and packages it first"
    current = {"binaries/linux64/hyq_vfa.so": ROOT / "target" / "release" / "libhyq_vfa.so",
               "resources/hyq.urdf": ROOT / "models" / "hyq" / "hyq.urdf",
               "resources/cnn.safetensors": ROOT / "models" / "cnn" / "cnn.safetensors"}
    with zipfile.ZipFile(FMU) as z:
        for name, path in current.items():
            assert path.is_file() and z.read(name) == path.read_bytes(), \
                f"{FMU}'s {name} is not {path}: run `./target/release/hyq package` (scripts/test.sh does)"


def test_fmpy_validate_reports_no_problem():
    assert validate_fmu(str(FMU)) == []
    out = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(FMU)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_model_description_is_structured_and_documented():
    md = read_model_description(str(FMU))
    assert md.variableNamingConvention == "structured"
    assert md.defaultExperiment.stepSize == "0.001" or float(md.defaultExperiment.stepSize) == 0.001
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real" and v.name.startswith(("joint.", "base.position", "base.velocity")):
            assert v.unit, v.name


def test_fmpy_simulate_alone_runs_to_stop_time_with_standing_torques():
    res = simulate_fmu(str(FMU), stop_time=0.5, output_interval=0.001,
                       output=["joint.LF_KFE.torque", "joint.LH_KFE.torque", "estimate.trunk_height"])
    assert res["time"][-1] == pytest.approx(0.5)
    knee = res["joint.LF_KFE.torque"]
    assert np.all(np.isfinite(knee)) and np.all(np.abs(knee) <= 150)
    # Default inputs: standing pose, all feet in contact: the knees carry the weight.
    assert np.all(np.abs(knee) > 5)


def test_fmpy_command_line_simulate(tmp_path):
    out = tmp_path / "out.csv"
    r = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(FMU), "--stop-time", "0.1",
                        "--output-interval", "0.001", "--output-file", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    header = out.read_text().splitlines()[0]
    assert "joint.LF_KFE.torque" in header


def test_python_closed_loop_stands():
    r = closed_loop.run(scene="flat", duration=3.0)
    assert r["failure"] is None, r["failure"]
    assert not r["fell"]
    assert abs(r["trunk_height_mean"] - r["trunk_height_target"]) < 0.01
    assert r["roll_max_deg"] < 1 and r["pitch_max_deg"] < 1


@pytest.mark.parametrize("perception", ["exact", "camera"])
def test_rust_and_python_trot_the_gap_course_alike(tmp_path, perception):
    """One plant: `hyq run` (the built-in plant) and the Python loop (the two FMUs through
    fmpy) cross or fall alike, and their trunk paths agree to 1 mm, with the exact map and
    with the camera's (the same seeded noise and drift)."""
    out = tmp_path / "rust"
    r = subprocess.run([str(ROOT / "target/release/hyq"), "run", "--scene", "gap", "--vx", "0.5", "--duration", "15",
                        "--perception", perception, "--json", "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    rust = json.loads(r.stdout)
    log = np.genfromtxt(out / "log.csv", delimiter=",", names=True)
    py = closed_loop.run(scene="gap", duration=15.0, vx=0.5, record=True, perception=perception)
    assert py["failure"] is None, py["failure"]
    assert (py["crossed"], py["fell"]) == (rust["crossed"], rust["fell"]) == (True, False)
    rust_path = np.stack([log["base_x"], log["base_y"], log["base_z"]], axis=1)
    assert rust_path.shape == py["path"].shape
    assert np.abs(rust_path - py["path"]).max() < 1e-3


def test_python_closed_loop_trots_onto_the_pallet_with_corrections():
    r = closed_loop.run(scene="step", duration=3.5, vx=0.5, correction=2)
    assert r["failure"] is None, r["failure"]
    assert not r["fell"]
    assert r["distance"] > 1.2  # on the pallet
    # The map reached the FMU: near the pallet's edge the footholds were moved.
    assert r["max_correction"] > 0.01


def test_batch_on_a_local_dask_cluster_keeps_going_past_a_bad_trial(tmp_path):
    from hyq_vfa import batch

    args = {"scene": "flat", "vx": 0.5, "duration": 3.0, "correction": 0, "push": None, "timeout": 300,
            "out": str(tmp_path)}
    # Seed -1 is a trial the command line refuses; the good trials around it still run.
    rows = batch.run_batch([0, -1, 1], args, dask="local", workers=2)
    assert [r["seed"] for r in rows] == [-1, 0, 1]
    assert "-1" in rows[0]["failure"], rows[0]
    assert all(not r.get("failure") and not r["fell"] for r in rows[1:]), rows
    s = batch.summarize(rows)
    # The trial that could not run is a failure, not a fall.
    assert (s["trials"], s["failures"], s["falls"]) == (3, 1, 0), s
    # Reproducible: a trial is the same run as that seed's row of `hyq run --seeds`.
    out = tmp_path / "seeds"
    subprocess.run([str(batch.HYQ), "run", "--seeds", "2", "--vx", "0.5", "--duration", "3", "--set", "correction.mode=0",
                    "--out", str(out), "--json"],
                   check=True, capture_output=True, cwd=batch.ROOT)
    rows_cli = [json.loads(l) for l in (out / "runs.jsonl").read_text().splitlines()]
    assert [r["speed_mean"] for r in rows_cli] == [r["speed_mean"] for r in rows[1:]]


def test_a_batch_keeps_each_row_resumes_and_keeps_to_one_batch(tmp_path, capsys):
    from hyq_vfa import batch

    out = tmp_path / "b"
    base = ["--scene", "flat", "--duration", "1", "--perception", "exact", "--workers", "2", "--out", str(out)]
    rows = lambda: [json.loads(l) for l in (out / "trials.jsonl").read_text().splitlines()]
    # A batch that cannot run stops before its first trial and writes nothing.
    assert batch.main(["--trials", "2", "--scene", "no_such_scene", "--out", str(out)]) == 2
    assert not out.exists()
    assert batch.main(["--trials", "2"] + base) == 0
    first = rows()
    assert sorted(r["seed"] for r in first) == [0, 1] and not any(r.get("failure") for r in first), first
    record = json.loads((out / "batch.json").read_text())
    assert (record["scene"], record["correction"], record["perception"]) == ("flat", 0, "exact"), record
    # A row cut short by a kill is dropped and its seed runs again; rows done are not rerun.
    with (out / "trials.jsonl").open("a") as f:
        f.write('{"seed": 2, "fell"')
    capsys.readouterr()
    assert batch.main(["--trials", "3"] + base) == 0
    assert "2 done before" in capsys.readouterr().err
    again = rows()
    assert again[:2] == first and [r["seed"] for r in again[2:]] == [2], again
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["trials"], summary["failures"], summary["scene"]) == (3, 0, "flat"), summary
    # Another batch into the same folder is refused and changes nothing.
    assert batch.main(["--trials", "3", "--vx", "0.3"] + base) == 2
    assert "vx" in capsys.readouterr().err and rows() == again
    # A batch whose every trial fails to run exits 1 (its rows are failures, not falls).
    bad = tmp_path / "bad"
    assert batch.main(["--trials", "2", "--scene", "flat", "--duration", "1e20", "--out", str(bad)]) == 1
    assert json.loads((bad / "summary.json").read_text())["falls"] == 0


@pytest.fixture(scope="module")
def dask_cluster():
    from dask.distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True)
    yield cluster.scheduler_address
    cluster.close()


def test_bad_trials_on_a_dask_scheduler_are_rows_with_the_reason(tmp_path, dask_cluster):
    from hyq_vfa import batch

    args = {"scene": "no_such_scene", "vx": 0.5, "duration": 2.0, "correction": 0, "push": None, "timeout": 300,
            "out": str(tmp_path)}
    rows = batch.run_batch([3, 4], args, dask=dask_cluster, workers=2)
    assert [r["seed"] for r in rows] == [3, 4]
    assert all("no scene file" in r["failure"] for r in rows), rows
    # Arguments the trial cannot even turn into a command: a failed row on the worker, on
    # the local pool alike, never an exception that ends the batch.
    broken = {k: v for k, v in args.items() if k != "out"}
    for rows in (batch.run_batch([5], broken, dask=dask_cluster), batch.run_batch([5], broken)):
        assert rows == [{"seed": 5, "failure": "KeyError: 'out'"}]
    assert batch.summarize(rows)["failures"] == 1


def test_runs_in_an_independent_master_libcosim():
    """The Open Simulation Platform's libcosim (FMI Library underneath) imports and steps the FMU."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_step_size(step_size=1_000_000)  # 1 ms, in ns
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(FMU), instance_name="hyq"))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(slave_index=idx)}
    assert ex.simulate_until(target_time=100_000_000)  # 0.1 s
    knee = obs.last_real_values(slave_index=idx, variable_references=[refs["joint.LF_KFE.torque"]])[0]
    # The default inputs stand: the front knee carries weight, within the torque limit.
    assert 5 < abs(knee) <= 150


def test_bad_numbers_are_argument_errors_and_a_failed_loop_is_no_fall():
    from hyq_vfa import batch, closed_loop, cosim, ssp, study, trial_fmu

    for main, args in [(trial_fmu.main, ["--simulate", "nan"]), (closed_loop.main, ["--duration", "inf"]),
                       (cosim.main, ["--stop-time", "0"]), (ssp.main, ["--step", "-1"]),
                       (batch.main, ["--trials", "0"]), (batch.main, ["--workers", "0"]),
                       (study.main, ["studies/bench.toml", "--dask", "local", "--chunk", "0"])]:
        with pytest.raises(SystemExit) as e:
            main(args)
        assert e.value.code == 2, (main, args)
    # A loop that could not run (no such scene) is a failure, never a fall.
    r = closed_loop.run(scene="no_such_scene", duration=0.5)
    assert r["failure"] and r["fell"] is False, r
