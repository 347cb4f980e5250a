"""What makes a figure misread, by matplotlib's own extents (:func:`figure_faults`): an
additive offset on an axis, tick labels that repeat (a constant drawn on a range of
rounding), a text or legend outside the canvas, two titles over one panel, a legend entry
that draws nothing."""
from __future__ import annotations

from matplotlib.backends.backend_agg import RendererAgg
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.text import Text
from matplotlib.ticker import ScalarFormatter


def _visible_line(handle) -> bool:
    if isinstance(handle, Line2D):
        styled = handle.get_linestyle() not in ("None", "none", "", " ") and \
            handle.get_linewidth() > 0
        marked = handle.get_marker() not in (None, "None", "none", "", " ")
        return (styled or marked) and (handle.get_alpha() is None or handle.get_alpha() > 0)
    if isinstance(handle, Patch):
        return handle.get_facecolor()[3] > 0 or handle.get_edgecolor()[3] > 0
    return True


def figure_faults(fig, drawn: bool = False) -> list[str]:
    """Every fault of ``fig`` as one line (empty: none), after laying it out as it is saved
    (``drawn``: it was just saved at its own dpi, and is laid out so)."""
    if not drawn:
        fig.draw_without_rendering()
    renderer = RendererAgg(int(fig.bbox.width), int(fig.bbox.height), fig.dpi)
    box = fig.bbox
    faults = []
    for ax in fig.axes:
        names = ("x", "y", "z") if hasattr(ax, "get_zlim") else ("x", "y")
        for name in names:
            axis = getattr(ax, f"{name}axis")
            if axis.get_offset_text().get_text():
                faults.append(f"{name} axis offset {axis.get_offset_text().get_text()!r}")
            if isinstance(axis.get_major_formatter(), ScalarFormatter) and name != "z":
                lo, hi = sorted(getattr(ax, f"get_{name}lim")())
                labels = [t.get_text() for t, v in zip(axis.get_ticklabels(),
                                                       axis.get_ticklocs())
                          if lo <= v <= hi and t.get_text()]
                if len(labels) != len(set(labels)):
                    faults.append(f"{name} ticks repeat: {labels}")
    hidden = set()  # the labels of ticks outside the view: matplotlib does not draw them
    for ax in fig.axes:
        for name in ("x", "y", "z") if hasattr(ax, "get_zlim") else ("x", "y"):
            axis = getattr(ax, f"{name}axis")
            lo, hi = sorted(axis.get_view_interval())
            eps = 1e-9 * max(abs(lo), abs(hi), 1e-300)
            for ticks, locs in ((axis.get_major_ticks(), axis.get_majorticklocs()),
                                (axis.get_minor_ticks(), axis.get_minorticklocs())):
                for tick, loc in zip(ticks, locs):
                    # a 3-D axes projects its tick labels in its own draw: no extent here
                    if not lo - eps <= loc <= hi + eps or hasattr(ax, "get_zlim"):
                        hidden.update((id(tick.label1), id(tick.label2)))
    for text in fig.findobj(Text):
        if id(text) in hidden or not text.get_visible() or not text.get_text().strip():
            continue
        ext = text.get_window_extent(renderer)
        if ext.width == 0:
            continue
        if ext.x0 < box.x0 - 1 or ext.x1 > box.x1 + 1 or ext.y0 < box.y0 - 1 \
                or ext.y1 > box.y1 + 1:
            faults.append(f"text {text.get_text()!r} outside the canvas")
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    for leg in legends:
        ext = leg.get_window_extent(renderer)
        if ext.x0 < box.x0 - 1 or ext.x1 > box.x1 + 1 or ext.y0 < box.y0 - 1 \
                or ext.y1 > box.y1 + 1:
            faults.append("legend outside the canvas")
        for handle, text in zip(leg.legend_handles, leg.get_texts()):
            if not _visible_line(handle):
                faults.append(f"legend entry {text.get_text()!r} draws nothing")
    panels = {}
    for ax in fig.axes:
        panels.setdefault(tuple(round(v, 3) for v in ax.get_position().bounds), []).append(ax)
    suptitle = fig.get_suptitle()
    if suptitle and len(panels) == 1:
        for ax in next(iter(panels.values())):
            if ax.get_title():
                faults.append(f"two titles over one panel: {suptitle!r}, {ax.get_title()!r}")
    return faults
