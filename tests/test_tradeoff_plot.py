"""The trade-off figure's labels: none over another, none over a marker, none left out.

Checked on the geometry the figure function lays out (text boxes in display pixels), not on
pixels of the PNG.  The points are those of `companion tradeoff --config
configs/paper_case2.toml --seeds 1` (default grid: y x thrust_deviation_n, two nearly
coincident curves), where the old fixed-offset labels ran into one another.
"""

import itertools
import math

import pytest

from companion.tradeoff import GRID_KEYS
from companion.tradeoff_plot import MARKER_HALF_PX, series_layout, tradeoff_figure

EVENT = [  # y, thrust_deviation_n, rmse_ep_m, setpoints_per_s
    ("0.3", "0.2", 0.0740, 508.2), ("0.8", "0.2", 0.0547, 589.9), ("1.3", "0.2", 0.0445, 649.0),
    ("3", "0.2", 0.0358, 755.1), ("10", "0.2", 0.0353, 870.3), ("30", "0.2", 0.0355, 925.6),
    ("0.3", "0.5", 0.0761, 494.7), ("0.8", "0.5", 0.0564, 577.0), ("1.3", "0.5", 0.0460, 638.2),
    ("3", "0.5", 0.0361, 748.1), ("10", "0.5", 0.0353, 866.9), ("30", "0.5", 0.0355, 924.1),
]
PERIODIC = [("10", math.nan, math.nan, 2.834, 10.07), ("15", 0.3983, 14.93, 0.3983, 14.93),
            ("20", math.nan, math.nan, 0.6118, 20.07), ("50", 0.3668, 50.07, 0.3668, 50.07),
            ("250", 0.0910, 250.1, 0.0910, 250.1)]


def _points():
    common = {"ref_rate": "20.0", "ref_noise": "0.005", "runs": 1}
    pts = [{"label": "event", "y": y, "thrust_deviation_n": dt, "diverged_runs": 0,
            "rmse_ep_m": r, "setpoints_per_s": sp, "rmse_all_runs_m": r,
            "setpoints_per_s_all_runs": sp, **common} for y, dt, r, sp in EVENT]
    pts += [{"label": f"periodic_{hz}", "periodic_hz": hz, "diverged_runs": int(math.isnan(r)),
             "rmse_ep_m": r, "setpoints_per_s": sp, "rmse_all_runs_m": ra,
             "setpoints_per_s_all_runs": spa, **common} for hz, r, sp, ra, spa in PERIODIC]
    return pts


@pytest.fixture
def figure():
    import matplotlib.pyplot as plt

    fig, ax, labels = tradeoff_figure(_points(), {"y": "1.3"}, "test", tuple(GRID_KEYS))
    yield fig, ax, labels
    plt.close(fig)


def _boxes(fig, labels):
    """Text boxes of the placed labels, measured again on the drawn figure: a plain copy of
    each annotation (same text, point, offset, alignment, size) without its leader line."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    out = []
    for lab in labels:
        if lab.placed:
            a = lab.artist
            copy = a.axes.annotate(a.get_text(), a.xy, textcoords="offset points",
                                   xytext=a.xyann, ha=a.get_ha(), va=a.get_va(),
                                   fontsize=a.get_fontsize())
            out.append((lab, copy.get_window_extent(r)))
            copy.remove()
    return out


def test_the_labelling_key_is_y_and_the_other_varying_key_makes_series():
    assert series_layout(_points(), tuple(GRID_KEYS)) == ("y", ["thrust_deviation_n"])


def test_labels_are_short_and_none_is_left_out(figure):
    fig, ax, labels = figure
    assert {lab.text for lab in labels if lab.color != "k" and lab.color != "red"} == {
        f"y={y}" for y, *_ in EVENT}
    assert {lab.text for lab in labels if lab.color == "red"} == {"10 Hz (lost)", "20 Hz (lost)"}
    assert {lab.text for lab in labels if lab.color == "k"} == {"15 Hz", "50 Hz", "250 Hz"}
    assert all(lab.placed or lab.shared for lab in labels)
    # every y value is written at least once
    assert {lab.text for lab in labels if lab.placed} >= {f"y={y}" for y, *_ in EVENT}


def test_no_label_overlaps_another_or_a_marker_or_leaves_the_axes(figure):
    fig, ax, labels = figure
    boxes = _boxes(fig, labels)
    for (a, ba), (b, bb) in itertools.combinations(boxes, 2):
        assert not ba.overlaps(bb), (a.text, b.text)
    inside = ax.get_window_extent(fig.canvas.get_renderer())
    h = MARKER_HALF_PX
    for lab, box in boxes:
        assert inside.x0 <= box.x0 and box.x1 <= inside.x1 and inside.y0 <= box.y0 and box.y1 <= inside.y1
        for other in labels:
            cx, cy = ax.transData.transform((other.x, other.y))
            assert not (box.x0 < cx + h and cx - h < box.x1 and box.y0 < cy + h and cy - h < box.y1), (
                lab.text, other.text)


def test_the_legend_sits_outside_the_axes(figure):
    fig, ax, _ = figure
    r = fig.canvas.get_renderer()
    assert fig.legends and fig.legends[0].get_window_extent(r).y1 <= ax.get_window_extent(r).y0


def test_the_old_fixed_offset_labels_did_overlap_on_these_points(figure):
    """Control: the data is a hard case (the layout above is not trivially overlap-free)."""
    fig, ax, labels = figure
    r = fig.canvas.get_renderer()
    old = [ax.annotate(f"dT={dt} y={y}", (sp, rm), textcoords="offset points", xytext=(3, -9),
                       fontsize=6) for y, dt, rm, sp in EVENT]
    boxes = [a.get_window_extent(r) for a in old]
    assert any(a.overlaps(b) for a, b in itertools.combinations(boxes, 2))


def test_a_point_with_some_runs_lost_says_how_many():
    import matplotlib.pyplot as plt

    pts = _points()
    per15 = next(p for p in pts if p["label"] == "periodic_15")
    per15.update(runs=3, diverged_runs=1)
    fig, _, labels = tradeoff_figure(pts, {}, "test", tuple(GRID_KEYS))
    assert "15 Hz (1/3 lost)" in {lab.text for lab in labels}
    plt.close(fig)
