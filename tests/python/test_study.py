"""Studies on Dask: a LocalCluster of 2 worker processes started in another working
directory runs a study with only what the client ships, and its rows are those of
`hyq study` on this machine."""
import json
import pathlib
import subprocess

from hyq_vfa import study

STUDY = """
name = "dask"
seed = 11
trials = 2
modes = ["off", "cnn"]
duration = 2.5
[course]
family = "mixed"
friction = [0.6, 1.0]
[robot]
payload_kg = [0, 8]
"""

# What must agree between two runs of the same trial (timings differ).
SAME = ("trial", "mode", "family", "outcome", "reason", "factors", "duration", "simulated", "progress_m",
        "course_length", "speed_mean", "roll_max_deg", "pitch_max_deg")


def rows(out: pathlib.Path) -> dict:
    got = [json.loads(line) for line in (out / "rows.jsonl").read_text().splitlines()]
    keyed = {(r["trial"], r["mode"]): {k: r[k] for k in SAME} for r in got}
    assert len(keyed) == len(got), "a trial was run twice"
    return keyed


def test_a_study_on_dask_equals_the_local_study(tmp_path, monkeypatch):
    file = tmp_path / "dask.toml"
    file.write_text(STUDY)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    scratch = tmp_path / "dask-workers"
    s = study.run_study(file, tmp_path / "on-dask", "local", workers=2, chunk=1,
                        cluster_kwargs={"local_directory": str(scratch)})
    assert [(m["mode"], m["rows"], m["failed"]) for m in s["modes"]] == [("off", 2, 0), ("cnn", 2, 0)], s
    # The workers ran the bundle they were sent, unpacked in their own directories.
    assert s["bundles"] and all(b.startswith(str(scratch)) for b in s["bundles"]), s["bundles"]
    assert (tmp_path / "on-dask" / "rows.parquet").is_file()
    subprocess.run([str(study.HYQ), "study", str(file), "--out", str(tmp_path / "here"), "--json"],
                   check=True, capture_output=True)
    assert rows(tmp_path / "on-dask") == rows(tmp_path / "here")
    # A second run into the same folder finds every trial done and runs none.
    again = study.run_study(file, tmp_path / "on-dask", "local", workers=2)
    assert again["modes"] == s["modes"] and again["bundles"] == []
    assert len((tmp_path / "on-dask" / "rows.jsonl").read_text().splitlines()) == 4


def test_a_study_that_cannot_run_stops_before_dask_starts(tmp_path):
    file = tmp_path / "bad.toml"
    file.write_text(STUDY.replace('"cnn"', '"blind"'))
    try:
        study.run_study(file, tmp_path / "out", "local")
    except SystemExit as e:
        assert "unknown mode 'blind'" in str(e)
    else:
        raise AssertionError("a study with an unknown mode ran")
    assert not (tmp_path / "out" / "rows.jsonl").exists()
