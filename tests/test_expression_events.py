"""Events: breath puffs and gulps (seeded, causal, rate growing with fatigue and respiration),
their pulse shapes, and the breathing cycle in the open mouth -- on real clips through the real
stages, plus the generator on its own."""
from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
import pytest

from conftest import MOCAP
from winded.character import Character
from winded.errors import ParameterError
from winded.expression import EventParams, StreamingExpression, express
from winded.expression.events import EventGenerator, pulse_length_s, pulse_shape
from winded.physiology import Person, simulate
from winded.pipeline import ClipSpec, prepare, session_mechanics

FPS = 30.0
RUN = MOCAP / "cmu_iclone" / "002_03.bvh"


@functools.lru_cache(maxsize=None)
def run_state(tl=2.0):
    ch = Character(person=Person(training_level=tl))
    mech, _ = session_mechanics(prepare([ClipSpec(path=RUN, loop=250, rest_after_s=60.0)]), ch, fps=FPS)
    return ch, mech, simulate(mech.power_w_per_kg, mech.time_s, ch.person)


def test_same_seed_same_face_different_seeds_differ():
    ch, mech, phys = run_state()
    a = express(mech, phys, ch, seed=3)
    b = express(mech, phys, replace(ch, seed=3))
    c = express(mech, phys, ch, seed=4)
    for name in ("breath_puff", "gulp"):
        np.testing.assert_array_equal(a.events[name], b.events[name])
        assert a.event_times[name] == b.event_times[name]
        assert a.event_times[name] != c.event_times[name]
    np.testing.assert_array_equal(a.breath_cycle, b.breath_cycle)
    assert not np.allclose(a.breath_cycle, c.breath_cycle)      # a crowd does not breathe in unison
    np.testing.assert_array_equal(a.components, c.components)   # seeds vary events only


def test_puffs_and_gulps_come_more_often_with_fatigue_and_respiration():
    ch, mech, phys = run_state()
    t = mech.time_s
    # breathing rises within the first half-minute of running (VO2's fast phase, Hey's pattern:
    # winded.physiology.metabolic), so the low-fatigue, low-respiration window is the first 30 s
    early_s = 30.0
    early, late = (t < early_s), (t > 180) & (t < 300)
    counts = {"breath_puff": [0, 0], "gulp": [0, 0]}
    for seed in range(12):
        ex = express(mech, phys, ch, seed=seed)
        for name, times in ex.event_times.items():
            times = np.asarray(times)
            counts[name][0] += np.sum(times < early_s)
            counts[name][1] += np.sum((times > 180) & (times < 300))
        f, r = ex.terms["fatigue"], ex.terms["respiration"]
    assert f[late].mean() > f[early].mean() + 0.3 and r[late].mean() > r[early].mean() + 0.3
    for name, (n_early, n_late) in counts.items():
        rate_early, rate_late = n_early / (12 * early_s), n_late / (12 * 120.0)
        assert rate_late > 2.0 * rate_early, (name, rate_early, rate_late)
    # near exhaustion: roughly one puff every 10 s and a gulp every 15-20 s (EventParams docs)
    assert 3.0 < counts["breath_puff"][1] / 12 / 2 < 9.0
    assert 1.5 < counts["gulp"][1] / 12 / 2 < 6.0


def test_event_rates_follow_each_factor():
    p = EventParams()
    gen_rates = []
    for fatigue, resp in ((0.0, 0.0), (0.8, 0.0), (0.0, 0.8), (0.8, 0.8)):
        from winded.expression.events import event_rates_per_s

        gen_rates.append(event_rates_per_s(np.array([fatigue]), np.array([resp]), p))
    (p0, g0), (pf, gf), (pr, gr), (pb, gb) = [(a[0], b[0]) for a, b in gen_rates]
    assert pf > p0 and pr > p0 and pb > max(pf, pr)          # puffs: fatigue and respiration
    assert gb > gf and gb > gr and gf == g0 == gr            # gulps: their product


def test_pulses_are_shaped_and_bounded():
    for peak, k in ((0.12, 2.0), (0.3, 3.0)):
        tau = np.linspace(-0.5, 3.0, 3501)
        g = pulse_shape(tau, peak, k)
        assert g.max() == pytest.approx(1.0, abs=1e-6) and tau[np.argmax(g)] == pytest.approx(peak, abs=1e-3)
        assert np.all(g[tau < 0] == 0) and np.all(g >= 0)
        rise = tau[np.argmax(g > 0.5)]
        fall = tau[len(g) - 1 - np.argmax(g[::-1] > 0.5)]
        assert (fall - peak) > (peak - rise)                     # quick rise, slower release
        assert pulse_length_s(peak, k) < 10 * peak
    ch, mech, phys = run_state()
    ex = express(mech, phys, ch)
    for name, v in ex.events.items():
        assert v.min() >= 0 and v.max() <= 1
        for te in ex.event_times[name][:20]:                    # every event shows as a pulse
            i = np.searchsorted(ex.time_s, te)
            window = v[i:i + int(0.6 * FPS)]
            assert window.max() > EventParams().amplitude_min * 0.8


