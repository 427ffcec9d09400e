"""Sweeps and the result store (issue 6): resume after a kill, recorded
failures, reproducibility, reading without saps, the Dask path, `results`."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from saps.errors import SapsInputError, SimulationError
from saps.params import load_vehicle
from saps.store import CASE_FORMAT, ResultStore, StoreError, format_report, load_table
from saps.sweep import (Case, case_id, expand_cases, register_plant, run_case, run_sweep,
                        vehicle_digest)

DIGEST = vehicle_digest(load_vehicle())
SHORT = 6.0          # s of simulated time: enough for one 5 s comfort window


def _ok_jsons(store_dir: Path) -> dict:
    """{file name: mtime_ns} of the .json and .npz of every complete case (one
    with its .json: a kill between the .npz and the .json leaves an orphan .npz
    that the rerun rewrites)."""
    cases = Path(store_dir) / "cases"
    done = {p.stem for p in cases.glob("*.json")}
    return {p.name: p.stat().st_mtime_ns for p in cases.iterdir()
            if p.suffix in (".json", ".npz") and p.stem in done}


# ------------------------------------------------------------------ kill + resume
SWEEP_SCRIPT = """
import faulthandler, json, sys
# a hang shows where (stderr), then exits: after what the tests allow for the first
# case (40 s, _wait_for_cases) and for the stop (60 s, communicate) -- 35 s here
# killed a slow but healthy sweep on a loaded machine (exit 1, not the sweep's 0)
faulthandler.dump_traceback_later(95, exit=True)
from saps.sweep import expand_cases, run_sweep
cases = expand_cases(["coupling"], list(range(200, 351, 10)), ["Q2"], duration=8.0)
s = run_sweep(cases, sys.argv[1], jobs=int(sys.argv[2]), progress=False)
print(json.dumps(s.to_json()))
"""
KILL_CASES = expand_cases(["coupling"], list(range(200, 351, 10)), ["Q2"], duration=8.0)


def _start(store: Path, jobs: int = 1) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", SWEEP_SCRIPT, str(store), str(jobs)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for_cases(store: Path, n: int, proc: subprocess.Popen, timeout: float = 40.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        cases = store / "cases"
        if cases.is_dir() and len(list(cases.glob("*.json"))) >= n:
            return
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended before {n} cases were written: {proc.stderr.read()}")
        time.sleep(0.005)
    pytest.fail(f"no {n} case files after {timeout} s")


def test_sigkill_then_rerun_finishes_without_redoing_completed_cases(tmp_path):
    store = tmp_path / "sweep"
    proc = _start(store, jobs=1)
    _wait_for_cases(store, 2, proc)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    before = _ok_jsons(store)
    done_before = {n[:-5] for n in before if n.endswith(".json")}
    assert 2 <= len(done_before) < len(KILL_CASES), "the kill came too late to test a resume"
    pids = {json.loads((store / "cases" / f"{cid}.json").read_text())["pid"]
            for cid in done_before}
    assert pids == {proc.pid}

    s = run_sweep(KILL_CASES, store, jobs=1, progress=False)
    assert (s.total, s.skipped, s.ran, s.ok, s.failed) == (
        len(KILL_CASES), len(done_before), len(KILL_CASES) - len(done_before),
        len(KILL_CASES) - len(done_before), 0)
    after = _ok_jsons(store)
    for name, mtime in before.items():          # completed cases were not rewritten
        assert after[name] == mtime, name
    ids = {case_id(c, DIGEST) for c in KILL_CASES}
    assert {n[:-5] for n in after if n.endswith(".json")} == ids
    assert not list(store.rglob(".*.tmp")), "temporary files left behind"
    rep = ResultStore(store).report()
    assert rep["counts"]["done"] == len(KILL_CASES) and rep["complete"]
    # a third run does nothing
    s3 = run_sweep(KILL_CASES, store, jobs=1, progress=False)
    assert (s3.skipped, s3.ran) == (len(KILL_CASES), 0)
    assert _ok_jsons(store) == after


def test_sigterm_and_sigint_stop_cleanly_keeping_finished_cases(tmp_path):
    # On a signal the running cases finish (at most one per worker: cases are
    # handed out one at a time), so the sweep has enough cases that some are
    # always left.  A signal while a finished case is being stored is held until
    # it is stored and counted (saps.sweep._Interrupts).
    for sig, jobs in ((signal.SIGTERM, 1), (signal.SIGINT, 2)):
        store = tmp_path / f"sweep{sig}"
        proc = _start(store, jobs=jobs)
        _wait_for_cases(store, 1, proc)
        t0 = time.monotonic()
        n_before = len(list((store / "cases").glob("*.json")))
        proc.send_signal(sig)                   # the parent only: workers ignore SIGINT
        out, err = proc.communicate(timeout=60)
        assert time.monotonic() - t0 < 10, f"the sweep did not stop promptly: {err}"
        assert proc.returncode == 0, err
        s = json.loads(out.strip().splitlines()[-1])
        assert s["interrupted"] and s["ok"] >= 1 and s["remaining"] >= 1, (sig, jobs, s)
        # only the running cases finished (+1: one may end between the count and the signal)
        assert s["ok"] <= n_before + jobs + 1, (sig, jobs, n_before, s)
        assert s["ok"] + s["remaining"] == len(KILL_CASES)
        assert not list(store.rglob(".*.tmp"))
        rep = ResultStore(store).report()
        assert rep["counts"]["done"] == s["ok"]
        assert rep["counts"]["missing"] == s["remaining"]


# ------------------------------------------------------------------ failures
def _exploding_plant(case, params, design):
    raise SimulationError("the test plant diverged", time=1.25)


def test_a_failing_case_is_recorded_with_its_error_and_the_others_complete(tmp_path):
    register_plant("exploding", _exploding_plant)
    register_plant("unavailable", "saps_no_such_module:simulate_case")
    good = expand_cases(["coupling"], [200, 250], ["passive", "Q1"], duration=SHORT)
    bad = [Case(controller="Q9", duration=SHORT),                   # unknown controller
           Case(model="unavailable", controller="Q2", duration=SHORT),  # model not available
           Case(model="exploding", duration=SHORT)]                 # fails during the run
    cases = good[:2] + bad + good[2:]
    s = run_sweep(cases, tmp_path, jobs=1, progress=False)
    assert (s.total, s.ok, s.failed) == (7, 4, 3)
    store = ResultStore(tmp_path)
    errors = {}
    for c in bad:
        state, rec = store.state(case_id(c, DIGEST))
        assert state == "failed"
        assert rec["metrics"] is None and rec["arrays"] is None
        assert rec["case"]["model"] == c.model and rec["case"]["controller"] == c.controller
        errors[c.model + "/" + c.controller] = rec["error"]
    assert errors["coupling/Q9"]["type"] == "SapsInputError"
    assert "Q9" in errors["coupling/Q9"]["message"] and "Q2" in errors["coupling/Q9"]["message"]
    assert errors["unavailable/Q2"]["type"] == "ModelUnavailableError"
    assert "saps_no_such_module" in errors["unavailable/Q2"]["message"]
    assert errors["exploding/passive"]["type"] == "SimulationError"
    assert "t = 1.2500 s" in errors["exploding/passive"]["message"]
    for c in good:
        assert store.state(case_id(c, DIGEST))[0] == "ok"
    # failed cases are kept on a rerun; retry_failed runs them again
    assert run_sweep(cases, tmp_path, jobs=1, progress=False).ran == 0
    s2 = run_sweep(cases, tmp_path, jobs=1, progress=False, retry_failed=True)
    assert (s2.ran, s2.failed, s2.skipped) == (3, 3, 4)


# ------------------------------------------------------------------ reproducibility
def test_same_case_gives_identical_numbers_and_a_stable_id():
    case = Case(model="coupling", controller="Q2", speed_kmh=230, seed=3, duration=SHORT)
    a, b = run_case(case), run_case(case)
    assert a["record"]["status"] == "ok", a["record"]["error"]
    assert a["id"] == b["id"] == case_id(case, DIGEST)
    assert a["record"]["metrics"] == b["record"]["metrics"]
    assert a["record"]["dampers"] == b["record"]["dampers"]
    for k in a["arrays"]:
        assert np.array_equal(a["arrays"][k], b["arrays"][k]), k
    # a different seed is a different case with different numbers
    c = run_case(Case(model="coupling", controller="Q2", speed_kmh=230, seed=4,
                      duration=SHORT))
    assert c["id"] != a["id"]
    assert c["record"]["metrics"]["nmvz"] != a["record"]["metrics"]["nmvz"]
    # the id does not depend on how the case was built, but on every setting
    same = expand_cases(["coupling"], [230.0], ["Q2"], seeds=[3], duration=SHORT)[0]
    assert case_id(same, DIGEST) == a["id"]
    assert a["id"].startswith("coupling_Q2_230kmh_seed3_")
    for change in ({"duration": 7.0}, {"track": "german-low"}, {"lag": "coefficient"},
                   {"design_model": "classic"}, {"weights": {"cz": 1e7}}):
        other = Case(**{**case.to_dict(), **change})
        assert case_id(other, DIGEST) != a["id"], change
    assert case_id(case, "another-vehicle") != a["id"]


# ------------------------------------------------------------------ reading the store
READER = """
import csv, json, pathlib, sys
import numpy as np
d = pathlib.Path(sys.argv[1])
recs = [json.loads(p.read_text()) for p in sorted((d / "cases").glob("*.json"))]
ok = [r for r in recs if r["status"] == "ok"]
speed = np.array([r["case"]["speed_kmh"] for r in ok])
nmvz = np.array([r["metrics"]["nmvz"]["centre"] for r in ok])
z = np.load(d / "cases" / ok[0]["arrays"], allow_pickle=False)
with open(d / "table.csv", newline="") as fh:
    rows = list(csv.DictReader(fh))
