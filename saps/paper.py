"""The paper study end to end: run every figure's cases, then plot and report.

Each figure of the paper has a small config in ``studies/figNN_*.toml``
(title, kind, plant(s), speeds, controllers, design models).  ``run_paper``
unions their cases into one sweep (:mod:`saps.sweep`, resumable, parallel),
adds the modal analysis (Fig. 3) and the beam calibration (Fig. 7), and
``build_report`` turns the stored results into figures, tables and the
paper-vs-saps comparison.  Running and plotting are separate: the report is
built from the result store alone.

The report's sections: each study kind has one builder
(:func:`section_builder`, :data:`SECTION_BUILDERS`); a new kind of study is
one new builder.  The summary (verdict counts, saps beside the paper, what
is not reproduced and why -- :data:`WHY`) opens the report.
"""

from __future__ import annotations

import json
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SapsInputError
from .io import atomic_write_json

STUDIES = Path(__file__).resolve().parent.parent / "studies"
#: the paper's published numbers (§3.1.1, §5.1, Table 1, Fig. 15)
PAPER = {
    "modes_hz": (8.0, 8.8, 10.9, 11.8),
    "resonance_kmh": (157, 173, 212, 230),
    "nmvz_change": {"Q1": (-68, -74), "Q2": (-75, -76)},          # front, centre, %
    "band_8_16_centre": {"q": -71, "ttheta": -72},
    "table1": {  # 1-8 Hz then 8-16 Hz (our reading of the garbled row), %
        "centre": {"cz": (-71, 39), "ctheta": (32, 43), "q": (13, -71), "tz": (-32, 86),
                   "ttheta": (7, -72), "Q1": (-65, -78), "Q2": (-59, -80)},
        "rear": {"cz": (0, 24), "ctheta": (-24, 35), "q": (13, -37), "tz": (-17, 79),
                 "ttheta": (19, -69), "Q1": (-35, -72), "Q2": (-38, -79)}},
    "peak_force_n": 5000.0,
}


#: how saps reads the paper's Table 1 (the caption of saps's Table 1)
TABLE1_READING = (
    "The paper's values in brackets are saps's reading of its table, whose text keeps only "
    "the centre and rear rows of 14 values, without column headings: seven 1-8 Hz values, "
    "then seven 8-16 Hz values, each in the order cz, ctheta, q, tz, ttheta, Q1, Q2. The "
    "8-16 Hz reading agrees with the paper's text (q -71 %, ttheta -72 % at the centre); the "
    "1-8 Hz one does not fully: the text says cz and ctheta do less than tz at every "
    "location, this reading has cz -71 % against tz -32 % at the centre, so the 1-8 Hz "
    "brackets are uncertain.")

#: how the report's numbers are computed (the summary's first paragraph)
METHODS = (
    "How the numbers are computed (saps.comfort): PSDs by Welch's method (Hann window, "
    "segments of 1/{res:g} Hz = {seg:g} s, 50 % overlap, mean removed); band RMS from the "
    "periodogram of the whole record, summed over f1 <= f < f2 (brick-wall band, Parseval); "
    "N_MVz (EN 12299) = 6 x the 95th percentile of the Wb-weighted RMS of consecutive 5 s "
    "windows: {n} in a {T:g} s record, where the standard asks for 5 min (60 windows). "
    "Figures and band-RMS values are of the first track seed ({seed}); an N_MVz change "
    "marked 'mean of N seeds' is the change of the mean over those seeds.")

#: bands of the "where does SAPS not help" table (the Wb weighting still
#: counts up to 80 Hz: 0.53 at 31.5 Hz)
WHY_BANDS = ((1.0, 8.0), (8.0, 16.0), (16.0, 40.0), (40.0, 80.0))
WHY_TEXT = (
    "A rise above 16 Hz while 1-16 Hz falls is the semi-active constraint at work: the damper "
    "force must change sign with the damper speed, and at high speed that speed is dominated by "
    "wheelset vibration above 20 Hz (slab harmonics, 17.8/35.7 Hz at 350 km/h), so the clipped "
    "force follows it and the secondary dampers (pure viscous in both models) carry it to the "
    "car-body. The ideal actuator (--dampers active) does not do this, and the lag on the damping "
    "coefficient (--lag coefficient) halves it; see docs/status.md.")


def _match_modes(paper_hz, modes):
    """One model mode per paper mode at most, each used once: the closest
    pair (relative frequency deviation) first, then the next closest among
    the rest (None where the model has fewer modes than the paper)."""
    pairs = sorted((abs(m["frequency_hz"] / fp - 1), i, k)
                   for i, fp in enumerate(paper_hz) for k, m in enumerate(modes))
    best, used = [None] * len(paper_hz), set()
    for _, i, k in pairs:
        if best[i] is None and k not in used:
            best[i] = modes[k]
            used.add(k)
    return best


def _band_rms_rows(fs, bands):
    """Band RMS of a one-sided PSD ``fs = (f, S)`` for each band ``(a, b)``:

    .. math:: \\sqrt{\\int_a^b S(f)\\,df}

    by the trapezoidal rule on the grid points inside the band and ``S``
    interpolated linearly at ``a`` and ``b`` (exact for a PSD linear between
    its grid points, whatever the band edges)."""
    f, S = (np.asarray(x, float) for x in fs)
    out = []
    for a, b in bands:
        inner = (f > a) & (f < b)
        ff = np.concatenate([[a], f[inner], [b]])
        SS = np.concatenate([[np.interp(a, f, S)], S[inner], [np.interp(b, f, S)]])
        out.append(float(np.sqrt(np.trapezoid(SS, ff))))
    return out


