"""Sweeps: many cases (model x controller x design model x speed x seed), in parallel.

* :class:`~saps.run.Case` -- everything that defines one run (frozen,
  hashable; defined in :mod:`saps.run`, the one run path, and importable
  from here).
* :func:`expand_cases` -- the cross product of the sweep's axes, validated,
  at most :data:`saps.validate.CASES_MAX` cases (counted before any is made).
* :func:`run_case` -- one case, as a pure function of (case, vehicle) that a
  worker process imports: :func:`saps.run.simulate_case` (design cached per
  process, plant run), evaluation; an exception -- also a NaN or an
  overflow in any number of the result -- becomes a ``failed`` record with
  its type and message.
* :func:`run_sweep` -- skips what the store already holds, runs the rest on
  local processes (:class:`concurrent.futures.ProcessPoolExecutor`) or on a
  Dask cluster (``scheduler=ADDRESS``), writes each case as soon as it is
  done (see :mod:`saps.store`), shows a progress bar (tqdm, on stderr, only
  on a terminal), and stops cleanly on Ctrl-C / SIGTERM keeping every
  finished case: the jobs already running finish and are stored (at most
  one per worker: jobs are handed out one at a time), the others are not
  started; a second Ctrl-C stops at once.  Rerunning the same sweep computes only what is
  missing.
* Batches (:func:`plan_jobs`, :func:`run_cases`): MR-damper fault cases that
  differ only in their faults and fallback (:func:`batch_key`) run as one
  job on a batch plant (:data:`BATCH_PLANTS`: the linearised detailed
  plant steps them in lockstep, ``saps.detailed.linear_plant.iter_linear_batch``);
  each case keeps its own id and record, written as it is evaluated; a
  resumed sweep batches only the cases still missing.  A job is a case or a
  batch (locally; the Dask path hands out single cases).

Plant models are looked up by name in the registry of :mod:`saps.run`
(:func:`~saps.run.register_plant`): ``classic`` and ``coupling`` run
:func:`saps.simulate.simulate`; ``detailed`` is resolved lazily from
``saps.detailed.sweep:simulate_case`` and a case of a model that cannot be
loaded fails with a recorded :class:`~saps.run.ModelUnavailableError` while
the other cases go on.  A plant is a callable
``plant(case, params, controller) -> saps.run.Result`` whose channels
include ``a_front``, ``a_centre``, ``a_rear`` and, in closed loop, the
``damper<k>_force/_demand/_velocity`` and ``u_ref<j>/u_applied<j>``
channels (:func:`saps.run.channel`).

Reproducibility: a case's numbers depend only on its settings (the seed
drives the track and the sensor noise) and the vehicle file, never on the
worker, the number of jobs or the order of completion.

Failures: an exception inside a case (bad controller, divergence, a model
that is not available) is stored as a ``failed`` case and kept on reruns
(``retry_failed=True`` runs them again).  A local worker process that dies
(``kill -9``, the out-of-memory killer, a segfault), before or after the
first case has finished, is reported in ``SweepSummary.worker_deaths`` (the
worker, its signal or exit status, the cases it was running); the pool is
restarted and the unfinished cases run again, at most twice per sweep, after
which they are stored as failed with that cause.  A case lost to the
infrastructure that way (or on a Dask worker that was killed) is stored as
failed with ``error.retryable = true`` and is run again by the next sweep.

Local worker processes are *spawned* (not forked), so a script that calls
:func:`run_sweep` with ``jobs > 1`` must guard its top level with
``if __name__ == "__main__":`` (as for any spawned multiprocessing); the
``saps`` command and ``python -c`` need nothing.  A worker that finds itself
in such a script's unguarded top level says so and exits
(:data:`MAIN_GUARD_STATUS`), and the sweep raises :class:`SapsError` with
that hint.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import traceback
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from . import __version__, validate
from .errors import SapsError, SapsInputError
# the case, the plants and the controller design are the one run path of saps.run
from .run import (DESIGN_MODELS, Case, ModelUnavailableError, channel,  # noqa: F401
                  design_controller, get_plant, n_dampers, plant_names, register_plant,
                  simulate_case, vehicle_digest)
from .store import ResultStore, _utc
from .track import DEFAULT_TRACK

#: bump when what run_case computes changes, so old results are not reused
CASE_HASH_VERSION = 1
DEFAULT_DURATION = 60.0          # s; issue 6: speed sweeps use >= 60 s per case
WINDOW_SECONDS = 10.0            # time-history window stored per case
WINDOW_RATE = 250.0              # Hz, target rate of the decimated window


def case_id(case: Case, vehicle_digest: str) -> str:
    """Readable prefix + a stable hash of the full settings and the vehicle digest."""
    key = json.dumps({"case": case.resolved().to_dict(), "vehicle_digest": vehicle_digest,
                      "v": CASE_HASH_VERSION}, sort_keys=True, separators=(",", ":"))
    return f"{case.label()}_{hashlib.sha256(key.encode()).hexdigest()[:12]}"


def stored(store, vehicle_digest: str, case: Case) -> tuple:
    """``(state, record)`` of a case in a result store: ``("ok", rec)``,
    ``("failed", rec)``, or ``(None, None)`` when it is missing, unreadable or
    not finished (a study's gap, reported by the study)."""
    try:
        state, rec = store.state(case_id(case, vehicle_digest))
    except Exception:      # noqa: BLE001 -- a missing or unreadable case is a gap
        return None, None
    return (state, rec) if state in ("ok", "failed") else (None, None)


def stored_ok(store, vehicle_digest: str, case: Case):
    """The record of a case that finished well (:func:`stored`), else ``None``."""
    state, rec = stored(store, vehicle_digest, case)
    return rec if state == "ok" else None


def expand_cases(models: Iterable[str], speeds: Iterable[float], controllers: Iterable[str],
                 design_models: Iterable[str] = ("coupling",), seeds: Iterable[int] = (1,),
                 duration: float = DEFAULT_DURATION, track: str = DEFAULT_TRACK,
                 check: bool = True, **options) -> list[Case]:
    """The cross product model x controller x design model x speed x seed.

    The passive vehicle has no design model, so it appears once per
    (model, speed, seed).  ``options`` are further :class:`Case` fields
    (``dampers``, ``lag``, ``estimator``, ``sensor_noise``, ``dt``,
    ``design_speed_kmh``, ``sensor_sigma``, ``settle``, ...).  With ``check``
    every case is validated (:class:`SapsInputError` names the field).  More
    than :data:`saps.validate.CASES_MAX` cases are refused before any is made.
    """
    names = set(Case.field_names())
    bad = set(options) - names
    if bad:
        raise SapsInputError("unknown case option", key="options", value=sorted(bad),
                             allowed=", ".join(sorted(names)))
    models, speeds, controllers = list(models), list(speeds), list(controllers)
    design_models, seeds = list(design_models) or ["coupling"], list(seeds)
    n_ctrl = sum(1 if c == "passive" else len(design_models) for c in controllers)
    validate.case_count("cases", len(models) * n_ctrl * len(speeds) * len(seeds))
    out, seen = [], set()
    for model in models:
        for ctrl in controllers:
            for dm in (design_models if ctrl != "passive" else [None]):
                for v in speeds:
                    for seed in seeds:
                        c = Case(model=model, controller=ctrl, design_model=dm,
                                 speed_kmh=v, seed=seed, duration=duration,
                                 track=track, **options).resolved()
                        if c not in seen:
                            seen.add(c)
                            out.append(c.check() if check else c)
    return out


def cases_from_manifest(store: ResultStore | str | Path) -> list[Case]:
    """The cases listed in a store's manifest (to resume a sweep from its folder)."""
    store = store if isinstance(store, ResultStore) else ResultStore(store, create=False)
    m = store.manifest()
    if m is None:
        raise SapsInputError("the result store has no manifest", key="store",
                             value=str(store.path))
    return [Case.from_dict(c["case"]) for c in m["cases"]]


# ------------------------------------------------------------------- run one case
_VEHICLES: dict = {}


def _vehicle(vehicle):
    from .params import VehicleParams, load_vehicle
    if isinstance(vehicle, VehicleParams):
        return vehicle
    key = None if vehicle is None else str(Path(vehicle).resolve())
    if key is not None:
        try:
            key = (key, os.stat(key).st_mtime_ns)
        except OSError:
            pass
    if key not in _VEHICLES:
        _VEHICLES[key] = load_vehicle(vehicle)
    return _VEHICLES[key]


def _window(result, seconds=WINDOW_SECONDS, rate=WINDOW_RATE) -> dict:
    from scipy.signal import decimate
    fs = result.fs
    n = min(len(result.t), int(round(seconds * fs)) + 1)
    q = max(1, int(round(fs / rate)))
    sl = slice(len(result.t) - n, None)

    def dec(x):
        x = np.asarray(x[sl], float)
        return decimate(x, q, ftype="fir", zero_phase=True) if q > 1 else x
    ch = result.channels
    out = {"window_t": result.t[sl][::q][:len(dec(ch[channel("floor", "front")]))]}
    for pos in ("front", "centre", "rear"):
        out[f"window_a_{pos}"] = dec(ch[channel("floor", pos)])
    nd = n_dampers(ch)
    if nd:
        out["window_damper_force"] = np.array([dec(ch[channel("damper_force", d + 1)])
                                               for d in range(nd)])
    return out


ARRAY_UNITS = {"f": "Hz", "S_front": "(m/s^2)^2/Hz", "S_centre": "(m/s^2)^2/Hz",
               "S_rear": "(m/s^2)^2/Hz", "window_t": "s", "window_a_front": "m/s^2",
               "window_a_centre": "m/s^2", "window_a_rear": "m/s^2", "window_damper_force": "N"}


def run_case(case: Case, vehicle=None, _batched=None) -> dict:
    """Run one case; never raises for a failing case (only for KeyboardInterrupt).

    Parameters
    ----------
    case : Case
    vehicle : path, VehicleParams or None (the default vehicle)

    Returns
    -------
    dict
        ``{"id": str, "record": dict, "arrays": dict | None}`` -- what
        :meth:`saps.store.ResultStore.write_case` stores.  A case is ``ok``
        only when every number of its record and arrays is finite; NaN or
        overflow anywhere makes it ``failed`` with the quantity named.

    ``_batched`` (internal, :func:`run_cases`): ``(result or exception,
    design)`` of the case from a batch, evaluated and recorded as a result
    of :func:`saps.run.simulate_case`.
    """
    from . import comfort
    from .run import damper_statistics, evaluate
    t0, started = time.perf_counter(), time.time()
    case = case.resolved()
    record = {"status": "failed", "saps_version": __version__, "case": case.to_dict(),
              "seed": case.seed, "vehicle": None, "vehicle_digest": None, "run_settings": None,
              "metrics": None, "dampers": None, "design": None, "error": None, "warnings": [],
              "started_utc": _utc(started), "host": socket.gethostname(), "pid": os.getpid()}
    arrays = None
    cid = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            params = _vehicle(vehicle)
            digest = vehicle_digest(params)
            cid = case_id(case, digest)
            record["vehicle"], record["vehicle_digest"] = params.source, digest
            if _batched is None:
                result, design = simulate_case(case, params)
            else:
                result, design = _batched
                if isinstance(result, BaseException):
                    raise result
                result.meta["case"] = case.to_dict()
                result = result.check_finite(f"the {case.model} plant")
            ev = evaluate(result)
            fs = result.fs
            f, S = None, {}
            for pos in ("front", "centre", "rear"):
                f, S[f"S_{pos}"] = comfort.psd(result.channels[channel("floor", pos)], fs)
            arrays = validate.finite_result({"f": f, **S, **_window(result)},
                                            "the stored arrays of the case")
            record.update(
                status="ok", metrics=ev, dampers=damper_statistics(result, params),
                design=design.summary() if design is not None else None,
                run_settings={**dataclasses.asdict(result.settings)},
                track_source=result.meta.get("track_source"),
                simulated_time_s=result.settings.duration,
                plant_wall_time_s=result.meta.get("wall_time_s"),
                fault_events=result.meta.get("fault_events") or [],
                array_units={k: ARRAY_UNITS.get(k, "") for k in arrays})
        except Exception as exc:  # noqa: BLE001 -- every failure is recorded
            record.update(status="failed", metrics=None, dampers=None)
            record["error"] = {"type": type(exc).__name__, "message": str(exc),
                               "traceback": "".join(traceback.format_exception(exc))[-4000:]}
            arrays = None
    msgs = []
    for w in caught:
        m = f"{w.category.__name__}: {w.message}"
        if m not in msgs:
            msgs.append(m)
    record["warnings"] = msgs
    record["wall_time_s"] = time.perf_counter() - t0
    record["finished_utc"] = _utc()
    if cid is None:
        cid = case_id(case, "unknown-vehicle")
    return {"id": cid, "record": record, "arrays": arrays}


# ------------------------------------------------------------------- batches
#: plants that run a group of cases in one pass: model -> "module:function",
#: ``(cases, params, design) -> iterator of Result or exception``, one per case
BATCH_PLANTS = {"detailed-linear": "saps.detailed.linear_plant:simulate_cases"}
#: most cases in one batch (its records: ~40 MB per case of 60 s at 1 kHz)
BATCH_MAX = 24
#: fewest cases worth a batch (below: one job per case)
BATCH_MIN = 4


def batch_key(case: Case):
    """What the cases of one batch share, or ``None`` for a case that runs on
    its own: :func:`saps.batch.batch_key` on a batch plant (:data:`BATCH_PLANTS`)."""
    from .batch import batch_key as key
    return key(case) if case.model in BATCH_PLANTS else None


def plan_jobs(todo, jobs: int = 1) -> list:
    """The jobs of a sweep: lists of ``(case id, case)``.  Batchable cases
    (:func:`batch_key`) of one key form a group; a group is split into
    near-equal batches of at most :data:`BATCH_MAX` cases, and into at least
    ``2 jobs`` batches in all when the groups allow, so that the workers
    finish together (the batches are handed out first, largest first: one
    case of a batch costs a fraction of a single case, a batch several).  A
    group smaller than :data:`BATCH_MIN` runs case by case, as does every
    other case, in the order given."""
    groups: dict = {}
    singles = []
    for cid, c in todo:
        key = batch_key(c)
        if key is None:
            singles.append([(cid, c)])
        else:
            groups.setdefault(key, []).append((cid, c))
    total = sum(len(g) for g in groups.values() if len(g) >= BATCH_MIN)
    size = BATCH_MAX
    if total and jobs > 1:
        size = max(BATCH_MIN, min(BATCH_MAX, math.ceil(total / (2 * jobs))))
    batches = []
    for g in groups.values():
        if len(g) < BATCH_MIN:
            singles += [[x] for x in g]
            continue
        k = math.ceil(len(g) / size)
        bounds = [round(i * len(g) / k) for i in range(k + 1)]
        batches += [g[a:b] for a, b in zip(bounds, bounds[1:])]
    batches.sort(key=len, reverse=True)
    return batches + singles


def _batch_plant(model: str):
    import importlib
    mod, fn = BATCH_PLANTS[model].split(":")
    return getattr(importlib.import_module(mod), fn)


def run_cases(cases, vehicle=None) -> list[dict]:
    """Run a job of :func:`plan_jobs`: one case (:func:`run_case`) or a batch
    on its batch plant; returns the ``run_case`` output of every case, in
    order, as if each had run alone (its own id, record and arrays).

    A case of a batch that fails (NaN, divergence) is recorded as failed with
    its cause and the others go on; if the batch cannot start (a bad case, a
    design that fails), every case is run on its own instead, so each records
    its own error.  ``wall_time_s`` of a batched case is its evaluation plus
    an equal share of the batch's plant time; ``plant_wall_time_s`` its share
    of the batch's loop plus its own records (``meta["batch"]`` of the run)."""
    cases = list(cases)
    if len(cases) == 1:
        return [run_case(cases[0], vehicle)]
    params = _vehicle(vehicle)
    t0 = time.perf_counter()
    try:
        checked = [c.resolved().check() for c in cases]
        design = design_controller(checked[0], params)
        it = iter(_batch_plant(checked[0].model)(checked, params, design))
        first = next(it)
    except Exception:  # noqa: BLE001 -- each case then records its own error
        return [run_case(c, vehicle) for c in cases]
    outs, plant_time = [], time.perf_counter() - t0
    for i, case in enumerate(checked):
        t1 = time.perf_counter()
        if i == 0:
            res = first
        else:
            try:
                res = next(it)
            except StopIteration:
                res = RuntimeError("the batch plant returned fewer results than cases")
            except Exception as exc:  # noqa: BLE001
                res = exc
        plant_time += time.perf_counter() - t1
        outs.append(run_case(case, params, _batched=(res, design)))
    for out in outs:
        out["record"]["wall_time_s"] += plant_time / len(outs)
        out["record"]["batch"] = {"cases": len(outs), "plant_time_s": plant_time}
    return outs


# ------------------------------------------------------------------- the sweep
@dataclass
class SweepSummary:
    """What a call of :func:`run_sweep` did."""

    store: str
    total: int = 0          # cases of this sweep
    skipped: int = 0        # already in the store (done, or failed and not retried)
    ran: int = 0            # computed by this call
    ok: int = 0             # ... and succeeded
    failed: int = 0         # ... and failed (recorded with their error)
    remaining: int = 0      # not computed (interrupted)
    interrupted: bool = False
    wall_time_s: float = 0.0
    jobs: int = 1
    backend: str = "inline"
    failed_ids: list = field(default_factory=list)
    worker_restarts: int = 0
    worker_deaths: list = field(default_factory=list)   # reports of workers that died
    removed_temporary: int = 0

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def format_worker_deaths(s: SweepSummary) -> list[str]:
    """One line per broken pool of a sweep: the worker that died, how, and
    what became of the unfinished cases."""
    return [f"{d['message']}; " + (
        f"the pool was restarted and its {len(d['unfinished'])} unfinished case(s) "
        "handed out again" if d["restarted"] else
        f"{len(d['unfinished'])} unfinished case(s) recorded as failed (retryable: the "
        "next sweep runs them again)") for d in s.worker_deaths]


def format_summary(s: SweepSummary) -> str:
    """The closing lines of ``saps sweep``."""
    lines = [*format_worker_deaths(s),
             f"saps sweep: {s.total} cases in {s.store}: {s.skipped} already there, "
             f"{s.ran} run now ({s.ok} ok, {s.failed} failed) in {s.wall_time_s:.1f} s "
             f"({s.backend}, {s.jobs} worker{'s' if s.jobs != 1 else ''})"]
    if s.failed:
        lines.append(f"{s.failed} case(s) failed, their errors are recorded: "
                     f"saps results {s.store}")
    if s.interrupted:
        lines.append(f"interrupted: {s.remaining} case(s) not run; rerun the same command "
                     "to finish (completed cases are kept)")
    return "\n".join(lines)


def _default_jobs() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


#: thread pools of the numerical libraries, one thread each in a worker (unless
#: the user's environment says otherwise)
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _single_threaded_children():
    """While the pool spawns its workers, their BLAS runs on one thread: the
    workers are as many as the cores, and the plants' matrices (≤ 24 x 135
    by 135 x 135 per step) are too small to gain from threads, whose spinning
    only takes CPU from the other worker (measured: the 150 MR fault cases
    of the paper study with 2 workers, 84.3 s wall / 142 s CPU with
    OpenBLAS's default threads, 71.6 s / 124 s with one; the nonlinear
    detailed cases the same either way).  A variable the user has set is
    left as it is."""
    unset = [k for k in THREAD_VARIABLES if k not in os.environ]
    try:
        for k in unset:
            os.environ[k] = "1"
        yield
    finally:
        for k in unset:
            os.environ.pop(k, None)


#: glibc's mallopt parameters (malloc.h) and the environment that sets them
_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4
MALLOC_VARIABLES = ("GLIBC_TUNABLES", "MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_MAX_")


def keep_freed_memory() -> bool:
    """Let this process's allocator keep the memory it frees, for its next
    allocations (glibc: every block from the heap, ``M_MMAP_MAX = 0``, and
    the heap kept up to ``M_TRIM_THRESHOLD`` = 2^31 - 1 B free); True if set.

    A worker allocates and frees the same large arrays case after case
    (a batch of fault cases: ~40 MB per case).  By default glibc maps every
    block above its mmap threshold (at most 32 MB) afresh and unmaps it
    when freed, so every case touches new pages; on a virtual machine that
    hands freed memory back to its host, a new page costs tens of
    microseconds (measured here: a fresh 400 MB array written in 1.6-4.0 s,
    the same size again at once 0.09 s).  The memory a worker keeps is its
    largest case's (batch's): it stays resident at that high-water mark
    (``benchmarks/worker_memory.py``, 4 rounds of fault batches and
    nonlinear cases: 1.1-1.2 GB, against 0.35-0.47 GB between the peaks
    by default).  Measured, the 150 MR fault cases of the
    paper study in 8 batches, 2 workers: 78.1 s wall by default, 58.6 s
    with the memory kept, the same metrics stored
    (``benchmarks/sweep_memory.py --repeat 2``, best of 2).  Not on other C
    libraries, nor when the user's environment sets the allocator
    (:data:`MALLOC_VARIABLES`)."""
    if not sys.platform.startswith("linux") or any(k in os.environ for k in MALLOC_VARIABLES):
        return False
    import ctypes
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):              # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    # (mallopt takes an int: 2^31 - 1 B is more than a worker frees at once)
    return bool(mallopt(_M_TRIM_THRESHOLD, 2**31 - 1) and mallopt(_M_MMAP_MAX, 0))


