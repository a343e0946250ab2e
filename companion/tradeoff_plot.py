"""The trade-off figure of ``companion tradeoff``: RMSE against setpoints per second.

Layout, so that nothing is written over anything else:

* the grid key that varies most naturally along a curve (``y`` when it varies) labels the
  points; every other key that varies across the grid makes a series of its own (colour and
  legend entry), so a label is one short ``y=1.3`` instead of every key of the point;
* labels are placed one by one at the first of a ring of offsets around their point where
  they overlap no label already placed and no marker, stay inside the axes and are nearer to
  their own point than to any other, or else sit farther out with a leader line; a label whose text
  equals a neighbour's already placed is shared;
  one that finds no free place is left out and counted (:class:`Label`);
* the legend sits below the axes, outside the data.

Grid points whose every run lost the target are drawn as red crosses where those runs
landed, labelled "(lost)"; a point some of whose runs were lost says how many, "(1/3 lost)".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.transforms import Bbox  # noqa: E402

SHORT = {"thrust_deviation_n": "dT", "theta_scale": "th", "max_silence_s": "ka",
         "conditioning": "cond", "k1_scale": "K1x", "k2_scale": "K2x", "smoother_hz": "sm",
         "ref_rate": "rep", "ref_noise": "noise"}
RADII_PT = (5.0, 10.0, 18.0, 26.0, 36.0, 48.0, 62.0, 80.0)  # label offsets tried, points from the marker
DIRECTIONS = ((1, 0), (1, 1), (1, -1), (0, 1), (0, -1), (-1, 1), (-1, -1), (-1, 0))
DPI = 110
MARKER_HALF_PX = 6.0  # half the size of the box a marker occupies, px (at DPI)
PAPER_HALF_PX = 10.0  # the paper's ring, px
LABEL_GAP_PX = 2.0  # clear space kept around a label, px
SHARE_PX = 24.0  # a label of the same text within this distance is shared, px


@dataclass
class Label:
    """One point label: where it belongs, and whether (and where) it was drawn."""

    text: str
    x: float  # data coordinates of its point
    y: float
    color: str
    placed: bool = False
    shared: bool = False  # not drawn: a neighbour with the same text carries it
    artist: Any = None  # the matplotlib Annotation when placed
    box: Any = None  # its text's Bbox in display px (without the leader line) when placed


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.inf


def _fmt_key(k: str, v: Any) -> str:
    return f"{SHORT.get(k, k)}={v}"


def _finite(*vals: Any) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in vals)


def _lost_note(p: dict[str, Any]) -> str:
    """" (1/3 lost)" when some of the point's runs lost the target (left out of its mean)."""
    k = int(p.get("diverged_runs") or 0)
    return f" ({k}/{p['runs']} lost)" if k else ""


def series_layout(points: list[dict[str, Any]], grid_keys: Sequence[str]
                  ) -> tuple[str | None, list[str]]:
    """(the key that labels event points, the keys that split them into series).

    Only keys whose values differ across the event points count; ``y`` labels when it varies,
    else the first varying key; the rest make series.
    """
    ev = [p for p in points if p["label"] == "event"]
    varying = [k for k in grid_keys if len({str(p.get(k)) for p in ev}) > 1]
    if not varying:
        return None, []
    main = "y" if "y" in varying else varying[0]
    return main, [k for k in varying if k != main]


