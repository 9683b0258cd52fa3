"""The Python batch's bad input and its rates: a damaged row before whole ones is refused
(a last row a kill cut is dropped), an unreachable Dask scheduler is a one-line error with
exit code 2 (for the study driver too), and the summary gives the no-fall and crossed rates
with the Wilson intervals the Rust side computes."""
import json
import os
import subprocess
import sys

import pytest

from hyq_vfa import batch

ROOT = batch.ROOT


def test_batch_wilson_intervals_are_the_rust_rates():
    # Wilson (1927) at 5 of 10 and 10 of 10; no trial, no rate.
    r = batch.wilson(5, 10)
    assert (r["successes"], r["n"], r["rate"]) == (5, 10, 0.5)
    assert (r["low"], r["high"]) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert (batch.wilson(10, 10)["low"], batch.wilson(10, 10)["high"]) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert batch.wilson(0, 0) == {"successes": 0, "n": 0, "rate": None, "low": None, "high": None}
    assert batch.rate_text(batch.wilson(5, 10)) == "50.0 % [23.7, 76.3] (5 of 10)"
    # Over the trials that ran: a failed row is in neither count, and a scene with a course
    # has a crossed rate.
    rows = [{"seed": 0, "fell": False, "crossed": True}, {"seed": 1, "fell": True, "crossed": False},
            {"seed": 2, "failure": "it did not run"}]
    s = batch.summarize(rows)
    assert s["no_fall_rate"] == batch.wilson(1, 2) and s["crossed_rate"] == batch.wilson(1, 2), s
    assert batch.summarize([{"seed": 0, "fell": False, "crossed": None}])["crossed_rate"] is None


def test_a_batch_gives_the_rates_of_hyq_run_seeds(tmp_path):
    # The same seeds through `hyq run --seeds` and the batch: the same rates, to the bit.
    out = tmp_path / "b"
    common = ["--scene", "gap", "--duration", "1", "--perception", "exact"]
    assert batch.main(["--trials", "2", "--vx", "0.5", "--correction", "0", "--out", str(out)] + common) == 0
    s = json.loads((out / "summary.json").read_text())
    r = subprocess.run([str(batch.HYQ), "run", "--seeds", "2", "--vx", "0.5", "--set", "correction.mode=0",
                        "--no-logs", "--json", "--out", str(tmp_path / "seeds")] + common,
                       check=True, capture_output=True, text=True, cwd=ROOT)
    rust = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("no_fall_rate", "crossed_rate"):
        assert s[key] is not None and s[key]["n"] == 2, s
        assert s[key] == pytest.approx(rust[key], rel=1e-12), (key, s[key], rust[key])


def test_a_batch_refuses_a_damaged_row_and_drops_a_cut_last_one(tmp_path, capsys):
    out = tmp_path / "b"
    base = ["--scene", "flat", "--duration", "1", "--perception", "exact", "--workers", "2", "--out", str(out)]
    assert batch.main(["--trials", "2"] + base) == 0
    journal = out / "trials.jsonl"
    whole = journal.read_bytes()
    printed = capsys.readouterr().out
    assert "no_fall_rate     100.0 % [" in printed, printed
    # A bad line before whole rows is damage, not a kill's cut: refused, nothing dropped or rerun.
    journal.write_bytes(b'{"seed": 0, garbage\n' + whole)
    assert batch.main(["--trials", "3"] + base) == 2
    err = capsys.readouterr().err
    assert "line 1: not a row" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert journal.read_bytes() == b'{"seed": 0, garbage\n' + whole
    # A row that is JSON but no row (no seed) is refused too.
    journal.write_bytes(b"[]\n" + whole)
    assert batch.main(["--trials", "3"] + base) == 2
    assert "line 1: not a row (no seed)" in capsys.readouterr().err
    # A last line cut short by a kill is dropped, its seed run again, the whole rows kept as they were.
    journal.write_bytes(whole + b'{"seed": 2, "fe')
    assert batch.main(["--trials", "3"] + base) == 0
    assert "dropping a cut last row" in capsys.readouterr().err
    after = journal.read_bytes()
    assert after.startswith(whole) and [json.loads(l)["seed"] for l in after[len(whole):].splitlines()] == [2]


@pytest.mark.parametrize("module, args", [
    ("hyq_vfa.batch", ["--trials", "1", "--scene", "flat", "--duration", "1"]),
    ("hyq_vfa.study", ["studies/bench.toml", "--trials", "1"]),
])
def test_batch_and_study_on_an_unreachable_scheduler_end_in_one_line_and_exit_2(tmp_path, module, args):
    out = tmp_path / "out"
    # dask's connect time-out, shortened from its 30 s: the same failure, sooner.
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "3s"}
    r = subprocess.run([sys.executable, "-m", module, *args, "--dask", "tcp://127.0.0.1:1", "--out", str(out)],
                       capture_output=True, text=True, env=env, cwd=ROOT)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith(f"{module.split('.')[1]}: --dask tcp://127.0.0.1:1: "), r.stderr
    if module == "hyq_vfa.batch":
        assert not out.exists(), "the batch wrote nothing"
    else:
        assert not (out / "rows.jsonl").exists() or not (out / "rows.jsonl").read_text(), "no trial ran"
