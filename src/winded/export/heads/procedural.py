"""`procedural_head()`: a stylised head that winded builds itself (no third-party asset ships in
the package): an ellipsoid with a nose, ears, cheekbones, brow ridges, a chin, eye openings with
eyeballs, a mouth slit with lips, teeth and a mouth cavity, and the morph targets that the four
components and the two events drive (see `PROCEDURAL_TARGETS`).

Why by hand: the procedural head is winded's own asset.
"""
from __future__ import annotations

import numpy as np

from winded.errors import ParameterError
from winded.export.heads.types import _BROW, _IRIS, _LIP, _MOUTH_IN, _PUPIL, _SCLERA, _SKIN, _TEETH, Head, vertex_normals

# ---------------------------------------------------------------- procedural head

PROCEDURAL_TARGETS = (
    "eyeBlinkLeft", "eyeBlinkRight", "jawOpen", "mouthClose", "mouthStretchLeft", "mouthStretchRight", "mouthUpperUpLeft",
    "mouthUpperUpRight", "mouthPressLeft", "mouthPressRight", "mouthRollLower", "mouthFunnel",
    "mouthPucker", "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "eyeSquintLeft",
    "eyeSquintRight", "browDownLeft", "browDownRight", "noseSneerLeft", "noseSneerRight",
    "browInnerUp",
)

# head proportions (m): semi-axes of the skull ellipsoid; an adult head is about 0.15-0.16 m
# wide, 0.19-0.20 m deep and 0.22-0.24 m from chin to crown (anthropometric averages).
_AX, _AY, _AZ = 0.077, 0.113, 0.097
# feature positions on the ellipsoid, radians: u = longitude (+ = character's left), v = latitude
_EYE_U, _EYE_V, _EYE_HW, _EYE_HH = 0.42, 0.10, 0.165, 0.062
_MOUTH_V, _MOUTH_HW = -0.44, 0.34
_EYE_R = 0.0125  # eyeball radius, m (a human eyeball is about 24 mm across)
_BROW_U, _BROW_V = 0.40, 0.27
_JAW_MAX_RAD = np.radians(17.0)   # jawOpen = 1: about 17 degrees of jaw rotation, ~3 cm at the lips
_JAW_CORNER = 0.5                # mouth-corner share of the jaw rotation (ICT FaceKit jawOpen: 0.38)
_PIVOT = np.array([0.0, -0.005, -0.005])  # jaw hinge, near the ears (the temporomandibular joint)



def _g(x, s):
    return np.exp(-(np.asarray(x) / s) ** 2)


