"""The whole trial in FMI masters: the plant FMU alone in fmpy (on a machine with nothing
installed: libmujoco ships inside it), the container FMU under fmpy's simulate, and the SSP
as fmpy's SSP reader sees it."""
import os
import pathlib
import shutil
import subprocess
import sys
import zipfile

import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.ssp.simulation import add_path, simulate_ssp
from fmpy.ssp.ssd import find_components, get_connections, read_ssd
from fmpy.validation import validate_fmu

ROOT = pathlib.Path(__file__).resolve().parents[2]
FMUS = ROOT / "target" / "fmu"
PLANT, CONTROLLER, SSP, PACKED_SSP, TRIAL = (FMUS / n for n in ("hyq_plant.fmu", "hyq_vfa.fmu", "hyq_trial.ssp",
                                                                 "hyq_trial_packed.ssp", "hyq_trial.fmu"))


@pytest.fixture(scope="module", autouse=True)
def packaged():
    """The packaged plant holds the library cargo built last; the SSP and the container hold
    the packaged FMUs."""
    for f in (PLANT, CONTROLLER, SSP, PACKED_SSP, TRIAL):
        assert f.is_file(), f"{f} missing: scripts/setup.sh packages it (hyq package, python -m hyq_vfa.trial_fmu)"
    with zipfile.ZipFile(PLANT) as z:
        assert z.read("binaries/linux64/hyq_plant.so") == (ROOT / "target/release/libhyq_plant.so").read_bytes(), \
            "run `./target/release/hyq package`"
    for ssp in (SSP, PACKED_SSP):
        with zipfile.ZipFile(ssp) as z:
            assert z.read("resources/hyq_plant.fmu") == PLANT.read_bytes() and z.read("resources/hyq_vfa.fmu") == CONTROLLER.read_bytes()
    with zipfile.ZipFile(TRIAL) as z:
        assert z.read("resources/hyq_plant/binaries/linux64/hyq_plant.so") == (ROOT / "target/release/libhyq_plant.so").read_bytes(), \
            "run `.venv/bin/python -m hyq_vfa.trial_fmu`"


@pytest.mark.parametrize("fmu", [PLANT, TRIAL], ids=["plant", "container"])
def test_fmpy_validate_reports_no_problem(fmu):
    assert validate_fmu(str(fmu)) == []


def test_the_plant_runs_with_nothing_installed(tmp_path):
    """No LD_LIBRARY_PATH, no .mujoco: the plant's library finds the libmujoco beside it."""
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp")}
    csv = tmp_path / "plant.csv"
    out = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(PLANT), "--stop-time", "0.3",
                          "--output-interval", "0.01", "--output-variables", "base.position.z", "trial.fell",
                          "--output-file", str(csv)], capture_output=True, text=True, env=env, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    # Without torques HyQ sags from its drop height.
    last = csv.read_text().strip().splitlines()[-1].split(",")
    assert float(last[1]) < 0.6, last


def test_the_container_trots_the_gap_course_by_its_default_experiment():
    """fmpy simulate on the container alone: its parameters' defaults are the trial's."""
    r = simulate_fmu(str(TRIAL), stop_time=3.0, output_interval=0.01)
    assert r["base.position.x"][-1] > 0.8, r["base.position.x"][-1]  # about 0.5 m/s after the start
    assert not r["trial.fell"].any()
    assert abs(r["base.position.y"][-1]) < 0.1
    assert r["base.position.z"].min() > 0.45


def test_the_container_carries_the_map_as_its_reals_would(tmp_path):
    """The shipped container moves the map as map.packed; one built with the Reals takes the
    same steps, past the pallet's edge, where the correction needs the map."""
    from hyq_vfa import trial_fmu

    reals = trial_fmu.build(CONTROLLER, PLANT, tmp_path / "reals.fmu", "reals")
    a, b = (simulate_fmu(str(f), stop_time=4.0, output_interval=0.01) for f in (TRIAL, reals))
    assert a["base.position.x"][-1] > 1.5, a["base.position.x"][-1]
    for k in ("base.position.x", "base.position.y", "base.position.z"):
        assert (a[k] == b[k]).all(), k


