"""HTML report structure, tolerance verdicts, and the vehicle assumptions list."""

from html.parser import HTMLParser

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from saps.params import DEFAULT_VEHICLE  # noqa: E402
from saps.report import Comparison, HtmlReport, vehicle_assumptions  # noqa: E402


class _Count(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.imgs = {}, []

    def handle_starttag(self, tag, attrs):
        self.tags[tag] = self.tags.get(tag, 0) + 1
        if tag == "img":
            self.imgs.append(dict(attrs)["src"])


def test_comparison_verdicts():
    assert Comparison("f", 11.8, 11.5, "Hz", 0.03, relative=True).within          # 2.5 %
    assert not Comparison("f", 11.8, 11.3, "Hz", 0.03, relative=True).within      # 4.2 %
    assert Comparison("dN", -74, -70, "%", 5).within and not Comparison("dN", -74, -60, "%", 5).within
    assert Comparison("x", 1.0, None).within is None
    # a published limit ("below 5 kN"): within only at or below it
    assert Comparison("F", 5000, 4999, "N", upper_bound=True).within
    assert not Comparison("F", 5000, 5001, "N", upper_bound=True).within
    assert Comparison("F", 5000, 1, "N", upper_bound=True).tolerance_text() == "<= 5000 N"


def test_report_is_self_contained_html(tmp_path):
    r = HtmlReport("saps test report", "unit test")
    r.section("Figures", "one figure")
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    r.figure(fig, "a line")
    r.table(["a", "b"], [["x", 1.5], ["y", None]], "a table")
    r.comparisons([Comparison("f", 11.8, 11.5, "Hz", 0.03, relative=True),
                   Comparison("g", 8.0, 9.0, "Hz", 0.03, relative=True)])
    f = r.write(tmp_path / "r.html")
    text = f.read_text()
    p = _Count()
    p.feed(text)
    assert p.tags["figure"] == 1 and p.tags["table"] == 2
    assert p.imgs and all(s.startswith("data:image/png;base64,") for s in p.imgs)
    assert "1 of 2 within tolerance" in text and "outside" in text
    assert "http" not in text.replace("http-equiv", "")            # nothing external


def test_vehicle_assumptions_lists_every_value_with_status():
    rows = vehicle_assumptions(DEFAULT_VEHICLE)
    keys = {r["key"]: r for r in rows}
    assert keys["carbody.mass"]["status"] == "A" and "converter" in keys["carbody.mass"]["reason"]
    assert keys["carbody.bending_damping_ratio"]["status"] == "S"
    assert keys["carbody.bending_frequency"]["status"].startswith("A")
    assert "230 km/h" in keys["carbody.bending_frequency"]["reason"]      # continuation line
    import tomllib
    data = tomllib.loads(DEFAULT_VEHICLE.read_text())
    n_values = sum(len(v) for v in data.values())
    assert len(rows) == n_values and all(r["status"] for r in rows)