def _smoothstep(e0, e1, x):
    t = np.clip((np.asarray(x, dtype=np.float64) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _ellipsoid(u, v):
    """Point and outward normal of the (jaw-tapered) skull ellipsoid at longitude u, latitude v."""
    cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
    # the lower face is narrower than the skull: taper x below the cheekbones, and the
    # back of the lower head forms a neck-like column
    taper = 1.0 - 0.20 * _smoothstep(-0.15, -1.0, v)
    ax = _AX * taper
    az = _AZ * (1.0 - 0.10 * _smoothstep(-0.2, -1.2, v) * (cu < 0))
    ay = _AY * np.where(v > 0, 0.92, 1.0)  # a lower crown: the eyes sit near half the head height
    p = np.stack([ax * cv * su, ay * sv, az * cv * cu], axis=-1)
    n = np.stack([cv * su / ax, sv / ay, cv * cu / az], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return p, n


def _relief(u, v):
    """Outward displacement (m) that makes the face: nose, sockets, brows, cheeks, lips, chin, ears."""
    au = np.abs(u)
    d = np.zeros(np.broadcast(u, v).shape)
    d += 0.020 * _g(u, 0.11) * _g(v + 0.08, 0.085)             # nose tip
    d += 0.010 * _g(u, 0.075) * _smoothstep(0.30, -0.02, v) * _smoothstep(-0.16, -0.02, v)  # bridge
    d += 0.005 * _g(au - 0.12, 0.06) * _g(v + 0.12, 0.05)       # nostril wings
    d -= 0.011 * _g(au - _EYE_U, 0.14) * _g(v - _EYE_V, 0.09)   # eye sockets
    d += 0.005 * _g(au - _BROW_U, 0.22) * _g(v - _BROW_V, 0.06)  # brow ridges
    d += 0.006 * _g(au - 0.62, 0.15) * _g(v + 0.04, 0.10)       # cheekbones
    d += 0.006 * _g(u, 0.24) * _g(v - _MOUTH_V, 0.075)          # lips / muzzle
    d += 0.003 * _g(u, 0.2) * _g(v - _MOUTH_V - 0.06, 0.03)     # upper lip ridge
    d += 0.008 * _g(u, 0.22) * _g(v + 0.80, 0.11)               # chin
    d += 0.016 * _g(au - np.pi / 2 - 0.08, 0.10) * _g(v - 0.02, 0.16)  # ears
    return d


def _grid(n, beta):
    """n+1 samples of [-1, 1], denser around 0 (density ratio (1+beta)/(1-beta))."""
    s = np.linspace(-1.0, 1.0, n + 1)
    return s - beta * np.sin(np.pi * s) / np.pi


def procedural_head(*, resolution: int = 1) -> Head:
    """winded's own stylised head with the morph targets the components drive.

    resolution : 1 (about 21k vertices) or 2 (four times as many), for renders.
    """
    if resolution not in (1, 2):
        raise ParameterError(f"procedural head resolution must be 1 or 2, got {resolution!r}")
    nu, nv = 160 * resolution, 120 * resolution
    us = np.pi * _grid(nu, 0.62)[:-1]               # longitudes, wrap-around (no duplicate seam)
    vs = 0.5 * np.pi * _grid(nv, 0.45)[1:-1]        # latitudes without the poles
    jm = int(np.argmin(np.abs(vs - _MOUTH_V)))
    vs[jm] = _MOUTH_V                               # a row exactly on the mouth line
    U, Vv = np.meshgrid(us, vs)                     # (rows, cols)
    u0, v0 = U.ravel().copy(), Vv.ravel().copy()
    rows, cols = len(vs), len(us)
    vid = np.arange(rows * cols).reshape(rows, cols)

    # eye openings: snap the grid vertices nearest the almond outline onto it, drop the faces inside
    def almond(u, v, side):
        du = (u - side * _EYE_U) / _EYE_HW
        # an almond: taller in the middle, pointed at the corners, the outer corner a little higher
        dv = (v - _EYE_V - 0.012 * side * (u - side * _EYE_U) / _EYE_HW) / (_EYE_HH * (1 - 0.25 * du ** 2) + 1e-9)
        return np.hypot(du, dv)

    # surface quads (with wrap-around columns)
    a = vid[:-1, :]
    b = np.roll(vid[:-1, :], -1, axis=1)
    c = np.roll(vid[1:, :], -1, axis=1)
    d = vid[1:, :]
    quads = np.stack([a, b, c, d], axis=-1).reshape(-1, 4)
    qu = np.angle(np.exp(1j * U[:-1]) + np.exp(1j * np.roll(U[:-1], -1, axis=1))).ravel()
    qv = (0.5 * (Vv[:-1] + Vv[1:])).ravel()
    keep = np.ones(len(quads), bool)
    for side in (1, -1):
        keep &= almond(qu, qv, side) >= 1.0
    # vertices on the rim of a removed quad go onto the outline
    rim = np.zeros(u0.size, bool)
    rim[quads[~keep].ravel()] = True
    on_kept = np.zeros(u0.size, bool)
    on_kept[quads[keep].ravel()] = True
    rim &= on_kept
    for side in (1, -1):
        sel = rim & (np.abs(u0 - side * _EYE_U) < 2 * _EYE_HW)
        # bisection along the ray from the eye centre to land on r = 1
        cu, cv = side * _EYE_U, _EYE_V
        lo, hi = np.zeros(sel.sum()), np.full(sel.sum(), 3.0)
        du, dv = u0[sel] - cu, v0[sel] - cv
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            inside = almond(cu + mid * du, cv + mid * dv, side) < 1.0
            lo = np.where(inside, mid, lo)
            hi = np.where(inside, hi, mid)
        u0[sel], v0[sel] = cu + lo * du, cv + lo * dv
    quads = quads[keep]

    # mouth slit: duplicate the mouth-line vertices strictly inside the corners; quads below the
    # line take the duplicates (the lower lip), quads above keep the originals (the upper lip)
    slit = vid[jm, np.abs(us) < _MOUTH_HW]
    n_shell = u0.size
    dup = np.full(n_shell, -1)
    dup[slit] = n_shell + np.arange(slit.size)
    below = np.zeros(n_shell + slit.size, bool)
    u0 = np.concatenate([u0, u0[slit]])
    v0 = np.concatenate([v0, v0[slit]])
    qrow = np.repeat(np.arange(rows - 1), cols)[keep]
    lower_q = qrow == jm - 1        # quads between row jm-1 and jm: their top edge is the lower lip
    tops = quads[lower_q][:, 2:]
    quads[lower_q, 2:] = np.where(dup[tops] >= 0, dup[tops], tops)
    below[n_shell:] = True
    below[:n_shell] = v0[:n_shell] < _MOUTH_V - 1e-9

    # poles: one vertex each, fans
    bottom_i, top_i = u0.size, u0.size + 1
    ring_lo, ring_hi = vid[0], vid[-1]
    fan_lo = np.stack([np.full(cols, bottom_i), np.roll(ring_lo, -1), ring_lo], axis=1)
    fan_hi = np.stack([np.full(cols, top_i), ring_hi, np.roll(ring_hi, -1)], axis=1)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]], fan_lo, fan_hi])
    n_surf = u0.size + 2
    below = np.concatenate([below, [True, False]])

    relief = _relief(u0, v0)

    # eyeballs behind the openings; the lids (the skin around each opening) wrap onto them:
    # each vertex near the outline is pushed inward along its normal until it meets the ball
    eye_centres = {}
    for side in (1, -1):
        pe, ne = _ellipsoid(np.array([side * _EYE_U]), np.array([_EYE_V]))
        depth = _relief(np.array([side * _EYE_U]), np.array([_EYE_V]))[0] - 0.8 * _EYE_R
        eye_centres[side] = pe[0] + ne[0] * depth
        r_al = almond(u0, v0, side)
        near = (r_al < 1.8) & (np.abs(u0 - side * _EYE_U) < 2 * _EYE_HW)
        p, n = _ellipsoid(u0[near], v0[near])
        q = p + relief[near, None] * n - eye_centres[side]
        qn = np.einsum("ij,ij->i", q, n)
        disc = qn ** 2 - np.einsum("ij,ij->i", q, q) + (_EYE_R + 0.0008) ** 2
        t = np.where(disc > 0, qn - np.sqrt(np.maximum(disc, 0)), qn)
        relief[near] -= _smoothstep(1.8, 1.0, r_al[near]) * np.maximum(t, 0.0)

    def shell(du=0.0, dv=0.0, dd=0.0):
        p, n = _ellipsoid(u0 + du, v0 + dv)
        p = p + (relief + dd)[:, None] * n
        # poles (the crown is lowered by 0.92 in _ellipsoid)
        return np.concatenate([p, [[0.0, -_AY * 0.98, -0.01], [0.0, _AY * 0.92, 0.0]]])

    neutral_shell = shell()

    # --- colours: skin, lips, brows
    au = np.abs(u0)
    # soft-edged lips (a lens around the mouth line, fuller below) and brows (arcs over the eyes)
    lens = np.sqrt(np.clip(1 - (u0 / (_MOUTH_HW * 1.08)) ** 2, 0, 1))
    lip_w = _smoothstep(1.0, 0.75, np.abs(v0 - _MOUTH_V) / (np.where(v0 < _MOUTH_V, 0.062, 0.048) * lens + 1e-6)) * (lens > 0.05)
    arc = _BROW_V + 0.035 * (1 - ((au - _BROW_U) / 0.2) ** 2) - 0.02 * (au > _BROW_U) * ((au - _BROW_U) / 0.2)
    brow_w = (_smoothstep(1.0, 0.6, np.abs(v0 - arc) / (0.040 * (1.15 - 0.6 * np.clip((au - 0.2) / 0.45, 0, 1))))
              * _smoothstep(0.20, 0.09, np.abs(au - _BROW_U - 0.02) / 1.1) / 1.0)
    brow_w = np.clip(brow_w * 1.0, 0, 1) * _smoothstep(0.60, 0.46, au) * _smoothstep(0.13, 0.19, au)
    col = _SKIN * (1 - lip_w[:, None]) + _LIP * lip_w[:, None]
    col = col * (1 - brow_w[:, None]) + _BROW * brow_w[:, None]
    col = np.concatenate([col, [_SKIN, _SKIN]])

    # --- inner parts: mouth cavity with teeth, eyeballs (UV spheres, outward normals)
    def sphere(center, radii, n_lon=24, n_lat=16):
        lon = np.linspace(-np.pi, np.pi, n_lon, endpoint=False)
        lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat + 1)[1:-1]
        L, B = np.meshgrid(lon, lat)
        d = np.stack([np.cos(B) * np.sin(L), np.sin(B), np.cos(B) * np.cos(L)], axis=-1).reshape(-1, 3)
        d = np.concatenate([d, [[0, -1, 0], [0, 1, 0]]])
        pts = center + d * radii
        g = np.arange(len(lat) * n_lon).reshape(len(lat), n_lon)
        qa, qb = g[:-1], np.roll(g[:-1], -1, axis=1)
        qc, qd = np.roll(g[1:], -1, axis=1), g[1:]
        q = np.stack([qa, qb, qc, qd], -1).reshape(-1, 4)
        bi, ti = len(lat) * n_lon, len(lat) * n_lon + 1
        f = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]],
                            np.stack([np.full(n_lon, bi), np.roll(g[0], -1), g[0]], 1),
                            np.stack([np.full(n_lon, ti), g[-1], np.roll(g[-1], -1)], 1)])
        return pts, f, d

    mouth_front, _ = _ellipsoid(np.array([0.0]), np.array([_MOUTH_V]))
    cav_c = mouth_front[0] + np.array([0.0, -0.004, -0.040])
    cav_p, cav_f, cav_d = sphere(cav_c, np.array([0.036, 0.021, 0.030]), 32, 20)
    # the inside is darkest in the middle of the opening (the throat's shadow), so an open mouth
    # reads as a hole, not as a lit red bulge
    cav_col = _MOUTH_IN * np.clip(0.3 + 1.4 * np.abs(cav_d[:, 1]), 0.3, 1.0)[:, None]
    front = cav_d[:, 2] > 0.35
    # teeth: the edges of the upper row just below the upper lip and of the lower row above the
    # lower lip, narrow bands (an open panting mouth shows them little; a wide white band under
    # a still upper lip reads as a grin)
    cav_col[front & (cav_d[:, 1] > 0.30) & (cav_d[:, 1] < 0.55)] = _TEETH    # upper teeth
    cav_col[front & (cav_d[:, 1] < -0.40) & (cav_d[:, 1] > -0.6)] = _TEETH  # lower teeth
    cav_lower = np.clip(-cav_d[:, 1] * 3 + 0.5, 0, 1)  # how much of each cavity vertex rides the jaw

    # eyeballs: latitude rings around the gaze axis, with rings on the pupil and iris edges so
    # the vertex colours draw round, crisp discs (pupil 14 degrees, iris 30 degrees from the axis)
    ring_deg = np.array([5, 10, 13.5, 15, 20, 25, 29.5, 31, 40, 55, 70, 90, 110, 130, 150, 170])
    eye_parts = []
    for side in (1, -1):
        # gaze ahead, turned 12 degrees outward toward the opening's own normal so the iris sits
        # in the middle of the opening
        gaze = np.array([side * np.sin(np.radians(12)), 0.0, np.cos(np.radians(12))])
        side_ax = np.cross([0.0, 1.0, 0.0], gaze)
        side_ax /= np.linalg.norm(side_ax)
        up_ax = np.cross(gaze, side_ax)
        th = np.radians(ring_deg)[:, None]
        ph = np.linspace(0, 2 * np.pi, 40, endpoint=False)[None, :]
        local = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th) * np.ones_like(ph)], -1)
        dirs = np.concatenate([[[0, 0, 1.0]], local.reshape(-1, 3), [[0, 0, -1.0]]])
        world = dirs[:, :1] * side_ax + dirs[:, 1:2] * up_ax + dirs[:, 2:] * gaze
        ep = eye_centres[side] + _EYE_R * world
        nr, nl = len(ring_deg), ph.size
        g = 1 + np.arange(nr * nl).reshape(nr, nl)
        q = np.stack([g[:-1], np.roll(g[:-1], -1, 1), np.roll(g[1:], -1, 1), g[1:]], -1).reshape(-1, 4)
        back = 1 + nr * nl
        ef = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]],
                             np.stack([np.zeros(nl, int), np.roll(g[0], -1), g[0]], 1),
                             np.stack([np.full(nl, back), g[-1], np.roll(g[-1], -1)], 1)])
        angle = np.degrees(np.arccos(np.clip(dirs[:, 2], -1, 1)))
        ec = np.tile(_SCLERA, (len(ep), 1))
        ec[angle < 30] = _IRIS
        ec[angle < 14] = _PUPIL
        eye_parts.append((ep, ef, ec))

    positions = [neutral_shell, cav_p] + [e[0] for e in eye_parts]
    offsets = np.cumsum([0] + [len(p) for p in positions])
    faces = [tris, cav_f + offsets[1]] + [e[1] + offsets[2 + k] for k, e in enumerate(eye_parts)]
    colors = np.concatenate([col, cav_col] + [e[2] for e in eye_parts])
    P = np.concatenate(positions)
    F = np.concatenate(faces)
    V = len(P)
    sl_shell = slice(0, n_surf)
    sl_cav = slice(offsets[1], offsets[2])

    # --- morph targets as changes of the surface parameters (u, v, outward d), evaluated so that
    # every material point keeps its relief: new position = ellipsoid(u + du, v + dv) + (relief + dd) n
    def shell_delta(du=0.0, dv=0.0, dd=0.0):
        out = np.zeros((V, 3))
        out[sl_shell] = shell(du, dv, dd) - neutral_shell
        return out

    def lid_delta(side, du=0.0, dv=0.0):
        """shell_delta that keeps the lids outside the eyeball (pushed out along the normal)."""
        p = shell(du, dv)[:u0.size]
        n = _ellipsoid(u0 + du, v0 + dv)[1]
        q = p - eye_centres[side]
        qn = np.einsum("ij,ij->i", q, n)
        r2 = (_EYE_R + 0.0008) ** 2
        qq = np.einsum("ij,ij->i", q, q)
        disc = qn ** 2 - qq + r2
        push = np.where((qq < r2) & (disc > 0) & (side * u0 > 0), -qn + np.sqrt(np.maximum(disc, 0)), 0.0)
        return shell_delta(du, dv, push)

    sgn_u = np.sign(u0)
    mouth_region = _g(u0, _MOUTH_HW * 1.2) * _g(v0 - _MOUTH_V, 0.16)
    lips = _g(u0, _MOUTH_HW * 0.9) * _g(v0 - _MOUTH_V, 0.07)
    upper = ~below[:u0.size]
    lower = below[:u0.size]

    # jaw: rotation about the hinge, weighted: the lower lip and chin fully, the corners not
    lip_profile = np.clip(1 - (u0 / _MOUTH_HW) ** 2, 0, 1) ** 0.7
    ramp = _smoothstep(_MOUTH_V, _MOUTH_V - 0.16, v0)
    lateral = _smoothstep(1.35, 0.45, au)
    # under the jaw, the skin moves with the jaw in front and fades to the neck behind (by depth,
    # so the chin never passes under the skin behind it and folds)
    z_n = neutral_shell[:u0.size, 2]
    under = np.where(v0 < -0.85, _smoothstep(-0.045, 0.045, z_n), 1.0)
    # the mouth corners follow the jaw part of the way (the ICT FaceKit's jawOpen drops its corners
    # by 0.38 of the lower lip's drop): an oval opening, not a bowl under a still upper lip
    # (below the lip line the weight does not fall off downward: skin under the corner never
    # moves less than the corner, which would fold it)
    corner_w = _JAW_CORNER * _g(au - _MOUTH_HW, 0.10) * np.where(lower, 1.0, _g(v0 - _MOUTH_V, 0.07))
    w_jaw = np.where(lower, np.maximum(lateral * np.maximum(lip_profile * (au < _MOUTH_HW), ramp) * under, corner_w),
                     corner_w)
    w_jaw = np.concatenate([w_jaw, [0.0, 0.0]])

    def rotate(points, angle):
        rel = points - _PIVOT
        ca, sa = np.cos(angle), np.sin(angle)
        y = rel[:, 1] * ca - rel[:, 2] * sa
        z = rel[:, 1] * sa + rel[:, 2] * ca
        return np.stack([rel[:, 0], y, z], 1) + _PIVOT

    jaw = np.zeros((V, 3))
    jaw[sl_shell] = rotate(neutral_shell, _JAW_MAX_RAD * w_jaw) - neutral_shell
    # skin facing down (under the jaw) follows the jaw down but not back, so it stretches
    # instead of folding over the skin behind it
    ny = np.concatenate([_ellipsoid(u0, v0)[1][:, 1], [-1.0, 1.0]])
    # (only behind the chin: the chin itself goes down and back with the jaw, as on the ICT head)
    jaw[sl_shell, 2] *= 1.0 - _smoothstep(0.15, 0.7, -ny) * (1.0 - 0.6 * _smoothstep(0.02, 0.075, neutral_shell[:, 2]))
    jaw[sl_cav] = rotate(cav_p, _JAW_MAX_RAD * cav_lower) - cav_p

    T = {}
    T["jawOpen"] = jaw
    # mouthClose: the lips close over an open jaw (used with jawOpen, mouthClose <= jawOpen):
    # the lower lip band undoes the jaw drop, the upper lip comes down a little
    close_w = np.concatenate([_g(v0 - _MOUTH_V, 0.16) * np.maximum(np.where(lower, lip_profile, 0.0),
                                                                     _g(au - _MOUTH_HW, 0.12)), [0, 0]])
    mc = np.zeros((V, 3))
    mc[sl_shell] = -jaw[sl_shell] * close_w[:, None] * 0.95
    mc += shell_delta(dv=np.where(upper, -0.012 * lip_profile * _g(v0 - _MOUTH_V, 0.05), 0.0))
    T["mouthClose"] = mc
    for side, nm in ((1, "Left"), (-1, "Right")):
        corner = _g(u0 - side * _MOUTH_HW, 0.16) * _g(v0 - _MOUTH_V, 0.10)
        # AU20 lip stretcher: the corner is pulled sideways and a little down, lips flatten
        T["mouthStretch" + nm] = shell_delta(du=side * 0.12 * corner, dv=-0.025 * corner, dd=-0.003 * corner)
        # AU10: the upper lip, the corner and the skin up to the nostril wing rise together
        up = _g(u0 - side * 0.17, 0.20) * _g(v0 - _MOUTH_V - 0.12, 0.22) * upper
        cheek_up = _g(au - 0.42, 0.14) * _g(v0 + 0.10, 0.10) * (side * u0 > 0)
        T["mouthUpperUp" + nm] = shell_delta(du=side * (0.010 * up + 0.012 * cheek_up), dv=0.065 * up + 0.028 * cheek_up,
                                             dd=0.002 * cheek_up)
        # AU9 nose wrinkler (the ICT FaceKit's noseSneer): the nostril wing, the cheek beside the
        # nose, the upper lip and the corner rise together, and the inner brow is pulled down
        sneer_cheek = _g(au - 0.32, 0.20) * _g(v0 + 0.10, 0.12) * (side * u0 > 0)
        sneer_corner = _g(au - _MOUTH_HW, 0.10) * _g(v0 - _MOUTH_V, 0.08) * (side * u0 > 0)
        sneer_brow = _g(au - 0.20, 0.14) * _g(v0 - _BROW_V, 0.10) * _smoothstep(-0.1, 0.1, side * u0)
        T["noseSneer" + nm] = shell_delta(du=side * 0.010 * up - side * 0.012 * sneer_cheek - side * 0.004 * sneer_brow,
                                          dv=0.080 * up + 0.060 * sneer_cheek + 0.035 * sneer_corner - 0.026 * sneer_brow,
                                          dd=0.003 * sneer_cheek)
        half = _smoothstep(-0.15, 0.15, side * u0)
        # pressed lips (AU24): the lower lip and the chin push up against a still upper lip, whose
        # band thins a little; the corner goes up with the lower lip
        press_lo = half * _g(u0, _MOUTH_HW * 1.1) * _smoothstep(_MOUTH_V + 0.02, _MOUTH_V - 0.03, v0) * _g(v0 - _MOUTH_V + 0.2, 0.3)
        press_side = (_g(au - _MOUTH_HW, 0.10) * _g(v0 - _MOUTH_V, 0.07)
                      + 0.7 * _g(au - 0.45, 0.15) * _g(v0 + 0.12, 0.14)) * (side * u0 > 0)
        press_up = half * lips * upper
        T["mouthPress" + nm] = shell_delta(dv=0.026 * press_lo + 0.016 * press_side - 0.25 * (v0 - _MOUTH_V) * press_up,
                                           dd=0.0015 * press_lo * lips)
        cheek = _g(au - 0.52, 0.16) * _g(v0 + 0.06, 0.13) * (side * u0 > 0)
        T["cheekSquint" + nm] = shell_delta(dv=0.075 * cheek, dd=0.004 * cheek)
        # eye squint (ARKit's, as the ICT FaceKit makes it): the lower lid rises and the cheek
        # under it goes up and in; the upper lid stays (eyeBlink lowers it)
        r = almond(u0, v0, side)
        du_eye = np.clip((u0 - side * _EYE_U) / _EYE_HW, -1, 1)
        # lids move most in the middle and not at the corners, where they meet (no crossing)
        mid = np.clip(1 - du_eye ** 2, 0, 1) ** 1.5
        near = _smoothstep(2.4, 1.0, r) * mid
        under_eye = _g(au - _EYE_U - 0.03, 0.16) * _g(v0 - _EYE_V + 0.14, 0.08) * (side * u0 > 0)
        T["eyeSquint" + nm] = lid_delta(side, du=-side * 0.012 * under_eye,
                                        dv=np.where(v0 < _EYE_V, 0.45 * _EYE_HH * near, 0.0) + 0.012 * under_eye)
        # eye blink: the upper lid margin comes down to the lower lid (the almond's height at each
        # point of the opening), the skin above it following less and less
        height = _EYE_HH * (1 - 0.25 * du_eye ** 2) * np.sqrt(np.clip(1 - du_eye ** 2, 0, 1))
        lid_up = _smoothstep(-0.004, 0.004, v0 - _EYE_V - 0.012 * side * du_eye) * _smoothstep(2.4, 1.0, r) * (side * u0 > 0)
        T["eyeBlink" + nm] = lid_delta(side, dv=-(1.0 + 0.6 * (1 - du_eye ** 2)) * height * lid_up)
        brow = _g(au - _BROW_U, 0.24) * _g(v0 - _BROW_V - 0.02, 0.09) * (side * u0 > 0)
        # AU4: brows down and drawn together, the outer part most (as on the ICT FaceKit head)
        T["browDown" + nm] = shell_delta(du=-side * 0.070 * brow, dv=-0.050 * brow, dd=0.003 * brow)
    # the lower lip rolls in: its band folds up toward the lip line and back into the mouth
    roll = _g(u0, _MOUTH_HW * 0.9) * _g(v0 - _MOUTH_V, 0.10) * lower
    T["mouthRollLower"] = shell_delta(dv=(_MOUTH_V - v0) * 0.75 * roll, dd=-0.010 * roll)
    # funnel: lips forward and rounded open (the jaw drops a little); pucker: lips forward,
    # corners together, closed
    T["mouthFunnel"] = shell_delta(du=-0.30 * u0 * mouth_region,
                                   dv=np.where(lower, -0.045, 0.050) * lips * lip_profile,
                                   dd=0.0105 * mouth_region) + 0.17 * jaw
    T["mouthPucker"] = shell_delta(du=-0.45 * u0 * mouth_region, dd=0.015 * mouth_region)
    # puffed cheeks push the lips and the whole muzzle forward, the corners a little together
    puff = _g(au - 0.42, 0.22) * _g(v0 + 0.36, 0.16)
    muzzle = _g(u0, 0.40) * _g(v0 + 0.30, 0.26)
    T["cheekPuff"] = shell_delta(du=-0.10 * u0 * muzzle, dv=0.025 * _g(u0, 0.4) * _g(v0 - _MOUTH_V, 0.10),
                                 dd=0.014 * puff + 0.011 * muzzle)
    # AU1 (+ a little AU2): the inner brows rise most, the outer brows a third as much
    inner = (_g(au - 0.20, 0.16) + 0.3 * _g(au - 0.50, 0.14)) * _g(v0 - _BROW_V - 0.02, 0.10)
    T["browInnerUp"] = shell_delta(dv=0.065 * inner, du=0.01 * sgn_u * inner)

    # orient every triangle outward (away from its part's centre) so backface culling is right
    centres = np.zeros((V, 3))
    centres[offsets[1]:offsets[2]] = cav_c
    for k, e in enumerate(eye_parts):
        centres[offsets[2 + k]:offsets[3 + k]] = e[0].mean(0)
    tri_p = P[F]
    fn = np.cross(tri_p[:, 1] - tri_p[:, 0], tri_p[:, 2] - tri_p[:, 0])
    out = tri_p.mean(1) - centres[F[:, 0]]
    flip = np.einsum("ij,ij->i", fn, out) < 0
    F[flip] = F[flip][:, ::-1]

    # drop the vertices inside the eye openings that no triangle uses (importers drop them too)
    used = np.zeros(V, bool)
    used[F.ravel()] = True
    remap = np.cumsum(used) - 1
    P, F, colors = P[used], remap[F], colors[used]
    V = len(P)
    targets = {name: T[name][used].astype(np.float32) for name in PROCEDURAL_TARGETS}
    landmarks = {k: int(remap[v]) for k, v in _landmarks(u0, v0, below[:u0.size], used[:u0.size], slit, dup).items()}
    return Head(positions=P.astype(np.float32), normals=vertex_normals(P, F), indices=F.astype(np.uint32),
                targets=targets, name="winded procedural head", source="winded.export.heads.procedural_head",
                colors=colors.astype(np.float32),
                info={"units": "m", "resolution": resolution, "vertices": int(V), "triangles": int(len(F)),
                      "landmarks": landmarks})


