"""`winded replay`: play a Motion (a BVH clip, or the built-in workout) as a VMC bone stream.

Each frame becomes one bundle: `/VMC/Ext/Root/Pos` (identity root), `/VMC/Ext/Bone/Pos` per
humanoid bone found by `winded.humanoid.map_humanoid`, renamed to Unity HumanBodyBones, with
the bone's local position and rotation relative to its humanoid parent (the nearest mapped
ancestor in Unity's hierarchy), converted to Unity's left-handed space; then `/VMC/Ext/OK`
(i 1) and `/VMC/Ext/T` (f, the clip time, continuing across loops).

Local transforms are computed from the Motion's world joint transforms:
local rotation = parent_world^-1 * world, local position = parent_world^-1 (p - p_parent),
so forward kinematics over the humanoid bones alone gives back the clip's world positions of
those bones exactly (intermediate joints such as CMU's LHipJoint are folded into the offsets).
BVH joint frames are world-aligned in the rest pose (a BVH offset carries no rotation), so a
VRM avatar in a receiver is posed correctly when the clip's rest pose is a T-pose.

Pacing: frame k leaves at start + k * dt / speed (absolute deadlines, so timing errors do not
accumulate), waited with `time.sleep` (no busy wait: it would starve a receiver sharing the
machine, or the GIL in tests).
"""
from __future__ import annotations

import socket
import time
from dataclasses import dataclass

import numpy as np

from winded.errors import ParameterError, check_range
from winded.live.vmc import UNITY_BONES, BoneEncoder, canonical_to_unity, present_parents
from winded.motion import Motion
from winded.motion.fk import quat_multiply, quat_rotate


@dataclass(frozen=True)
class VmcClip:
    """A Motion as VMC frames (winded right-handed space; the encoder converts to Unity).

    bone_names : tuple[str] (B,) Unity HumanBodyBones names, parents first
    parents : (B,) index of the humanoid parent within bone_names, -1 for Hips
    local_positions_m : (F, B, 3); local_rotations_xyzw : (F, B, 4)
    dt_s : frame time, s
    """

    bone_names: tuple[str, ...]
    parents: np.ndarray
    local_positions_m: np.ndarray
    local_rotations_xyzw: np.ndarray
    dt_s: float
    source: str

    @property
    def n_frames(self) -> int:
        return int(self.local_positions_m.shape[0])


def _conj(q: np.ndarray) -> np.ndarray:
    out = q.copy()
    out[..., :3] *= -1.0
    return out


def vmc_clip(motion: Motion, humanoid=None) -> VmcClip:
    """The humanoid bones of `motion` as local transforms named after Unity HumanBodyBones.

    humanoid : a winded.humanoid.HumanoidMap (default: map_humanoid(motion.skeleton))."""
    if humanoid is None:
        from winded.humanoid import map_humanoid

        humanoid = map_humanoid(motion.skeleton, source=motion.source)
    by_unity = {canonical_to_unity(c): j for c, j in humanoid.index.items()}
    names = tuple(b for b in UNITY_BONES if b in by_unity)
    if not names or names[0] != "Hips":
        raise ParameterError(f"{motion.source}: no hips bone found by the humanoid map; cannot stream it as VMC")
    joints = np.array([by_unity[b] for b in names])
    parents = present_parents(names)
    pos = motion.positions_m[:, joints]          # (F, B, 3) world
    rot = motion.rotations_xyzw[:, joints]       # (F, B, 4) world
    lpos = pos.copy()
    lrot = rot.copy()
    child = np.flatnonzero(parents >= 0)
    par = parents[child]
    inv_parent = _conj(rot[:, par])
    lrot[:, child] = quat_multiply(inv_parent, rot[:, child])
    lpos[:, child] = quat_rotate(inv_parent, pos[:, child] - pos[:, par])
    # keep the quaternion sign continuous over time (w >= 0 is a common receiver expectation)
    lrot *= np.where(lrot[..., 3:4] < 0, -1.0, 1.0)
    return VmcClip(names, parents, lpos, lrot, float(motion.dt_s), motion.source)


def parse_udp_url(url: str, *, schemes=("vmc", "osc"), default_host="127.0.0.1", what="--out") -> tuple[str, str, int]:
    """'vmc://HOST:PORT' -> ('vmc', host, port)."""
    if "://" not in url:
        raise ParameterError(f"{what} {url!r}: expected SCHEME://HOST:PORT with SCHEME one of {', '.join(schemes)}")
    scheme, rest = url.split("://", 1)
    scheme = scheme.lower()
    if scheme not in schemes:
        raise ParameterError(f"{what} {url!r}: unsupported scheme {scheme!r}; expected one of {', '.join(schemes)}")
    rest = rest.rstrip("/")
    if rest.startswith("["):  # [::1]:39539
        host, _, port_s = rest[1:].partition("]:")
    elif ":" in rest:
        host, _, port_s = rest.rpartition(":")
    else:
        host, port_s = rest, ""
    if not port_s:
        raise ParameterError(f"{what} {url!r}: missing port; expected {scheme}://HOST:PORT")
    try:
        port = int(port_s)
    except ValueError:
        raise ParameterError(f"{what} {url!r}: port must be an integer, got {port_s!r}") from None
    if not 0 <= port <= 65535:
        raise ParameterError(f"{what} {url!r}: port must be 0-65535, got {port}")
    return scheme, host or default_host, port


