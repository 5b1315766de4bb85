"""PNG plot of a whole session: mechanics, physiology, components and events over time."""
from __future__ import annotations

import numpy as np


def plot_session(path, session) -> None:
    from winded.plot import plot_timeseries

    panels, events, title = session_panels(session)
    plot_timeseries(path, session.time_s, panels, events=events, title=title)


def session_panels(session):
    """(panels, events, title) of the session plot, in winded.plot's panel format."""
    from winded.expression import COMPONENTS

    m, p, e = session.mechanics, session.physiology, session.expression
    panels = [
        ("Mechanical power", {"total": m.power_w_per_kg}, "W/kg"),
        ("Heart", {"HR": p.hr_bpm}, "bpm"),
        ("Normalized HR and fatigue", {"NHR": p.nhr, "fatigue": p.fatigue}, "0..1"),
        ("EPOC", {"EPOC": p.epoc_ml_kg}, "ml/kg"),
        ("Respiration", {"rate": p.respiration_rate_bpm}, "breaths/min"),
        ("Face components", {name: e.components[:, k] for k, name in enumerate(COMPONENTS) if name != "brows"},
         "weight 0..1"),
        # signed like the curves (winded.expression.rules): exertion lowers, fatigue raises
        ("Brows (+ lowered, - raised)", {"brows": e.components[:, COMPONENTS.index("brows")]}, "-1..1"),
    ]
    events = {name: np.asarray(times) for name, times in e.event_times.items()}
    return panels, events, f"winded session: {', '.join(pl.name for pl in session.placements)}"
