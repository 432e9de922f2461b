"""The job runner on its own: the store skips what is done, a failing job is reported with its
seed and rerun command while the others are kept, keys follow what decides a result."""
import json

import numpy as np
import pytest

from harness.cli import main
from harness.jobs import Backend, Job, JobsFailed, run_jobs
from harness.jobs.identity import job_key
from harness.jobs.store import JobStore, round_trip

CALLS = []


def square(x):
    CALLS.append(x)
    if x < 0:
        raise ValueError(f"negative {x}")
    return {"x": x, "square": np.array([x * x], dtype=np.int64), "pair": (x, 0.1 * x)}


def _jobs(values):
    return [Job(f"sq-{v}", v, {"v": v}, seed=v, rerun=f"square {v}") for v in values]


def test_a_rerun_runs_only_the_jobs_not_in_the_store(tmp_path):
    store = JobStore(tmp_path / "jobs")
    CALLS.clear()
    first = run_jobs(square, _jobs([1, 2]), store=store)
    assert CALLS == [1, 2]
    again = run_jobs(square, _jobs([1, 2, 3]), store=store)
    assert CALLS == [1, 2, 3]  # 1 and 2 came from the store
    assert [(r["x"], r["square"].tolist(), r["pair"]) for r in again[:2]] == \
        [(r["x"], r["square"].tolist(), r["pair"]) for r in first]
    np.testing.assert_array_equal(again[2]["square"], [9])
    assert again[2]["square"].dtype == np.int64 and again[2]["pair"] == [3, 0.30000000000000004]
    assert sorted(p.name for p in store.folder.iterdir()) == ["sq-1.json", "sq-2.json", "sq-3.json"]
    assert json.loads(store.path("sq-3").read_text())["identity"] == {"v": 3}


def test_a_fresh_result_is_given_as_the_store_would_give_it_back():
    result = square(4)
    back = round_trip(result)
    assert back["pair"] == [4, 0.4] and isinstance(back["square"], np.ndarray)
    CALLS.clear()
    assert run_jobs(square, _jobs([4]))[0]["pair"] == [4, 0.4]


def test_a_failing_job_is_reported_with_seed_and_rerun_and_the_others_are_kept(tmp_path, capsys):
    store = JobStore(tmp_path / "jobs")
    with pytest.raises(JobsFailed) as failed:
        run_jobs(square, _jobs([5, -7, 6]), store=store)
    assert [f.job.key for f in failed.value.failures] == ["sq--7"]
    err = capsys.readouterr().err
    assert "job sq--7 (seed -7) failed: ValueError: negative -7" in err
    assert "rerun it alone: square -7" in err
    assert sorted(p.name for p in store.folder.iterdir()) == ["sq-5.json", "sq-6.json"]


def test_keys_differ_by_what_decides_the_result():
    base = {"kind": "suture", "seed": 3, "skill": "novice", "controller": "ciac", "model": "ab"}
    key = job_key("x", base)
    assert key == job_key("x", dict(reversed(base.items())))  # order does not matter
    assert all(job_key("x", {**base, k: "other"}) != key for k in base)


@pytest.mark.parametrize("argv, message", [
    (["study", "reaching", "--participants", "1", "--cluster", "local:0"], "--cluster local:0: expected local:N"),
    (["study", "reaching", "--participants", "1", "--cluster", "local:two"], "--cluster local:two"),
    (["study", "reaching", "--participants", "1", "--jobs", "0"], "argument --jobs: expected an integer >= 1"),
    (["dataset", "--operator", "novice", "--out", "unused", "--cluster", "local:-1"], "--cluster local:-1"),
])
def test_bad_back_end_flags_exit_2_with_one_line(argv, message, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path / "out")] if argv[0] == "study" else argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.jobs").exists()


def test_backend_from_flags_describes_where_jobs_run():
    assert Backend(2).describe() == "2 processes"
    assert Backend(1, "local:2").describe() == "Dask cluster local:2"


def test_the_code_version_follows_job_code_not_summary_code(tmp_path):
    import shutil

    from harness.jobs.identity import ROOT, source_digest

    for package in ("controller", "firmware_io", "harness"):
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__", "*.srm"))
    before = source_digest(tmp_path)
    assert before == source_digest(ROOT)
    for summary_side in ("harness/study/tables.py", "harness/commands/study.py", "harness/jobs/runner.py"):
        with open(tmp_path / summary_side, "a") as f:
            f.write("\n# a new table column\n")
    assert source_digest(tmp_path) == before  # stored runs stay valid
    (tmp_path / "firmware_io" / "_hot_path.c").write_text("/* a compiled leaf */\n")
    assert source_digest(tmp_path) != before  # the C of a compiled hot path is job code too
    before = source_digest(tmp_path)
    for job_side in ("harness/study/suture.py", "controller/__init__.py", "firmware_io/_hot_path.c",
                     "firmware_io/psm.dbc"):
        with open(tmp_path / job_side, "a") as f:
            f.write("\n# a changed run\n")
        assert source_digest(tmp_path) != before
        before = source_digest(tmp_path)