def load_studies(folder: Path = STUDIES) -> dict:
    out = {}
    for f in sorted([*folder.glob("fig*.toml"), *folder.glob("mr_*.toml"),
                     *folder.glob("beyond_*.toml")]):
        try:
            cfg = tomllib.loads(f.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise SapsInputError(f"not a valid TOML file: {exc}", source=str(f)) from None
        for key in ("title", "kind", "speeds", "controllers"):
            if key not in cfg:
                raise SapsInputError(f"key '{key}' is missing", source=str(f), key=key)
        if cfg["kind"] not in SECTION_BUILDERS:
            raise SapsInputError("unknown study kind", source=str(f), key="kind",
                                 value=cfg["kind"], allowed=", ".join(SECTION_BUILDERS))
        if "seed_speeds" in cfg:
            sp = cfg["seed_speeds"]
            ok = isinstance(sp, list) and all(isinstance(v, (int, float)) for v in sp)
            if not ok or not all(_among(v, _speeds(cfg["speeds"])) for v in sp):
                raise SapsInputError("seed_speeds must be a list of speeds of the study",
                                     source=str(f), key="seed_speeds", value=sp,
                                     allowed=f"a subset of speeds = {cfg['speeds']}")
        out[f.stem] = cfg
    if not out:
        raise SapsInputError("no study configs (fig*.toml)", source=str(folder))
    return out


def _among(v, speeds) -> bool:
    return any(abs(v - w) < 1e-9 for w in speeds)


def _speeds(spec):
    if isinstance(spec, str):
        a, b, step = (float(v) for v in spec.split(":"))
        return list(np.arange(a, b + 1e-9, step))
    return [float(v) for v in spec]


def paper_cases(studies: dict, plant: str, duration: float, seeds, track: str, dt: float,
                params=None):
    """The union of every study's cases (a list of saps.run.Case); a study kind
    with its own case list (:data:`CASE_SOURCES`) makes it from ``params``."""
    from .sweep import Case
    cases = {}
    for name, cfg in studies.items():
        if cfg["kind"] in CASE_SOURCES:
            if params is None:
                from .params import load_vehicle
                params = load_vehicle()
            cases.update(dict.fromkeys(CASE_SOURCES[cfg["kind"]][0](
                cfg, plant=plant, duration=duration, seeds=list(seeds), track=track, dt=dt,
                params=params)))
            continue
        plants = [plant if p == "main" else p for p in cfg.get("plants", [cfg.get("plant", "main")])]
        all_seeds = cfg.get("seeds") == "all"
        seed_speeds = _speeds(cfg["seed_speeds"]) if "seed_speeds" in cfg else None
        for pl in plants:
            for v in _speeds(cfg["speeds"]):
                every = all_seeds and (seed_speeds is None or _among(v, seed_speeds))
                study_seeds = seeds if every else seeds[:1]
                for c in cfg["controllers"]:
                    dms = [None] if c == "passive" else cfg.get("design_models", ["coupling"])
                    for dm in dms:
                        for s in study_seeds:
                            case = Case(model=pl, controller=c, speed_kmh=float(v), seed=int(s),
                                        duration=duration, design_model=dm, track=track, dt=dt)
                            cases[case] = None
    return list(cases)


def run_paper(out: Path, *, plant: str = "detailed", duration: float = 60.0, seeds=(1, 2, 3),
              track: str | None = None, dt: float = 1e-3, jobs=None, scheduler=None,
              vehicle=None, progress: bool = True, studies: dict | None = None) -> dict:
    """Run (or resume) every case of the paper study into ``out/store``, and
    the products that need no case: ``modes.json``, the mode pictures and
    (detailed plants) ``calibration.json``.

    Those products come first, so that they overlap the work instead of
    following it: the beam calibration (its own FE car-body, with the converter
    rigid, ~35 s) in a process of its own (:class:`saps.sweep.SideJob`;
    inline with ``jobs=1``) while this process builds the plant's FE modes for
    the modes and pictures, which the sweep's workers then read from the cache
    instead of each building them at the same time.
    """
    from .params import load_vehicle
    from .sweep import SideJob
    from .track import DEFAULT_TRACK
    out = Path(out)
    studies = studies or load_studies()
    params = load_vehicle(vehicle)
    track = track or DEFAULT_TRACK
    cases = paper_cases(studies, plant, duration, list(seeds), track, dt, params=params)
    cal_file = out / "calibration.json"
    side = None
    if _detailed(plant) and not _calibration_current(cal_file):
        side = SideJob(_calibration_record, params, duration,
                       inline=jobs == 1 and scheduler is None)
    try:
        _modes_products(out, params, plant)
        summary, n_cases = _paper_sweeps(out, studies, cases, plant=plant, duration=duration,
                                         seeds=seeds, track=track, dt=dt, jobs=jobs,
                                         scheduler=scheduler, vehicle=vehicle, params=params,
                                         progress=progress)
        if side is not None:
            atomic_write_json(cal_file, side.result())
    finally:
        if side is not None:
            side.close()
    atomic_write_json(out / "paper.json", {"plant": plant, "duration_s": duration,
                                           "seeds": list(seeds), "studies": studies,
                                           "track": track, "dt": dt,
                                           "sweep": summary.to_json()})
    return {"sweep": summary, "n_cases": n_cases}


def _paper_sweeps(out, studies, cases, *, plant, duration, seeds, track, dt, jobs, scheduler,
                  vehicle, params, progress):
    """The paper's cases, and in the same sweep the cases that depend on
    stored results (the spot checks of a study, :data:`CASE_SOURCES`: made
    from the store once that study's cases are in it); the sweep's summary
    and the number of its cases."""
    from functools import partial

    from .sweep import run_sweep
    kw = dict(plant=plant, duration=duration, seeds=list(seeds), track=track, dt=dt,
              params=params)
    follow_ups = []
    for cfg in studies.values():
        make_cases, follow, sources = CASE_SOURCES.get(cfg["kind"], (None, None, None))
        if follow is not None:
            follow_ups.append(((sources or make_cases)(cfg, **kw),
                               partial(_follow_up, follow, cfg, out / "store", kw)))
    summary = run_sweep(cases, out / "store", vehicle=vehicle, jobs=jobs, scheduler=scheduler,
                        progress=progress, description={"study": "paper", "plant": plant},
                        follow_ups=follow_ups)
    return summary, summary.total


def _follow_up(follow, cfg, store, kw):
    from .store import ResultStore
    return follow(cfg, ResultStore(store, create=False), **kw)


def _modes_products(out: Path, params, plant) -> None:
    """``modes.json`` and the mode pictures, unless the run has them."""
    modes_file = out / "modes.json"
    if not modes_file.exists():
        atomic_write_json(modes_file, _modes_json(params, plant))
    fig_dir = out / "figures"
    if _pictured_modes(fig_dir) is None:
        _mode_pictures(params, plant, fig_dir)


def _calibration_record(params, duration: float) -> dict:
    """The content of ``calibration.json``: the beam fitted to the FE car-body
    (:func:`saps.detailed.calibration.calibrate_beam`) on a record of the
    cases' duration within 10-60 s, at the FE's own first vertical bending (the
    paper's procedure; its time histories at every 4th sample), and the same fit
    with the beam at the 7-DOF models' ``carbody.bending_frequency``
    (``at_vehicle_frequency``)."""
    from .detailed.calibration import MIN_RECORD_S, calibrate_beam
    from .detailed.carbody import carbody_modes
    d = min(max(duration, MIN_RECORD_S), 60.0)
    cb = carbody_modes(params, converter="rigid")
    r = calibrate_beam(params, cb, duration=d)
    rv = calibrate_beam(params, cb, duration=d, beam_frequency=params.carbody.bending_frequency)
    return {**r.to_json(), "t": r.t[::4], "fe": {k: v[::4] for k, v in r.fe.items()},
            "beam": {k: v[::4] for k, v in r.beam.items()},
            "at_vehicle_frequency": rv.to_json()}


def _calibration_current(path: Path) -> bool:
    """A ``calibration.json`` of this version (one without the fit at the
    vehicle's beam frequency is made again)."""
    try:
        return "at_vehicle_frequency" in json.loads(path.read_text())
    except (OSError, ValueError):
        return False


def _detailed(plant: str) -> bool:
    """The detailed Exudyn model, nonlinear or linearised (the same modes)."""
    return plant in ("detailed", "detailed-linear")


#: the rule that picks Fig. 3's modes, recorded in ``figures/modes.done`` (a run
#: whose pictures were picked by another rule draws them again)
FIG3_RULE = "vertical bending (label), bending share >= 0.1, 6-14 Hz"


def is_vertical_bending(mode: dict) -> bool:
    """A mode (``Mode.to_json()`` form) that Fig. 3 and the mode comparison count as
    a coupled car-body vertical-bending mode: 6-14 Hz, a car-body bending share of
    at least 0.1 and "bending" in its label, but not "lateral bending".  The share
    counts every flexible coordinate of the car-body, so breathing, torsion and
    lateral bending are told apart by the label."""
    label = mode["label"]
    return (6.0 <= mode["frequency_hz"] <= 14.0
            and mode["participation"].get("carbody_bending", 0.0) >= 0.1
            and "bending" in label and "lateral bending" not in label)


def _pictured_modes(fig_dir: Path) -> list | None:
    """``[(frequency_hz, label), ...]`` of the Fig. 3 pictures in ``fig_dir``, or None
    when there are none or they were picked by another rule than :data:`FIG3_RULE`."""
    try:
        done = json.loads((fig_dir / "modes.done").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(done, dict) or done.get("rule") != FIG3_RULE:
        return None
    return [tuple(m) for m in done["modes"]]


def _mode_pictures(params, plant, fig_dir: Path):
    """Fig. 3: pictures of the coupled vertical-bending modes (plant model, 6-14 Hz)."""
    from .modal import reduced_modes
    from .plots import detailed_mode_drawing, reduced_mode_drawing, save_mode_pictures
    from .reduced import build_reduced
    if _detailed(plant):
        from .detailed.linear import detailed_modes
        from .detailed.vehicle import build_detailed
        model = build_detailed(params, speed=230 / 3.6)
        modes = [m for m in detailed_modes(model, fmax=14.0) if m.damping_ratio < 1.0]
        drawing = lambda m: detailed_mode_drawing(model, m)  # noqa: E731
    else:
        model = build_reduced(params, plant)
        modes = reduced_modes(model)
        drawing = lambda m: reduced_mode_drawing(model, m)  # noqa: E731
    coupled = [m for m in modes if is_vertical_bending(m.to_json())]
    for old in fig_dir.glob("fig3_*.png"):          # pictures of another rule
        old.unlink()
    save_mode_pictures([drawing(m) for m in coupled], fig_dir, prefix="fig3")
    atomic_write_json(fig_dir / "modes.done", {
        "rule": FIG3_RULE, "modes": [[float(m.frequency_hz), m.label] for m in coupled]})
    if _detailed(plant):
        model.close()


def _modes_json(params, plant):
    from .modal import reduced_modes
    from .reduced import build_reduced
    out = {m: [x.to_json() for x in reduced_modes(build_reduced(params, m))]
           for m in ("classic", "coupling")}
    if _detailed(plant):
        from .detailed.linear import detailed_modes
        out["detailed"] = [m.to_json() for m in detailed_modes(params, fmax=20.0)
                           if m.damping_ratio < 1.0]
    return out


# ---------------------------------------------------------------- report
#: the reasons of what is not reproduced (docs/status.md, docs/detailed_modes.md)
WHY = {
    "modes_detailed": "the detailed model's bogie-pitch + longitudinal mode near 8.8 Hz{near} "
                      "is not counted as a bending mode; the changes that add bending to it "
                      "take it out of the 10.9 Hz mode (docs/detailed_modes.md, "
                      "studies/mode_ablation.py)",
    "modes_reduced": "the 7-DOF models have a single car-body bending mode (the beam's first), "
                     "so at most one of the paper's four coupled bending modes can be matched; "
                     "the others need the converter and the shell structure of a detailed "
                     "car-body (parameters.md §2.3)",
    "band_8_16": "q weights the one bending mode of the 7-DOF-Coupling design model (11.9 Hz); "
                 "in the detailed plant the first bending is spread over three coupled modes "
                 "(7.9, 10.9, 11.8 Hz, docs/detailed_modes.md), so q alone reaches part of it",
    "nmvz_paper_weights": "the paper's weights were tuned for its vehicle (Table A.1 is "
                          "missing); refined on this plant from the paper's Q2 (Q2-tuned) they "
                          "reach the paper's reductions (docs/status.md)",
    "nmvz_front": "at the front the clipping to d_min..d_max and the 10 ms lag cap the "
                  "reduction: with an ideal actuator the same Q2 law reaches the paper's cut "
                  "(docs/status.md, 'The front with an ideal actuator')",
    "nmvz_front_q1": "Q1 weights the car-body modes only, and its law does little at the front "
                     "of this plant: with an ideal actuator it cuts less there than with the "
                     "semi-active dampers, whose added damping gives most of the front's cut "
                     "(docs/status.md, 'The front with an ideal actuator')",
    "nmvz_tuned": "the controller sees a plant that differs from its design model (more FE "
                  "modes, bogie modes with wheelset surge), on top of the clipping and lag "
                  "(docs/status.md)",
    "peak_force": "the damper speed carries wheelset vibration above 20 Hz, which the clipped "
                  "force follows (docs/status.md)",
    "peak_speed": "where the passive N_MVz peaks over speed depends on the slab line against "
                  "the broadband track level, an assumed input (the vehicle file's [track], "
                  "calibrated on the passive vehicle; docs/status.md)",
    "calibration": "the FE car-body of saps was softened so that the detailed plant has the "
                   "paper's coupled modes (docs/detailed_modes.md; its first vertical bending "
                   "with the converter rigid is in the section, the paper's 7-DOF beam is at "
                   "11.9 Hz); the beam fitted to it has another lever, and the FE's other "
                   "modes add to its response, which one beam mode cannot follow (the fit's "
                   "NRMSE in the section)",
}


def load_meta(run_dir: Path) -> dict:
    """``paper.json`` of a paper run; :class:`SapsInputError` naming the file if
    it is missing, unreadable or not a paper run's."""
    f = Path(run_dir) / "paper.json"
    if not f.is_file():
        raise SapsInputError("not a paper run folder (no paper.json)", source=str(run_dir),
                             allowed="the --out folder of `saps paper`")
    try:
        meta = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise SapsInputError(f"cannot be read ({exc}); rerun `saps paper --out "
                             f"{run_dir}` to write it again (finished cases are kept)",
                             source=str(f)) from None
    need = {"plant": str, "studies": dict, "seeds": list, "duration_s": (int, float),
            "track": str, "dt": (int, float)}
    for key, typ in need.items():
        if not isinstance(meta, dict) or not isinstance(meta.get(key), typ):
            raise SapsInputError("not a paper run description (missing or malformed key)",
                                 source=str(f), key=key,
                                 allowed="the paper.json written by `saps paper`")
    return meta


@dataclass
class ReportContext:
    """What every section builder reads: the run, its results and the report."""

    run_dir: Path
    meta: dict
    params: object
    store: object
    recs: dict
    rep: object
    comps: list = field(default_factory=list)
    claims: list = field(default_factory=list)       # saps.claims.Claim

    @property
    def plant(self) -> str:
        return self.meta["plant"]

    @property
    def seeds(self) -> list:
        return self.meta["seeds"]

    def get(self, model, ctrl, v, seed=None, dm="coupling"):
        """The stored record of a case (``None`` if it is not done)."""
        dm = None if ctrl == "passive" else dm
        return self.recs.get((model, ctrl, dm, float(v),
                              int(seed if seed is not None else self.seeds[0])))

    def seed_records(self, model, ctrl, v, dm="coupling") -> list:
        """The stored records of a case over the run's seeds (those that are done)."""
        return [r for r in (self.get(model, ctrl, v, seed=s, dm=dm) for s in self.seeds)
                if r is not None]

    def psd(self, rec, pos):
        a = self.store.load_arrays(rec["id"])
        return a["f"], a[f"S_{pos}"]

    def arrays(self, rec):
        return self.store.load_arrays(rec["id"])


def _index(store, cases, vehicle_digest: str) -> tuple[dict, list]:
    """``(records, missing)`` of this run's ``cases`` (:func:`paper_cases` of
    its ``paper.json``), each looked up once by its full case id: a store that
    also holds cases of an earlier run into the same folder (another duration,
    track, step, or a preset tuned since) gives only this run's.

    ``records``: (model, controller, design model, speed, seed) -> record of
    each finished case with the paper's dampers (a study's variants -- MR
    dampers, faults, another d_min -- are looked up by their case id by the
    study, :mod:`saps.mr_study`); ``missing``: the ids of the cases without a
    file (a manifest rebuilt by ``--repair`` lists only the cases it found;
    corrupt ones are the store report's)."""
    from .run import Case
    from .sweep import case_id
    later = {f.name for f in Case.__dataclass_fields__.values() if f.metadata.get("since", 1) > 1}
    recs, missing = {}, []
    for case in cases:
        cid = case_id(case, vehicle_digest)
        state, rec = store.state(cid)
        if state == "missing":
            missing.append(cid)
        c = case.resolved().to_dict()
        if later & set(c) or c.get("dampers", "semi-active") != "semi-active":
            continue
        key = (c["model"], c["controller"], c.get("design_model"), float(c["speed_kmh"]),
               int(c["seed"]))
        if key in recs:
            raise RuntimeError(f"internal: two cases of the paper study have the key {key}")
        if state == "ok":
            recs[key] = rec
    return recs, missing


#: study kind -> the function that writes its section (see :func:`section_builder`)
SECTION_BUILDERS: dict = {}
#: study kind -> (cases(cfg, plant=, duration=, seeds=, track=, dt=, params=),
#: follow_up(cfg, store, **the same) or None: more cases made from the stored
#: results, sources(cfg, **the same) or None: the cases follow_up reads (None:
#: all of the study's)): a study whose cases are not the plant x speed x
#: controller grid of the figure configs
CASE_SOURCES: dict = {}


def section_builder(kind: str):
    """Register ``builder(ctx, name, cfg)`` as the section of studies of ``kind``."""
    def deco(fn):
        SECTION_BUILDERS[kind] = fn
        return fn
    return deco


def _psd_figures(ctx: ReportContext, cfg: dict):
    plant, speeds = ctx.plant, _speeds(cfg["speeds"])
    for pos in ("front", "centre"):
        curves = []
        if cfg.get("curves") == "speed":
            for v in speeds:
                r = ctx.get(plant, "passive", v)
                if r:
                    curves.append((f"{v:g} km/h", *ctx.psd(r, pos)))
        elif cfg.get("curves") == "plant":
            for pl in [plant if p == "main" else p for p in cfg["plants"]]:
                r = ctx.get(pl, "passive", speeds[0])
                if r:
                    curves.append((pl, *ctx.psd(r, pos)))
        else:
            for c in cfg["controllers"]:
                r = ctx.get(plant, c, speeds[0])
                if r:
                    curves.append((c, *ctx.psd(r, pos)))
        if curves:
            from .plots import plot_psds
            ctx.rep.figure(plot_psds(curves, f"{cfg['title']} — car-body {pos}"),
                           f"{cfg['title']}: {pos} (track seed {ctx.seeds[0]})")


@section_builder("psd")
def _psd_section(ctx, name, cfg):
    _psd_figures(ctx, cfg)


@section_builder("psd_and_table1")
def _table1_section(ctx, name, cfg):
    from .report import Comparison
    _psd_figures(ctx, cfg)
    plant, rows = ctx.plant, []
    for c in cfg["controllers"][1:]:
        row = [c]
        for pos in ("front", "centre", "rear"):
            r, r0 = ctx.get(plant, c, 230), ctx.get(plant, "passive", 230)
            for k, band in enumerate(("1-8", "8-16")):
                if r and r0:
                    ch = 100 * (r["metrics"]["band_rms"][pos][band]
                                / r0["metrics"]["band_rms"][pos][band] - 1)
                    ref = PAPER["table1"].get(pos, {}).get(c)
                    row.append(f"{ch:+.0f}%" + (f" ({ref[k]:+d}%)" if ref else ""))
                    if ref and pos == "centre" and band == "8-16" and c in ("q", "ttheta"):
                        ctx.comps.append(Comparison(f"Table 1 {c} centre 8-16 Hz", ref[k], ch,
                                                    "%", 15.0, note=f"seed {ctx.seeds[0]}",
                                                    why=WHY["band_8_16"]))
                else:
                    row.append("–")
        rows.append(row)
    ctx.rep.table(["controller", "front 1-8", "front 8-16", "centre 1-8", "centre 8-16",
                   "rear 1-8", "rear 8-16"], rows,
                  f"Table 1: band-RMS change vs passive at 230 km/h, track seed {ctx.seeds[0]}, "
                  f"saps (paper). {TABLE1_READING}")


@section_builder("multi_mode")
def _multi_mode_section(ctx, name, cfg):
    import matplotlib.pyplot as plt
    from .report import Comparison
    _psd_figures(ctx, cfg)
    plant = ctx.plant
    # every seed the run has at 230 km/h: the change of the mean N_MVz over the seeds
    # that both cases have, the largest damper force of any of them
    r0 = {r["case"]["seed"]: r for r in ctx.seed_records(plant, "passive", 230)}
    for c in ("Q1", "Q2", "Q1-tuned", "Q2-tuned"):
        rs = [r for r in ctx.seed_records(plant, c, 230) if r["case"]["seed"] in r0]
        if not rs:
            continue

        def mean(recs, pos):
            return float(np.mean([r["metrics"]["nmvz"][pos] for r in recs]))
        ch = [100 * (mean(rs, pos) / mean([r0[r["case"]["seed"]] for r in rs], pos) - 1)
              for pos in ("front", "centre")]
        ref = PAPER["nmvz_change"].get(c.replace("-tuned", ""))
        tuned = "tuned" in c
        seeds = f"{len(rs)} seed{'s' if len(rs) > 1 else ''}"
        for pos, val, rv in zip(("front", "centre"), ch, ref):
            if pos == "front":
                why = WHY["nmvz_front_q1" if c.startswith("Q1") else "nmvz_front"]
            else:
                why = WHY["nmvz_tuned"] if tuned else WHY["nmvz_paper_weights"]
            ctx.comps.append(Comparison(f"N_MVz change {c} {pos}", rv, val, "%", 10.0,
                                        note=("tuned" if tuned else "paper") + " weights; "
                                             f"mean N_MVz of {seeds}", why=why))
        peak = max(r["dampers"]["max_force_overall_n"] for r in rs)
        ctx.comps.append(Comparison(f"peak damper force {c}", PAPER["peak_force_n"], peak, "N",
                                    note=f"paper: below 5 kN at 230 km/h; largest of {seeds}",
                                    upper_bound=True, why=WHY["peak_force"]))
    # Fig. 12 / 13: time windows
    fig, axes = plt.subplots(2, 1, figsize=(9, 6))
    for c in ("passive", "Q1", "Q2", "Q2-tuned"):
        r = ctx.get(plant, c, 230)
        if not r:
            continue
        a = ctx.arrays(r)
        t = a["window_t"]
        sel = t <= t[0] + 2.0
        axes[0].plot(t[sel], a["window_a_centre"][sel], label=c, lw=1)
        if "window_damper_force" in a:
            axes[1].plot(t[sel], a["window_damper_force"][0][sel] / 1e3, label=c, lw=1)
    axes[0].set_ylabel("centre acceleration [m/s²]")
    axes[1].set_ylabel("damper 1 force [kN]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    ctx.rep.figure(fig, "Figs. 12-13: car-body centre acceleration and damper force, 230 km/h")


@section_builder("nmvz_speed")
def _speed_section(ctx, name, cfg):
    from .plots import plot_over_speed
    from .report import Comparison
    plant, seeds, speeds, rep = ctx.plant, ctx.seeds, _speeds(cfg["speeds"]), ctx.rep
    for pos in ("front", "centre"):
        ref = [r["metrics"]["nmvz"][pos] for s in seeds if (r := ctx.get(plant, "passive", 230, s))]
        if not ref:
            continue
        norm = float(np.mean(ref))
        series, spread = {}, {}
        for c in cfg["controllers"]:
            vals = np.array([[r["metrics"]["nmvz"][pos] / norm if (r := ctx.get(plant, c, v, s))
                              else np.nan for s in seeds] for v in speeds])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)      # a speed with no case
                series[c] = np.nanmean(vals, axis=1)
                spread[c] = (np.nanmin(vals, axis=1), np.nanmax(vals, axis=1))
        rep.figure(plot_over_speed(speeds, series, f"N_MVz {pos}, normalised by passive at 230 km/h",
                                   "N_MVz / N_MVz(passive, 230 km/h)", spread=spread),
                   f"Fig. 15: N_MVz at the car-body {pos} over speed (mean and range over "
                   "the seeds each speed has; normalised by the passive mean at 230 km/h)")
        worse = [(v, c) for k, v in enumerate(speeds)
                 for c in cfg["controllers"][1:] if series[c][k] >= series["passive"][k]]
        if worse:
            rep.paragraph(f"At the {pos}, SAPS does not improve N_MVz at: " + "; ".join(
                f"{v:g} km/h ({', '.join(c for w, c in worse if w == v)})"
                for v in sorted({v for v, _ in worse})) + ". Where the rise is, by "
                "frequency band (first seed):")
            rep.table(["speed [km/h]", "controller"] + [f"{a:g}-{b:g} Hz [m/s²]" for a, b in
                                                         WHY_BANDS], [
                [f"{v:g}", c] + _band_rms_rows(ctx.psd(r, pos), WHY_BANDS)
                for v in sorted({v for v, _ in worse})
                for c in ["passive"] + [c for w, c in worse if w == v]
                if (r := ctx.get(plant, c, v))],
                f"Car-body {pos}: RMS by band where SAPS does not improve N_MVz", left_columns=2)
            rep.paragraph(WHY_TEXT)
        spread_rows = []
        for v in _speeds(cfg.get("seed_speeds", [])):
            for c in cfg["controllers"]:
                vals = [r["metrics"]["nmvz"][pos] for s in seeds if (r := ctx.get(plant, c, v, s))]
                if len(vals) > 1:
                    spread_rows.append([f"{v:g}", c, len(vals), float(np.mean(vals)),
                                        float(np.min(vals)), float(np.max(vals)),
                                        100 * float(np.std(vals, ddof=1) / np.mean(vals))])
        if spread_rows:
            rep.table(["speed [km/h]", "controller", "seeds", "mean N_MVz", "min", "max",
                       "std / mean [%]"], spread_rows,
                      f"N_MVz at the car-body {pos}: spread over track seeds "
                      f"({ctx.meta['duration_s']:g} s per run)", left_columns=2)
        if pos == "centre" and np.isfinite(series["passive"]).any():
            peak_v = speeds[int(np.nanargmax(series["passive"]))]
            ctx.comps.append(Comparison("passive N_MVz peak speed (centre)", 230.0, peak_v,
                                        "km/h", 10.0, why=WHY["peak_speed"]))


@section_builder("psd_design_model")
def _design_model_section(ctx, name, cfg):
    from .plots import plot_psds
    for v in _speeds(cfg["speeds"]):
        curves = []
        for c, dm in (("passive", None), ("Q1", "coupling"), ("Q1", "classic")):
            r = ctx.get(ctx.plant, c, v, dm=dm or "coupling")
            if r:
                curves.append((c if dm is None else f"Q1 on {dm}", *ctx.psd(r, "centre")))
        if curves:
            ctx.rep.figure(plot_psds(curves, f"Fig. 16: {v:g} km/h, centre"),
                           f"Fig. 16: Q1 designed on the classic vs coupling model, {v:g} km/h")


def _run_file(path: Path, keys=()) -> dict | None:
    """A JSON file written by :func:`run_paper` (``None`` if there is none);
    :class:`SapsInputError` naming it if it cannot be read or lacks ``keys``."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        missing = [k for k in keys if k not in data]
    except (OSError, UnicodeDecodeError, ValueError, TypeError) as exc:
        why = f"cannot be read ({type(exc).__name__}: {exc})"
    else:
        if not missing:
            return data
        why = f"lacks {', '.join(missing)}"
    raise SapsInputError(f"{why}; delete it and rerun `saps paper` to write it again",
                         source=str(path))


def _modes_section(ctx: ReportContext):
    """Fig. 3: the modes of each model and the coupled bending modes vs the paper."""
    from .report import Comparison
    modes = _run_file(ctx.run_dir / "modes.json")
    if modes is None:
        return
    plant, rep = ctx.plant, ctx.rep
    rep.section("Modes (Fig. 3)")
    for model, ms in modes.items():
        rows = [[f"{m['frequency_hz']:.2f}", f"{m['damping_ratio']:.3f}", m["label"]]
                for m in ms if m["frequency_hz"] <= 20]
        rep.table(["f [Hz]", "zeta", "label"], rows, f"Modes of the {model} model, 0-20 Hz",
                  left_columns=0)
    fig_dir = ctx.run_dir / "figures"
    pictured = _pictured_modes(fig_dir) or []
    for png, (f, label) in zip(sorted(fig_dir.glob("fig3_*.png")), pictured):
        rep.image(png, f"Fig. 3: {f:.2f} Hz, {label} ({plant} model)")
    det = modes.get("detailed" if _detailed(plant) else "coupling", [])
    bend = [m for m in det if is_vertical_bending(m)]
    why = WHY["modes_detailed"].format(near=_pitch_mode_near(det, 8.8)) if _detailed(plant) \
        else WHY["modes_reduced"]
    for k, (fp, best) in enumerate(zip(PAPER["modes_hz"], _match_modes(PAPER["modes_hz"], bend))):
        ctx.comps.append(Comparison(
            f"coupled bending mode {k + 1}", fp, best["frequency_hz"] if best else None, "Hz",
            0.03, True, best["label"] if best else
            f"not found: the model has {len(bend)} vertical-bending mode(s) (>= 10 % "
            "bending) in 6-14 Hz, each matched to one paper mode, closest first",
            missing="not found", why=why))


def _pitch_mode_near(modes: list, f_hz: float) -> str:
    """`` (F Hz: bending share B, below the 0.1 counted)`` of the mode nearest
    ``f_hz`` whose main bogie motion is pitch (share >= 0.15), from the run's
    modes; empty when there is none within 10 %."""
    near = [m for m in modes if abs(m["frequency_hz"] / f_hz - 1) <= 0.1
            and m["participation"].get("bogie_pitch", 0.0) >= 0.15]
    if not near:
        return ""
    m = min(near, key=lambda m: abs(m["frequency_hz"] - f_hz))
    return (f" ({m['frequency_hz']:.2f} Hz: car-body bending share "
            f"{m['participation'].get('carbody_bending', 0.0):.3f}, below the 0.1 counted)")


def _calibration_section(ctx: ReportContext):
    from types import SimpleNamespace
    from .plots import plot_calibration
    from .report import Comparison
    c = _run_file(ctx.run_dir / "calibration.json",
                  ("xi1", "neutral_axis_height", "fit", "t", "fe", "beam", "settings",
                   "at_limit", "at_vehicle_frequency"))
    if c is None:
        return
    xi1, hcb, st, lim = c["xi1"], c["neutral_axis_height"], c["settings"], c["at_limit"]
    at_f = c["at_vehicle_frequency"]

    def fit_text(r):
        return ", ".join(f"{k} NRMSE {f['nrmse']:.2f} (RMS ratio {f['rms_ratio']:.2f})"
                         for k, f in r["fit"].items())

    name_key = {"xi1": "xi1", "neutral_axis_height": "hcb"}

    def value(r, key, name):
        return (f"{name} = {r[key]:.4g}" + (" (at the end of the search grid: not fitted)"
                                              if r["at_limit"].get(name_key[key]) else ""))
    ctx.rep.section(
        "Beam calibration (Sec. 3.2.2, Fig. 7)",
        f"The paper's procedure: the one-mode beam at the FE car-body's own first vertical "
        f"bending ({st['beam_frequency_hz']:.2f} Hz, converter rigid, rigid motion constrained) "
        f"fitted to its response: {value(c, 'xi1', 'xi_1')}, "
        f"{value(c, 'neutral_axis_height', 'H_cb')} m; fit: {fit_text(c)}. The FE modal damping "
        f"is an input ({st['fe_damping']:g}, assumed, the paper's 3 %): xi_1 recovers it rather "
        f"than measures it; H_cb is identified. The 7-DOF models use the beam at "
        f"{at_f['settings']['beam_frequency_hz']:g} Hz (carbody.bending_frequency, standing for "
        f"the detailed plant's 11.8 Hz coupled mode); fitted there the beam cannot follow the FE: "
        f"{value(at_f, 'xi1', 'xi_1')}, {value(at_f, 'neutral_axis_height', 'H_cb')} m; "
        f"{fit_text(at_f)} "
        "(a wide resonance, not a damping value).")
    cres = SimpleNamespace(t=np.asarray(c["t"]), fe={k: np.asarray(v) for k, v in c["fe"].items()},
                           beam={k: np.asarray(v) for k, v in c["beam"].items()},
                           xi1=xi1, hcb=hcb)
    ctx.rep.figure(plot_calibration(cres), "Fig. 7: FE car-body vs calibrated beam at the FE's "
                   f"first vertical bending, {st['beam_frequency_hz']:.2f} Hz (rigid motion "
                   "constrained)")
    ctx.comps.append(Comparison("calibrated H_cb", 1.6, None if lim.get("hcb") else hcb, "m",
                                0.2, why=WHY["calibration"], missing="at the grid's end"))
    ctx.comps.append(Comparison(
        "calibrated xi_1", 0.03, None if lim.get("xi1") else xi1, "", 0.01,
        note=f"recovers the FE modal damping, an input ({st['fe_damping']:g})",
        why=WHY["calibration"], missing="at the grid's end"))


def _assumptions_section(ctx: ReportContext):
    from .report import vehicle_assumptions
    rep = ctx.rep
    rep.section("Assumptions that differ from the paper",
                "Every value of the vehicle file that is not from the paper ([S]), with the reason "
                "written beside it; the corrections of the paper's equations are in docs/conventions.md.")
    rows = [[a["key"], a["value"], a["status"], a["reason"]]
            for a in vehicle_assumptions(ctx.params.source) if not a["status"].startswith("S")]
    rep.table(["key", "value", "status", "reason"], rows, "Assumed and external values", left_columns=4)
    rep.bullets(["Eq. 9: displacements in the stiffness terms; F_sz,2 uses Zt2; Y' in the link terms; K_t.",
                 "Eq. 4 with omega = 2 pi f.", "Eq. 18: last entry Lw theta_t2'.",
                 _track_text(ctx),
                 "Table A.1 is missing: the vehicle is the reconstructed set of parameters.md."])


def _track_text(ctx: ReportContext) -> str:
    """The track of the run, in words (the paper used a measured profile)."""
    spec = ctx.meta.get("track", "vehicle")
    if spec != "vehicle":
        return f"Track: {spec}, not the paper's measured profile."
    t = ctx.params.track
    a = ", ".join(f"{1e3 * x:.3g}" for x in t.slab_amplitudes)
    return (f"Track (the vehicle file's [track]): {t.spectrum} spectrum x {t.spectrum_scale:g} "
            f"plus the {t.slab_length:g} m slab component (harmonics {a} mm, per-slab scatter "
            f"{100 * t.slab_jitter:g} %), calibrated on the passive vehicle; not the paper's "
            "measured profile.")


def _summary_section(ctx: ReportContext, gaps: dict):
    """The first section: verdict counts, the paper-vs-saps table, what is not
    reproduced and why, and what the store lacks."""
    rep, comps = ctx.rep, ctx.comps
    counts = {}
    for c in comps:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    rep.section("Summary", first=True, id="summary")
    verdicts = ", ".join(f"{n} {v}" for v, n in sorted(counts.items(), key=lambda kv: -kv[1]))
    rep.paragraph(f"{len(comps)} published numbers compared: {verdicts or 'none'}. "
                  f"Plant: {ctx.plant}; {ctx.meta['duration_s']:g} s per case, seeds {ctx.seeds}.")
    from .comfort import COMFORT_WINDOW, PSD_RESOLUTION
    T = float(ctx.meta["duration_s"])
    rep.paragraph(METHODS.format(res=PSD_RESOLUTION, seg=1 / PSD_RESOLUTION,
                                 n=int(T // COMFORT_WINDOW), T=T, seed=ctx.seeds[0]))
    rep.comparisons(comps)
    if ctx.claims:
        n_hold = sum(1 for c in ctx.claims if c.holds)
        rep.paragraph(f"The paper's story, claim by claim: {n_hold} of {len(ctx.claims)} hold on "
                      f"the {ctx.plant} plant (saps.claims; first seed).")
        rep.table(["claim", "paper", "saps", "verdict"],
                  [[c.statement, c.source, c.saps, c.verdict] for c in ctx.claims],
                  "The paper's story, claim by claim", left_columns=3)
        unmet = [c for c in ctx.claims if c.holds is False]
        if unmet:
            rep.paragraph("Claims that do not hold, and why:")
            rep.bullets([f"{c.statement}: saps {c.saps} — "
                         f"{c.why or 'no explanation recorded'}" for c in unmet])
    missed = [c for c in comps if not c.within]
    if missed:
        rep.paragraph("Not reproduced, and why:")
        rep.bullets([f"{c.quantity}: saps {_fmt_value(c)} vs paper {c.paper:g} {c.unit} "
                     f"({c.verdict}) — {c.why or 'no explanation recorded'}" for c in missed])
    if gaps["partial"]:
        rep.paragraph("This report is partial: " + gaps["text"] + ". Missing, failed or "
                      "corrupt cases are left out of every figure and table.")
        rows = ([["missing", cid, ""] for cid in gaps["missing"]]
                + [["failed", r["id"], f"{(r.get('error') or {}).get('type')}: "
                                      f"{(r.get('error') or {}).get('message')}"]
                   for r in gaps["failed"]]
                + [["corrupt", r["id"], str((r.get("error") or {}).get("message"))]
                   for r in gaps["corrupt"]])
        rep.table(["state", "case", "error"], rows, "Cases the report lacks", left_columns=3)


def _fmt_value(c) -> str:
    return "–" if c.saps is None else f"{c.saps:.4g} {c.unit}".strip()


@dataclass
class BuiltReport:
    """What :func:`build_report` wrote, and what it lacks."""

    html: Path
    pdf: Path
    missing: list = field(default_factory=list)      # case ids
    failed: list = field(default_factory=list)       # "id: type: message"
    corrupt: list = field(default_factory=list)      # "id: reason"

    @property
    def partial(self) -> bool:
        return bool(self.missing or self.failed or self.corrupt)

    def gaps_text(self) -> str:
        return (f"{len(self.missing)} case(s) missing, {len(self.failed)} failed, "
                f"{len(self.corrupt)} corrupt")


def build_report(run_dir: Path, out: Path, vehicle=None) -> BuiltReport:
    """The HTML report of a paper run and the same as a PDF beside it (``out``
    with ``.pdf``).

    The report opens with the summary (verdict counts, saps beside the
    paper, what is not reproduced and why), then the contents, the model,
    the modes, one section per study (its builder from
    :data:`SECTION_BUILDERS`, by the study's kind), the beam calibration
    and the assumptions.  When the store lacks cases (missing, failed or
    corrupt) the report says so at the top and lists them, and the
    returned :class:`BuiltReport` names them.

    Raises :class:`SapsInputError` naming the file when ``paper.json``, the
    store's manifest or another input of the run cannot be read.
    """
    import matplotlib
    matplotlib.use("Agg")
    from .params import load_vehicle
    from .report import HtmlReport
    from .store import ResultStore
    run_dir = Path(run_dir)
    meta = load_meta(run_dir)
    for name, cfg in meta["studies"].items():
        if not isinstance(cfg, dict) or cfg.get("kind") not in SECTION_BUILDERS:
            raise SapsInputError("unknown study kind", source=str(run_dir / "paper.json"),
                                 key=f"studies.{name}.kind",
                                 value=cfg.get("kind") if isinstance(cfg, dict) else cfg,
                                 allowed=", ".join(SECTION_BUILDERS))
    store = ResultStore(run_dir / "store", create=False)
    state = store.report(details=False)
    if state["manifest"] is None:
        raise SapsInputError("the result store has no manifest; rebuild it with "
                             f"`saps results {store.path} --repair`", source=str(store.path))
    params = load_vehicle(vehicle)
    from .run import vehicle_digest
    digest = vehicle_digest(params)
    run_digest = state["manifest"].get("vehicle_digest")
    if run_digest != digest:
        raise SapsInputError(
            f"the run's results are of another vehicle ({state['manifest'].get('vehicle')}, "
            f"digest {run_digest})", source=str(store.path), key="vehicle",
            value=f"{params.source} (digest {digest})",
            allowed="the vehicle file the run was made with (saps report --vehicle FILE)")
    plant = meta["plant"]
    rep = HtmlReport(f"saps: SAPS paper study ({plant} plant)",
                     f"vehicle {params.source}, {meta['duration_s']:g} s per case, "
                     f"seeds {meta['seeds']}")
    cases = paper_cases(meta["studies"], plant, meta["duration_s"], meta["seeds"],
                        meta["track"], meta["dt"], params=params)
    recs, not_done = _index(store, cases, digest)
    ctx = ReportContext(run_dir=run_dir, meta=meta, params=params, store=store, recs=recs,
                        rep=rep)
    # missing: what the store's manifest lists as not done, and every case of the
    # studies without a result
    built = BuiltReport(html=Path(out), pdf=Path(out).with_suffix(".pdf"),
                        missing=list(dict.fromkeys([*state["missing"], *not_done])),
                        failed=[f"{r['id']}: {r['error']['type']}: {r['error']['message']}"
                                for r in state["failed"]],
                        corrupt=[f"{r['id']}: {r['error']['message']}" for r in state["corrupt"]])
    gaps = {"partial": built.partial, "text": built.gaps_text(), "missing": built.missing,
            "failed": state["failed"], "corrupt": state["corrupt"]}
    if built.partial:
        rep.title += " (partial)"
        rep.mark_partial(built.gaps_text() + "; see the summary for the list")
    rep.section("Model and parameters",
                "Reduced models: 7-DOF classic and 7-DOF-Coupling (Eqs. 5-14, 18, corrections of "
                "docs/conventions.md). Plant of the study: " + plant + ". Semi-active dampers: Eq. 2 "
                f"with the lag of Eq. 3 (T_r = {1e3 * params.semi_active_damper.time_constant:g} "
                f"ms), {params.semi_active_damper.dampers_per_wheelset} per wheelset; LQG "
                "designed on the "
                "7-DOF-Coupling model unless stated; controller at 1 kHz.")
    _modes_section(ctx)
    for name, cfg in meta["studies"].items():
        rep.section(cfg.get("title", name))
        SECTION_BUILDERS[cfg["kind"]](ctx, name, cfg)
    robustness = run_dir / "robustness"        # saps study robustness --out DIR/robustness
    if (robustness / "robustness.json").exists():
        from .robustness import robustness_section
        robustness_section(rep, robustness, params)
    _calibration_section(ctx)
    _assumptions_section(ctx)
    speed_studies = [cfg for cfg in meta["studies"].values() if cfg["kind"] == "nmvz_speed"]
    if speed_studies:
        from .claims import paper_claims
        ctx.claims = paper_claims(ctx, _speeds(speed_studies[0]["speeds"]))
    _summary_section(ctx, gaps)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep.write(built.html)
        rep.write_pdf(built.pdf)        # the same content, for print
    return built


# ---------------------------------------------------------------- beyond the paper
@section_builder("mr_faults")
def _mr_faults_section(ctx, name, cfg):
    """Issue 13: the MR damper in the loop and single faults (:mod:`saps.mr_study`)."""
    from .mr_study import mr_section
    mr_section(ctx, name, cfg)


def _mr_cases(*args, **kw):
    from .mr_study import study_cases
    return study_cases(*args, **kw)


def _mr_follow_up(*args, **kw):
    from .mr_study import follow_up_cases
    return follow_up_cases(*args, **kw)


def _mr_follow_up_sources(*args, **kw):
    from .mr_study import follow_up_sources
    return follow_up_sources(*args, **kw)


CASE_SOURCES["mr_faults"] = (_mr_cases, _mr_follow_up, _mr_follow_up_sources)


@section_builder("passive_damping")
def _passive_damping_section(ctx, name, cfg):
    """SAPS against the passive primary damper range (:mod:`saps.passive_damping`)."""
    from .passive_damping import section
    section(ctx, name, cfg)


def _passive_damping_cases(*args, **kw):
    from .passive_damping import study_cases
    return study_cases(*args, **kw)


CASE_SOURCES["passive_damping"] = (_passive_damping_cases, None, None)
