"""The streaming composition of the real stages, one pose at a time (`winded live`):

    pose (local VMC/WebSocket transforms, or world positions)
      -> forward kinematics over the streamed humanoid bones (world positions, rotations)
      -> winded.mechanics.StreamingMechanics (causal filter, backward differences)
      -> winded.physiology.step (exact, time-step independent), physiology.frame
      -> winded.expression.StreamingExpression (same rules/filters as `express`)
      -> winded.retarget.to_arkit (52 ARKit weights)

The skeleton: the bones of the first frame that has Hips (Unity HumanBodyBones names), each
parented to its nearest streamed ancestor.  Its rest pose, on which the body model places
its segments, is that frame's local offsets with identity rotations (the model's bind pose:
the T-pose of a VRM-normalized avatar): VMC's `/VMC/Ext/Bone/Pos` carries the local
positions, i.e. the performer's own bone lengths.  A WebSocket client that sends rotations
only gets the default humanoid's offsets (`default_local_offsets`, Drillis & Contini
proportions scaled to the character's height), a T-pose: its rotations must then be
relative to a T-pose too.  World-position clients: the first frame is the rest pose.

Time: `push(frame, t_s)` takes any increasing clock; irregular frame times are fine (the
mechanics resamples onto its own clock, the physiology step is exact for any dt).  A frame
more than `gap_s` after the previous one (or after `idle()` calls, which the server makes
while the stream is silent) is a gap: the body recovered at rest over it (zero mechanical
power; the face keeps being computed), the mechanics filter restarts at the new pose, so the
stream resumes without a velocity spike.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from winded.errors import InputError
from winded.live.vmc import UNITY_BONES, UNITY_INDEX, present_parents
from winded.motion.types import Motion, Skeleton

_IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
MAX_BRIDGE_S = 10.0
"""Longest interval between two processed frames that the mechanics bridges by interpolation
when the stream itself had no gap (the loop was busy); longer is always a gap."""

# Default humanoid (T-pose, facing +z, left = +x, Y up, right-handed), joint heights and
# widths as fractions of stature H: Drillis & Contini (1966) proportions as drawn in Winter
# (2009), Biomechanics and Motor Control of Human Movement, 4th ed., Fig. 4.1: hip joint
# 0.530 H, knee 0.285 H, ankle 0.039 H, shoulder 0.818 H, chin 0.870 H, shoulder width
# 0.259 H, hip width 0.191 H, upper arm 0.186 H, forearm 0.146 H, foot length 0.152 H.
# Spine joints are spread evenly between the hip and shoulder heights; the Head joint sits
# midway between chin and eye height (0.936 H); toes at the ball of the foot (0.7 of the foot
# length ahead of the heel, ankle 0.2 ahead of the heel).
_DEFAULT_WORLD_FRACTIONS = {
    "Hips": (0.0, 0.530, 0.0), "Spine": (0.0, 0.600, 0.0), "Chest": (0.0, 0.670, 0.0),
    "UpperChest": (0.0, 0.740, 0.0), "Neck": (0.0, 0.830, 0.0), "Head": (0.0, 0.903, 0.0),
    "LeftShoulder": (0.020, 0.800, 0.0), "LeftUpperArm": (0.1295, 0.818, 0.0),
    "LeftLowerArm": (0.1295 + 0.186, 0.818, 0.0), "LeftHand": (0.1295 + 0.186 + 0.146, 0.818, 0.0),
    "LeftUpperLeg": (0.0955, 0.530, 0.0), "LeftLowerLeg": (0.0955, 0.285, 0.0),
    "LeftFoot": (0.0955, 0.039, 0.0), "LeftToes": (0.0955, 0.010, 0.152 * 0.5),
}
for _k, _v in list(_DEFAULT_WORLD_FRACTIONS.items()):
    if _k.startswith("Left"):
        _DEFAULT_WORLD_FRACTIONS["Right" + _k[4:]] = (-_v[0], _v[1], _v[2])
_DEFAULT_EXTENT = (_DEFAULT_WORLD_FRACTIONS["Head"][1] - _DEFAULT_WORLD_FRACTIONS["LeftToes"][1])
"""Vertical extent of the default humanoid's joints as a fraction of stature (0.893): the
stature of a streamed skeleton is estimated as its first frame's joint extent / this."""