manifest = json.loads((d / "manifest.json").read_text())
assert "saps" not in sys.modules
print(json.dumps({"n": len(recs), "n_ok": len(ok), "speeds": sorted(speed.tolist()),
                  "nmvz_sum": float(nmvz.sum()), "arrays": sorted(z.files),
                  "f_max": float(z["f"].max()), "S_len": len(z["S_centre"]),
                  "table_rows": len(rows), "table_nmvz": sorted(float(r["nmvz_centre"])
                                                               for r in rows if r["nmvz_centre"]),
                  "manifest_cases": len(manifest["cases"])}))
"""


def test_store_reads_back_with_plain_json_and_numpy_without_saps(tmp_path):
    cases = expand_cases(["coupling"], [200, 250], ["passive", "Q2"], duration=SHORT)
    run_sweep(cases + [Case(controller="Q9", duration=SHORT)], tmp_path, jobs=1,
              progress=True)               # progress on a non-terminal stderr: no bar
    proc = subprocess.run([sys.executable, "-I", "-c", READER, str(tmp_path)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    table = load_table(tmp_path)
    ok = table[table["status"] == "ok"]
    assert got["n"] == 5 and got["n_ok"] == 4 and got["manifest_cases"] == 5
    assert got["speeds"] == [200.0, 200.0, 250.0, 250.0]
    assert got["nmvz_sum"] == pytest.approx(float(ok["nmvz_centre"].sum()), rel=1e-12)
    assert got["table_rows"] == 5
    assert got["table_nmvz"] == sorted(ok["nmvz_centre"].tolist())
    assert {"f", "S_front", "S_centre", "S_rear", "window_t", "window_a_front",
            "window_a_centre", "window_a_rear"} <= set(got["arrays"])
    assert 490 < got["f_max"] <= 500.0          # up to fs/2
    # load_table: numpy structured array, NaN where a failed case has no metric
    assert table.dtype["nmvz_centre"] == np.float64 and table.dtype["controller"].kind == "U"
    failed = table[table["status"] == "failed"]
    assert len(failed) == 1 and np.isnan(failed["nmvz_centre"][0])
    assert failed["error_type"][0] == "SapsInputError"
    # the arrays: PSD integrates to the variance; the closed-loop window has damper forces
    store = ResultStore(tmp_path)
    q2 = next(c for c in cases if c.controller == "Q2")
    arr = store.load_arrays(case_id(q2, DIGEST))
    rec = store.read_case(case_id(q2, DIGEST))
    var = np.trapezoid(arr["S_centre"], arr["f"])      # one Hann segment of a 6 s record
    assert np.sqrt(var) == pytest.approx(rec["metrics"]["rms"]["centre"], rel=0.15)
    assert arr["window_damper_force"].shape == (8, len(arr["window_t"]))
    assert rec["format"] == CASE_FORMAT and rec["saps_version"] and rec["seed"] == 1
    assert rec["vehicle_digest"] == DIGEST and rec["case"]["weights"]["cz"] == 1e7
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(SapsInputError, match="pandas"):
            load_table(tmp_path, kind="pandas")
    else:
        assert len(load_table(tmp_path, kind="pandas")) == 5


# ------------------------------------------------------------------ dask
def test_dask_localcluster_runs_the_cases_with_the_same_numbers(tmp_path):
    distributed = pytest.importorskip("distributed")
    cases = expand_cases(["coupling", "classic"], [230], ["passive", "Q2"], duration=SHORT)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        s = run_sweep(cases, tmp_path, scheduler=cluster.scheduler_address, progress=False)
        assert (s.backend, s.ok, s.failed, s.jobs) == ("dask", 4, 0, 2)
        with distributed.Client(cluster) as client:      # a Client is accepted too
            s2 = run_sweep(cases, tmp_path, scheduler=client, progress=False)
            assert (s2.skipped, s2.ran) == (4, 0)
    store = ResultStore(tmp_path)
    hosts_pids = set()
    for c in cases:
        rec = store.read_case(case_id(c, DIGEST))
        local = run_case(c)["record"]
        assert rec["metrics"] == local["metrics"], c
        assert rec["dampers"] == local["dampers"], c
        hosts_pids.add(rec["pid"])
    assert os.getpid() not in hosts_pids           # the cases really ran on the workers


def test_unreachable_scheduler_is_a_clear_error(tmp_path):
    pytest.importorskip("distributed")
    import socket
    with socket.socket() as s:          # a free port that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(SapsInputError, match="'scheduler'"):
        import dask
        with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
            run_sweep([Case(duration=SHORT)], tmp_path, scheduler=f"tcp://127.0.0.1:{port}",
                      progress=False)


def test_scheduler_without_distributed_names_the_extra(tmp_path, monkeypatch):
    """``make main`` installs no Dask (the cluster extra): --scheduler then says
    what to install instead of a traceback."""
    monkeypatch.setitem(sys.modules, "distributed", None)      # import -> ImportError
    with pytest.raises(SapsInputError, match=r"saps\[cluster\]"):
        run_sweep([Case(duration=SHORT)], tmp_path, scheduler="tcp://127.0.0.1:8786",
                  progress=False)


# ------------------------------------------------------------------ results listing
def test_results_lists_done_failed_missing_and_corrupt_cases(tmp_path):
    cases = expand_cases(["coupling"], [200, 230, 260], ["passive"], duration=SHORT)
    bad = Case(controller="Q9", duration=SHORT)
    run_sweep(cases[:2] + [bad], tmp_path, jobs=1, progress=False)
    store = ResultStore(tmp_path)
    # the full sweep is declared (as a sweep interrupted before case 3 would leave it)
    store.write_manifest([(case_id(c, DIGEST), c.to_dict()) for c in cases],
                         vehicle="x", vehicle_digest=DIGEST)
    # a truncated case file (e.g. copied by hand and cut off)
    broken = store.json_path(case_id(cases[1], DIGEST))
    broken.write_text(broken.read_text()[:100])
    rep = store.report()
    assert rep["counts"] == {"total": 4, "done": 1, "failed": 1, "missing": 1, "corrupt": 1,
                             "extra": 0}
    assert rep["missing"] == [case_id(cases[2], DIGEST)]
    assert rep["failed"][0]["error"]["type"] == "SapsInputError"
    assert rep["corrupt"][0]["id"] == case_id(cases[1], DIGEST)
    assert not rep["complete"]
    json.dumps(rep, allow_nan=False)            # the --json output is plain JSON
    text = format_report(rep)
    assert "4 cases: 1 done, 1 failed, 1 missing, 1 corrupt" in text
    assert "Q9" in text and case_id(cases[2], DIGEST) in text
    # the rerun computes the missing and the corrupt case, keeps the rest
    s = run_sweep(cases + [bad], tmp_path, jobs=1, progress=False)
    assert (s.ran, s.ok, s.skipped) == (2, 2, 2)
    rep = store.report()
    assert rep["counts"]["done"] == 3 and rep["counts"]["failed"] == 1 and rep["complete"]


def test_a_damaged_array_file_is_corrupt_and_made_again(tmp_path):
    """Bytes flipped inside a case's .npz (its zip index intact): the case is
    corrupt (its CRC), not done, and the rerun computes it again."""
    cases = expand_cases(["coupling"], [200], ["passive"], duration=SHORT)
    run_sweep(cases, tmp_path, jobs=1, progress=False)
    store = ResultStore(tmp_path)
    cid = case_id(cases[0], DIGEST)
    npz = store.cases_dir / store.read_case(cid)["arrays"]
    raw = bytearray(npz.read_bytes())
    mid = len(raw) // 2
    raw[mid:mid + 64] = bytes(64)
    npz.write_bytes(bytes(raw))
    state, why = store.state(cid)
    assert state == "corrupt" and npz.name in why
    s = run_sweep(cases, tmp_path, jobs=1, progress=False)
    assert (s.ran, s.ok) == (1, 1) and store.state(cid)[0] == "ok"


# ------------------------------------------------------------------ validation
def test_store_validation(tmp_path):
    f = tmp_path / "file"
    f.write_text("not a folder")
    with pytest.raises(StoreError, match="not a folder"):
        run_sweep([Case(duration=SHORT)], f, jobs=1, progress=False)
    with pytest.raises(StoreError, match="no result store"):
        ResultStore(tmp_path / "nowhere", create=False)

    d = tmp_path / "s"
    run_sweep([Case(duration=SHORT)], d, jobs=1, progress=False)
    manifest = json.loads((d / "manifest.json").read_text())
    # another sweep holds the lock: refused, not raced
    with ResultStore(d).lock():
        with pytest.raises(StoreError, match="another sweep"):
            run_sweep([Case(duration=SHORT)], d, jobs=1, progress=False)
    # a manifest of another vehicle, of another format, not JSON
    for text, match in ((json.dumps({**manifest, "vehicle_digest": "0" * 16}), "another vehicle"),
                        (json.dumps({**manifest, "format": "saps-sweep-store/99"}),
                         "incompatible"),
                        (json.dumps({"cases": []}), "not a saps sweep manifest"),
                        ("{ truncated", "cannot be read")):
        (d / "manifest.json").write_text(text)
        with pytest.raises(StoreError, match=match):
            run_sweep([Case(duration=SHORT)], d, jobs=1, progress=False)
        if match != "another vehicle":          # reading a store of another vehicle is fine
            with pytest.raises(StoreError, match=match):
                ResultStore(d).report()


def test_expand_cases():
    cases = expand_cases(["coupling", "classic"], [150, 230, 350], ["passive", "Q1", "Q2"],
                         design_models=["coupling", "classic"], seeds=[1, 2])
    # passive has no design model: 2 models x 3 speeds x 2 seeds x (1 + 2 x 2)
    assert len(cases) == 2 * 3 * 2 * 5 == len(set(cases))
    assert all(c.duration >= 60 for c in cases)
    assert {c.design_model for c in cases if c.controller == "passive"} == {None}
    assert len({case_id(c, DIGEST) for c in cases}) == len(cases)
    with pytest.raises(SapsInputError, match="speed_kmh"):
        expand_cases(["coupling"], [500], ["passive"])
    with pytest.raises(SapsInputError, match="Q9"):
        expand_cases(["coupling"], [230], ["Q9"])
    with pytest.raises(SapsInputError, match="'model'"):
        expand_cases(["granite"], [230], ["passive"])
    with pytest.raises(SapsInputError, match="design_model"):
        expand_cases(["coupling"], [230], ["Q2"], design_models=["detailed"])
    with pytest.raises(SapsInputError, match="'duration'"):
        expand_cases(["coupling"], [230], ["passive"], duration=2)
    with pytest.raises(SapsInputError, match="'jobs'"):
        run_sweep([], "unused", jobs=0)
    assert Case.from_dict(cases[7].to_dict()) == cases[7]


def test_pool_workers_get_one_blas_thread_unless_the_user_set_it(monkeypatch):
    """The variables are set while the pool spawns its workers, a value the
    user set is kept, and the parent's environment is restored afterwards."""
    import os
    from saps.sweep import THREAD_VARIABLES, _single_threaded_children
    for k in THREAD_VARIABLES:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    with _single_threaded_children():
        seen = {k: os.environ.get(k) for k in THREAD_VARIABLES}
    assert seen == {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "3"}
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["MKL_NUM_THREADS"] == "3"