@pytest.mark.parametrize("ssp", [SSP, PACKED_SSP], ids=["reals", "packed"])
def test_fmpy_reads_every_connection_of_the_ssp(ssp):
    """Every plant output the controller takes by name, and every torque: the map as its
    Reals in hyq_trial.ssp, as the one String map.packed in hyq_trial_packed.ssp."""
    ssd = read_ssd(str(ssp))
    add_path(ssd.system)
    components = {c.name: c for c in find_components(ssd.system)}
    assert set(components) == {"controller", "plant"}
    plant = read_model_description(str(PLANT))
    controller = read_model_description(str(CONTROLLER))
    map_reals = {v.name for v in controller.modelVariables if v.type == "Real" and v.name.startswith("map.")}
    carried_elsewhere = {"map.packed"} if ssp == SSP else map_reals
    inputs = {v.name for v in controller.modelVariables if v.causality == "input"} - carried_elsewhere
    plant_to_controller = {v.name for v in plant.modelVariables if v.causality == "output" and v.name in inputs}
    torques = {v.name for v in controller.modelVariables if v.causality == "output" and v.name.endswith(".torque")}
    connections = get_connections(ssd.system)
    assert len(connections) == len(plant_to_controller) + len(torques)
    assert {(a.parent.name, a.name, b.parent.name, b.name) for a, b in connections} == \
        {("plant", n, "controller", n) for n in plant_to_controller} | {("controller", n, "plant", n) for n in torques}


def test_fmpy_ssp_runs_the_trial_with_the_ssps_bindings():
    """fmpy's own SSP master: zeros to every input before any output is read (the controller
    answers that step with zero torques and a warning), then HyQ stands and starts its trot."""
    from hyq_vfa import ssp

    names = {p.name: p.value for p in ssp.bindings(SSP).parameters}
    assert names["controller.command.velocity.x"] == 0.5 and names["controller.command.trot"] is True
    r = ssp.run(SSP, stop_time=0.3, step=0.001)
    assert r["steps"] >= 300 and not r["fell"], r
    assert r["z"] > 0.5 and r["x"] > 0.005, r  # up, and moving off


def without_plant(ssp, tmp_path):
    """A copy of `ssp` that lacks the plant FMU."""
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(broken, "w") as dst:
        for info in src.infolist():
            if info.filename != "resources/hyq_plant.fmu":
                dst.writestr(info, src.read(info))
    return broken


def test_an_ssp_whose_fmu_is_missing_fails_in_the_master_with_that_reason(tmp_path):
    broken = without_plant(SSP, tmp_path)
    with pytest.raises(Exception) as e:
        simulate_ssp(str(broken), stop_time=0.01, step_size=0.001)
    assert "hyq_plant.fmu" in str(e.value)


def test_libcosim_runs_the_packed_ssp_and_the_map_as_reals_alike():
    """OSP libcosim: its own SSP reader on hyq_trial_packed.ssp (the map as map.packed, the
    bindings of the default experiment), and the two FMUs as local slaves wired here as
    hyq_trial.ssp is, the map as 5,123 Reals. HyQ trots off, the controller judged templates
    on a map that reached it (with none, no cell is safe), and both wirings take the same steps."""
    from hyq_vfa import cosim

    packed = cosim.run(stop_time=3.0)
    reals = cosim.run(CONTROLLER, PLANT, stop_time=3.0, wiring="reals")
    assert reals["connections"] == len(get_connections(read_ssd(str(SSP)).system))
    for r in (packed, reals):
        assert not r["fell"] and r["x"] > 0.8 and r["z"] > 0.45, r
        assert any(r["safe"]), r
    assert [packed[k] for k in "xyz"] == [reals[k] for k in "xyz"]


def test_a_packed_ssp_whose_fmu_is_missing_fails_in_libcosim_with_that_reason(tmp_path):
    from hyq_vfa import cosim

    broken = without_plant(PACKED_SSP, tmp_path)
    with pytest.raises(RuntimeError, match="hyq_plant.fmu"):
        cosim.run(stop_time=0.01, ssp=broken)
