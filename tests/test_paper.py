"""The paper study pipeline on a small subset: run into a store, then the HTML report."""

import json

import numpy as np
from html.parser import HTMLParser

import pytest

from saps.errors import SapsInputError
from saps.paper import build_report, load_studies, paper_cases, run_paper


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.n = {}

    def handle_starttag(self, tag, attrs):
        self.n[tag] = self.n.get(tag, 0) + 1


def test_study_configs_cover_the_papers_figures():
    st = load_studies()
    kinds = {cfg["kind"] for cfg in st.values()}
    assert {"psd", "psd_and_table1", "multi_mode", "nmvz_speed", "psd_design_model"} <= kinds
    cases = paper_cases(st, "detailed", 60.0, [1, 2, 3], "chinese-ballastless+slab", 1e-3)
    speeds = {c.speed_kmh for c in cases if c.controller == "passive" and c.model == "detailed"}
    assert {157.0, 173.0, 212.0, 230.0, 150.0, 350.0} <= speeds
    assert any(c.design_model == "classic" for c in cases)
    # (+ the single faults of the MR/fault study on the linearised detailed plant)
    assert {c.model for c in cases} == {"detailed", "coupling", "classic", "detailed-linear"}


def test_paper_on_the_linearised_detailed_plant(tmp_path):
    """``saps paper --plant detailed-linear``: the study's cases on the
    linearised plant, the detailed model's modes in the report, which names
    the plant."""
    st = load_studies()
    sub = {"fig15_speed_sweep": {**st["fig15_speed_sweep"], "speeds": [230],
                                 "controllers": ["passive", "Q2"]}}
    r = run_paper(tmp_path, plant="detailed-linear", duration=6.0, seeds=(1,), studies=sub,
                  progress=False, jobs=1)
    assert r["sweep"].failed == 0 and r["n_cases"] == 2
    modes = json.loads((tmp_path / "modes.json").read_text())
    # the detailed model's coupled car-body bending modes (paper: 8.0-11.8 Hz)
    assert sum(1 for m in modes["detailed"] if 7.0 <= m["frequency_hz"] <= 13.0
               and m["participation"].get("carbody_bending", 0.0) >= 0.15) >= 3
    # Fig. 3 draws the vertical-bending modes only (not the breathing at 11.3 Hz nor the
    # lateral bending at 12.9 Hz, which have car-body shares of 0.5-0.9 too), each
    # captioned with its label
    pictured = json.loads((tmp_path / "figures" / "modes.done").read_text())["modes"]
    assert len(pictured) >= 3 and len(list((tmp_path / "figures").glob("fig3_*.png"))) == \
        len(pictured)
    assert all("vertical bending" in label for _, label in pictured)
    built = build_report(tmp_path, tmp_path / "report.html")
    assert not built.partial
    html = built.html.read_text()
    assert "(detailed-linear plant)" in html
    for f, label in pictured:
        assert f"Fig. 3: {f:.2f} Hz, {label}" in html.replace("&amp;", "&")
    # the note on the paper's 8.8 Hz mode gives the run's own mode (the bogie-pitch
    # mode nearest 8.8 Hz) and its bending share, not a number written in the code
    pitch = min((m for m in modes["detailed"] if 7.9 <= m["frequency_hz"] <= 9.7
                 and m["participation"]["bogie_pitch"] >= 0.15),
                key=lambda m: abs(m["frequency_hz"] - 8.8))
    assert (f"({pitch['frequency_hz']:.2f} Hz: car-body bending share "
            f"{pitch['participation']['carbody_bending']:.3f}, below the 0.1 counted)") in html
    # how the numbers are computed: Welch PSDs, 5 s windows of a 6 s record: 1
    assert "Welch" in html and "5 s windows: 1 in a 6 s record" in html