def test_side_job_runs_in_another_process_returns_raises_and_stops():
    """:class:`saps.sweep.SideJob` (the beam calibration of ``saps paper``
    beside the FE build and the sweep): its value comes from another process
    (inline: from this one), its exception is raised where the result is
    asked for, and closing it stops a job that still runs."""
    import math
    from saps.sweep import SideJob
    job = SideJob(os.getpid)
    assert job.result() != os.getpid()
    assert SideJob(os.getpid, inline=True).result() == os.getpid()
    assert SideJob(math.factorial, 20).result() == 2432902008176640000
    with pytest.raises(ValueError, match="math domain error"):
        SideJob(math.sqrt, -1.0).result()
    t0 = time.perf_counter()
    job = SideJob(time.sleep, 60.0)
    job.close()
    job.close()                                   # again: nothing
    assert time.perf_counter() - t0 < 30.0
    assert job._fut.done()


@pytest.mark.parametrize("jobs", [1, 2])
def test_follow_ups_join_the_sweep_once_their_sources_are_stored(tmp_path, jobs):
    """``run_sweep(follow_ups=...)`` (the spot checks of ``saps paper``): the
    follow-up is made from the store once its sources are in it, before the
    other cases, and its cases run in the same sweep and are counted; an
    exception of a follow-up is raised once the sweep has stored the rest;
    a rerun makes the follow-ups again and runs nothing."""
    store = ResultStore(tmp_path)
    sources = expand_cases(["coupling"], [200, 250], ["passive"], duration=SHORT)
    others = expand_cases(["coupling"], [200, 250, 300], ["Q1"], duration=SHORT)
    seen = {}

    def make():
        # the sources are stored, and no other case yet when one worker runs
        seen["sources"] = [store.state(case_id(c, DIGEST))[0] for c in sources]
        seen["others"] = [store.state(case_id(c, DIGEST))[0] for c in others]
        return [Case(model="coupling", controller="Q2", speed_kmh=230.0, duration=SHORT)]

    s = run_sweep(others + sources, store, jobs=jobs, progress=False,
                  follow_ups=[(sources, make)])
    assert seen["sources"] == ["ok", "ok"]
    if jobs == 1:
        assert seen["others"] == ["missing"] * 3
    assert (s.total, s.ran, s.ok, s.remaining) == (6, 6, 6, 0)
    extra = Case(model="coupling", controller="Q2", speed_kmh=230.0, duration=SHORT)
    assert store.state(case_id(extra, DIGEST))[0] == "ok"
    assert case_id(extra, DIGEST) in {c["id"] for c in store.manifest()["cases"]}
    again = run_sweep(others + sources, store, jobs=jobs, progress=False,
                      follow_ups=[(sources, make)])
    assert (again.total, again.ran, again.skipped) == (6, 0, 6)

    def broken():
        raise ValueError("no table")
    more = expand_cases(["coupling"], [210], ["passive", "Q1"], duration=SHORT)
    with pytest.raises(ValueError, match="no table"):
        run_sweep(more, store, jobs=jobs, progress=False, follow_ups=[(more[:1], broken)])
    assert all(store.state(case_id(c, DIGEST))[0] == "ok" for c in more)