def default_local_offsets(height_m: float) -> np.ndarray:
    """Local offsets [shape=(55, 3)] m of every Unity bone from its humanoid parent in the
    default T-pose (zero for bones without a default: fingers, eyes, jaw)."""
    world = np.zeros((55, 3))
    have = np.zeros(55, dtype=bool)
    for b, f in _DEFAULT_WORLD_FRACTIONS.items():
        world[UNITY_INDEX[b]] = np.asarray(f) * height_m
        have[UNITY_INDEX[b]] = True
    from winded.live.vmc import UNITY_PARENT

    out = np.zeros((55, 3))
    for i, b in enumerate(UNITY_BONES):
        p = UNITY_PARENT[b]
        while p is not None and not have[UNITY_INDEX[p]]:
            p = UNITY_PARENT[p]
        if p is None:
            out[i] = world[i]
        elif have[i]:
            out[i] = world[i] - world[UNITY_INDEX[p]]
    return out


@dataclass
class LiveFrame:
    """One output frame.  components (4,) in COMPONENTS order; arkit (52,) 0..1 in ARKIT_NAMES
    order; nhr 0..1; hr_bpm; power_w_per_kg W/kg; respiration_rate_bpm; fatigue 0..1;
    events {name: 0..1}; t_s the pipeline time, s; at_rest: computed during a gap;
    epoc_ml_kg ml/kg; joints_m (B, 3) world positions of the streamed bones, m, winded's
    right-handed Y-up space (None in idle frames: the pose holds)."""

    t_s: float
    components: np.ndarray
    arkit: np.ndarray
    nhr: float
    hr_bpm: float
    power_w_per_kg: float
    respiration_rate_bpm: float
    fatigue: float
    events: dict
    at_rest: bool = False
    epoc_ml_kg: float = float("nan")
    joints_m: np.ndarray | None = None
    ventilation_l_min: float = float("nan")
    """Minute ventilation, l/min (NaN from pipelines that do not report it: the native one)."""
    head_ypr: tuple | None = None
    """The head's (yaw, pitch, roll), radians, relative to the upper body, as the Live Link Face
    app reports them (winded.live.livelink.head_angles); None when the stream has no head and
    torso bone, or in idle frames (the pose holds)."""

    def to_json(self, t_echo: float | None = None) -> dict:
        from winded.expression import COMPONENTS
        from winded.retarget import ARKIT_NAMES

        return {"type": "frame", "t_s": round(self.t_s, 6),
                "t_pose_s": round(self.t_s if t_echo is None else t_echo, 6),
                "nhr": round(self.nhr, 5), "hr_bpm": round(self.hr_bpm, 3),
                "power_w_per_kg": round(self.power_w_per_kg, 4),
                "respiration_rate_bpm": round(self.respiration_rate_bpm, 3),
                "fatigue": round(self.fatigue, 5), "at_rest": self.at_rest,
                "components": {n: round(float(v), 5) for n, v in zip(COMPONENTS, self.components)},
                "events": {k: round(float(v), 5) for k, v in self.events.items()},
                "arkit": {n: round(float(v), 5) for n, v in zip(ARKIT_NAMES, self.arkit)},
                # additions (older clients ignore them): EPOC, and the streamed skeleton's
                # world joint positions, flat x0 y0 z0 x1 ..., mm precision
                **({"epoc_ml_kg": round(self.epoc_ml_kg, 4)} if math.isfinite(self.epoc_ml_kg) else {}),
                **({"joints_m": np.round(self.joints_m, 3).ravel().tolist()} if self.joints_m is not None else {})}


