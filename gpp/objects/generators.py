"""Seeded procedural object generators for the ten categories of DESIGN.md and the task objects.

Each generator draws its proportions and style from a NumPy Generator seeded by (seed, category, index),
builds the shape from convex hulls and surfaces of revolution (`gpp.objects._build`), and scales it so that
its longest extent is uniform in the category's range. Meshes are watertight, in metres, in the model frame
(origin at the bottom centre, z up) and rest stably on their base in the identity pose, the canonical task's
goal pose.
"""

from __future__ import annotations

import functools
import zlib
from collections.abc import Callable, Sequence

import numpy as np
import trimesh

from gpp.errors import unknown_name
from gpp.objects._build import (
    Profile,
    ShapeBuilder,
    bevelled_box_points,
    box_points,
    circle_points,
    ellipsoid_points,
    section_points,
)
from gpp.objects.model import ObjectModel

# Longest extent [m] drawn uniformly in these ranges; DESIGN.md ("Objects"), from the reference code.
CATEGORIES: dict[str, tuple[float, float]] = {
    "airplane": (0.06, 0.15),
    "boat": (0.06, 0.15),
    "bottle": (0.09, 0.22),
    "bowl": (0.06, 0.15),
    "box": (0.05, 0.16),
    "car": (0.06, 0.14),
    "dinosaur": (0.06, 0.18),
    "mug": (0.05, 0.12),
    "stapler": (0.07, 0.16),
    "wine_glass": (0.08, 0.18),
    # task objects (DESIGN.md, "Bottles task" and "Blocks task")
    "task_bottle": (0.09, 0.22),  # height; horizontal widths in [TASK_BOTTLE_WIDTH]
    "coaster": (0.08, 0.12),  # diameter; height in COASTER_HEIGHT
    "block": (0.02, 0.07),  # every edge
}
TASK_BOTTLE_WIDTH = (0.030, 0.080)  # m, narrow width >= 0.030 and wide width <= 0.080; reference code
COASTER_HEIGHT = (0.005, 0.020)  # m; reference code
# Curved shells (bowls, glass bowls) merge bands of a sector while the hull adds at most this volume fraction:
# fewer convex parts for MJX at the price of filling the cavity near the wall.
SHELL_MERGE_TOLERANCE = 0.3


def _rng(category: str, index: int, seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(category.encode()), index]))


# ------------------------------------------------------------------------------------------ revolved shapes


# Bottle styles: ranges of the body height, shoulder height, neck radius and neck height (body radius 1).
_BOTTLE_STYLES: dict[str, tuple[tuple[float, float], ...]] = {
    "wine": ((2.2, 3.0), (0.6, 1.0), (0.28, 0.38), (1.0, 1.6)),
    "water": ((1.8, 2.8), (0.5, 0.9), (0.35, 0.5), (0.2, 0.4)),
    "jug": ((1.0, 1.6), (0.7, 1.1), (0.3, 0.45), (0.3, 0.6)),
    "flask": ((1.5, 2.2), (0.4, 0.7), (0.25, 0.4), (0.3, 0.6)),
    "longneck": ((1.6, 2.2), (1.0, 1.5), (0.25, 0.33), (0.7, 1.1)),
}


def _bottle_profile(rng: np.random.Generator) -> Profile:
    """Body, shoulder, neck and lip of a bottle (radius 1 body), one of five styles."""
    style = rng.choice(list(_BOTTLE_STYLES))
    body, shoulder, neck_radius_range, neck_height_range = _BOTTLE_STYLES[str(style)]
    body_height = rng.uniform(*body)
    shoulder_height = rng.uniform(*shoulder)
    neck_radius = rng.uniform(*neck_radius_range)
    neck_height = rng.uniform(*neck_height_range)
    bulge = rng.uniform(-0.06, 0.08)
    round_shoulder = style in ("wine", "jug", "flask") or rng.random() < 0.3
    z = [0.0, 0.08]
    r = [0.9, 1.0]
    for s in (0.35, 0.7, 1.0):
        z.append(0.08 + s * (body_height - 0.08))
        r.append(1.0 + bulge * np.sin(np.pi * s) if s < 1.0 else 1.0)
    for s in np.linspace(0.25, 1.0, 4):
        t = np.sin(0.5 * np.pi * s) if round_shoulder else s
        z.append(body_height + s * shoulder_height)
        r.append(
            1.0 - (1.0 - neck_radius) * (1.0 - np.cos(0.5 * np.pi * t)) / (1 - np.cos(0.5 * np.pi))
            if round_shoulder
            else 1.0 - (1.0 - neck_radius) * t
        )
    top = body_height + shoulder_height + neck_height
    z.append(top - 0.12)
    r.append(neck_radius)
    lip = rng.uniform(1.08, 1.3) if style != "water" else rng.uniform(1.1, 1.25)
    z += [top - 0.12, top]
    r += [neck_radius * lip, neck_radius * lip]
    z, r = np.asarray(z), np.asarray(r)
    scale_y = rng.uniform(0.5, 0.75) if style == "flask" else 1.0
    return Profile(z=z, r_out=r, r_in=np.zeros_like(r), scale_y=scale_y, segments=20, sector_size=4)