# ------------------------------------------------------------------ worker deaths
def _workers(pid: int) -> list[int]:
    """The spawned multiprocessing workers among the children of ``pid``."""
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            children = [int(x) for x in fh.read().split()]
    except OSError:
        return []
    out = []
    for c in children:
        try:
            with open(f"/proc/{c}/cmdline", "rb") as fh:
                if b"spawn_main" in fh.read():
                    out.append(c)
        except OSError:
            pass
    return out


def _kill_workers(proc: subprocess.Popen, store: Path, n: int, killed: list,
                  timeout: float = 60.0):
    """SIGKILL up to ``n`` workers of ``proc`` while it runs, each as soon as
    it appears (the first: before any case is stored); ``killed`` gets
    ``(pid, cases stored then)``."""
    t0 = time.monotonic()
    while len(killed) < n and proc.poll() is None and time.monotonic() - t0 < timeout:
        new = [p for p in _workers(proc.pid) if p not in {k for k, _ in killed}]
        if new:
            stored_now = len(list((store / "cases").glob("*.json"))) \
                if (store / "cases").is_dir() else 0
            os.kill(new[0], signal.SIGKILL)
            killed.append((new[0], stored_now))
        time.sleep(0.002)


def _communicate(proc: subprocess.Popen, timeout: float = 120.0):
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"the sweep hung: {err[-3000:]}")


