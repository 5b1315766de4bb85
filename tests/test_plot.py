"""The session plot (winded.png): no legend over the curves, the brows panel says which sign is
lowered, on a real clip's session (the figure that plot_session writes, inspected before saving)."""
from __future__ import annotations

import numpy as np

from conftest import CLIP_PER_CONVENTION


def test_legends_beside_the_panels_and_brows_signed(tmp_path):
    from winded.character import Character
    from winded.expression import COMPONENTS
    from winded.export.plot import plot_session, session_panels
    from winded.pipeline import ClipSpec, animate
    from winded.plot import timeseries_figure

    session = animate([ClipSpec(path=CLIP_PER_CONVENTION["cmu_iclone"], loop=2, rest_after_s=20)], Character(), fps=20)
    panels, events, title = session_panels(session)
    fig = timeseries_figure(session.time_s, panels, events, title=title)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    legends = 0
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None:
            continue
        legends += 1
        box, area = leg.get_window_extent(renderer), ax.get_window_extent(renderer)
        assert box.x0 >= area.x1 - 1, (ax.get_title(), box, area)  # to the right of the panel, not over it
        assert box.x1 <= fig.bbox.x1 + 1  # and inside the picture
    assert legends >= 2  # the face components and the events at least
    titles = [ax.get_title(loc="left") for ax in fig.axes]
    brows = [t for t in titles if t.lower().startswith("brows")]
    assert len(brows) == 1 and "+ lowered" in brows[0] and "- raised" in brows[0]
    ax = fig.axes[titles.index(brows[0])]
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), session.expression.components[:, COMPONENTS.index("brows")])
    face = fig.axes[titles.index("Face components")]
    assert [l.get_label() for l in face.get_lines()] == [c for c in COMPONENTS if c != "brows"]
    plot_session(tmp_path / "p.png", session)
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