#: (in a pool worker) the pool's job slots, see :func:`_run_job`
_SLOTS = None


def _worker_init(slots=None):
    global _SLOTS
    # Ctrl-C goes to the whole process group: only the parent handles it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    keep_freed_memory()
    _SLOTS = slots


class SideJob:
    """``fn(*args)`` in one spawned process beside this one, for work that
    needs no case of a sweep (e.g. the beam calibration of ``saps paper``), so
    that it runs while this process builds or sweeps instead of after it.

    The process runs its BLAS on one thread and ignores Ctrl-C (as the sweep's
    workers do); ``fn`` and ``args`` must be picklable (a module-level
    function).  :meth:`result` waits and returns the value or raises the
    exception of ``fn``; a Ctrl-C while it waits (or :meth:`close`) stops the
    process.  ``inline=True`` (one core, ``--jobs 1``) runs ``fn`` in
    :meth:`result` instead, in this process.
    """

    def __init__(self, fn, *args, inline: bool = False):
        self._fn, self._args, self._ex, self._fut = fn, args, None, None
        self._closed = False
        if not inline:
            ctx = multiprocessing.get_context("spawn")
            with _single_threaded_children():
                self._ex = cf.ProcessPoolExecutor(max_workers=1, mp_context=ctx,
                                                  initializer=_worker_init)
                self._fut = self._ex.submit(fn, *args)   # (spawns the process now)

    def result(self):
        if self._ex is None:
            return self._fn(*self._args)
        try:
            return self._fut.result()
        finally:
            self.close()

    def close(self):
        """Stop the process (if it still runs) and free it (again: nothing)."""
        ex = self._ex
        if ex is not None and not self._closed:
            self._closed = True
            if not self._fut.done():
                _kill_pool(ex)
            ex.shutdown(wait=True, cancel_futures=True)