def _landmarks(u0, v0, below, used, slit, dup):
    """{iBUG 68-point index: shell vertex} for the points winded.export.heads.landmarks uses:
    the vertex nearest each point's surface parameters (u, v), on the right lip for lip points."""
    pts = {}
    for side, outer, inner, up, lo in ((-1, 36, 39, (37, 38), (41, 40)), (1, 45, 42, (44, 43), (46, 47))):
        # corners: the almond's ends (the outer corner a little higher, see almond()); lids at a
        # third of the width from the middle (outer first)
        pts[outer] = (side * (_EYE_U + _EYE_HW), _EYE_V + 0.012, None)
        pts[inner] = (side * (_EYE_U - _EYE_HW), _EYE_V - 0.012, None)
        for k, du in zip(up + lo, (1 / 3, -1 / 3, 1 / 3, -1 / 3)):
            h = _EYE_HH * (1 - 0.25 * du * du) * (1 if k in up else -1)
            pts[k] = (side * (_EYE_U + du * _EYE_HW), _EYE_V + 0.012 * du + h, None)
    for k, u in ((21, -0.19), (22, 0.19), (18, -0.52), (25, 0.52)):
        au = abs(u)
        arc = _BROW_V + 0.035 * (1 - ((au - _BROW_U) / 0.2) ** 2) - 0.02 * (au > _BROW_U) * ((au - _BROW_U) / 0.2)
        pts[k] = (u, arc, None)
    pts.update({30: (0.0, -0.08, None), 33: (0.0, -0.21, None), 31: (-0.12, -0.12, None), 35: (0.12, -0.12, None),
                8: (0.0, -0.86, None), 48: (-_MOUTH_HW, _MOUTH_V, None), 54: (_MOUTH_HW, _MOUTH_V, None),
                51: (0.0, _MOUTH_V + 0.048, False), 57: (0.0, _MOUTH_V - 0.062, True)})
    out = {}
    for k, (u, v, lower) in pts.items():
        ok = used & (np.ones_like(below) if lower is None else (below == lower))
        dist = np.hypot((u0 - u) * np.cos(v), v0 - v)
        out[k] = int(np.argmin(np.where(ok, dist, np.inf)))
    mid = slit[np.argmin(np.abs(u0[slit]))]
    out[62], out[66] = int(mid), int(dup[mid])      # the inner lip midpoints: upper, lower
    return out