@dataclass
class ReplayStats:
    frames_sent: int = 0
    loops_done: int = 0
    late_frames: int = 0
    """Frames sent more than one frame time after their deadline."""
    duration_s: float = 0.0


def clip_head_angles(motion: Motion, humanoid) -> np.ndarray | None:
    """(F, 3) the head's yaw, pitch, roll (radians, as the Live Link Face app reports them) of
    each frame of `motion`, relative to the upper body and the rest pose; None without a head
    or trunk bone.  The same functions as the live engine's (winded.live.livelink)."""
    from winded.live.livelink import body_basis, head_angles
    from winded.motion.fk import forward_kinematics

    idx = humanoid.index
    torso = next((idx[b] for b in ("upperChest", "chest", "spine") if b in idx), None)
    if "head" not in idx or torso is None:
        return None
    basis = None
    if "leftUpperLeg" in idx and "rightUpperLeg" in idx:
        sk = motion.skeleton
        ident = np.zeros((1, len(sk.names), 4))
        ident[..., 3] = 1.0
        rest, _ = forward_kinematics(sk.parents, sk.offsets_m[None], ident)
        basis = body_basis(rest[0, idx["leftUpperLeg"]], rest[0, idx["rightUpperLeg"]])
    rot = motion.rotations_xyzw
    return head_angles(rot[:, idx["head"]], rot[:, torso], basis)


@dataclass(frozen=True)
class FaceTrack:
    """What `winded replay --out livelink://` sends per frame: the session's ARKit weights
    (N, 52) at the clip's frame times over every loop, and the head angles (F, 3) of one loop
    (or None)."""

    arkit: np.ndarray
    head_ypr: np.ndarray | None
    encoder: object
    dests: tuple


def replay(clip: VmcClip, host: str | None, port: int | None, *, loop: int = 1, speed: float = 1.0,
           stop=None, on_frame=None, face: FaceTrack | None = None) -> ReplayStats:
    """Send `clip` to host:port as VMC bundles, `loop` times, at `speed` x its frame rate.

    host None: no VMC bones (only `face`).
    face : also send one Live Link Face packet per frame to face.dests (the same deadlines).
    stop : a threading.Event (or anything with is_set()) that ends playback early.
    on_frame(k, t_s) : called after each frame is sent (tests, progress)."""
    if not isinstance(loop, int) or loop < 1:
        raise ParameterError(f"--loop must be an integer >= 1, got {loop!r}")
    check_range("--speed", speed, 0.01, 100)
    enc = BoneEncoder(clip.bone_names)
    first = host if host is not None else (face.dests[0][0] if face is not None and face.dests else "")
    family = socket.AF_INET6 if ":" in first else socket.AF_INET  # one socket: one address family
    sock = socket.socket(family, socket.SOCK_DGRAM)
    root_p = np.zeros(3)
    root_q = np.array([0.0, 0.0, 0.0, 1.0])
    stats = ReplayStats()
    period = clip.dt_s / speed
    t0 = time.perf_counter()
    try:
        k = 0
        for li in range(loop):
            for f in range(clip.n_frames):
                if stop is not None and stop.is_set():
                    return stats
                t_clip = (li * clip.n_frames + f) * clip.dt_s
                data = None if host is None else enc.encode(root_p, root_q, clip.local_positions_m[f],
                                                            clip.local_rotations_xyzw[f], t_clip)
                face_data = None
                if face is not None:
                    w = face.arkit[min(k, len(face.arkit) - 1)]
                    face_data = face.encoder.encode(w, t_clip, None if face.head_ypr is None else face.head_ypr[f])
                deadline = t0 + k * period
                now = time.perf_counter()
                if deadline > now:
                    time.sleep(deadline - now)  # Linux wakes within ~0.1 ms; no busy wait (2 shared cores)
                if time.perf_counter() - deadline > period:
                    stats.late_frames += 1
                for payload, dests in ((data, ((host, port),)), (face_data, face.dests if face else ())):
                    if payload is None:
                        continue
                    for dest in dests:
                        try:
                            sock.sendto(payload, dest)
                        except OSError:
                            pass  # nobody listening (ICMP port unreachable): keep the clock going
                stats.frames_sent += 1
                k += 1
                if on_frame is not None:
                    on_frame(k, t_clip)
            stats.loops_done += 1
    finally:
        stats.duration_s = time.perf_counter() - t0
        sock.close()
    return stats