def tradeoff_figure(points: list[dict[str, Any]], paper: dict[str, str], title: str,
                    grid_keys: Sequence[str]) -> tuple[plt.Figure, plt.Axes, list[Label]]:
    """The figure, its axes and its point labels (placed or not); the caller saves or closes.

    ``points`` are :func:`companion.tradeoff.aggregate`'s; ``grid_keys`` the sweep's keys in
    the order they are preferred for labelling.
    """
    fig, ax = plt.subplots(figsize=(8.0, 5.6), dpi=DPI)
    main, split = series_layout(points, grid_keys)
    labels: list[Label] = []
    xs: list[float] = []
    ys: list[float] = []

    ev = [p for p in points if p["label"] == "event"]
    groups: dict[tuple[str, ...], list[dict[str, Any]]] = {}
    for p in ev:
        groups.setdefault(tuple(str(p.get(k)) for k in split), []).append(p)
    for i, (gkey, ps) in enumerate(sorted(groups.items(), key=lambda kv: [_num(v) for v in kv[0]])):
        color = f"C{i % 10}"
        ok = sorted((p for p in ps if _finite(p["setpoints_per_s"], p["rmse_ep_m"])),
                    key=lambda p: _num(p.get(main)) if main else 0.0)
        name = "event-triggered" + (" (" + ", ".join(_fmt_key(k, v) for k, v in zip(split, gkey))
                                    + ")" if split else "")
        if ok:
            px = [p["setpoints_per_s"] for p in ok]
            py = [p["rmse_ep_m"] for p in ok]
            ax.plot(px, py, "-", lw=0.6, color=color, alpha=0.6)
            ax.scatter(px, py, s=18, color=color, label=name, zorder=3)
            xs += px
            ys += py
            if main:
                labels += [Label(_fmt_key(main, p.get(main)) + _lost_note(p), p["setpoints_per_s"],
                                 p["rmse_ep_m"], color) for p in ok]
    marked = [p for p in ev if paper and all(p.get(k) == v for k, v in paper.items())
              and _finite(p["setpoints_per_s"], p["rmse_ep_m"])]
    obstacles = [(p["setpoints_per_s"], p["rmse_ep_m"], PAPER_HALF_PX) for p in marked]
    if marked:
        ax.scatter([p["setpoints_per_s"] for p in marked], [p["rmse_ep_m"] for p in marked],
                   s=120, facecolors="none", edgecolors="red", zorder=4,
                   label="paper's " + ", ".join(f"{k} = {v}" for k, v in paper.items()))
    per = sorted((p for p in points if p["label"].startswith("periodic")),
                 key=lambda p: _num(p["label"].removeprefix("periodic_")))
    per_ok = [p for p in per if _finite(p["setpoints_per_s"], p["rmse_ep_m"])]
    if per_ok:
        ax.scatter([p["setpoints_per_s"] for p in per_ok], [p["rmse_ep_m"] for p in per_ok],
                   marker="s", s=36, color="k", label="periodic streaming, same controller",
                   zorder=3)
        for p in per_ok:
            xs.append(p["setpoints_per_s"])
            ys.append(p["rmse_ep_m"])
            labels.append(Label(p["label"].replace("periodic_", "") + " Hz" + _lost_note(p),
                                p["setpoints_per_s"], p["rmse_ep_m"], "k"))
    lost = [p for p in points if not _finite(p["setpoints_per_s"], p["rmse_ep_m"])
            and _finite(p.get("setpoints_per_s_all_runs"), p.get("rmse_all_runs_m"))]
    if lost:
        ax.scatter([p["setpoints_per_s_all_runs"] for p in lost], [p["rmse_all_runs_m"] for p in lost],
                   marker="x", s=40, color="red", label="every run lost the target", zorder=3)
        for p in lost:
            xs.append(p["setpoints_per_s_all_runs"])
            ys.append(p["rmse_all_runs_m"])
            what = (p["label"].replace("periodic_", "") + " Hz" if p["label"] != "event"
                    else (_fmt_key(main, p.get(main)) if main else "event"))
            labels.append(Label(what + " (lost)", p["setpoints_per_s_all_runs"],
                                p["rmse_all_runs_m"], "red"))

    ax.set_xscale("log")
    ax.set_yscale("log")
    if xs:  # room around the data for the labels
        ax.set_xlim(min(xs) / 1.8, max(xs) * 2.2)
        ax.set_ylim(min(ys) / 1.6, max(ys) * 1.8)
    ax.set_xlabel("setpoints per second (t >= settle)")
    ax.set_ylabel("tracking RMSE of ||e_p|| (m), mean over seeds")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    handles, names = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, names, loc="lower center", ncol=2, fontsize=8, frameon=False)
    rows = math.ceil(len(handles) / 2) if handles else 0
    fig.tight_layout(rect=(0.0, 0.035 * rows + 0.01, 1.0, 1.0))
    place_labels(fig, ax, labels, obstacles)
    return fig, ax, labels