def test_streaming_events_equal_batch_events():
    ch, mech, phys = run_state()
    n = 3300  # 110 s: several puffs whatever the seed's stream (7 with seed 0)
    live = StreamingExpression(ch, body_mass_kg=mech.body_mass_kg, displaced_mass_kg=mech.displaced_mass_kg,
                               dt_nominal_s=1 / FPS)
    regions = mech.power_w_by_region
    puffs, fired = [], []
    for i in range(n):
        fr = live.push({"power_w": mech.power_w[i], "power_w_by_region": {k: v[i] for k, v in regions.items()},
                        "work_j": mech.work_j[i]},
                       {"nhr": phys.nhr[i], "respiration_rate_bpm": phys.respiration_rate_bpm[i],
                        "epoc_ml_kg": phys.epoc_ml_kg[i]}, 1 / FPS)
        puffs.append(fr.events["breath_puff"])
        if "breath_puff" in fr.fired:
            fired.append(i / FPS)
    batch = express(mech, phys, ch, causal=True)
    bt = [t for t in batch.event_times["breath_puff"] if t < (n - 1) / FPS]
    assert len(bt) > 3 and np.allclose(fired, bt, atol=1.01 / FPS)
    np.testing.assert_allclose(puffs, batch.events["breath_puff"][:n], atol=1e-9)


def test_breathing_cycle_shows_in_the_open_mouth_only_when_mouth_breathing():
    ch, mech, phys = run_state()
    ex = express(mech, phys, ch)
    t, cyc = ex.time_s, ex.breath_cycle
    assert cyc[t < 5].max() < 0.01                                  # nose breathing at the start
    sel = (t > 200) & (t < 260)                                     # hard breathing, mouth open
    assert ex.terms["mouth_breathing"][sel].min() > 0.9 and cyc[sel].max() > 0.15
    # the cycle runs at the respiration rate
    x = cyc[sel] - cyc[sel].mean()
    freq = np.fft.rfftfreq(len(x), 1 / FPS)
    f_peak = freq[np.argmax(np.abs(np.fft.rfft(x)))]
    assert f_peak == pytest.approx(phys.respiration_rate_bpm[sel].mean() / 60, rel=0.1)
    # and reaches jawOpen
    from winded.retarget import ARKIT_NAMES, to_arkit

    jaw = to_arkit(ex.components, {}, breath_cycle=cyc)[:, ARKIT_NAMES.index("jawOpen")]
    assert np.std(jaw[sel]) > 0.03 and np.std(to_arkit(ex.components, {})[sel, ARKIT_NAMES.index("jawOpen")]) < 0.01


def test_generator_alone_is_resumable_and_checks_parameters(rng):
    t = np.arange(6000) / 60.0
    dt = np.full(t.size, 1 / 60.0)
    rates = {"breath_puff": np.full(t.size, 0.3), "gulp": np.full(t.size, 0.1)}
    whole = EventGenerator(EventParams(), seed=9).run(t, dt, rates, np.full(t.size, 30.0))
    g = EventGenerator(EventParams(), seed=9)
    parts = [g.run(t[a:b], dt[a:b], {k: v[a:b] for k, v in rates.items()}, np.full(b - a, 30.0))
             for a, b in ((0, 1234), (1234, 1235), (1235, 6000))]
    for name in ("breath_puff", "gulp"):
        joined = np.concatenate([p[0][name] for p in parts])
        np.testing.assert_allclose(joined, whole[0][name], atol=1e-9)
        assert sum((p[1][name] for p in parts), []) == pytest.approx(whole[1][name])
    np.testing.assert_allclose(np.concatenate([p[2] for p in parts]), whole[2], atol=1e-9)
    # refractory: puffs never closer than puff_refractory_s even at a huge rate
    fast = EventGenerator(EventParams(), seed=1).run(t, dt, {"breath_puff": np.full(t.size, 50.0),
                                                            "gulp": np.zeros(t.size)}, np.full(t.size, 30.0))
    assert np.min(np.diff(fast[1]["breath_puff"])) >= EventParams().puff_refractory_s - 1e-9
    assert fast[1]["gulp"] == []
    with pytest.raises(ParameterError, match="puff_peak_s"):
        EventParams(puff_peak_s=0)
