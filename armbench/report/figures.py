"""The report's figures: matplotlib :class:`~matplotlib.figure.Figure` objects, drawn with Agg.

Every function takes tables (the results table, or what :mod:`armbench.stats` made of it) and
returns a figure; :func:`png` turns one into PNG bytes. Figures are built without ``pyplot``, so
nothing here touches global matplotlib state or needs a display. Every method keeps the colour
:func:`method_colors` gives it in every figure.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from armbench.measures import MEASURES

__all__ = [
    "embodiment_figure",
    "grid_figure",
    "measure_label",
    "method_boxes",
    "method_colors",
    "png",
    "push_figure",
    "scenario_boxes",
    "shape_boxes",
]

_THRESHOLD = dict(color="0.2", linestyle="--", linewidth=0.9)
_HATCHES = ("", "///", "...", "xxx", "\\\\\\", "ooo")


def method_colors(methods: Sequence[str]) -> dict[str, tuple[float, ...]]:
    """A colour per method, fixed by its position in ``methods`` (tab10, tab20 beyond ten)."""
    cmap = mpl.colormaps["tab10" if len(methods) <= 10 else "tab20"]
    return {m: cmap(i % cmap.N) for i, m in enumerate(methods)}


def measure_label(key: str, unit: bool = True) -> str:
    """The paper's label of a measure, with its unit in brackets: ``mean-jerk [mm/s³]``."""
    info = MEASURES[key]
    return f"{info.label} [{info.unit}]" if unit and info.unit else info.label