class _FK:
    """Forward kinematics of one frame in plain float arithmetic.

    Live FK is one frame of 20-55 joints at a time; numpy's per-call overhead dominates such
    tiny arrays: measured on this machine, the vectorized-by-tree-level version (8 numpy calls
    per level) took 113-230 us per 22-joint frame and `winded.motion.fk.forward_kinematics`
    (vectorized over frames, looping over joints) ~400 us, against 27 us here.  The tests
    check it against `winded.motion.fk.forward_kinematics`."""

    def __init__(self, parents: np.ndarray):
        self.parents = [int(p) for p in parents]

    def __call__(self, local_pos: np.ndarray, local_rot: np.ndarray, root_pos=None, root_rot=None):
        """local_pos (B,3), local_rot (B,4); root_pos (3,), root_rot (4,): the transform that
        carries the root bones (identity if None).  Returns world (B,3), (B,4)."""
        lp = local_pos.tolist()
        lq = local_rot.tolist()
        root = ([0.0, 0.0, 0.0] if root_pos is None else list(root_pos),
                [0.0, 0.0, 0.0, 1.0] if root_rot is None else list(root_rot))
        P: list = [None] * len(lp)
        Q: list = [None] * len(lq)
        for j, p in enumerate(self.parents):
            tx, ty, tz = lp[j]
            bx, by, bz, bw = lq[j]
            if p < 0:
                (px, py, pz), (ax, ay, az, aw) = root
            else:
                ax, ay, az, aw = Q[p]
                px, py, pz = P[p]
            # t rotated by a: t + 2w (u x t) + 2 u x (u x t), u = (ax, ay, az)
            cx = 2.0 * (ay * tz - az * ty)
            cy = 2.0 * (az * tx - ax * tz)
            cz = 2.0 * (ax * ty - ay * tx)
            P[j] = [px + tx + aw * cx + (ay * cz - az * cy),
                    py + ty + aw * cy + (az * cx - ax * cz),
                    pz + tz + aw * cz + (ax * cy - ay * cx)]
            # Hamilton product a * b
            Q[j] = [aw * bx + ax * bw + ay * bz - az * by,
                    aw * by - ax * bz + ay * bw + az * bx,
                    aw * bz + ax * by - ay * bx + az * bw,
                    aw * bw - ax * bx - ay * by - az * bz]
        return np.array(P), np.array(Q)


