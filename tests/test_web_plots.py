"""Inline SVG plots of the web pages: ticks, missing values, proportions, escaping, CSP safety."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

from server.web import plots

SVG = "{http://www.w3.org/2000/svg}"


def parse(svg: str) -> ET.Element:
    return ET.fromstring(svg)  # every plot is well-formed XML


def test_nice_ticks_use_round_steps_covering_the_range():
    assert plots.nice_ticks(0, 97) == [0, 20, 40, 60, 80, 100]
    assert plots.nice_ticks(12.5, 13.4, 5) == [12.4, 12.6, 12.8, 13.0, 13.2, 13.4]


def test_nice_ticks_of_an_empty_range_still_give_an_axis():
    assert plots.nice_ticks(5, 5) == [5.0, 5.2, 5.4, 5.6, 5.8, 6.0]


def test_scatter_leaves_out_points_missing_a_coordinate():
    svg = plots.scatter([plots.Point("a", 50, 40), plots.Point("b", None, 30), plots.Point("c", 70, math.nan),
                         plots.Point("d", 60, 20, baseline=True)], title="t", x_label="mAP", y_label="MOTA")
    root = parse(svg)
    assert len(root.findall(f".//{SVG}circle")) == 1
    assert len(root.findall(f".//{SVG}rect")) == 1  # the baseline is a square
    assert "2 submissions" in root.find(f"{SVG}desc").text


def test_scatter_without_data_says_so():
    svg = plots.scatter([plots.Point("a", None, 1)], title="t", x_label="x", y_label="y")
    assert "no submission has both numbers yet" in svg
    assert parse(svg).findall(f".//{SVG}circle") == []


def test_scatter_links_each_point_to_its_submission():
    svg = plots.scatter([plots.Point("a", 1, 2, href="/submissions/7")], title="t", x_label="x", y_label="y")
    anchors = parse(svg).findall(f".//{SVG}a")
    assert [a.get("href") for a in anchors] == ["/submissions/7"]


def test_bar_lengths_are_proportional_to_values():
    root = parse(plots.bars([plots.Bar("full", 100.0), plots.Bar("half", 50.0), plots.Bar("none", None)],
                            title="t", value_label="AP (%)"))
    widths = [float(r.get("width")) for r in root.findall(f".//{SVG}rect")]
    assert len(widths) == 2  # the missing value has no bar
    assert widths[1] == widths[0] / 2
    assert "n/a" in [t.text for t in root.iter(f"{SVG}text")]


def test_curve_draws_finite_points_and_marks_the_best():
    series = plots.Series("m", (0.0, 0.5, 0.9), (30.0, None, 10.0), marker=0)
    root = parse(plots.curves([series], title="t", x_label="threshold", y_label="MOTA (%)"))
    polyline = root.find(f".//{SVG}polyline")
    assert len(polyline.get("points").split()) == 2
    best = root.find(f".//{SVG}circle")
    assert "best MOTA (%) 30.0 at threshold 0" in best.find(f"{SVG}title").text


def test_labels_are_escaped():
    svg = plots.bars([plots.Bar("<script>x</script>", 1.0)], title="a & b", value_label="v")
    assert "<script>" not in svg
    assert "&lt;script&gt;" in svg and "a &amp; b" in svg


def test_plots_use_no_style_attributes():
    # style="" would need 'unsafe-inline' in the pages' Content-Security-Policy.
    svgs = [plots.scatter([plots.Point("a", 1, 2)], title="t", x_label="x", y_label="y"),
            plots.curves([plots.Series("s", (0, 1), (1, 2), 1)], title="t", x_label="x", y_label="y"),
            plots.bars([plots.Bar("a", 1)], title="t", value_label="v")]
    assert not any(re.search(r"\bstyle=", svg) for svg in svgs)


def test_scatter_numbers_its_points_and_names_them_in_a_legend_with_hover_titles():
    points = [plots.Point(f"method-{i} (team)", 10.0 + i, 20.0 + i, baseline=i == 0) for i in range(3)]
    root = parse(plots.scatter(points, title="t", x_label="mAP (%)", y_label="MOTA (%)"))
    labels = [t.text for t in root.iter(f"{SVG}text") if t.get("class") == "point-label"]
    assert labels == ["1", "2", "3"]
    legend = [t.text for t in root.iter(f"{SVG}text") if t.get("class") == "legend-entry"]
    assert legend == ["1. method-0 (team): 10.0, 20.0 – square (baseline)", "2. method-1 (team): 11.0, 21.0",
                      "3. method-2 (team): 12.0, 22.0"]
    titles = [e.find(f"{SVG}title").text for e in root.iter() if e.tag in (f"{SVG}circle", f"{SVG}rect")]
    assert titles[1] == "method-1 (team): mAP (%) 11.0, MOTA (%) 21.0"
    assert float(root.get("height")) >= plots.HEIGHT + 3 * 16  # the legend fits inside the SVG


def test_scatter_legend_is_capped_and_says_how_many_points_it_leaves_out():
    points = [plots.Point(f"m{i}", float(i), float(i)) for i in range(plots.LEGEND_POINTS + 5)]
    root = parse(plots.scatter(points, title="t", x_label="x", y_label="y"))
    legend = [t.text for t in root.iter(f"{SVG}text") if t.get("class") == "legend-entry"]
    assert len(legend) == plots.LEGEND_POINTS + 1
    assert legend[-1] == "5 more without a number; hover a point for its name"


def test_scatter_legend_cuts_long_labels_and_the_hover_title_keeps_them_whole():
    name = "m" * 150 + " (team)"
    root = parse(plots.scatter([plots.Point(name, 1.0, 2.0)], title="t", x_label="x", y_label="y"))
    entry = next(t.text for t in root.iter(f"{SVG}text") if t.get("class") == "legend-entry")
    assert entry == f"1. {'m' * (plots.LEGEND_CHARS - 1)}…: 1.0, 2.0"
    assert root.find(f".//{SVG}circle/{SVG}title").text == f"{name}: x 1.0, y 2.0"