def _kill_pool(ex: cf.ProcessPoolExecutor):
    if hasattr(ex, "terminate_workers"):          # Python >= 3.14
        with contextlib.suppress(Exception):
            ex.terminate_workers()
        return
    for p in list((getattr(ex, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            p.terminate()


def _failed_outside(case: Case, digest: str, exc: BaseException, where: str) -> dict:
    """A failed record for an error outside run_case (a worker that died)."""
    return {"id": case_id(case, digest), "arrays": None, "record": {
        "status": "failed", "saps_version": __version__, "case": case.to_dict(),
        "seed": case.seed, "metrics": None, "dampers": None, "design": None, "warnings": [],
        "error": {"type": type(exc).__name__, "message": f"{where}: {exc}", "traceback": "",
                  "retryable": True},
        "wall_time_s": None, "finished_utc": _utc()}}


class _Interrupts:
    """Ctrl-C and SIGTERM (``kill``) stop the sweep; finished cases are kept.

    Both signals raise :class:`KeyboardInterrupt`, except inside
    :meth:`atomic` (storing one finished case and counting it), where the
    signal is held until the block ends: a case is either stored and
    counted, or neither, and no temporary file is left half made.
    """

    def __init__(self):
        self.critical = 0
        self.pending = None

    def handler(self, signum, frame):
        if self.critical:
            self.pending = signum
            return
        raise KeyboardInterrupt(f"signal {signum}")

    @contextlib.contextmanager
    def atomic(self):
        self.critical += 1
        try:
            yield
        finally:
            self.critical -= 1
            if not self.critical and self.pending is not None:
                signum, self.pending = self.pending, None
                raise KeyboardInterrupt(f"signal {signum}")

    @contextlib.contextmanager
    def installed(self):
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        old = {sig: signal.signal(sig, self.handler) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for sig, h in old.items():
                signal.signal(sig, h)


def _progress_bar(total: int, progress: bool, desc: str):
    from tqdm import tqdm
    disable = (not progress) or not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty())
    return tqdm(total=total, desc=desc, unit="case", file=sys.stderr, disable=disable,
                dynamic_ncols=True, smoothing=0.1)


def run_sweep(cases: Iterable[Case], store: ResultStore | str | Path, *, vehicle=None,
              jobs: int | None = None, scheduler=None, progress: bool = True,
              retry_failed: bool = False, description: dict | None = None,
              follow_ups=()) -> SweepSummary:
    """Run every case not yet in the store; write each one as it completes.

    Parameters
    ----------
    cases : iterable of Case
    store : ResultStore or folder
    vehicle : path, VehicleParams or None (default vehicle)
    jobs : int, optional
        Local worker processes (default: the usable cores).  ``1`` runs in
        this process.  Ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``tcp://host:8786``) or a Client; the
        workers need saps installed (the vehicle is sent to them).
    progress : bool
        A progress bar on stderr (only when stderr is a terminal).
    retry_failed : bool
        Run cases recorded as failed again (default: keep their record).
    description : dict, optional
        Stored in the manifest under ``"sweep"`` (e.g. the command line).
    follow_ups : sequence of (sources, make), optional
        Cases that depend on stored results (the spot checks of a study):
        ``make()`` returns more cases and is called once every case of
        ``sources`` (Cases, a part of ``cases``) is in the store, done or
        failed; its cases join this sweep ahead of the jobs not yet started,
        so that they run beside the rest instead of after it (the sources
        are handed out first).  An exception of ``make`` lets the sweep
        finish and is raised at its end.  An interrupted sweep makes no
        follow-up whose sources it did not finish.

    Ctrl-C or SIGTERM cancels what is pending and returns with
    ``interrupted=True``; everything finished is in the store.
    """
    _check_not_bootstrapping()
    wall0 = time.perf_counter()
    params = _vehicle(vehicle)
    digest = vehicle_digest(params)
    store = store if isinstance(store, ResultStore) else ResultStore(store)
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise SapsInputError("jobs must be a positive integer", key="jobs", value=jobs,
                             allowed="1, 2, ...")
    unique: dict[str, Case] = {}
    for c in cases:
        c = c.resolved()
        unique.setdefault(case_id(c, digest), c)
    summary = SweepSummary(store=str(store.path), total=len(unique))
    with store.lock():
        summary.removed_temporary = len(store.clean_temporary())
        store.write_manifest([(cid, c.to_dict()) for cid, c in unique.items()],
                             vehicle=params.source, vehicle_digest=digest, extra=description)

        def to_run(items):
            """The ``(id, case)`` of ``items`` that need a run (counted as skipped otherwise)."""
            out = []
            for cid, c in items:
                state, rec = store.state(cid)
                retry = retry_failed or (state == "failed" and bool((rec.get("error") or {})
                                                                    .get("retryable")))
                if state == "ok" or (state == "failed" and not retry):
                    summary.skipped += 1
                else:
                    out.append((cid, c))
            return out

        todo = to_run(unique.items())
        summary.remaining = len(todo)
        queued = {cid for cid, _ in todo}
        waiting = [({case_id(c.resolved(), digest) for c in src} & queued, make)
                   for src, make in follow_ups]
        first = set().union(*(ids for ids, _ in waiting))
        todo = [x for x in todo if x[0] in first] + [x for x in todo if x[0] not in first]
        errors = []
        bar = None

        def follow() -> list:
            """The ``(id, case)`` of every follow-up whose sources are all stored."""
            new = []
            for entry in [w for w in waiting if not w[0]]:
                waiting.remove(entry)
                try:
                    made = [c.resolved() for c in entry[1]()]
                except Exception as exc:  # noqa: BLE001 -- raised once the sweep is over
                    errors.append(exc)
                    continue
                added = {}
                for c in made:
                    cid = case_id(c, digest)
                    if cid not in unique:
                        unique[cid] = added[cid] = c
                if added:
                    store.write_manifest([(cid, c.to_dict()) for cid, c in added.items()],
                                         vehicle=params.source, vehicle_digest=digest,
                                         extra=description)
                summary.total += len(added)
                new += to_run(added.items())
            summary.remaining += len(new)
            if new and bar is not None:
                bar.total += len(new)
                bar.refresh()
            return new

        todo += follow()                       # (sources already stored)
        if scheduler is not None:
            summary.backend = "dask"
        else:
            summary.jobs = jobs or _default_jobs()
            if not first:          # no more workers than jobs (unless follow-ups will come)
                summary.jobs = max(1, min(summary.jobs, len(todo) or 1))
            summary.backend = "inline" if summary.jobs == 1 else "processes"
        bar = _progress_bar(len(todo), progress,
                            f"saps sweep ({summary.skipped} of {summary.total} already done)"
                            if summary.skipped else "saps sweep")

        interrupts = _Interrupts()

        def done(out: dict, expected: str):
            if out["id"] != expected:          # cannot happen unless the hash changed
                out["record"]["id_computed_by_worker"] = out["id"]
            with interrupts.atomic():          # stored and counted, or neither
                store.write_case(expected, out["record"], out["arrays"])
                for ids, _ in waiting:
                    ids.discard(expected)
                summary.ran += 1
                summary.remaining -= 1
                if out["record"]["status"] == "ok":
                    summary.ok += 1
                else:
                    summary.failed += 1
                    summary.failed_ids.append(expected)
            if out["record"]["status"] != "ok":
                bar.set_postfix_str(f"{summary.failed} failed")
            bar.update(1)

        try:
            with interrupts.installed():
                if scheduler is not None:
                    while todo:
                        _run_dask(todo, params, digest, scheduler, done, summary)
                        todo = follow()
                elif summary.jobs == 1:
                    queue = plan_jobs(todo, 1)
                    while queue:
                        job = queue.pop(0)
                        for out, (cid, _) in zip(run_cases([c for _, c in job], params), job):
                            done(out, cid)
                        queue[:0] = plan_jobs(follow(), 1)
                elif todo:
                    summary.worker_restarts, summary.worker_deaths = _run_pool(
                        plan_jobs(todo, summary.jobs), params, digest, summary.jobs, done,
                        more=lambda: plan_jobs(follow(), summary.jobs))
        except KeyboardInterrupt:
            summary.interrupted = True
        finally:
            bar.close()
            with contextlib.suppress(OSError):
                store.write_table()
    summary.wall_time_s = time.perf_counter() - wall0
    if errors:
        raise errors[0]
    return summary


def _run_pool(todo, params, digest, jobs, done, max_restarts: int = 2, more=list):
    """Local processes, at most ``jobs`` jobs of :func:`plan_jobs` (a case or
    a batch, lists of ``(case id, case)``) handed out at a time (so a stop
    waits for the running jobs only).  ``more()``, called after each finished
    job, returns jobs to hand out before the others (the sweep's follow-ups).
    The workers run their BLAS on one thread (:func:`_single_threaded_children`).

    A worker that dies (``kill -9``, the out-of-memory killer, a segfault),
    before or after the first case has finished, breaks the pool: it is
    restarted and the unfinished jobs are handed out again, at most
    ``max_restarts`` times; at the next death every unfinished case is
    recorded as failed (retryable) with the cause.  Each death is reported
    (:func:`_worker_death`).  Workers that could not start at all (exited
    with an error before running any job of the first pool: the missing
    main guard of a script, :data:`MAIN_GUARD_STATUS`, or a broken
    installation) raise :class:`SapsError` instead, since a new pool would
    fail the same way.

    Returns ``(restarts, deaths)``: the number of restarts and the death
    reports."""
    ctx = multiprocessing.get_context("spawn")       # no fork of a threaded parent
    with _single_threaded_children():
        return _run_pool_spawned(ctx, todo, params, digest, jobs, done, max_restarts, more)


def _run_pool_spawned(ctx, todo, params, digest, jobs, done, max_restarts, more=list):
    pending = list(todo)
    restarts, deaths = 0, []
    while pending:
        # slot k: the pid of the worker running the job handed out in slot k (0: not yet)
        slots = ctx.RawArray("q", jobs)
        ex = cf.ProcessPoolExecutor(max_workers=min(jobs, len(pending)), mp_context=ctx,
                                    initializer=_worker_init, initargs=(slots,))
        # every worker started by the first submit, before the pool's manager
        # thread (as for fork): when a worker dies while a later submit spawns
        # another, the broken pool stops the workers it knew, then joins the
        # new one, which runs a job and blocks for ever sending a result that
        # nobody reads (seen here, CPython 3.11)
        if hasattr(ex, "_safe_to_dynamically_spawn_children"):
            ex._safe_to_dynamically_spawn_children = False
        queue, running, broken, broken_exc = list(pending), {}, [], None
        free, procs = list(range(jobs)), {}
        finished = 0

        def submit():
            nonlocal broken_exc
            while queue and len(running) < jobs and not broken:
                job, slot = queue[0], free[-1]
                slots[slot] = 0
                try:
                    fut = ex.submit(_run_job, slot, [c for _, c in job], params)
                except cf.process.BrokenProcessPool as exc:
                    broken_exc = exc
                    broken.append((queue.pop(0), 0))
                    return
                finally:                          # (workers are started by submit)
                    procs.update(getattr(ex, "_processes", None) or {})
                running[fut] = (job, free.pop())
                queue.pop(0)

        def collect(fut):
            nonlocal broken_exc, finished
            job, slot = running.pop(fut)
            try:
                outs = fut.result()
            except cf.process.BrokenProcessPool as exc:
                broken.append((job, slots[slot]))
                broken_exc = exc
                return
            except Exception as exc:  # noqa: BLE001 (pickling errors etc.)
                outs = [_failed_outside(c, digest, exc, "the worker could not run the case")
                        for _, c in job]
            free.append(slot)
            finished += 1
            for out, (cid, _) in zip(outs, job):
                done(out, cid)
        try:
            submit()
            while running:
                completed, _ = cf.wait(list(running), return_when=cf.FIRST_COMPLETED)
                for fut in completed:
                    collect(fut)
                queue[:0] = more()
                submit()
        except KeyboardInterrupt:
            # Ctrl-C / SIGTERM: start nothing more and let the running jobs (at
            # most one per worker) finish and be stored.  Terminating a worker
            # instead can kill it in the middle of sending its result, which
            # leaves a partial message in the result pipe and hangs the executor
            # for good (seen once in the test suite).
            try:
                for fut in cf.as_completed(list(running)):
                    if fut in running:
                        collect(fut)
            except KeyboardInterrupt:          # a second one: stop at once
                _kill_pool(ex)
                ex.shutdown(wait=False, cancel_futures=True)
                raise
            ex.shutdown(wait=True)
            raise
        except BaseException:
            for f in running:
                f.cancel()
            _kill_pool(ex)
            ex.shutdown(wait=True, cancel_futures=True)
            raise
        ex.shutdown(wait=True)                 # (joins the workers: their exit codes are known)
        if not broken:
            break
        death = _worker_death(procs, broken, broken_exc)
        deaths.append(death)
        codes = [w["exitcode"] for w in death["workers"]]
        if (not restarts and not finished and not any(pid for _, pid in broken)
                and codes and all(c is not None and c > 0 for c in codes)):
            raise SapsError(_start_failure(death))    # (no job started: a new pool fails too)
        restarts += 1
        unfinished = [job for job, _ in broken] + queue
        death["restarted"] = restarts <= max_restarts
        death["unfinished"] = [cid for job in unfinished for cid, _ in job]
        if not death["restarted"]:
            for cid, c in [x for job in unfinished for x in job]:
                done(_failed_outside(c, digest, RuntimeError(
                    "a worker process died while this case was pending or running, "
                    f"{restarts} times (the last: {death['message']})"), "worker crashed"), cid)
            break
        pending = unfinished
    return restarts, deaths


#: exit status of a worker that found itself importing a script's unguarded
#: top level (``run_sweep`` called while multiprocessing bootstraps it)
MAIN_GUARD_STATUS = 86


def _check_not_bootstrapping():
    """In a spawned worker that imports the main module, :func:`run_sweep`
    was reached from that script's top level, which has no
    ``if __name__ == "__main__":`` guard: say so on stderr and end this
    worker with :data:`MAIN_GUARD_STATUS` (the parent reports it)."""
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        main = getattr(sys.modules.get("__mp_main__"), "__file__", None) or "the main module"
        print(f"saps: a sweep worker process, importing {main}, reached run_sweep: the "
              "script needs `if __name__ == \"__main__\":` around its top level",
              file=sys.stderr)
        raise SystemExit(MAIN_GUARD_STATUS)


def _exit_cause(exitcode) -> str:
    """How a process ended, from its exit code (negative: the signal)."""
    if exitcode is None:
        return "died (exit status unknown)"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = "unknown signal"
        more = ": kill -9 or the out-of-memory killer" if -exitcode == signal.SIGKILL else ""
        return f"killed by signal {-exitcode} ({name}{more})"
    if exitcode == MAIN_GUARD_STATUS:
        return (f"exited with status {exitcode} (it imported the main module, whose top "
                "level calls run_sweep)")
    return f"exited with status {exitcode}"


def _worker_death(procs: dict, lost, exc) -> dict:
    """The report of a broken pool: which worker(s) died, how, and on which
    cases.  ``procs`` are the pool's processes (pid -> Process, joined),
    ``lost`` the unfinished jobs with the pid of the worker that had started
    each (0: not started).  A worker that died by itself is one with an exit
    code other than 0 and SIGTERM (which the pool sends to the others once
    it is broken); if there is none (a worker stopped with ``kill``, or a
    result that could not be read: ``exc``'s cause), every SIGTERM'd worker
    is named."""
    codes = {pid: p.exitcode for pid, p in procs.items()}
    dead = [pid for pid, c in codes.items() if c not in (0, -signal.SIGTERM)]
    by_itself = bool(dead)
    dead = dead or [pid for pid, c in codes.items() if c == -signal.SIGTERM]
    workers, idle = [], {}
    for pid in dead:
        ran = [cid for job, on in lost if on == pid for cid, _ in job]
        workers.append({"pid": pid, "exitcode": codes[pid], "cause": _exit_cause(codes[pid]),
                        "cases": ran})
        if not ran:
            idle.setdefault(workers[-1]["cause"], []).append(str(pid))

    def who(pids, cause):
        many = len(pids) > 1
        verb = ("were " if many else "was ") if cause.startswith("killed") else ""
        return f"worker process{'es' if many else ''} {', '.join(pids)} {verb}{cause}"
    parts = [f"{who([str(w['pid'])], w['cause'])} while running case " + ", ".join(w["cases"])
             for w in workers if w["cases"]]
    parts += [f"{who(p, cause)} before {'they' if len(p) > 1 else 'it'} started a case"
              for cause, p in idle.items()]
    text = "; ".join(parts) or f"a worker process died ({exc})"
    cause = [ln.strip("' ") for ln in str(getattr(exc, "__cause__", None) or "").splitlines()]
    cause = [ln for ln in cause if ln]
    if cause and not by_itself:
        text += f" (the pool reported: {cause[-1]})"
    return {"workers": workers, "message": text}


def _start_failure(death: dict) -> str:
    """The error of workers that could not start (see :func:`_run_pool`)."""
    msg = f"the sweep's worker processes could not start: {death['message']}"
    if any(w["exitcode"] == MAIN_GUARD_STATUS for w in death["workers"]):
        return (msg + ". The script that calls run_sweep must guard its top level with "
                "`if __name__ == \"__main__\":` (worker processes are spawned and import "
                "the main module)")
    return msg + " (its error is printed above, on stderr); run with jobs=1 to see it here"


def _run_job(slot: int, cases, vehicle) -> list[dict]:
    """:func:`run_cases` in a pool worker, which first writes its pid in the
    job's slot (so that the sweep knows the cases of a worker that dies)."""
    _SLOTS[slot] = os.getpid()
    return run_cases(cases, vehicle)


def _run_dask(todo, params, digest, scheduler, done, summary):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise SapsInputError("the Dask path needs the 'distributed' package (the cluster "
                             "extra)", key="scheduler", value=str(scheduler),
                             allowed="pip install 'saps[cluster]'") from None
    own = not hasattr(scheduler, "submit")
    if own:
        try:
            client = Client(scheduler, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SapsInputError(f"cannot connect to the Dask scheduler ({exc})",
                                 key="scheduler", value=str(scheduler),
                                 allowed="the address of a running dask scheduler, "
                                         "e.g. tcp://host:8786") from None
    else:
        client = scheduler
    futs = []
    try:
        with contextlib.suppress(Exception):
            summary.jobs = int(sum(client.nthreads().values())) or 1
        run = uuid.uuid4().hex[:8]
        keys = [f"saps-case-{cid}-{run}" for cid, _ in todo]
        futs = client.map(run_case, [c for _, c in todo], vehicle=params, key=keys)
        by_key = {f.key: (cid, c) for f, (cid, c) in zip(futs, todo)}
        for fut in as_completed(futs, loop=client.loop):
            cid, c = by_key[fut.key]
            try:
                out = fut.result()
            except Exception as exc:  # noqa: BLE001 (KilledWorker, lost workers, ...)
                out = _failed_outside(c, digest, exc, "the Dask worker could not run the case")
            fut.release()
            done(out, cid)
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(futs)
        raise
    finally:
        if own:
            with contextlib.suppress(Exception):
                client.close()