def test_small_paper_run_and_report(tmp_path):
    st = load_studies()
    sub = {"fig10_one_at_a_time": {**st["fig10_one_at_a_time"], "controllers": ["passive", "q"]},
           "fig15_speed_sweep": {**st["fig15_speed_sweep"], "speeds": [200, 230],
                                 "controllers": ["passive", "Q2-tuned"]}}
    r = run_paper(tmp_path, plant="coupling", duration=6.0, seeds=(1, 2), studies=sub,
                  progress=False, jobs=1)
    # fig15: 2 controllers at 200 km/h (seed 1) and at 230 km/h (seed_speeds: seeds 1, 2);
    # fig10: passive (shared with fig15) and q at 230 km/h, seed 1
    assert r["sweep"].failed == 0 and r["n_cases"] == 2 + 4 + 1
    assert list((tmp_path / "figures").glob("fig3_*.png"))          # Fig. 3 mode pictures
    built = build_report(tmp_path, tmp_path / "report.html")
    assert not built.partial
    html = built.html
    p = _Tags()
    p.feed(html.read_text())
    assert p.n.get("figure", 0) >= 4 and p.n.get("table", 0) >= 4
    text = html.read_text()
    assert "Table 1" in text and "within tolerance" in text and "Assumed and external values" in text
    assert "spread over track seeds" in text
    pdf = (tmp_path / "report.pdf").read_bytes()
    assert pdf.startswith(b"%PDF") and pdf.count(b"/Type /Page\n") + pdf.count(b"/Type /Page ") \
        >= p.n["figure"]                                       # one page per figure at least
    # a second run resumes: nothing is recomputed
    r2 = run_paper(tmp_path, plant="coupling", duration=6.0, seeds=(1, 2), studies=sub,
                   progress=False, jobs=1)
    assert r2["sweep"].ran == 0 and r2["sweep"].skipped == r["n_cases"]


def test_seed_speeds_outside_the_studys_speeds_are_refused(tmp_path):
    (tmp_path / "fig99_bad.toml").write_text(
        'title = "x"\nkind = "nmvz_speed"\nspeeds = [150, 230]\ncontrollers = ["passive"]\n'
        'seeds = "all"\nseed_speeds = [240]\n')
    with pytest.raises(SapsInputError) as e:
        load_studies(tmp_path)
    assert e.value.key == "seed_speeds" and "fig99_bad.toml" in str(e.value)


def test_each_model_mode_is_matched_to_one_paper_mode_at_most():
    from saps.paper import _match_modes
    two = [{"frequency_hz": 10.73}, {"frequency_hz": 11.85}]
    assert [m and m["frequency_hz"] for m in _match_modes((8.0, 8.8, 10.9, 11.8), two)] == \
        [None, None, 10.73, 11.85]
    five = [{"frequency_hz": f} for f in (13.0, 9.0, 11.9, 7.9, 10.8)]
    assert [m["frequency_hz"] for m in _match_modes((8.0, 8.8, 10.9, 11.8), five)] == \
        [7.9, 9.0, 10.8, 11.9]
    # the natural pairs win over a forced match of every model mode
    three = [{"frequency_hz": f} for f in (10.73, 11.85, 13.62)]
    assert [m and m["frequency_hz"] for m in _match_modes((8.0, 8.8, 10.9, 11.8), three)] == \
        [None, 13.62, 10.73, 11.85]


PAPER_SCRIPT = """
import sys
from pathlib import Path
from saps.paper import load_studies, run_paper
st = load_studies()
sub = {"fig15_speed_sweep": {**st["fig15_speed_sweep"], "speeds": [150, 170, 190, 210, 230, 250],
                             "seed_speeds": [230], "controllers": ["passive", "Q2"]}}
run_paper(Path(sys.argv[1]), plant="coupling", duration=8.0, seeds=(1, 2), studies=sub,
          progress=False, jobs=1)
"""


