"""The default character: a procedural walking humanoid, made with numpy and trimesh.

The body is a tree of rigid parts (surfaces of revolution with elliptic
cross-sections, an ellipsoid head, a hair cap; a coat or a skirt) on a
small skeleton. A looping walk cycle places each ankle on a foot path (on
the ground for 60% of the cycle, moving backwards at a constant speed; then
a swing forwards) and solves hip and knee by two-bone inverse kinematics,
the pelvis as high as the legs reach (no twist: the IK is exact in the body frame),
the shoulders turning and the arms swinging against the legs; each
keyframe is then lowered so the lowest foot touches y = 0 (walking on the
spot, the agent's motion is added at run time). The cycle length is the
ground foot's travel over its stance, so a cycle advanced by distance at it
leaves the feet still on the ground (engine/character/gait.py measures it). Left and right are mirror images half
a cycle apart, so a keyframe mirrored in x equals the keyframe F/2 later.

Everything is deterministic: the same :class:`WalkerSpec` gives the same
arrays, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from engine.character.model import REGION_NAMES, CharacterModel
from engine.errors import InvalidValueError

SKIN, HAIR, SHIRT, TROUSERS, SHOES = range(5)

VARIANTS = {
    "default": dict(height=1.75, build=1.0, hair_length=0.5),
    "tall": dict(height=1.92, build=0.9, hair_length=0.3),
    "stocky": dict(height=1.66, build=1.25, hair_length=0.4),
    "slim": dict(height=1.72, build=0.85, hair_length=0.9),
    "coat": dict(height=1.80, build=1.05, hair_length=0.1, garment="coat"),
    "skirt": dict(height=1.66, build=0.9, hair_length=1.0, hair_volume=1.25, garment="skirt"),
    "elder": dict(height=1.62, build=1.1, hair_length=0.2, hair_volume=1.1, garment="coat"),
    "teen": dict(height=1.56, build=0.8, hair_length=0.8, hair_volume=1.4, garment="skirt"),
}
CROWD = ("stocky", "tall", "coat", "skirt")  # the mixed default crowd: bodies that differ pairwise in silhouette
GARMENTS = ("trousers", "coat", "skirt")


@dataclass(frozen=True)
class WalkerSpec:
    """Parameters of the procedural walker.

    height : float, m (0.5..3); build : girth scale (0.5..2); hair_length :
    0 (cropped) .. 1 (to the shoulders); hair_volume : size of the hair
    over the head (1..1.5); garment : "trousers", "coat" (the shirt's colour
    down to the knees over the trousers) or "skirt" (the trousers' colour,
    flared to the knees, over bare legs); keyframes : >= 2, even for
    mirroring; detail : segments around each limb (triangle budget scales
    with it).
    """

    height: float = 1.75
    build: float = 1.0
    hair_length: float = 0.5
    hair_volume: float = 1.0
    garment: str = "trousers"
    keyframes: int = 16
    detail: int = 24

    def __post_init__(self) -> None:
        if self.garment not in GARMENTS:
            raise InvalidValueError(f"WalkerSpec.garment must be one of {list(GARMENTS)}, got {self.garment!r}")
        checks = (("height", 0.5, 3.0), ("build", 0.5, 2.0), ("hair_length", 0.0, 1.0), ("hair_volume", 1.0, 1.5))
        for name, lo, hi in checks:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
                raise InvalidValueError(f"WalkerSpec.{name} must be in [{lo}, {hi}], got {value!r}")
        if not isinstance(self.keyframes, int) or self.keyframes < 2:
            raise InvalidValueError(f"WalkerSpec.keyframes must be an integer >= 2, got {self.keyframes!r}")
        if not isinstance(self.detail, int) or not 6 <= self.detail <= 96:
            raise InvalidValueError(f"WalkerSpec.detail must be an integer in [6, 96], got {self.detail!r}")


def lathe(profile: list[tuple[float, float]], segments: int, sx: float = 1.0, sz: float = 1.0,
          axis: str = "y") -> tuple[np.ndarray, np.ndarray]:
    """Closed surface of revolution along ``axis`` from ``profile`` [(t, radius), ...].

    Cross-sections are ellipses of half-axes ``radius * sx`` and ``radius * sz``
    (``sx``/``sz`` act on the two axes perpendicular to ``axis``). The ends are
    closed with a fan. Returns vertices (V, 3) float64 and faces (T, 3) int64,
    wound counter-clockwise seen from outside.
    """
    t = np.array([p[0] for p in profile], dtype=np.float64)
    r = np.array([p[1] for p in profile], dtype=np.float64)
    ang = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ca, sa = np.cos(ang), np.sin(ang)
    rings = len(profile)
    a = (r[:, None] * ca[None] * sx).ravel()
    b = (r[:, None] * sa[None] * sz).ravel()
    along = np.repeat(t, segments)
    tips = np.array([[0.0, 0.0, t[0]], [0.0, 0.0, t[-1]]])
    body = np.stack([a, b, along], axis=1)
    verts = np.concatenate([body, tips])
    faces = []
    for i in range(rings - 1):
        for j in range(segments):
            p0, p1 = i * segments + j, i * segments + (j + 1) % segments
            q0, q1 = p0 + segments, p1 + segments
            faces += [(p0, p1, q1), (p0, q1, q0)]
    start, end = rings * segments, rings * segments + 1
    last = (rings - 1) * segments
    for j in range(segments):
        faces.append((start, (j + 1) % segments, j))
        faces.append((end, last + j, last + (j + 1) % segments))
    faces = np.array(faces, dtype=np.int64)
    # orient outwards: the profile may run in either direction along the axis
    if t[-1] < t[0]:
        faces = faces[:, ::-1]
    permutation = {"z": [0, 1, 2], "y": [1, 2, 0], "x": [2, 0, 1]}[axis]
    return verts[:, permutation], faces


def _rounded(length: float, r0: float, r1: float, rings: int) -> list[tuple[float, float]]:
    """Profile [(t, radius)] of a limb from 0 down to -length, radius r0 -> r1, with rounded ends, top first."""
    cap = 5
    angles = [(k + 1) / (cap + 1) * (np.pi / 2) for k in range(cap)]
    top = [(r0 * math.cos(a) * 0.999, r0 * math.sin(a)) for a in angles]  # 0.999: no tie with the t = 0 ring
    body = [(-k / (rings - 1) * length, r0 + (r1 - r0) * k / (rings - 1)) for k in range(rings)]
    bottom = [(-length - r1 * math.sin(a), r1 * math.cos(a)) for a in angles]
    return sorted(top + body + bottom, key=lambda q: -q[0])


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _swing(forward: float) -> np.ndarray:
    """Rotation that swings a part hanging along -Y forwards (towards +Z) by ``forward`` rad."""
    return _rot_x(-forward)


@dataclass
class _Part:
    bone: str
    vertices: np.ndarray  # (v, 3) in the bone frame
    faces: np.ndarray
    region: int
    albedo: np.ndarray  # (v, 3)


def _shade(vertices: np.ndarray, top: float, bottom: float, lo: float = 0.82) -> np.ndarray:
    """Albedo (v, 3): a soft vertical gradient (darker low on the part), a cheap occlusion cue."""
    s = np.clip((vertices[:, 1] - bottom) / max(top - bottom, 1e-6), 0.0, 1.0)
    g = lo + (1.0 - lo) * s
    return np.repeat(g[:, None], 3, axis=1)


def _build_parts(spec: WalkerSpec) -> tuple[dict[str, tuple[str | None, np.ndarray]], list[_Part]]:
    """Skeleton {bone: (parent, joint offset from parent)} and parts, for a 1.75 m body scaled to height."""
    h = spec.height / 1.75
    g = spec.build
    n = spec.detail
    bones = {
        "pelvis": (None, np.array([0.0, 0.95, 0.0]) * h),
        "spine": ("pelvis", np.array([0.0, 0.05, 0.0]) * h),
        "neck": ("spine", np.array([0.0, 0.46, 0.0]) * h),
        "head": ("neck", np.array([0.0, 0.09, 0.0]) * h),
    }
    for side, sx in (("l", 1.0), ("r", -1.0)):
        bones[f"shoulder_{side}"] = ("spine", np.array([sx * 0.19 * g ** 0.5, 0.40, 0.0]) * h)
        bones[f"elbow_{side}"] = (f"shoulder_{side}", np.array([0.0, -0.29, 0.0]) * h)
        bones[f"wrist_{side}"] = (f"elbow_{side}", np.array([0.0, -0.26, 0.0]) * h)
        bones[f"hip_{side}"] = ("pelvis", np.array([sx * 0.095 * g ** 0.5, -0.03, 0.0]) * h)
        bones[f"knee_{side}"] = (f"hip_{side}", np.array([0.0, -0.44, 0.0]) * h)
        bones[f"ankle_{side}"] = (f"knee_{side}", np.array([0.0, -0.43, 0.0]) * h)

    parts: list[_Part] = []

    def add(bone, verts_faces, region, lo=0.82):
        v, f = verts_faces
        parts.append(_Part(bone, v, f, region, _shade(v, v[:, 1].max(), v[:, 1].min(), lo)))

    # torso: shirt from the waist to the shoulders, wider than deep
    torso = [(0.0, 0.135), (0.06, 0.13), (0.14, 0.135), (0.24, 0.15), (0.32, 0.16), (0.38, 0.155),
             (0.42, 0.13), (0.45, 0.08), (0.47, 0.03)]
    add("spine", lathe([(y * h, r * h * g) for y, r in torso], 2 * n, sx=1.25, sz=0.8), SHIRT)
    # pelvis: trousers
    pelvis = [(0.09, 0.12), (0.06, 0.14), (0.0, 0.15), (-0.06, 0.145), (-0.11, 0.12), (-0.14, 0.06)]
    add("pelvis", lathe([(y * h, r * h * g) for y, r in pelvis], 2 * n, sx=1.15, sz=0.8), TROUSERS)
    if spec.garment != "trousers":  # hangs from the pelvis: it turns with the hips, the legs swing inside it
        top, hem = (0.30, 0.50) if spec.garment == "coat" else (0.10, 0.47)  # from the waist up, down to the hem
        flare = 0.27 if spec.garment == "coat" else 0.30
        skirt = [(top, 0.15), (0.0, 0.155), (-0.10, 0.19), (-0.25, 0.5 * (0.19 + flare)), (-hem, flare)]
        add("pelvis", lathe([(y * h, r * h * g) for y, r in skirt], 2 * n, sx=1.1, sz=0.85),
            SHIRT if spec.garment == "coat" else TROUSERS, 0.75)
    # neck and head
    add("neck", lathe([(y * h, r * h * g ** 0.5) for y, r in [(0.0, 0.05), (0.05, 0.05), (0.11, 0.048)]], n), SKIN)
    head = trimesh.creation.uv_sphere(radius=1.0, count=[2 * n, 2 * n])
    hv = np.asarray(head.vertices) * np.array([0.085, 0.115, 0.1]) * h + np.array([0.0, 0.1, 0.01]) * h
    hf = np.asarray(head.faces)
    head_albedo = _shade(hv, hv[:, 1].max(), hv[:, 1].min(), 0.9)
    for ex in (-0.032, 0.032):  # eyes: darker spots on the face
        eye = np.array([ex, 0.115, 0.1]) * h
        near = np.linalg.norm(hv - eye, axis=1) < 0.014 * h
        head_albedo[near] = 0.15
    mouth = np.linalg.norm((hv - np.array([0.0, 0.045, 0.1]) * h) * np.array([0.5, 1.5, 1.0]), axis=1) < 0.012 * h
    head_albedo[mouth] *= 0.6
    parts.append(_Part("head", hv, hf, SKIN, head_albedo))
    # hair: a cap over the top and back of the head, longer at the back with hair_length
    cap = trimesh.creation.uv_sphere(radius=1.0, count=[2 * n, n + 4])
    cv = np.asarray(cap.vertices)
    keep_v = (cv[:, 1] > 0.15 - 0.9 * spec.hair_length * (cv[:, 2] < 0.2)) & ~((cv[:, 2] > 0.55) & (cv[:, 1] < 0.55))
    keep_f = keep_v[cap.faces].all(axis=1)
    volume = np.array([spec.hair_volume, 0.5 + 0.5 * spec.hair_volume, spec.hair_volume])
    sub = trimesh.Trimesh(cv * np.array([0.095, 0.125, 0.11]) * volume * h + np.array([0.0, 0.1, 0.0]) * h,
                          np.asarray(cap.faces)[keep_f], process=False)
    sub.remove_unreferenced_vertices()
    add("head", (np.asarray(sub.vertices), np.asarray(sub.faces)), HAIR, 0.7)
    for side in ("l", "r"):
        add(f"shoulder_{side}", lathe(_rounded(0.29 * h, 0.052 * h * g, 0.042 * h * g, 10), n), SHIRT)
        add(f"elbow_{side}", lathe(_rounded(0.25 * h, 0.038 * h * g, 0.028 * h * g, 9), n), SKIN)
        hand = [(0.0, 0.03), (-0.03, 0.036), (-0.07, 0.033), (-0.095, 0.02), (-0.105, 0.005)]
        add(f"wrist_{side}", lathe([(y * h, r * h * g ** 0.5) for y, r in hand], n, sx=0.75, sz=1.05), SKIN)
        legs = SKIN if spec.garment == "skirt" else TROUSERS
        slim = 0.8 if spec.garment == "skirt" else 1.0  # bare legs are thinner than trousered ones
        add(f"hip_{side}", lathe(_rounded(0.44 * h, 0.078 * h * g * slim, 0.055 * h * g * slim, 12), n), legs)
        add(f"knee_{side}", lathe(_rounded(0.42 * h, 0.054 * h * g * slim, 0.042 * h * g * slim, 12), n), legs)
        foot = [(-0.09, 0.01), (-0.08, 0.035), (-0.04, 0.05), (0.02, 0.052), (0.09, 0.045), (0.15, 0.03),
                (0.17, 0.01)]
        fv, ff = lathe([(z * h, r * h * g ** 0.5) for z, r in foot], n, sx=0.85, sz=0.75, axis="z")
        fv = fv + np.array([0.0, -0.04, 0.0]) * h  # sole near the ankle's height above ground
        add(f"ankle_{side}", (fv, ff), SHOES, 0.6)
    return bones, parts


STANCE = 0.6  # share of the cycle a foot is on the ground
STEP = 0.7  # m for a 1.75 m body: how far the ground foot travels backwards during its stance
LIFT = 0.09  # m: the swing foot's highest lift


def _foot_target(s: float, h: float) -> tuple[float, float]:
    """(forward, lift) of a foot's ankle at its own phase ``s`` in [0, 1) (0: heel strike), body frame, m:
    on the ground it moves backwards at a constant speed (so it does not slide once the cycle advances by
    distance at STEP / STANCE per cycle), in the air it swings forwards on a smooth arc."""
    step = STEP * h
    if s < STANCE:
        return step * (0.5 - s / STANCE), 0.0
    u = (s - STANCE) / (1.0 - STANCE)
    return step * (-0.5 + u * u * (3.0 - 2.0 * u)), LIFT * h * math.sin(math.pi * u)


def _leg(hip: np.ndarray, ankle: np.ndarray, thigh: float, shin: float) -> tuple[float, float]:
    """(hip swing, knee flex) in rad putting the ankle at ``ankle`` from the hip joint ``hip`` (sagittal plane,
    y-z; two-bone IK by the law of cosines, the knee in front), the reach clamped to the leg's length."""
    dz, dy = float(ankle[2] - hip[2]), float(ankle[1] - hip[1])
    reach = min(math.hypot(dz, dy), 0.999 * (thigh + shin))
    line = math.atan2(dz, -dy)  # forwards from straight down
    alpha = math.acos(max(-1.0, min(1.0, (thigh * thigh + reach * reach - shin * shin) / (2 * thigh * reach))))
    beta = math.acos(max(-1.0, min(1.0, (shin * shin + reach * reach - thigh * thigh) / (2 * shin * reach))))
    return line + alpha, alpha + beta


