"""Sizes, fonts and colours shared by every figure, and the small array helpers.

Every figure is a :class:`matplotlib.figure.Figure` built directly (no ``pyplot``, no
global figure state, no file I/O), so it runs headless and from several threads at once.
Policy colours (:func:`policy_colors`): ``'optimal'`` is blue, every other policy a shade
of red, as in the paper's Figs. 3-4; a label always gets the same colour, in every figure.
Regime colours: one per regime code of :mod:`securetrack_cli.policy.regimes`.
"""
from __future__ import annotations

import zlib
from collections.abc import Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure


# --------------------------------------------------------------------------- sizes
#: Width of one journal column and of a two-column (two-panel) figure, inches.
COLUMN_WIDTH = 3.5
DOUBLE_WIDTH = 7.0
FS_LABEL = 9
FS_TICK = 8
FS_LEGEND = 7
FS_TITLE = 9

# --------------------------------------------------------------------------- colours
#: The optimal policy is blue in the paper's Figs. 3-4.
OPTIMAL_COLOR = "#1f77b4"
#: Fixed red shades for the policies the project names itself.
KNOWN_POLICY_COLORS = {
    "gps": "#d62728",       # red
    "camera": "#8b0000",    # dark red
    "periodic": "#f08080",  # light coral
}
#: Further red shades for any other label (e.g. 'p=0.3,q=0.7'), picked by a hash
#: of the label so the choice does not depend on which other policies are drawn.
RED_SHADES = ("#e6550d", "#c51b7d", "#7f2704", "#fb6a4a", "#f4a582", "#a50026")
REFERENCE_STYLE = dict(color="black", linestyle="--", linewidth=1.0, label="reference")


def policy_colors(labels: Sequence[str],
                  sensors: Sequence[str] = ("gps", "camera")) -> dict[str, str]:
    """Colour (hex string) of each policy label, as in the paper's Figs. 3-4.

    ``'optimal'`` is always blue; ``'gps'``, ``'camera'``, ``'periodic'`` have fixed
    red shades, and the names of a scenario's S1 and S2 (``sensors``) those of gps and
    camera; any other label gets a red shade chosen from a hash (CRC-32) of the
    label, so the same label has the same colour in every figure. Only if two such
    labels collide within one call is the later one (in sorted order) moved to the
    next free shade.
    """
    out: dict[str, str] = {}
    used: set[str] = set()
    for label in labels:
        if label == "optimal":
            out[label] = OPTIMAL_COLOR
        elif label in tuple(sensors)[:2]:  # S1 / S2 alone by name: gps's, camera's red
            out[label] = KNOWN_POLICY_COLORS[("gps", "camera")[tuple(sensors).index(label)]]
        elif label in KNOWN_POLICY_COLORS:
            out[label] = KNOWN_POLICY_COLORS[label]
        else:
            continue
        used.add(out[label])
    for label in sorted({lab for lab in labels if lab not in out}):
        start = zlib.crc32(str(label).encode("utf-8")) % len(RED_SHADES)
        colour = RED_SHADES[start]
        for k in range(len(RED_SHADES)):
            candidate = RED_SHADES[(start + k) % len(RED_SHADES)]
            if candidate not in used:
                colour = candidate
                break
        out[label] = colour
        used.add(colour)
    return {label: out[label] for label in labels}


def policy_order(labels: Sequence[str]) -> list[str]:
    """'optimal' first, then the others in the given order."""
    labels = list(labels)
    return (["optimal"] if "optimal" in labels else []) + [l for l in labels if l != "optimal"]


def policy_linestyle(label: str) -> str:
    """Solid for 'optimal', otherwise a dash pattern (readable in greyscale too)."""
    if label == "optimal":
        return "-"
    styles = ("--", "-.", ":", (0, (5, 1, 1, 1)))
    if label in KNOWN_POLICY_COLORS:
        return styles[list(KNOWN_POLICY_COLORS).index(label)]
    return styles[3 if zlib.crc32(str(label).encode("utf-8")) % 2 else 1]


# --------------------------------------------------------------------------- regime colours
#: Colours of the regime codes (securetrack_cli.policy.regimes) for N = 2, Okabe-Ito:
#: 0 none, 1 all-GPS, 2 all-camera, 3 mixed, 7 periodic.
REGIME_COLORS_2 = {0: "#d9d9d9", 1: "#e69f00", 2: "#56b4e9", 3: "#cc79a7", 7: "#009e73"}
#: One colour per sensor (S1, S2, ...).
SENSOR_COLORS = ("#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#000000")


def regime_colors(codes: Sequence[int], n_sensors: int) -> dict[int, str]:
    """Colour of each regime code: the fixed two-sensor colours when they cover the codes,
    otherwise grey for 0 (none) and tab20 shades in code order for the rest."""
    if n_sensors == 2 and set(codes) <= set(REGIME_COLORS_2):
        return {c: REGIME_COLORS_2[c] for c in codes}
    cmap = colormaps["tab20"]
    out, k = {}, 0
    for c in sorted(codes):
        if c == 0:
            out[c] = "#d9d9d9"
        else:
            out[c] = cmap(k % 20)
            k += 1
    return out


# --------------------------------------------------------------------------- readable figures
#: A value axis whose span is below this share of its magnitude draws a constant: it is
#: widened to +-5 % of the value, so the ticks read the value (not an offset and rounding).
CONSTANT_SPAN = 1e-9


class ReadableFigure(Figure):
    """A figure that cannot be misread: no additive offset on any axis (a constant series
    is drawn with its value on the ticks), and every text and legend inside the canvas
    (a title or label too wide is broken into lines when it is drawn, after every artist
    is in place; a legend made by :func:`fit_legend` has as many columns as fit)."""

    def draw(self, renderer):
        for ax in self.axes:
            readable_axes(ax)
        super().draw(renderer)
        if fit_inside(self, renderer):
            super().draw(renderer)


