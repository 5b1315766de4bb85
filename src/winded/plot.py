"""Small generic PNG plotter: stacked time-series panels sharing one time axis.

`plot_timeseries(path, time_s, panels, events=None, title="")` with panels a list of
`(title, {label: (F,) array}, unit)`; events `{name: times_s}` drawn as vertical ticks in every
panel.  Matplotlib with the Agg backend (no display needed), written atomically.  Used by
`winded physiology --plot`, `winded animate --plot` and others.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from winded.errors import ParameterError


def plot_timeseries(path, time_s, panels, events=None, *, title: str = "", dpi: int = 110) -> Path:
    """Write a PNG of stacked panels.  time_s (F,) s; each series (F,) (NaN gaps allowed)."""
    from winded.export.atomic import atomic_path

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ParameterError(f"plot file {path}: expected a .png file name")
    fig = timeseries_figure(time_s, panels, events, title=title, dpi=dpi)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def timeseries_figure(time_s, panels, events=None, *, title: str = "", dpi: int = 110):
    """The matplotlib Figure that plot_timeseries writes (legends beside the panels)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure  # Figure objects: no pyplot global state

    t = np.asarray(time_s, dtype=float).ravel()
    panels = list(panels)
    if not panels:
        raise ParameterError("plot_timeseries needs at least one panel")
    for ptitle, series, _unit in panels:
        for label, y in series.items():
            if np.asarray(y).shape[0] != t.size:
                raise ParameterError(f"plot panel {ptitle!r}, series {label!r}: {np.asarray(y).shape[0]} values for {t.size} times")
    minutes = t.size and (t[-1] - t[0]) > 300
    tx = t / 60.0 if minutes else t
    fig = Figure(figsize=(10, 1.9 * len(panels) + 0.6), dpi=dpi)
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    colors = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:gray")
    for ax, (ptitle, series, unit) in zip(axes, panels):
        for k, (label, y) in enumerate(series.items()):
            ax.plot(tx, np.asarray(y, dtype=float), lw=1.1, color=colors[k % len(colors)], label=label)
        ax.set_ylabel(unit, fontsize=8)
        ax.set_title(ptitle, fontsize=9, loc="left")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
        if len(series) > 1:  # beside the panel, never over the curves
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0)
        for j, (name, times) in enumerate((events or {}).items()):
            ts = np.asarray(times, dtype=float)
            if ts.size:
                ax.vlines(ts / 60.0 if minutes else ts, 0, 1, transform=ax.get_xaxis_transform(),
                          colors=colors[(j + 3) % len(colors)], alpha=0.35, lw=0.8,
                          label=name if ax is axes[0] else None)
    if events and any(np.asarray(v).size for v in events.values()):
        axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0)
    axes[-1].set_xlabel("time, min" if minutes else "time, s", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