def _shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unit quaternions (n, 4) rotating unit vectors a (n, 3) onto b (n, 3)."""
    q = np.concatenate([np.cross(a, b), 1.0 + np.einsum("nc,nc->n", a, b)[:, None]], axis=1)
    n = np.linalg.norm(q, axis=1, keepdims=True)
    bad = n[:, 0] < 1e-9  # opposite vectors: any perpendicular axis, 180 degrees
    if np.any(bad):
        perp = np.cross(a[bad], np.array([1.0, 0.0, 0.0]))
        small = np.linalg.norm(perp, axis=1) < 1e-6
        perp[small] = np.cross(a[bad][small], np.array([0.0, 1.0, 0.0]))
        q[bad] = np.concatenate([perp / np.linalg.norm(perp, axis=1, keepdims=True), np.zeros((bad.sum(), 1))], axis=1)
        n = np.linalg.norm(q, axis=1, keepdims=True)
    return q / n


def tell_late_bones(pipeline, frame) -> None:
    """Say once (pipeline.on_notice) that bones appeared after the first frame fixed the
    skeleton; shared by StreamingPipeline and winded.native.NativePipeline."""
    if not pipeline._late_bones_told and int(np.count_nonzero(frame.present)) > len(pipeline.bones):
        late = [b for b in UNITY_BONES if frame.present[UNITY_INDEX[b]] and b not in pipeline.bones]
        pipeline._late_bones_told = True
        pipeline.on_notice(f"bone(s) {', '.join(late[:10])} appeared after the stream started and are ignored "
                           f"(the skeleton is fixed by the first frame; restart winded live to use them)")


def check_mode(pipeline, frame) -> None:
    """One pose kind per session (local or world), as the first frame set it."""
    if frame.kind != pipeline.mode:
        raise InputError(f"live frame: mode {frame.kind!r} after a stream that started in mode {pipeline.mode!r}; "
                         f"expected one mode per session")


class StreamingPipeline:
    """Live pipeline for one character and one streamed skeleton.

    bones : Unity HumanBodyBones names (parents first, Hips first) of the streamed skeleton
    rest_local_positions_m : (B, 3) local offsets of those bones (rest pose)
    mode : "local" (frames carry local rotations) or "world" (world positions)
    """

    def __init__(self, character, bones, rest_local_positions_m, *, mode: str = "local",
                 rest_world_positions_m=None, gap_s: float = 0.5, on_notice=None,
                 cutoff_hz: float = 6.0, window_s: float = 1.0):
        from winded.body import build_body
        from winded.humanoid import map_humanoid
        from winded.mechanics import StreamingMechanics
        from winded.physiology import frame as phys_frame
        from winded.physiology import heart_params, initial_state

        self.character = character
        self.bones = tuple(bones)
        self.mode = mode
        self.gap_s = float(gap_s)
        self.on_notice = on_notice or (lambda text: None)
        self._idx = np.array([UNITY_INDEX[b] for b in self.bones])
        self.parents = present_parents(self.bones)
        self._fk = _FK(self.parents)
        self.rest_local = np.asarray(rest_local_positions_m, dtype=float).copy()
        B = len(self.bones)
        # rest pose in the world
        if mode == "local":
            pos0, rot0 = self._fk(self.rest_local, np.tile(_IDENTITY, (B, 1)))
        else:
            pos0 = np.asarray(rest_world_positions_m, dtype=float)
            rot0 = np.tile(_IDENTITY, (B, 1))
        extent = float(pos0[:, 1].max() - pos0[:, 1].min())
        self.stature_estimate_m = extent / _DEFAULT_EXTENT
        self.scale = 1.0
        if character.height_given and self.stature_estimate_m > 0.3:
            self.scale = character.person.height_m / self.stature_estimate_m
        skeleton = Skeleton(names=self.bones, parents=self.parents, offsets_m=self.rest_local * self.scale,
                            is_end_site=np.zeros(B, dtype=bool))
        self.skeleton = skeleton
        rest = Motion(skeleton, (pos0 * self.scale)[None], rot0[None], 1 / 60, source="<live stream>")
        self.humanoid = map_humanoid(skeleton, source="live stream")
        person = character.person
        self.body = build_body(rest, self.humanoid, mass_kg=person.mass_kg, sex=person.sex, loads=character.loads)
        # gaps are decided here (the server knows them from arrival times): the mechanics only
        # restarts when told, or past MAX_BRIDGE_S
        self.mechanics = StreamingMechanics(self.body, cutoff_hz=cutoff_hz, window_s=window_s,
                                            max_gap_s=MAX_BRIDGE_S)
        self.params = heart_params(person, character.heart_model)
        self.state = initial_state(1)
        self._phys_frame = phys_frame
        self._expr = None
        self.t_last_s: float | None = None
        self.in_gap = False
        self.gaps = 0
        self.frames = 0
        self._held_power = 0.0  # W/kg, held from the previous frame (simulate's convention)
        self._last_rot = np.tile(_IDENTITY, (B, 1))
        self._late_bones_told = False
        self._face_tick = None   # mechanics tick time of the last face computed
        self._t_face = None      # pipeline time of the last face computed
        self._rest_dirs = None
        if mode == "world":
            self._init_world_dirs(pos0)
        from winded.live.livelink import head_bones

        self._head = head_bones(self.bones)
        self.want_head = False
        """Compute LiveFrame.head_ypr (set by the server when a livelink:// output needs it)."""
        legs = ("LeftUpperLeg", "RightUpperLeg")
        self._rest_legs = (pos0[self.bones.index(legs[0])].copy(), pos0[self.bones.index(legs[1])].copy()) \
            if all(b in self.bones for b in legs) else None
        self._body_basis = None  # from the rest legs, when first needed

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_first_frame(cls, character, frame, *, gap_s: float = 0.5, on_notice=None):
        """Build from the first received PoseFrame (see the module docstring)."""
        present = [b for b in UNITY_BONES if frame.present[UNITY_INDEX[b]]]
        if not present or present[0] != "Hips":
            raise InputError("live stream: the first frame has no Hips bone")
        idx = np.array([UNITY_INDEX[b] for b in present])
        if frame.kind == "world":
            world = frame.local_positions_m[idx]
            par = present_parents(present)
            local = world.copy()
            local[par >= 0] = world[par >= 0] - world[par[par >= 0]]
            return cls(character, present, local, mode="world", rest_world_positions_m=world,
                       gap_s=gap_s, on_notice=on_notice)
        local = frame.local_positions_m[idx].copy()
        given = getattr(frame, "positions_given", None)
        if given is not None and not np.all(given[idx]):
            defaults = default_local_offsets(character.person.height_m)
            # the hips' local position is its height in the world: a default too when not given
            missing = ~given[idx]
            local[missing] = defaults[idx[missing]]
            on_notice and on_notice(f"live stream: {int(missing.sum())} bone(s) without local positions use the "
                                    f"default humanoid's offsets ({character.person.height_m:.2f} m tall)")
        return cls(character, present, local, mode="local", gap_s=gap_s, on_notice=on_notice)

    def _init_world_dirs(self, pos0):
        # world mode without rotations: a bone's rotation is the swing of the direction to its
        # first child since the first frame (twist about the bone cannot be seen in positions)
        B = len(self.bones)
        child = np.full(B, -1)
        for j in range(B - 1, -1, -1):
            p = self.parents[j]
            if p >= 0:
                child[p] = j
        self._child = child
        has = child >= 0
        d = np.zeros((B, 3))
        d[has] = pos0[child[has]] - pos0[has]
        n = np.linalg.norm(d, axis=1)
        self._dir_ok = has & (n > 1e-6)
        d[self._dir_ok] /= n[self._dir_ok, None]
        self._rest_dirs = d

    # ------------------------------------------------------------------ pose -> world
    def world_pose(self, frame):
        """World positions (B,3) m (scaled) and rotations (B,4) of the streamed bones."""
        idx = self._idx
        tell_late_bones(self, frame)
        if self.mode == "local":
            lp = frame.local_positions_m[idx]
            given = getattr(frame, "positions_given", None)
            if given is not None:
                lp = np.where(given[idx][:, None], lp, self.rest_local)
            lr = frame.local_rotations_xyzw[idx]
            nan = np.isnan(lr[:, 0])
            if np.any(nan):  # a bone left out of this message: hold its last rotation
                lr = np.where(nan[:, None], self._last_rot, lr)
            self._last_rot = lr
            # the model root (VMC /VMC/Ext/Root/Pos) carries the hips
            pos, rot = self._fk(lp, lr, frame.root_position_m, frame.root_rotation_xyzw)
        else:
            pos = frame.local_positions_m[idx]
            rot = frame.local_rotations_xyzw[idx]
            nan = np.isnan(rot[:, 0])
            if np.any(nan):
                rot = rot.copy()
                cur = np.zeros_like(pos)
                ok = self._dir_ok
                cur[ok] = pos[self._child[ok]] - pos[ok]
                n = np.linalg.norm(cur, axis=1)
                ok = ok & (n > 1e-6)
                swing = np.tile(_IDENTITY, (len(pos), 1))
                swing[ok] = _shortest_arc(self._rest_dirs[ok], cur[ok] / n[ok, None])
                rot[nan] = swing[nan]
        if self.scale != 1.0:
            pos = pos * self.scale
        return pos, rot

    # ------------------------------------------------------------------ stepping
    def push(self, frame, t_s: float, *, gap: bool | None = None) -> LiveFrame:
        """One received PoseFrame at pipeline time t_s (s, increasing) -> LiveFrame.
        gap: the stream paused before this frame (None: decided by t_s - previous > gap_s)."""
        check_mode(self, frame)
        pos, rot = self.world_pose(frame)
        if not np.isfinite(pos.sum() + rot.sum()):
            raise InputError("live frame: non-finite pose after forward kinematics")
        return self.push_world(pos, rot, t_s, gap=gap)

    def push_world(self, positions_m: np.ndarray, rotations_xyzw: np.ndarray, t_s: float, *,
                   gap: bool | None = None) -> LiveFrame:
        """World positions (B,3) m and rotations (B,4) of the streamed bones at t_s -> LiveFrame."""
        t = float(t_s)
        if self.t_last_s is not None:
            dt = t - self.t_last_s
            if dt < 1e-4:
                raise InputError(f"live frame: time {t:.6f} s does not follow {self.t_last_s:.6f} s by 0.1 ms or more")
            if gap is None:
                gap = dt > self.gap_s
            # frames skipped by a busy loop are no gap; but nothing is interpolated over 10 s
            if self.in_gap or gap or dt > MAX_BRIDGE_S:
                # at rest until one nominal frame before this one, then this frame's step
                self._rest_until(t - 1 / 60)
                self._held_power = 0.0
                self.mechanics.reset()
                self.in_gap = False
        mech = self.mechanics.push(positions_m, rotations_xyzw, t)
        out = self._advance(t, mech, at_rest=False)
        out.joints_m = positions_m  # the feed's skeleton view (docs/live.md, "The JSON feed")
        if self.want_head and self._head is not None:
            from winded.live.livelink import body_basis, head_angles

            if self._body_basis is None and self._rest_legs is not None:
                self._body_basis = body_basis(*self._rest_legs)
            h, t = self._head
            out.head_ypr = tuple(head_angles(rotations_xyzw[h], rotations_xyzw[t], self._body_basis).tolist())
        self.frames += 1
        return out

    def idle(self, t_s: float) -> LiveFrame:
        """No frame since the last one: advance to t_s at rest (the body recovers)."""
        if self.t_last_s is None:
            raise InputError("live: idle() before any frame")
        if not self.in_gap:
            self.in_gap = True
            self.gaps += 1
        return self._rest_until(float(t_s))

    def _rest_until(self, t: float) -> LiveFrame:
        from winded.mechanics import MechanicsFrame
        from winded.body import REGIONS

        out = self._last_out
        if not self.in_gap:
            self.gaps += 1  # a gap seen only by its length (no idle frames in between)
            self.in_gap = True
        self._held_power = 0.0
        # rest in steps of at most 1/30 s so the face follows (bounded: 10 s of steps, then one)
        while self.t_last_s is not None and t - self.t_last_s > 1e-4:
            remaining = t - self.t_last_s
            if remaining > 10.0:  # long gaps: big steps (the step is exact) until 10 s remain
                step_s = min(max(remaining - 10.0, 1 / 30), 59.0)
            else:
                step_s = min(remaining, 1 / 30)
            if remaining - step_s < 1e-4:
                step_s = remaining
            tt = self.t_last_s + step_s
            rest = MechanicsFrame(0.0, 0.0, 0.0, {r: 0.0 for r in REGIONS}, tt)
            out = self._advance(tt, rest, at_rest=True)
        return out

    def _advance(self, t: float, mech, *, at_rest: bool) -> LiveFrame:
        from winded.expression import StreamingExpression
        from winded.physiology import step

        if self.t_last_s is None:
            dt = None
        else:
            dt = t - self.t_last_s
            self.state = step(self.state, np.array([self._held_power]), dt, self.params)
        self._held_power = float(mech.power_w_per_kg)
        pf = self._phys_frame(self.state, self.params)
        if self._expr is None:
            # the outlier window is set in seconds from the stream's rate, known at the 2nd frame
            if dt is None:
                self.t_last_s = t
                self._last_out = self._frame(t, np.zeros(4), {}, 0.0, mech, pf, at_rest)
                return self._last_out
            # the face is updated at most at the mechanics' rate (see below)
            self._expr = StreamingExpression(self.character, body_mass_kg=self.body.body_mass_kg,
                                             displaced_mass_kg=self.body.total_mass_kg,
                                             dt_nominal_s=float(np.clip(max(dt, self.mechanics.dt), 1 / 240, 1 / 15)))
        if not at_rest and mech.t_s == self._face_tick and self._last_out is not None:
            # no new mechanics tick since the last face (a stream faster than the mechanics'
            # internal clock, 120 Hz): the face inputs have not moved, so send the last face with
            # this frame's heart values instead of recomputing it (see docs/live.md)
            self.t_last_s = t
            prev = self._last_out
            self._last_out = LiveFrame(t_s=t, components=prev.components, arkit=prev.arkit,
                                       nhr=float(pf.nhr[0]), hr_bpm=float(pf.hr_bpm[0]),
                                       power_w_per_kg=float(mech.power_w_per_kg),
                                       respiration_rate_bpm=float(pf.respiration_rate_bpm[0]),
                                       fatigue=float(pf.fatigue[0]), events=prev.events, at_rest=False,
                                       epoc_ml_kg=float(pf.epoc_ml_kg[0]),
                                       ventilation_l_min=float(pf.ventilation_l_min[0]))
            return self._last_out
        dt_face = t - (self._t_face if self._t_face is not None else self.t_last_s)
        ef = self._expr.push(mech, {"nhr": float(pf.nhr[0]), "respiration_rate_bpm": float(pf.respiration_rate_bpm[0]),
                                    "epoc_ml_kg": float(pf.epoc_ml_kg[0])}, dt_face)
        self._face_tick = mech.t_s
        self._t_face = t
        self.t_last_s = t
        self._last_out = self._frame(t, ef.components, ef.events, ef.breath_cycle, mech, pf, at_rest)
        return self._last_out

    def _frame(self, t, components, events, breath_cycle, mech, pf, at_rest) -> LiveFrame:
        from winded.retarget import to_arkit

        comps = np.asarray(components, dtype=float)
        ev = {k: np.array([v]) for k, v in events.items()}
        arkit = to_arkit(comps[None], ev, breath_cycle=np.array([breath_cycle]))[0]
        return LiveFrame(t_s=t, components=comps, arkit=np.asarray(arkit, dtype=float),
                         nhr=float(pf.nhr[0]), hr_bpm=float(pf.hr_bpm[0]),
                         power_w_per_kg=float(mech.power_w_per_kg),
                         respiration_rate_bpm=float(pf.respiration_rate_bpm[0]),
                         fatigue=float(pf.fatigue[0]), events=dict(events), at_rest=at_rest,
                         epoc_ml_kg=float(pf.epoc_ml_kg[0]), ventilation_l_min=float(pf.ventilation_l_min[0]))