def _pose(t: float, spec: WalkerSpec, bones: dict) -> tuple[dict[str, np.ndarray], float]:
    """Local joint rotations (3, 3) at cycle phase ``t`` in [0, 1), and the pelvis bob (m): each ankle follows
    :func:`_foot_target` by inverse kinematics, the pelvis as high as the longer reach allows (highest at
    mid-stance), arms swinging against the legs, the ground foot kept flat."""
    w = 2 * math.pi * t
    h = spec.height / 1.75
    thigh, shin = float(-bones["knee_l"][1][1]), float(-bones["ankle_l"][1][1])
    hip_y = float(bones["pelvis"][1][1] + bones["hip_l"][1][1])
    ankle_y = 0.084 * h  # the ankle joint above the sole
    targets = {}
    for side, offset in (("l", 0.0), ("r", 0.5)):
        forward, lift = _foot_target((t + offset) % 1.0, h)
        targets[side] = (forward, ankle_y + lift)
    reach = 0.97 * (thigh + shin)
    bob = min(0.0, min(height + math.sqrt(max(reach * reach - forward * forward, 0.0)) - hip_y
                       for forward, height in targets.values()))
    rot = {b: np.eye(3) for b in ("pelvis", "spine", "neck", "head")}
    # no pelvis twist: the legs' IK works in the body frame, so the ground foot stays exactly on its path
    rot["spine"] = _rot_y(-0.1 * math.sin(w)) @ _rot_x(0.04)
    rot["neck"] = _rot_y(0.05 * math.sin(w))
    for side, phase, sx in (("l", 0.0, 1.0), ("r", math.pi, -1.0)):
        forward, height = targets[side]
        hip, knee = _leg(np.array([0.0, hip_y + bob, 0.0]), np.array([0.0, height, forward]), thigh, shin)
        rot[f"hip_{side}"] = _swing(hip)
        rot[f"knee_{side}"] = _swing(-knee)
        rot[f"ankle_{side}"] = _swing(knee - hip)  # the foot level with the ground
        s = w + phase
        rot[f"shoulder_{side}"] = _swing(-0.32 * math.sin(s)) @ _rot_z(sx * 0.06)
        rot[f"elbow_{side}"] = _swing(0.25 + 0.2 * max(0.0, -math.sin(s)))
        rot[f"wrist_{side}"] = np.eye(3)
    return rot, bob