def test_paper_run_killed_then_rerun_keeps_the_finished_cases(tmp_path):
    """`saps paper` is resumable: SIGKILL in the middle of its sweep, then the
    same run again does only the missing cases and leaves the others alone."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from saps.store import ResultStore
    proc = subprocess.Popen([sys.executable, "-c", PAPER_SCRIPT, str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    cases = tmp_path / "store" / "cases"
    t0 = time.monotonic()
    while not (cases.is_dir() and len(list(cases.glob("*.json"))) >= 3):
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() - t0 < 60, "no cases written"
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    done = {p.name: p.stat().st_mtime_ns for p in cases.glob("*.json")}
    assert 3 <= len(done) < 14 and not (tmp_path / "paper.json").exists()
    st = load_studies()
    sub = {"fig15_speed_sweep": {**st["fig15_speed_sweep"], "speeds": [150, 170, 190, 210, 230, 250],
                                 "seed_speeds": [230], "controllers": ["passive", "Q2"]}}
    r = run_paper(tmp_path, plant="coupling", duration=8.0, seeds=(1, 2), studies=sub,
                  progress=False, jobs=1)
    assert r["n_cases"] == 6 * 2 + 2 and r["sweep"].skipped == len(done)
    assert r["sweep"].ran == r["n_cases"] - len(done) and r["sweep"].failed == 0
    for name, mtime in done.items():                 # finished cases were not rewritten
        assert (cases / name).stat().st_mtime_ns == mtime
    assert ResultStore(tmp_path / "store").report()["complete"]
    assert (tmp_path / "paper.json").exists()


def test_fig3_counts_vertical_bending_only():
    from saps.paper import is_vertical_bending

    def mode(f, label, share):
        return {"frequency_hz": f, "label": label, "participation": {"carbody_bending": share}}
    assert is_vertical_bending(mode(7.86, "wheelset + car-body vertical bending 1", 0.23))
    assert is_vertical_bending(mode(11.9, "car-body bending", 0.9))          # reduced models
    assert not is_vertical_bending(mode(11.27, "car-body breathing (racking)", 0.88))
    assert not is_vertical_bending(mode(12.87, "converter + car-body lateral bending 1", 0.46))
    assert not is_vertical_bending(mode(14.72, "car-body torsion 1", 0.97))
    assert not is_vertical_bending(mode(8.69, "converter + car-body vertical bending 1", 0.099))
    assert not is_vertical_bending(mode(18.04, "car-body vertical bending 2", 0.95))


def test_fig3_pictures_of_another_rule_are_drawn_again(tmp_path):
    from saps.paper import FIG3_RULE, _pictured_modes
    (tmp_path / "modes.done").write_text("7.860\n11.270\n")       # a run of an earlier saps
    assert _pictured_modes(tmp_path) is None
    (tmp_path / "modes.done").write_text(json.dumps({"rule": "share >= 0.1", "modes": []}))
    assert _pictured_modes(tmp_path) is None
    (tmp_path / "modes.done").write_text(json.dumps({"rule": FIG3_RULE,
                                                     "modes": [[7.86, "x"]]}))
    assert _pictured_modes(tmp_path) == [(7.86, "x")]


def test_a_second_run_into_the_same_folder_reports_its_own_cases(tmp_path):
    """The store keeps the cases of an earlier run with another duration; the
    report's look-up takes the cases of the run that paper.json describes."""
    from saps.paper import _index
    from saps.params import load_vehicle
    from saps.run import vehicle_digest
    from saps.store import ResultStore
    st = load_studies()
    sub = {"fig15_speed_sweep": {**st["fig15_speed_sweep"], "speeds": [230],
                                 "controllers": ["passive", "Q2"]}}
    for duration in (7.0, 6.0):
        run_paper(tmp_path, plant="coupling", duration=duration, seeds=(1,), studies=sub,
                  progress=False, jobs=1)
    store = ResultStore(tmp_path / "store", create=False)
    assert len(store.case_ids()) == 4                       # both runs' cases
    p = load_vehicle()
    meta = json.loads((tmp_path / "paper.json").read_text())
    cases = paper_cases(meta["studies"], "coupling", meta["duration_s"], meta["seeds"],
                        meta["track"], meta["dt"], params=p)
    idx, _ = _index(store, cases, vehicle_digest(p))
    assert len(idx) == 2 and {r["case"]["duration"] for r in idx.values()} == {6.0}
    built = build_report(tmp_path, tmp_path / "report.html")
    assert "6 s per case" in built.html.read_text()


def test_band_rms_of_a_psd_is_its_integral_over_the_band():
    """The closed form of a PSD linear in f, S = 2 + f: the band power over
    [a, b] is 2 (b - a) + (b^2 - a^2) / 2, also for band edges off the grid."""
    from saps.paper import _band_rms_rows
    f = np.arange(0.0, 40.0, 0.125)
    S = 2.0 + f
    for a, b in ((1.0, 8.0), (8.0, 12.0), (0.93, 7.97), (8.06, 16.01)):
        exact = np.sqrt(2 * (b - a) + (b * b - a * a) / 2)
        assert _band_rms_rows((f, S), [(a, b)])[0] == pytest.approx(exact, rel=1e-12)