needs_proc = pytest.mark.skipif(not os.path.exists(f"/proc/{os.getpid()}/task"),
                                reason="finds the workers in /proc")


@needs_proc
def test_a_worker_killed_before_the_first_case_restarts_the_pool(tmp_path):
    """``saps sweep --jobs 2`` whose worker is killed (``kill -9``, as the
    out-of-memory killer does) before any case has finished: the death is
    reported with its signal, the pool restarts, every case is stored and
    the exit status is 0 -- not the missing-``__main__``-guard error."""
    store = tmp_path / "sweep"
    cases = expand_cases(["coupling"], [200, 230, 260], ["Q2"], duration=SHORT)
    proc = subprocess.Popen([sys.executable, "-m", "saps.cli", "sweep", "--model", "coupling",
                             "--speeds", "200:260:30", "--controllers", "Q2", "--duration",
                             str(SHORT), "--out", str(store), "--jobs", "2", "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    killed = []
    _kill_workers(proc, store, 1, killed)
    out, err = _communicate(proc)
    assert killed and killed[0][1] == 0, f"the kill came after a case was stored: {killed}"
    assert proc.returncode == 0, err
    assert "__main__" not in out + err
    pid = killed[0][0]
    assert f"worker process {pid} was killed by signal 9 (SIGKILL" in out, out
    assert "the pool was restarted" in out
    assert "3 run now (3 ok, 0 failed)" in out, out
    rep = ResultStore(store).report()
    assert rep["counts"]["done"] == 3 and rep["complete"]
    ids = {case_id(c, DIGEST) for c in cases}
    assert {p.stem for p in (store / "cases").glob("*.json")} == ids
    pids = {json.loads((store / "cases" / f"{cid}.json").read_text())["pid"] for cid in ids}
    assert pid not in pids


DYING_SCRIPT = """
import faulthandler, json, sys
faulthandler.dump_traceback_later(100, exit=True)
from saps.sweep import expand_cases, run_sweep
cases = expand_cases(["coupling"], [200, 250], ["passive"], duration=6.0)
print(json.dumps(run_sweep(cases, sys.argv[1], jobs=2, progress=False).to_json()))
"""


@needs_proc
def test_workers_that_keep_dying_leave_their_cases_failed_with_the_cause(tmp_path):
    """Every worker killed as it starts: after two restarts the unfinished
    cases are stored as failed, retryable, naming the signal; the next sweep
    runs them."""
    cases = expand_cases(["coupling"], [200, 250], ["passive"], duration=SHORT)
    proc = subprocess.Popen([sys.executable, "-c", DYING_SCRIPT, str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    killed = []
    _kill_workers(proc, tmp_path, 100, killed)
    out, err = _communicate(proc)
    assert proc.returncode == 0, err
    s = json.loads(out.strip().splitlines()[-1])
    assert killed and all(n == 0 for _, n in killed), killed
    assert (s["ran"], s["ok"], s["failed"], s["worker_restarts"]) == (2, 0, 2, 3), s
    assert [d["restarted"] for d in s["worker_deaths"]] == [True, True, False]
    kills = {pid for pid, _ in killed}
    for d in s["worker_deaths"]:
        assert d["workers"] and all(w["exitcode"] == -signal.SIGKILL and w["pid"] in kills
                                    for w in d["workers"]), d
    last = s["worker_deaths"][-1]["workers"][0]["pid"]
    store = ResultStore(tmp_path)
    for c in cases:
        state, rec = store.state(case_id(c, DIGEST))
        assert state == "failed" and rec["error"]["retryable"]
        assert "3 times" in rec["error"]["message"]
        assert f"{last}" in rec["error"]["message"]
        assert "killed by signal 9 (SIGKILL" in rec["error"]["message"]
    again = run_sweep(cases, tmp_path, jobs=2, progress=False)
    assert (again.ran, again.ok, again.worker_restarts) == (2, 2, 0)


NO_GUARD_SCRIPT = """
import sys
from saps.sweep import expand_cases, run_sweep
run_sweep(expand_cases(["coupling"], [200, 250], ["passive"], duration=6.0), sys.argv[1],
          jobs=2, progress=False)
"""


def test_a_script_without_main_guard_gets_the_hint(tmp_path):
    """A script whose top level calls run_sweep with jobs > 1 unguarded: its
    spawned workers import it, stop there, and the sweep names the guard."""
    script = tmp_path / "sweep_script.py"
    script.write_text(NO_GUARD_SCRIPT)
    r = subprocess.run([sys.executable, str(script), str(tmp_path / "store")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("saps.errors.SapsError: the sweep's worker processes could not "
                           "start"), r.stderr
    assert 'guard its top level with `if __name__ == "__main__":`' in last
    assert f"importing {script}, reached run_sweep" in r.stderr
    assert "another sweep is writing" not in r.stderr


# ------------------------------------------------------------------ worker memory
MALLINFO_SCRIPT = """
import ctypes, sys
import numpy as np
class Info(ctypes.Structure):          # glibc's struct mallinfo2 (malloc.h)
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks",
                "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
libc = ctypes.CDLL(None)
libc.mallinfo2.restype = Info
from saps.sweep import keep_freed_memory
kept = keep_freed_memory() if sys.argv[1] == "call" else None
a = libc.mallinfo2()
x = np.ones(8 * 2**20)                 # 64 MiB: glibc maps it afresh by default
b = libc.mallinfo2()
del x
c = libc.mallinfo2()
print(kept, b.hblkhd - a.hblkhd, b.arena - a.arena, c.arena - a.arena)
"""


def _mallinfo(call: bool, **env):
    """(what keep_freed_memory returned, bytes newly mapped, heap growth, heap
    after the free) in a fresh process, the allocator variables of this one
    left out and ``env`` added."""
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("GLIBC_", "MALLOC_"))}
    r = subprocess.run([sys.executable, "-c", MALLINFO_SCRIPT, "call" if call else "no"],
                       capture_output=True, text=True, env={**clean, **env}, timeout=120)
    assert r.returncode == 0, r.stderr
    kept, mapped, arena, after = r.stdout.split()
    return kept, int(mapped), int(arena), int(after)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_workers_keep_the_memory_they_free():
    """keep_freed_memory (called in every worker) puts a 64 MiB array on the heap
    instead of a fresh mapping, and the heap keeps it after it is freed (glibc's
    own counters, mallinfo2); without the call glibc maps and unmaps it; with
    the allocator set by the user's environment the call leaves it alone."""
    size = 8 * 2**20 * 8
    kept, mapped, arena, after = _mallinfo(True)
    assert kept == "True"
    # from the heap (which grows by it, less what it had free), kept after the free
    assert mapped < size // 100 and arena > size // 2 and after == arena
    kept, mapped, arena, after = _mallinfo(False)
    assert mapped >= size and arena < size // 100
    kept, mapped, _, _ = _mallinfo(True, GLIBC_TUNABLES="glibc.malloc.mmap_max=65536")
    assert kept == "False" and mapped >= size