def _box_free(box: Bbox, taken: list[Bbox], inside: Bbox) -> bool:
    box = box.padded(LABEL_GAP_PX)
    if box.x0 < inside.x0 or box.y0 < inside.y0 or box.x1 > inside.x1 or box.y1 > inside.y1:
        return False
    return not any(box.overlaps(t) for t in taken)


def _distance(box: Bbox, x: float, y: float) -> float:
    return math.hypot(max(box.x0 - x, 0.0, x - box.x1), max(box.y0 - y, 0.0, y - box.y1))


def _nearest_is_own(box: Bbox, lab: Label, cx: float, cy: float,
                    centres: list[tuple[str, float, float]]) -> bool:
    """No point with another text is nearer to the label than its own: no misreading."""
    own = _distance(box, cx, cy)
    return all(_distance(box, x, y) > own + 1.0 for text, x, y in centres if text != lab.text)


def place_labels(fig: plt.Figure, ax: plt.Axes, labels: list[Label],
                 obstacles: Sequence[tuple[float, float, float]] = (), fontsize: float = 7.0) -> None:
    """Draw each label at the first free offset around its point (see the module docstring).

    ``obstacles``: more markers to keep clear, (x, y) in data coordinates and a half size in px.
    Call after the layout is final: boxes are measured in display pixels.
    """
    renderer = fig.canvas.get_renderer()
    inside = ax.get_window_extent(renderer)
    taken = []  # marker boxes and placed labels, display px
    for x, y, h in [(lab.x, lab.y, MARKER_HALF_PX) for lab in labels] + list(obstacles):
        cx, cy = ax.transData.transform((x, y))
        taken.append(Bbox.from_extents(cx - h, cy - h, cx + h, cy + h))
    centres = [(lab.text, *ax.transData.transform((lab.x, lab.y))) for lab in labels]
    placed: list[tuple[Label, float, float]] = []
    for lab in labels:
        cx, cy = ax.transData.transform((lab.x, lab.y))
        if any(o.text == lab.text and math.hypot(ox - cx, oy - cy) <= SHARE_PX
               for o, ox, oy in placed):
            lab.shared = True
            continue
        for r in RADII_PT:
            for dx, dy in DIRECTIONS:
                norm = math.hypot(dx, dy)
                off = (r * dx / norm, r * dy / norm)
                leader = r >= RADII_PT[2]  # a line shows whose label it is
                style = dict(textcoords="offset points", xytext=off, fontsize=fontsize,
                             color=lab.color,
                             ha="left" if dx > 0 else ("right" if dx < 0 else "center"),
                             va="bottom" if dy > 0 else ("top" if dy < 0 else "center"))
                ann = ax.annotate(lab.text, (lab.x, lab.y), **style)  # measured without a leader
                box = ann.get_window_extent(renderer)
                if _box_free(box, taken, inside) and (
                        leader or _nearest_is_own(box, lab, cx, cy, centres)):
                    if leader:
                        ann.remove()
                        ann = ax.annotate(lab.text, (lab.x, lab.y), **style, arrowprops=dict(
                            arrowstyle="-", lw=0.4, color=lab.color, shrinkA=0, shrinkB=3))
                    taken.append(box)
                    lab.placed, lab.artist, lab.box = True, ann, box
                    placed.append((lab, cx, cy))
                    break
                ann.remove()
            if lab.placed:
                break


def write_tradeoff_figure(points: list[dict[str, Any]], png: Path, paper: dict[str, str],
                          title: str, grid_keys: Sequence[str]) -> Path:
    fig, _, labels = tradeoff_figure(points, paper, title, grid_keys)
    dropped = sum(1 for lab in labels if not lab.placed and not lab.shared)
    if dropped:
        fig.text(0.99, 0.005, f"{dropped} label(s) left out: no free place", ha="right",
                 fontsize=6, color="0.4")
    fig.savefig(png, dpi=DPI)
    plt.close(fig)
    return png