def png(fig: Figure, dpi: int = 80) -> bytes:
    """The figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _values(df: pd.DataFrame, key: str) -> np.ndarray:
    v = pd.to_numeric(df[key], errors="coerce").to_numpy(dtype=float)
    return v[np.isfinite(v)]


def _scale(ax, samples: Sequence[np.ndarray]) -> None:
    """A log axis where positive values span more than three decades."""
    allv = np.concatenate([np.asarray(s, float) for s in samples]) if samples else np.zeros(0)
    if allv.size and (allv > 0).all() and allv.max() / allv.min() > 1e3:
        ax.set_yscale("log")


def _boxes(ax, samples: Sequence[np.ndarray], labels: Sequence[str],
           colors: Sequence[tuple[float, ...]]) -> None:
    parts = ax.boxplot(list(samples), tick_labels=list(labels), patch_artist=True, widths=0.6,
                       medianprops=dict(color="black", linewidth=1.2),
                       flierprops=dict(marker=".", markersize=2, alpha=0.5))
    for box, color in zip(parts["boxes"], colors, strict=True):
        box.set_facecolor(color)
        box.set_alpha(0.85)
    _scale(ax, samples)


def _threshold(ax, key: str) -> bool:
    thr = MEASURES[key].threshold
    if thr is None:
        return False
    ax.axhline(thr, **_THRESHOLD)
    return True


def _threshold_handle() -> Line2D:
    return Line2D([], [], label="optimal threshold", **_THRESHOLD)


def _method_handles(methods: Sequence[str], colors: Mapping[str, tuple]) -> list[Patch]:
    return [Patch(facecolor=colors[m], label=m) for m in methods]


def grid_figure(grid: pd.DataFrame, scenarios: Sequence[str], methods: Sequence[str],
                keys: Sequence[str], title: str = "") -> Figure:
    """The overview grid (paper's Figure 4): one panel per scenario, methods × measures.

    Args:
        grid: :func:`armbench.stats.overview_grid` rows of one configuration.
        scenarios, methods, keys: panel, column and row order.
        title: the figure's title.
    """
    ncols = min(len(scenarios), 5)
    nrows = -(-len(scenarios) // ncols)
    fig = Figure(figsize=(1.2 + ncols * (0.5 * len(methods) + 1.3), 0.8 + nrows * 3.6),
                 layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    cmap = mpl.colormaps["gray"].with_extremes(bad="#c8d3e6")
    image = None
    for i, (ax, sc) in enumerate(zip(axes, scenarios, strict=False)):
        cells = grid[grid["scenario"].eq(sc)].pivot_table(
            index="measure", columns="method", values="score", dropna=False)
        m = cells.reindex(index=list(keys), columns=list(methods)).to_numpy(dtype=float)
        image = ax.imshow(m, cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto")
        for (r, c), v in np.ndenumerate(m):
            text = "n/a" if np.isnan(v) else f"{v:.2f}"
            ax.text(c, r, text, ha="center", va="center", fontsize=7,
                    color="black" if np.isnan(v) or v > 0.5 else "white")
        ax.set_xticks(range(len(methods)), methods, rotation=45, ha="right")
        ax.set_yticks(range(len(keys)), [measure_label(k, unit=False) for k in keys]
                      if i % ncols == 0 else [])
        ax.set_xticks(np.arange(len(methods) + 1) - 0.5, minor=True)
        ax.set_yticks(np.arange(len(keys) + 1) - 0.5, minor=True)
        ax.grid(which="minor", color="#7f7f7f", linewidth=0.6)
        ax.tick_params(which="minor", length=0)
        ax.set_title(sc)
        ax.set_xlabel("method")
        if i % ncols == 0:
            ax.set_ylabel("measure")
    for ax in axes[len(scenarios):]:
        ax.set_visible(False)
    if image is not None:
        bar = fig.colorbar(image, ax=list(axes[:len(scenarios)]), shrink=0.8, ticks=[0, 0.5, 1])
        bar.set_label("mean grid score (1 high, 0.5 common, 0 low)")
    if title:
        fig.suptitle(title)
    return fig


def scenario_boxes(df: pd.DataFrame, methods: Sequence[str], key: str, scenarios: Sequence[str],
                   colors: Mapping[str, tuple], title: str = "") -> Figure:
    """Figure 5(a): per method, one measure across the scenarios, over all shapes and trials.

    Args:
        df: results rows of one configuration (raw measures; failed trials have none).
        methods: one panel each.
        key: the measure.
        scenarios: one box each.
        colors: :func:`method_colors`.
    """
    ncols = min(len(methods), 4)
    nrows = -(-len(methods) // ncols)
    fig = Figure(figsize=(0.6 + ncols * (0.42 * len(scenarios) + 1.4), 0.7 + nrows * 2.8),
                 layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False, sharey=True)).ravel()
    for i, (ax, m) in enumerate(zip(axes, methods, strict=False)):
        part = df[df["method"].eq(m)]
        samples = [_values(part[part["scenario"].eq(sc)], key) for sc in scenarios]
        _boxes(ax, samples, scenarios, [colors[m]] * len(scenarios))
        _threshold(ax, key)
        ax.set_title(m, fontsize=9)
        ax.set_xlabel("scenario", fontsize=8)
        ax.tick_params(axis="x", labelrotation=40, labelsize=7)
        if i % ncols == 0:
            ax.set_ylabel(measure_label(key), fontsize=8)
    for ax in axes[len(methods):]:
        ax.set_visible(False)
    _legend(fig, methods, colors, key)
    if title:
        fig.suptitle(title)
    return fig


def _legend(fig: Figure, methods: Sequence[str], colors: Mapping[str, tuple], key: str) -> None:
    handles = _method_handles(methods, colors)
    if MEASURES[key].threshold is not None:
        handles.append(_threshold_handle())
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 6),
               fontsize=8)


def shape_boxes(df: pd.DataFrame, methods: Sequence[str], key: str, shapes: Sequence[str],
                colors: Mapping[str, tuple], title: str = "") -> Figure:
    """Figure 5(b): per method, one measure per shape, over all scenarios and trials.

    Args:
        df: results rows of one configuration.
        methods: one panel (row) each.
        key: the measure.
        shapes: one box each.
        colors: :func:`method_colors`.
    """
    fig = Figure(figsize=(max(6.0, 1.5 + 0.32 * len(shapes)), 0.9 + 2.1 * len(methods)),
                 layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(methods), 1, sharex=True, squeeze=False)).ravel()
    for ax, m in zip(axes, methods, strict=True):
        part = df[df["method"].eq(m)]
        samples = [_values(part[part["shape"].eq(s)], key) for s in shapes]
        _boxes(ax, samples, shapes, [colors[m]] * len(shapes))
        _threshold(ax, key)
        ax.set_ylabel(measure_label(key), fontsize=8)
        ax.set_title(m, fontsize=9, loc="left")
    axes[-1].tick_params(axis="x", labelrotation=60, labelsize=7)
    axes[-1].set_xlabel("shape")
    _legend(fig, methods, colors, key)
    if title:
        fig.suptitle(title)
    return fig


def method_boxes(df: pd.DataFrame, methods: Sequence[str], key: str, scenarios: Sequence[str],
                 colors: Mapping[str, tuple], title: str = "") -> Figure:
    """Figure 5(c): all methods for one measure, one panel per scenario, over all shapes.

    Args:
        df: results rows of one configuration.
        methods: one box each.
        key: the measure.
        scenarios: one panel each.
        colors: :func:`method_colors`.
    """
    ncols = min(len(scenarios), 5)
    nrows = -(-len(scenarios) // ncols)
    fig = Figure(figsize=(ncols * (0.45 * len(methods) + 1.6), 0.6 + nrows * 2.9),
                 layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for i, (ax, sc) in enumerate(zip(axes, scenarios, strict=False)):
        part = df[df["scenario"].eq(sc)]
        samples = [_values(part[part["method"].eq(m)], key) for m in methods]
        _boxes(ax, samples, methods, [colors[m] for m in methods])
        _threshold(ax, key)
        ax.set_title(sc, fontsize=9)
        ax.set_xlabel("method", fontsize=8)
        ax.tick_params(axis="x", labelrotation=45, labelsize=7)
        if i % ncols == 0:
            ax.set_ylabel(measure_label(key), fontsize=8)
    for ax in axes[len(scenarios):]:
        ax.set_visible(False)
    _legend(fig, methods, colors, key)
    if title:
        fig.suptitle(title)
    return fig


def push_figure(pushes: pd.DataFrame, methods: Sequence[str], configs: Sequence[str],
                colors: Mapping[str, tuple]) -> Figure:
    """Realized against drawn push displacement, one panel per simulator configuration.

    Args:
        pushes: rows with ``config``, ``method``, ``scenario``, ``drawn`` and ``realized`` [mm].
        methods: legend order.
        configs: panel order.
        colors: :func:`method_colors`.
    """
    markers = {"push": "o", "continuous-push": "^"}
    fig = Figure(figsize=(0.6 + 4.2 * len(configs), 4.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(configs), squeeze=False)).ravel()
    for ax, cfg in zip(axes, configs, strict=True):
        part = pushes[pushes["config"].eq(cfg)]
        for m in methods:
            for sc, marker in markers.items():
                sel = part[part["method"].eq(m) & part["scenario"].eq(sc)]
                if len(sel):
                    ax.scatter(sel["drawn"], sel["realized"], s=12, marker=marker,
                               color=colors[m], alpha=0.75, linewidths=0)
        top = float(np.nanmax([part["drawn"].max(), part["realized"].max(), 1.0]))
        ax.plot([0, top], [0, top], **_THRESHOLD)
        ax.set_xlim(0, top * 1.05)
        ax.set_ylim(0, top * 1.05)
        ax.set_aspect("equal")
        ax.set_title(cfg, fontsize=9)
        ax.set_xlabel("drawn displacement [mm]")
        ax.set_ylabel("realized displacement [mm]")
    handles: list = _method_handles(methods, colors)
    handles += [Line2D([], [], marker=mk, color="0.3", linestyle="", label=sc)
                for sc, mk in markers.items() if pushes["scenario"].eq(sc).any()]
    handles.append(Line2D([], [], label="realized = drawn", **_THRESHOLD))
    fig.legend(handles=handles, loc="outside right upper", fontsize=8)
    return fig


def embodiment_figure(medians: pd.DataFrame, methods: Sequence[str], keys: Sequence[str],
                      configs: Sequence[str], colors: Mapping[str, tuple],
                      title: str = "") -> Figure:
    """Per method and measure, the simulator configurations side by side (median and IQR).

    Bars keep the method's colour; the configuration is told by the hatching (legend).

    Args:
        medians: rows with ``config``, ``method``, ``measure``, ``median``, ``q25``, ``q75``.
        methods: bar group order.
        keys: one panel each.
        configs: bar order within a group.
        colors: :func:`method_colors`.
    """
    ncols = min(len(keys), 5)
    nrows = -(-len(keys) // ncols)
    width = 0.8 / len(configs)
    fig = Figure(figsize=(ncols * (0.5 * len(methods) * len(configs) ** 0.5 + 1.8),
                          0.8 + nrows * 3.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    table = medians.set_index(["config", "method", "measure"])
    for ax, key in zip(axes, keys, strict=False):
        heights = []
        for j, cfg in enumerate(configs):
            for i, m in enumerate(methods):
                if (cfg, m, key) not in table.index:
                    continue
                r = table.loc[(cfg, m, key)]
                x = i - 0.4 + width * (j + 0.5)
                err = [[max(r["median"] - r["q25"], 0)], [max(r["q75"] - r["median"], 0)]]
                ax.bar(x, r["median"], width=width, color=colors[m], hatch=_HATCHES[j % 6],
                       edgecolor="0.15", linewidth=0.6, yerr=err, ecolor="0.3", capsize=2)
                heights.append(r["median"])
        _scale(ax, [np.asarray(heights, float)])
        _threshold(ax, key)
        ax.set_xticks(range(len(methods)), methods, rotation=45, ha="right", fontsize=7)
        ax.set_xlabel("method", fontsize=8)
        ax.set_ylabel(measure_label(key), fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
    for ax in axes[len(keys):]:
        ax.set_visible(False)
    handles: list = [Patch(facecolor="white", edgecolor="0.15", hatch=_HATCHES[j % 6],
                           label=cfg) for j, cfg in enumerate(configs)]
    handles += _method_handles(methods, colors)
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 6),
               fontsize=8)
    if title:
        fig.suptitle(title)
    return fig