def _world_transforms(bones, rotations, bob: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Forward kinematics: bone -> (world rotation (3, 3), world joint position (3,))."""
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, (parent, offset) in bones.items():  # parents come before children in the dict
        if parent is None:
            out[name] = (rotations[name], offset + np.array([0.0, bob, 0.0]))
        else:
            prot, ppos = out[parent]
            out[name] = (prot @ rotations[name], ppos + prot @ offset)
    return out


def make_walker(spec: WalkerSpec | None = None, variant: str | None = None) -> CharacterModel:
    """The procedural walker as a :class:`CharacterModel` (about 20k triangles at the default detail)."""
    if variant is not None:
        if variant not in VARIANTS:
            raise InvalidValueError(f"unknown walker variant {variant!r}; known: {sorted(VARIANTS)}")
        spec = WalkerSpec(**VARIANTS[variant]) if spec is None else spec
    spec = spec or WalkerSpec()
    bones, parts = _build_parts(spec)
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
    faces = np.concatenate([p.faces + o for p, o in zip(parts, offsets[:-1])])
    albedo = np.concatenate([p.albedo for p in parts])
    region = np.concatenate([np.full(len(p.vertices), p.region) for p in parts])
    frames = np.empty((spec.keyframes, offsets[-1], 3), dtype=np.float64)
    for k in range(spec.keyframes):
        t = k / spec.keyframes
        rotations, bob = _pose(t, spec, bones)
        world = _world_transforms(bones, rotations, bob)
        for part, start in zip(parts, offsets[:-1]):
            r, p = world[part.bone]
            frames[k, start:start + len(part.vertices)] = part.vertices @ r.T + p
        frames[k, :, 1] -= frames[k, :, 1].min()  # the lowest foot stands on the ground
    scale = spec.height / frames[:, :, 1].max()  # the drawn proportions are approximate: the tallest keyframe
    frames *= scale
    cycle_length = STEP * spec.height / 1.75 / STANCE * scale  # the ground foot's travel over the stance share
    return CharacterModel(frames.astype(np.float32), faces.astype(np.int32), albedo, region, REGION_NAMES,
                          cycle_length, name=walker_name(spec))


def walker_name(spec: WalkerSpec) -> str:
    """A name that tells the bodies apart: height, and build, hair and garment where they are not the default's."""
    name = f"walker-{spec.height:.2f}m"
    if spec.build != 1.0:
        name += f"-b{spec.build:.2f}"
    if spec.garment != "trousers":
        name += f"-{spec.garment}"
    return name