def test_the_report_counts_the_studies_cases_not_the_manifests(tmp_path, capsys):
    """A case whose files are gone, after the manifest was rebuilt from the files
    (saps results --repair), is still missing: the report is partial. A report
    asked for with another vehicle than the run's is refused."""
    from saps.cli import main
    st = load_studies()
    sub = {"fig15_speed_sweep": {**st["fig15_speed_sweep"], "speeds": [230],
                                 "controllers": ["passive", "Q2"]}}
    run_paper(tmp_path, plant="coupling", duration=6.0, seeds=(1,), studies=sub,
              progress=False, jobs=1)
    gone = sorted((tmp_path / "store" / "cases").glob("*Q2*"))
    assert gone
    cid = gone[0].name.split(".")[0]
    for f in gone:
        f.unlink()
    (tmp_path / "store" / "manifest.json").write_text("garbage")
    assert main(["results", str(tmp_path / "store"), "--repair"]) == 0
    built = build_report(tmp_path, tmp_path / "report.html")
    assert built.partial and cid in built.missing
    other = tmp_path / "other.toml"
    from saps.params import DEFAULT_VEHICLE
    other.write_text(DEFAULT_VEHICLE.read_text().replace("mass = 36000.0", "mass = 36500.0", 1))
    with pytest.raises(SapsInputError) as e:
        build_report(tmp_path, tmp_path / "r2.html", vehicle=other)
    assert e.value.key == "vehicle" and "another vehicle" in str(e.value)
    capsys.readouterr()


def test_the_paper_comparison_takes_every_seed_at_230(tmp_path):
    """'saps beside the paper' at 230 km/h: the change of the mean N_MVz over the
    seeds the run has there against the passive mean, and the largest peak force
    of them (it took the first seed only)."""
    from saps.paper import (SECTION_BUILDERS, ReportContext, _index, load_meta,
                            paper_cases)
    from saps.params import load_vehicle
    from saps.report import HtmlReport
    from saps.run import vehicle_digest
    from saps.store import ResultStore
    st = load_studies()
    sub = {"fig11_multi_mode": {**st["fig11_multi_mode"], "controllers": ["passive", "Q1"],
                                "seeds": "all"}}
    run_paper(tmp_path, plant="coupling", duration=6.0, seeds=(1, 2), studies=sub,
              progress=False, jobs=1)
    p, meta = load_vehicle(), load_meta(tmp_path)
    store = ResultStore(tmp_path / "store", create=False)
    cases = paper_cases(meta["studies"], "coupling", 6.0, [1, 2], meta["track"], meta["dt"],
                        params=p)
    recs, _ = _index(store, cases, vehicle_digest(p))
    ctx = ReportContext(run_dir=tmp_path, meta=meta, params=p, store=store, recs=recs,
                        rep=HtmlReport("t", "t"))
    SECTION_BUILDERS["multi_mode"](ctx, "fig11_multi_mode", sub["fig11_multi_mode"])
    comps = {c.quantity: c for c in ctx.comps}
    pas = [recs[("coupling", "passive", None, 230.0, s)] for s in (1, 2)]
    q1 = [recs[("coupling", "Q1", "coupling", 230.0, s)] for s in (1, 2)]
    for pos in ("front", "centre"):
        mean = lambda rs: np.mean([r["metrics"]["nmvz"][pos] for r in rs])  # noqa: E731
        assert comps[f"N_MVz change Q1 {pos}"].saps == pytest.approx(
            100 * (mean(q1) / mean(pas) - 1), rel=1e-12)
        assert "2 seeds" in comps[f"N_MVz change Q1 {pos}"].note
    assert comps["peak damper force Q1"].saps == max(r["dampers"]["max_force_overall_n"]
                                                     for r in q1)
    assert q1[0]["metrics"]["nmvz"]["centre"] != q1[1]["metrics"]["nmvz"]["centre"]