def readable_axes(ax) -> None:
    """No offset on ``ax``'s linear axes; an axis that autoscales onto a constant is widened
    to the value +-5 % (+-1 at 0)."""
    from matplotlib.ticker import ScalarFormatter

    names = ("x", "y", "z") if hasattr(ax, "get_zlim") else ("x", "y")
    for name in names:
        axis = getattr(ax, f"{name}axis")
        formatter = axis.get_major_formatter()
        if isinstance(formatter, ScalarFormatter):
            formatter.set_useOffset(False)
        if name == "z" or getattr(ax, f"get_{name}scale")() != "linear" \
                or not getattr(ax, f"get_autoscale{name}_on")():
            continue
        lo, hi = getattr(ax, f"get_{name}lim")()
        size = max(abs(lo), abs(hi))
        if np.isfinite(size) and abs(hi - lo) <= CONSTANT_SPAN * size:
            mid = 0.5 * (lo + hi)
            half = 0.05 * abs(mid) if mid != 0 else 1.0
            getattr(ax, f"set_{name}lim")(mid - half, mid + half)


def _overflows(extent, width: float) -> bool:
    return extent.x0 < -0.5 or extent.x1 > width + 0.5


def fit_inside(fig: Figure, renderer) -> bool:
    """Make every title and axis label of ``fig`` fit its width, broken into lines (True if
    something changed, so the figure is drawn once more)."""
    from matplotlib.text import Text

    width = fig.bbox.width
    changed = False
    texts = [fig._suptitle] if getattr(fig, "_suptitle", None) is not None else []
    for ax in fig.axes:
        texts += [ax.title, ax.xaxis.label, ax.yaxis.label]
    for text in texts:
        if not isinstance(text, Text) or not text.get_text() or not text.get_visible():
            continue
        for _ in range(4):
            extent = text.get_window_extent(renderer)
            if extent.width <= 0.98 * width and not _overflows(extent, width):
                break
            wrapped = break_line(text.get_text())
            if wrapped == text.get_text():
                break
            text.set_text(wrapped)
            changed = True
    return changed


def break_line(text: str) -> str:
    """The longest line of ``text`` broken in two at the separator (', ', '; ', ' ')
    nearest its middle; the text unchanged if it has none."""
    lines = text.split("\n")
    k = max(range(len(lines)), key=lambda i: len(lines[i]))
    line = lines[k]
    for sep in ("; ", ", ", " "):
        cuts = [i for i in range(len(line)) if line.startswith(sep, i)]
        if cuts:
            i = min(cuts, key=lambda c: abs(c - len(line) / 2))
            lines[k:k + 1] = [line[:i + len(sep.rstrip())], line[i + len(sep):]]
            return "\n".join(lines)
    return text


def fit_legend(owner, ncols: int = 1, **kwargs):
    """``owner.legend(ncols=..., **kwargs)`` (a figure or an axes) with at most ``ncols``
    columns, fewer while it is wider than the figure."""
    from matplotlib.backends.backend_agg import RendererAgg

    fig = owner.get_figure(root=True) if hasattr(owner, "get_figure") else owner
    renderer = RendererAgg(int(fig.bbox.width), int(fig.bbox.height), fig.dpi)
    ncols = max(1, int(ncols))
    while True:
        leg = owner.legend(ncols=ncols, **kwargs)
        if ncols == 1 or leg.get_window_extent(renderer).width <= 0.98 * fig.bbox.width:
            return leg
        leg.remove()
        ncols -= 1


# --------------------------------------------------------------------------- helpers
def new_figure(width: float, height: float) -> Figure:
    """An empty :class:`ReadableFigure` of ``width`` x ``height`` inches, laid out by
    constrained layout."""
    return ReadableFigure(figsize=(width, height), layout="constrained")


def style_axes(ax, xlabel: str | None = None, ylabel: str | None = None,
           title: str | None = None) -> None:
    if xlabel is not None:
        ax.set_xlabel(xlabel, fontsize=FS_LABEL)
    if ylabel is not None:
        ax.set_ylabel(ylabel, fontsize=FS_LABEL)
    if title is not None:
        ax.set_title(title, fontsize=FS_TITLE)
    ax.tick_params(labelsize=FS_TICK)


def as_vector(name: str, x, n: int | None = None) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} has {a.shape[0]} values, expected {n}")
    return a


def finite_or_nan(x: np.ndarray) -> np.ndarray:
    """+-inf -> NaN so that a diverging value is a gap in a line, not a spike."""
    x = np.asarray(x, dtype=float)
    return np.where(np.isfinite(x), x, np.nan)


def cell_edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges around ascending cell centres (midpoints; end cells mirrored)."""
    c = np.asarray(centres, dtype=float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def check_ascending(name: str, x: np.ndarray) -> None:
    if x.size > 1 and not np.all(np.diff(x) > 0):
        raise ValueError(f"{name} must be strictly increasing")


def format_alpha(a: float) -> str:
    """0.4 -> '0.40', 0.425 -> '0.425': at least two decimals, exact up to 1e-6."""
    s = f"{a:.6f}".rstrip("0")
    whole, _, frac = s.partition(".")
    return f"{whole}.{frac.ljust(2, '0')}"


def title_suffix(alpha: float | None, wait: int | None) -> str:
    parts = []
    if alpha is not None:
        parts.append(f"α = {format_alpha(float(alpha))}")
    if wait is not None:
        parts.append(f"D = {int(wait)}")
    return (", " + ", ".join(parts)) if parts else ""