def _bottle(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    builder.revolve(_bottle_profile(rng))


def _shell(builder: ShapeBuilder, z: Sequence[float], r_out: Sequence[float], r_in: Sequence[float]) -> None:
    """An open shell of revolution (cup, bowl, glass bowl) from its profile samples (see `Profile`), its
    bands merged within SHELL_MERGE_TOLERANCE."""
    builder.revolve(
        Profile(
            z=np.asarray(z),
            r_out=np.asarray(r_out),
            r_in=np.asarray(r_in),
            segments=24,
            sector_size=3,
            merge_tolerance=SHELL_MERGE_TOLERANCE,
        )
    )


def _mug(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    """Straight, tapered or barrel cup with a flat-bottomed cavity and a round or D-shaped handle on +x."""
    radius, height = 1.0, rng.uniform(1.4, 2.6)
    taper = rng.uniform(1.0, 1.2)
    wall = rng.uniform(0.07, 0.12)
    floor = rng.uniform(0.1, 0.18)
    barrel = rng.uniform(0.04, 0.1) if rng.random() < 0.3 else 0.0

    def r_out(z: float) -> float:
        return radius + (radius * taper - radius) * z / height + barrel * np.sin(np.pi * z / height)

    z = np.array([0.0, 0.06, floor, floor] + ([0.35 * height, 0.65 * height] if barrel else []) + [height])
    outer = np.array([0.93 * radius] + [r_out(v) for v in z[1:]])
    inner = np.concatenate([[0.0, 0.0, 0.0], [r_out(v) - wall for v in z[3:]]])
    _shell(builder, z, outer, inner)

    z_top = height * rng.uniform(0.72, 0.88)
    z_bottom = max(height * rng.uniform(0.18, 0.4), floor + 0.15)
    depth = rng.uniform(0.45, 0.8)
    exponent = rng.choice([1.0, 0.5])
    half_n, half_y = rng.uniform(0.07, 0.11), rng.uniform(0.1, 0.2)
    t = np.linspace(0.0, 1.0, 6)
    zc = z_bottom + (z_top - z_bottom) * (1 - np.cos(np.pi * t)) / 2
    xc = np.array([r_out(v) - 0.5 * wall for v in zc]) + depth * np.sin(np.pi * t) ** exponent
    centres = np.stack([xc, np.zeros_like(xc), zc], axis=1)
    tangents = np.gradient(centres, axis=0)
    sections = [
        section_points(c, d, half_y, half_n, 8, up=np.array([1.0, 0.0, 0.0]))
        for c, d in zip(centres, tangents, strict=True)
    ]
    clip = float(inner.max())
    for a, b in zip(sections[:-1], sections[1:], strict=True):
        builder.hull(a, b, keep_x_above=clip)


def _bowl(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    """Open bowl with a flat base (optionally a foot ring) and a rounded or conical wall."""
    radius = 1.0
    height = rng.uniform(0.35, 0.8)
    base = rng.uniform(0.35, 0.6)
    roundness = rng.uniform(1.0, 2.5)
    wall = rng.uniform(0.05, 0.09)
    floor = rng.uniform(0.06, 0.12)
    foot = rng.random() < 0.4

    def r_out(z: float) -> float:
        s = np.clip(z / height, 0.0, 1.0)
        return base + (radius - base) * (1.0 - (1.0 - s) ** roundness)

    zs, outer, inner = [0.0], [base * (0.9 if foot else 0.97)], [0.0]
    if foot:
        foot_h = rng.uniform(0.05, 0.1)
        zs += [foot_h, foot_h]
        outer += [base * 0.9, r_out(foot_h) * 0.98]
        inner += [0.0, 0.0]
        floor = max(floor, foot_h + 0.05)
    zs.append(floor)
    outer.append(r_out(floor))
    inner.append(0.0)
    for s in (0.12, 0.4, 0.7, 1.0):
        z = floor + s * (height - floor)
        zs.append(z)
        outer.append(r_out(z))
        cavity = (r_out(height) - wall) * np.sqrt(1.0 - (1.0 - s) ** 2) ** (1.0 / roundness)
        inner.append(min(cavity, r_out(z) - wall))
    _shell(builder, zs, outer, inner)


def _wine_glass(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    """Foot disc, narrow stem and an open bowl (balloon, tulip or flared)."""
    bowl_radius = 1.0
    foot_radius = rng.uniform(0.6, 0.85)
    foot_thickness = rng.uniform(0.04, 0.07)
    stem_radius = rng.uniform(0.06, 0.1)
    stem_height = rng.uniform(0.7, 1.5)
    bowl_height = rng.uniform(1.0, 1.8)
    roundness = rng.uniform(1.0, 2.6)
    tulip = rng.uniform(0.0, 0.3)
    wall = rng.uniform(0.04, 0.06)

    def shape(s: float) -> float:
        return (1.0 - (1.0 - s) ** roundness) * (1.0 - tulip * s**2)

    norm = max(shape(s) for s in np.linspace(0, 1, 50))
    z0 = foot_thickness + stem_height
    zs = [0.0, foot_thickness, foot_thickness + 0.12, z0]
    outer = [foot_radius, foot_radius * 0.97, stem_radius * 1.6, stem_radius]
    inner = [0.0, 0.0, 0.0, 0.0]
    cavity_start = 0.12
    for s in (0.06, cavity_start, 0.25, 0.45, 0.65, 0.85, 1.0):
        zs.append(z0 + s * bowl_height)
        r = max(stem_radius * 1.2, bowl_radius * shape(s) / norm)
        outer.append(r)
        inner.append(0.0 if s <= cavity_start else max(0.02, r - wall))
    _shell(builder, zs, outer, inner)


def _coaster(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    builder.revolve(
        Profile(
            z=np.array([0.0, 1.0]), r_out=np.array([1.0, 1.0]), r_in=np.zeros(2), segments=32, sector_size=4
        )
    )


# ------------------------------------------------------------------------------------------ hull shapes


def _cabin(
    builder: ShapeBuilder,
    x_back: float,
    x_front: float,
    half_width: float,
    floor: float,
    height: float,
    back_slope: float,
    front_slope: float,
) -> None:
    """A cabin on a deck at z = floor: hull of a 1 cm slab over [x_back, x_front] x [-half_width, half_width]
    and a 5 mm roof `height` up, 10 % narrower and shortened by the back and front window slopes."""
    builder.hull(
        box_points([x_back, -half_width, floor - 0.01], [x_front, half_width, floor]),
        box_points(
            [x_back + back_slope, -half_width * 0.9, floor + height - 0.005],
            [x_front - front_slope, half_width * 0.9, floor + height],
        ),
    )


def _column(
    builder: ShapeBuilder,
    radius_x: float,
    radius_y: float,
    bottom: float,
    top: float,
    x_bottom: float,
    x_top: float,
    segments: int,
) -> None:
    """A vertical elliptic column (funnel, mast, chimney) from z = bottom at (x_bottom, 0) to z = top at
    (x_top, 0)."""
    builder.hull(
        circle_points(radius_x, radius_y, bottom, segments) + [x_bottom, 0, 0],
        circle_points(radius_x, radius_y, top, segments) + [x_top, 0, 0],
    )


def _mirrored_panels(builder: ShapeBuilder, root: np.ndarray, tip: np.ndarray, half_span: float) -> None:
    """A wing-like panel to each side: the hull of the root points and the tip points shifted to +-half_span
    in y."""
    for side in (-1.0, 1.0):
        moved = tip.copy()
        moved[:, 1] += side * half_span
        builder.hull(root, moved)


def _box(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    """Cardboard-style box with varied proportions: plain, chamfered, or with a lid."""
    size = np.array([1.0, rng.uniform(0.3, 1.0), rng.uniform(0.15, 1.2)])
    style = rng.choice(["plain", "chamfered", "lid"])
    lo, hi = -size / 2 * np.array([1, 1, 0]), size / 2 * np.array([1, 1, 0]) + np.array([0, 0, size[2]])
    if style == "chamfered":
        builder.hull(bevelled_box_points(lo, hi, rng.uniform(0.03, 0.12) * size.min()))
    elif style == "lid":
        lid = rng.uniform(0.1, 0.25) * size[2]
        builder.hull(box_points(lo, hi - np.array([0, 0, lid])))
        grow = np.array([1, 1, 0]) * rng.uniform(0.01, 0.03)
        builder.hull(box_points(lo - grow + np.array([0, 0, size[2] - lid * 1.2]), hi + grow))
    else:
        builder.hull(box_points(lo, hi))


def _car(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    """Body, cabin and four wheels (sedan, hatchback, pickup, sports car or van); long axis x."""
    style = rng.choice(["sedan", "hatchback", "pickup", "sports", "van"])
    length, width = 1.0, rng.uniform(0.38, 0.48)
    wheel_r = rng.uniform(0.09, 0.12)
    wheel_w = rng.uniform(0.06, 0.09)
    clearance = wheel_r * rng.uniform(0.6, 0.9)
    body_h = rng.uniform(0.12, 0.18) * (0.8 if style == "sports" else 1.0)
    nose = rng.uniform(0.05, 0.12)
    bottom, top = clearance, clearance + body_h
    half_l, half_w = length / 2, width / 2
    builder.hull(
        box_points([-half_l, -half_w, bottom], [half_l, half_w, bottom + 0.5 * body_h]),
        box_points([-half_l + 0.03, -half_w, top - 0.01], [half_l - nose, half_w, top]),
    )
    cabin_h = rng.uniform(0.12, 0.18) * {"sports": 0.75, "van": 1.6}.get(str(style), 1.0)
    cabin_len = {"sedan": 0.5, "hatchback": 0.6, "pickup": 0.3, "sports": 0.4, "van": 0.8}[
        str(style)
    ] * length
    cabin_back = {"sedan": -0.25, "hatchback": -0.45, "pickup": -0.05, "sports": -0.3, "van": -0.49}[
        str(style)
    ]
    cabin_back *= length
    slope_front, slope_back = rng.uniform(0.08, 0.16), rng.uniform(0.03, 0.12)
    cw = half_w * rng.uniform(0.8, 0.92)
    _cabin(builder, cabin_back, cabin_back + cabin_len, cw, top, cabin_h, slope_back, slope_front)
    if style == "pickup":
        bed_wall = 0.02
        for y in (-half_w, half_w - bed_wall):
            builder.hull(box_points([-half_l + 0.02, y, top - 0.01], [cabin_back, y + bed_wall, top + 0.05]))
    wheel_x = half_l - wheel_r * rng.uniform(1.3, 1.8)
    segments = 14
    phase = np.pi / segments  # a flat facet at the bottom, so the car rests on four faces
    for x in (-wheel_x, wheel_x):
        for side in (-1.0, 1.0):
            y_in, y_out = side * (half_w - wheel_w * 0.6), side * (half_w + wheel_w * 0.4)
            ring = circle_points(wheel_r, wheel_r, 0.0, segments, phase - np.pi / 2)
            disc = np.stack([ring[:, 0] + x, np.zeros(segments), ring[:, 1] + wheel_r], axis=1)
            builder.hull(disc + [0, y_in, 0], disc + [0, y_out, 0])


def _airplane(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    """Fuselage with a flat belly strip, two wings, horizontal tail and a fin (airliner, prop or jet)."""
    style = rng.choice(["airliner", "prop", "jet"])
    length = 1.0
    radius = rng.uniform(0.05, 0.075) * (0.8 if style == "jet" else 1.0)
    stations = [
        (-0.5, 0.25, 0.8),
        (-0.38, 0.6, 0.35),
        (-0.22, 0.92, 0.0),
        (0.3, 1.0, 0.0),
        (0.42, 0.7, 0.15),
        (0.5, 0.2, 0.45),
    ]
    sections = []
    for x, scale, lift in stations:
        r = radius * scale
        zc = radius + lift * radius
        ring = circle_points(r, r, 0.0, 10)
        section = np.stack([np.full(10, x * length), ring[:, 0], ring[:, 1] + zc], axis=1)
        if lift == 0.0:  # flat belly strip under the mid fuselage: the plane rests on it
            section[:, 2] = np.maximum(section[:, 2], 0.25 * radius)
            belly = np.array([[x * length, -0.6 * r, 0.25 * radius], [x * length, 0.6 * r, 0.25 * radius]])
            section = np.concatenate([section, belly])
        sections.append(section)
    builder.hull(*sections)

    span = rng.uniform(0.8, 1.3) if style != "jet" else rng.uniform(0.55, 0.8)
    root_chord = rng.uniform(0.16, 0.24) * (1.6 if style == "jet" else 1.0)
    tip_chord = root_chord * (rng.uniform(0.3, 0.6) if style != "jet" else rng.uniform(0.1, 0.25))
    sweep = {
        "airliner": rng.uniform(0.1, 0.25),
        "prop": rng.uniform(-0.02, 0.04),
        "jet": rng.uniform(0.25, 0.4),
    }[str(style)]
    mount = {"airliner": 1.0, "prop": rng.choice([0.6, 1.6]), "jet": 0.9}[str(style)] * radius
    dihedral = rng.uniform(0.0, 0.08) if mount < radius else rng.uniform(-0.03, 0.02)
    thickness = radius * 0.35
    wing_x = rng.uniform(-0.05, 0.1)
    root = box_points(
        [wing_x - root_chord / 2, -0.01, mount], [wing_x + root_chord / 2, 0.01, mount + thickness]
    )
    tip_x = wing_x - sweep * span / 2
    tip = box_points(
        [tip_x - tip_chord / 2, -0.005, mount + dihedral * span / 2],
        [tip_x + tip_chord / 2, 0.005, mount + dihedral * span / 2 + thickness * 0.5],
    )
    _mirrored_panels(builder, root, tip, span / 2)
    tail_span = span * rng.uniform(0.3, 0.45)
    tail_chord = root_chord * rng.uniform(0.45, 0.7)
    tail_x = -0.5 * length + tail_chord * 0.6
    tail_z = radius * 1.4
    root = box_points(
        [tail_x - tail_chord / 2, -0.01, tail_z], [tail_x + tail_chord / 2, 0.01, tail_z + thickness * 0.6]
    )
    tip = box_points([tail_x - tail_chord * 0.6, -0.005, tail_z], [tail_x, 0.005, tail_z + thickness * 0.4])
    _mirrored_panels(builder, root, tip, tail_span / 2)
    fin_h = rng.uniform(0.12, 0.2)
    fin_root = box_points(
        [tail_x - tail_chord * 0.6, -thickness * 0.3, tail_z],
        [tail_x + tail_chord * 0.5, thickness * 0.3, tail_z + 0.01],
    )
    fin_tip = box_points(
        [tail_x - tail_chord * 0.7, -thickness * 0.2, tail_z + fin_h],
        [tail_x - tail_chord * 0.2, thickness * 0.2, tail_z + fin_h + 0.005],
    )
    builder.hull(fin_root, fin_tip)
    if style == "airliner":
        engine_r = radius * rng.uniform(0.3, 0.4)
        for side in (-1.0, 1.0):
            y = side * span * rng.uniform(0.15, 0.25)
            # hang the engine under the wing where it is at this span station (swept, tapered, dihedral)
            f = abs(y) / (span / 2)
            x_wing = wing_x + f * (-sweep * span / 2)
            chord = root_chord + f * (tip_chord - root_chord)
            zc = mount + f * dihedral * span / 2 - engine_r * 0.7
            zc = max(zc, 0.3 * radius + engine_r)  # clear of the table: the plane rests on its belly
            front = section_points([x_wing + chord * 0.55, y, zc], [1, 0, 0], engine_r, engine_r, 8)
            back = section_points([x_wing - chord * 0.3, y, zc], [1, 0, 0], engine_r * 0.8, engine_r * 0.8, 8)
            builder.hull(front, back)


def _stapler(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    """Base arm and top arm joined by a hinge block at the back, the top arm slightly open."""
    length = 1.0
    width = rng.uniform(0.18, 0.28)
    base_h = rng.uniform(0.05, 0.09)
    arm_h = rng.uniform(0.08, 0.14)
    gap = rng.uniform(0.02, 0.06)
    opening = np.radians(rng.uniform(0.0, 10.0))
    hinge_len = rng.uniform(0.12, 0.2)
    round_front = circle_points(width / 2, width / 2, 0.0, 10)
    front = np.concatenate(
        [round_front[round_front[:, 0] >= -1e-9] * [0.6, 1, 1] + [length / 2 - 0.6 * width / 2, 0, 0]]
    )
    base = np.concatenate(
        [
            front,
            front + [0, 0, base_h],
            box_points([-length / 2, -width / 2, 0], [-length / 2 + 0.01, width / 2, base_h]),
        ]
    )
    builder.hull(base)
    builder.hull(
        box_points(
            [-length / 2, -width * 0.45, base_h - 0.01],
            [-length / 2 + hinge_len, width * 0.45, base_h + gap + arm_h * 0.8],
        )
    )
    arm_w = width * rng.uniform(0.7, 0.9)
    arm_len = length * rng.uniform(0.85, 0.97)
    pivot = np.array([-length / 2 + hinge_len * 0.5, 0.0, base_h + gap])
    arm = np.concatenate(
        [
            box_points([0.0, -arm_w / 2, 0.0], [arm_len - arm_w / 2, arm_w / 2, arm_h * 0.6]),
            section_points([arm_len * 0.15, 0, arm_h * 0.6], [1, 0, 0], arm_w * 0.45, arm_h * 0.4, 10),
            section_points([arm_len * 0.85, 0, arm_h * 0.55], [1, 0, 0], arm_w * 0.4, arm_h * 0.35, 10),
            [[arm_len, 0.0, arm_h * 0.3]],
        ]
    )
    arm[:, 2] = np.maximum(arm[:, 2], 0.0)
    rot = np.array([[np.cos(opening), 0, -np.sin(opening)], [0, 1, 0], [np.sin(opening), 0, np.cos(opening)]])
    arm = arm @ rot.T + pivot + [-hinge_len * 0.5, 0, 0]
    builder.hull(arm)
    if rng.random() < 0.5:  # anvil plate on the base under the arm tip
        x0 = length / 2 - width * 0.9
        builder.hull(
            box_points([x0, -width * 0.3, base_h - 0.005], [x0 + width * 0.5, width * 0.3, base_h + 0.008])
        )


def _boat(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    """Pointed hull with a flat keel plus a cabin; motorboat, tug, sailboat or ship superstructure."""
    style = rng.choice(["motorboat", "tug", "sailboat", "ship"])
    length = 1.0
    beam = rng.uniform(0.28, 0.42) * (0.85 if style == "sailboat" else 1.0)
    depth = rng.uniform(0.1, 0.16)
    bow_start = rng.uniform(-0.05, 0.2)
    xs = np.linspace(-0.5, 0.5, 9)
    half = (
        np.where(xs <= bow_start, 1.0, 1.0 - np.clip((xs - bow_start) / (0.5 - bow_start), 0, 1) ** 1.6)
        * beam
        / 2
    )
    half = np.maximum(half, 0.004)
    transom = rng.uniform(0.75, 0.95)
    half[0] *= transom
    deck = np.concatenate(
        [np.stack([xs, half, np.full(9, depth)], 1), np.stack([xs, -half, np.full(9, depth)], 1)]
    )
    deck[deck[:, 0] >= 0.499, 2] += depth * rng.uniform(0.1, 0.3)  # raised bow
    keel_half = beam / 2 * rng.uniform(0.3, 0.55)
    keel = box_points([-0.5 * length * 0.85, -keel_half, 0.0], [0.5 * length * 0.55, keel_half, 0.001])
    builder.hull(deck, keel)
    cabin_len = rng.uniform(0.2, 0.4)
    cabin_x = rng.uniform(-0.3, 0.05)
    cabin_h = rng.uniform(0.08, 0.16)
    cw = beam / 2 * rng.uniform(0.55, 0.8)
    slope = rng.uniform(0.02, 0.1)
    _cabin(builder, cabin_x - cabin_len / 2, cabin_x + cabin_len / 2, cw, depth, cabin_h, 0.0, slope)
    top = depth + cabin_h
    if style == "tug":
        r = cw * rng.uniform(0.3, 0.45)
        funnel_x = (cabin_x - cabin_len * 0.1, cabin_x - cabin_len * 0.2)
        _column(builder, r, r, top - 0.01, top + rng.uniform(0.08, 0.14), *funnel_x, 10)
    elif style == "sailboat":
        r = 0.008
        mast_h = rng.uniform(0.35, 0.6)
        mast_x = cabin_x + cabin_len * 0.3
        _column(builder, r, r, depth - 0.01, depth + mast_h, mast_x, mast_x, 6)
    elif style == "ship":
        upper_len = cabin_len * rng.uniform(0.5, 0.8)
        builder.hull(
            box_points(
                [cabin_x - upper_len / 2, -cw * 0.8, top - 0.01],
                [cabin_x + upper_len / 2, cw * 0.8, top + cabin_h * 0.7],
            )
        )
        r = cw * 0.3
        chimney_x = (cabin_x - cabin_len * 0.6, cabin_x - cabin_len * 0.65)
        _column(builder, r, r * 0.8, top - 0.01, top + cabin_h * 1.2, *chimney_x, 10)


def _segment(builder: ShapeBuilder, a: np.ndarray, b: np.ndarray, ra: float, rb: float) -> None:
    """A tapered limb from a to b with end radii ra, rb (hull of two low-poly spheres)."""
    builder.hull(
        ellipsoid_points(a, [ra] * 3, rings=2, segments=8), ellipsoid_points(b, [rb] * 3, rings=2, segments=8)
    )


def _dinosaur(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    """Body, legs with flat feet, neck, head and tail: sauropod, theropod, stegosaur or ceratopsian."""
    style = str(rng.choice(["sauropod", "theropod", "stegosaur", "ceratopsian"]))
    body_len = rng.uniform(0.35, 0.5)
    body_r = body_len * rng.uniform(0.3, 0.4)
    leg_len = {"sauropod": 0.28, "theropod": 0.3, "stegosaur": 0.16, "ceratopsian": 0.14}[style]
    leg_len *= rng.uniform(0.85, 1.15)
    body_z = leg_len + body_r * 0.6
    body_c = np.array([0.0, 0.0, body_z])
    builder.hull(ellipsoid_points(body_c, [body_len / 2, body_r * 0.9, body_r], rings=4, segments=10))
    # neck and head (front is +x)
    if style == "sauropod":
        neck = [
            body_c + [body_len * 0.4, 0, body_r * 0.3],
            body_c + [body_len * 0.8, 0, body_r * 1.6],
            body_c + [body_len * 1.0, 0, body_r * 2.6 * rng.uniform(0.8, 1.2)],
        ]
        radii = [body_r * 0.45, body_r * 0.3, body_r * 0.2]
        head_r = np.array([body_r * 0.35, body_r * 0.2, body_r * 0.18])
    elif style == "theropod":
        neck = [body_c + [body_len * 0.4, 0, body_r * 0.4], body_c + [body_len * 0.6, 0, body_r * 1.3]]
        radii = [body_r * 0.5, body_r * 0.4]
        head_r = np.array([body_r * 0.75, body_r * 0.35, body_r * 0.4])
    else:
        neck = [body_c + [body_len * 0.45, 0, 0.0], body_c + [body_len * 0.65, 0, -body_r * 0.2]]
        radii = [body_r * 0.5, body_r * 0.4]
        head_r = np.array([body_r * 0.45, body_r * 0.3, body_r * 0.3]) * (
            1.4 if style == "ceratopsian" else 1
        )
    for a, b, ra, rb in zip(neck[:-1], neck[1:], radii[:-1], radii[1:], strict=True):
        _segment(builder, a, b, ra, rb)
    head_c = neck[-1] + [head_r[0] * 0.7, 0, 0]
    builder.hull(ellipsoid_points(head_c, head_r, rings=3, segments=8))
    if style == "ceratopsian":  # frill and horns
        frill = section_points(
            head_c - [head_r[0] * 0.5, 0, -head_r[2] * 0.3],
            [1, 0.0, -0.4],
            head_r[1] * 2.2,
            head_r[2] * 1.8,
            10,
        )
        builder.hull(frill, frill + [-0.01, 0, 0])
        for y in (-head_r[1] * 0.5, head_r[1] * 0.5):
            base = head_c + [head_r[0] * 0.2, y, head_r[2] * 0.6]
            builder.hull(
                ellipsoid_points(base, [head_r[2] * 0.25] * 3, rings=1, segments=6),
                [base + [head_r[0] * 0.9, 0, head_r[2] * 0.9]],
            )
    # tail: sweeps back and slightly down, tapering
    tail_len = body_len * {"sauropod": 1.4, "theropod": 1.2, "stegosaur": 1.0, "ceratopsian": 0.7}[style]
    tail = [
        body_c + [-body_len * 0.4, 0, 0.0],
        body_c + [-body_len * 0.4 - tail_len * 0.5, 0, -body_r * 0.25],
        body_c + [-body_len * 0.4 - tail_len, 0, -body_r * 0.35],
    ]
    tail_r = [body_r * 0.55, body_r * 0.3, body_r * 0.08]
    for a, b, ra, rb in zip(tail[:-1], tail[1:], tail_r[:-1], tail_r[1:], strict=True):
        _segment(builder, a, b, ra, rb)
    if style == "stegosaur":
        for k, x in enumerate(np.linspace(-body_len * 0.4, body_len * 0.3, 5)):
            h = body_r * (0.5 + 0.3 * np.sin(np.pi * (k + 0.5) / 5))
            # plate roots sink into the body surface at this x
            z_top = body_z + body_r * np.sqrt(max(0.0, 1.0 - (2 * x / body_len) ** 2))
            builder.hull(
                box_points([x - h * 0.4, -0.006, z_top - 0.3 * body_r], [x + h * 0.4, 0.006, z_top]),
                np.array([[x, 0, z_top + h]]),
            )
    # legs under the centre of mass so the animal stands in the identity pose
    com_x = builder.centroid_estimate()[0]
    leg_r = body_r * {"sauropod": 0.3, "theropod": 0.25, "stegosaur": 0.28, "ceratopsian": 0.28}[style]
    foot_len, foot_h = leg_r * 2.6, leg_r * 0.5
    if style == "theropod":
        spread, xs = body_r * 0.5, [com_x]
        foot_len *= 1.8
    else:
        spread = body_r * 0.55
        xs = [com_x - body_len * 0.3, com_x + body_len * 0.3]
    for x in xs:
        for y in (-spread, spread):
            hip = np.array([x, y, body_z - body_r * 0.2])
            foot = np.array([x, y, max(foot_h, leg_r * 0.85)])  # keep the limb's end above the sole
            _segment(builder, hip, foot, leg_r, leg_r * 0.85)
            builder.hull(
                box_points([x - foot_len / 2, y - leg_r, 0.0], [x + foot_len / 2, y + leg_r, foot_h])
            )
    if style == "theropod":  # small arms
        for y in (-body_r * 0.5, body_r * 0.5):
            shoulder = body_c + [body_len * 0.35, y, -body_r * 0.2]
            _segment(
                builder, shoulder, shoulder + [body_r * 0.4, 0, -body_r * 0.5], body_r * 0.12, body_r * 0.08
            )


def _block(rng: np.random.Generator, builder: ShapeBuilder) -> None:
    builder.hull(box_points([-0.5, -0.5, 0.0], [0.5, 0.5, 1.0]))


_GENERATORS: dict[str, Callable[[np.random.Generator, ShapeBuilder], None]] = {
    "airplane": _airplane,
    "boat": _boat,
    "bottle": _bottle,
    "bowl": _bowl,
    "box": _box,
    "car": _car,
    "dinosaur": _dinosaur,
    "mug": _mug,
    "stapler": _stapler,
    "wine_glass": _wine_glass,
    "task_bottle": _bottle,
    "coaster": _coaster,
    "block": _block,
}


def generate(category: str, index: int, seed: int = 0) -> ObjectModel:
    """Generate instance `index` of `category`, deterministically from (category, index, seed).

    Returns an ObjectModel named `<category>_<index>` with a watertight mesh in the model frame [m] and its
    convex parts (each <= 64 vertices). Raises GppError for an unknown category.
    """
    if category not in CATEGORIES:
        raise unknown_name("category", category, list(CATEGORIES))
    if index < 0:
        raise ValueError(f"index must be >= 0, got {index}")
    vertices, faces, parts = _generate_arrays(category, int(index), int(seed))
    return ObjectModel(
        name=f"{category}_{index}",
        category=category,
        mesh=trimesh.Trimesh(vertices.copy(), faces.astype(np.int64), process=False),
        source=None,
        convex_parts=tuple(trimesh.Trimesh(v.copy(), f.astype(np.int64), process=False) for v, f in parts),
    )


@functools.lru_cache(maxsize=2048)
def _generate_arrays(
    category: str, index: int, seed: int
) -> tuple[np.ndarray, np.ndarray, tuple[tuple[np.ndarray, np.ndarray], ...]]:
    """(vertices, faces, ((part vertices, part faces), ...)) of one instance; cached, callers copy them."""
    rng = _rng(category, index, seed)
    lo, hi = CATEGORIES[category]
    size = rng.uniform(lo, hi)
    builder = ShapeBuilder()
    _GENERATORS[category](rng, builder)
    if category == "block":
        edges = rng.uniform(lo, hi, size=3)
        mesh, parts = builder.build(lambda extents: edges / extents)
    elif category == "coaster":
        target = np.array([size, size, rng.uniform(*COASTER_HEIGHT)])
        mesh, parts = builder.build(lambda extents: target / extents)
    elif category == "task_bottle":
        # height `size`; widths follow the bottle's proportions, clipped to the task's width limits
        def bottle_scale(extents: np.ndarray) -> np.ndarray:
            widths = np.clip(extents[:2] * size / extents[2], *TASK_BOTTLE_WIDTH)
            return np.append(widths, size) / extents

        mesh, parts = builder.build(bottle_scale)
    else:
        mesh, parts = builder.build(lambda extents: size / extents.max())
    return (
        np.asarray(mesh.vertices, dtype=np.float64),
        np.asarray(mesh.faces, dtype=np.int32),
        tuple((np.asarray(p.vertices, dtype=np.float64), np.asarray(p.faces, dtype=np.int32)) for p in parts),
    )
