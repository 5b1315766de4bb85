"""Physiology stage: heart rate, oxygen, breathing, EPOC and fatigue from mechanical power.

Public surface (docs/ARCHITECTURE.md, docs/physiology.md):
`Person`; `simulate(power_w_per_kg, time_s, person, *, model, steer, recording, initial)` ->
`Physiology`; step form `heart_params`, `initial_state`, `step`, `frame`; `Steer`;
`load_hr_recording` -> `HRRecording`; work-input conversions in `winded.physiology.work`.
"""
from winded.physiology.heart import MODELS, HeartParams, HeartState, heart_params, initial_state, step
from winded.physiology.person import Person
from winded.physiology.simulate import Physiology, PhysiologyFrame, Steer, frame, simulate


def __getattr__(name):
    # the recordings' readers (csv, datetime, xml, fitparse) only when a recording is read:
    # `winded animate` without --hr-recording does not pay their import (bench/cli_startup.py)
    if name in ("HRRecording", "load_hr_recording"):
        from winded.physiology import recordings
        return getattr(recordings, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = ["MODELS", "HeartParams", "HeartState", "HRRecording", "Person", "Physiology", "PhysiologyFrame",
           "Steer", "frame", "heart_params", "initial_state", "load_hr_recording", "simulate", "step"]
