"""Task layouts of the workcell and the MJCF world built from a layout and its objects.

A layout names how many objects a task drops and which static fixtures it has (the packing box, the
bottles task's coasters). `build_world` turns a list of ObjectModels and fixtures into one MjModel: a table
plane at TABLE_Z, one free body per object (body frame = the object's model frame, so qpos holds
world_from_obj directly) with its convex parts as mesh geoms, and static fixtures on the world body.

Collision bits (contype / conaffinity; MuJoCo collides two geoms iff ct1 & ca2 or ct2 & ca1):
objects ct=1 ca=1 (collide with objects and fixtures), fixtures ct=2 ca=1 (collide with objects only, never
with each other). The robot helper should give its links ct=4 ca=1 (collide with objects, not fixtures)
or pass its own bits in `extra_bodies`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np
import trimesh

from gpp import frames
from gpp.errors import GppError, unknown_name
from gpp.objects.model import ObjectModel
from gpp.transforms import np_matrix_to_quat

OBJECT_CONTYPE, OBJECT_CONAFFINITY = 1, 1
FIXTURE_CONTYPE, FIXTURE_CONAFFINITY = 2, 1
COLLISION_SHAPES = ("auto", "parts", "hull")
TABLE_HALF_EXTENT = (0.75, 0.75)  # m, x and y half size of the table top, centred at the world origin


# ----------------------------------------------------------------------------------------------- fixtures


@dataclasses.dataclass(frozen=True)
class Fixture:
    """A static body of the workcell (world frame, axis aligned).

    shape "box": size = half extents (x, y, z) [m]; shape "cylinder": size = (radius, half height) [m],
    axis along world z. pos = centre [m], world frame.
    """

    name: str
    shape: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]

    def __post_init__(self) -> None:
        if self.shape not in ("box", "cylinder"):
            raise GppError(
                f"fixture {self.name!r}: unknown shape {self.shape!r}; valid shapes: box, cylinder"
            )
        if len(self.size) != (3 if self.shape == "box" else 2) or min(self.size) <= 0:
            raise GppError(f"fixture {self.name!r}: bad size {self.size!r} for shape {self.shape!r}")

    def mesh(self) -> trimesh.Trimesh:
        """Triangle mesh of the fixture in the world frame (for the depth sensor)."""
        if self.shape == "box":
            mesh = trimesh.creation.box(extents=2.0 * np.asarray(self.size))
        else:
            mesh = trimesh.creation.cylinder(radius=self.size[0], height=2.0 * self.size[1], sections=48)
        mesh.apply_translation(self.pos)
        return mesh

    def to_json(self) -> dict:
        return {"name": self.name, "shape": self.shape, "size": list(self.size), "pos": list(self.pos)}

    @staticmethod
    def from_json(data: dict) -> Fixture:
        try:
            return Fixture(
                str(data["name"]),
                str(data["shape"]),
                tuple(float(v) for v in data["size"]),
                tuple(float(v) for v in data["pos"]),
            )  # type: ignore[arg-type]
        except (KeyError, TypeError, ValueError) as error:
            raise GppError(f"malformed fixture entry {data!r}: {error}") from error


def packing_box_fixtures() -> tuple[Fixture, ...]:
    """Floor and four walls of the packing box (interior 0.30 x 0.30 x 0.15, walls 0.01; DESIGN.md)."""
    (cx, cy), (ix, iy, iz), wall = frames.PACKING_BOX_XY, frames.PACKING_BOX_INTERIOR, frames.PACKING_BOX_WALL
    z0 = frames.TABLE_Z
    floor_top = z0 + wall
    wall_z = floor_top + iz / 2.0
    ox, oy = ix / 2.0 + wall, iy / 2.0 + wall  # outer half extents
    return (
        Fixture("box_floor", "box", (ox, oy, wall / 2.0), (cx, cy, z0 + wall / 2.0)),
        Fixture("box_wall_xneg", "box", (wall / 2.0, oy, iz / 2.0), (cx - ix / 2.0 - wall / 2.0, cy, wall_z)),
        Fixture("box_wall_xpos", "box", (wall / 2.0, oy, iz / 2.0), (cx + ix / 2.0 + wall / 2.0, cy, wall_z)),
        Fixture(
            "box_wall_yneg", "box", (ix / 2.0, wall / 2.0, iz / 2.0), (cx, cy - iy / 2.0 - wall / 2.0, wall_z)
        ),
        Fixture(
            "box_wall_ypos", "box", (ix / 2.0, wall / 2.0, iz / 2.0), (cx, cy + iy / 2.0 + wall / 2.0, wall_z)
        ),
    )


def sample_coasters(rng: np.random.Generator, n: int = 2, max_tries: int = 1000) -> tuple[Fixture, ...]:
    """n coasters lying on the table over the workspace, not overlapping each other.

    Diameter U(0.08, 0.12) m, height U(0.005, 0.020) m (DESIGN.md, bottles task). Centres are kept inside
    the workspace so the camera sees the whole coaster.
    """
    coasters: list[Fixture] = []
    for _ in range(max_tries):
        if len(coasters) == n:
            break
        radius = rng.uniform(0.08, 0.12) / 2.0
        half_height = rng.uniform(0.005, 0.020) / 2.0
        x = rng.uniform(frames.WORKSPACE_X[0] + radius, frames.WORKSPACE_X[1] - radius)
        y = rng.uniform(frames.WORKSPACE_Y[0] + radius, frames.WORKSPACE_Y[1] - radius)
        if all(np.hypot(x - c.pos[0], y - c.pos[1]) > radius + c.size[0] + 0.01 for c in coasters):
            pos = (float(x), float(y), frames.TABLE_Z + half_height)
            coasters.append(Fixture(f"coaster_{len(coasters)}", "cylinder", (radius, half_height), pos))
    if len(coasters) < n:
        raise GppError(f"could not place {n} coasters in the workspace without overlap")
    return tuple(coasters)


# ----------------------------------------------------------------------------------------------- layouts


@dataclasses.dataclass(frozen=True)
class TaskLayout:
    """What a task puts in the workcell.

    n_objects: objects dropped over the workspace. object_kind: where `make_scenes` takes objects from by
    default ("split": a category split such as test1; "bottle" / "block": the task's own generators).
    packing_box: the box fixture is present. n_coasters: coasters sampled per scene (static fixtures).
    view_centres_xy: points on the table the depth camera looks down at, one view each [m], world frame.
    """

    name: str
    n_objects: int
    object_kind: str = "split"
    packing_box: bool = False
    n_coasters: int = 0
    view_centres_xy: tuple[tuple[float, float], ...] = ((0.39, 0.0),)

    def static_fixtures(self) -> tuple[Fixture, ...]:
        """Fixtures that are the same in every scene of the task (the packing box)."""
        return packing_box_fixtures() if self.packing_box else ()

    def sample_fixtures(self, rng: np.random.Generator) -> tuple[Fixture, ...]:
        """All fixtures of one scene: static ones plus the sampled coasters."""
        coasters = sample_coasters(rng, self.n_coasters) if self.n_coasters else ()
        return self.static_fixtures() + coasters


_WORKSPACE_CENTRE = (
    (frames.WORKSPACE_X[0] + frames.WORKSPACE_X[1]) / 2.0,
    (frames.WORKSPACE_Y[0] + frames.WORKSPACE_Y[1]) / 2.0,
)

TASK_LAYOUTS: dict[str, TaskLayout] = {
    "canonical": TaskLayout("canonical", n_objects=5, view_centres_xy=(_WORKSPACE_CENTRE,)),
    "packing": TaskLayout(
        "packing", n_objects=6, packing_box=True, view_centres_xy=(_WORKSPACE_CENTRE, frames.PACKING_BOX_XY)
    ),
    "bottles": TaskLayout(
        "bottles", n_objects=2, object_kind="bottle", n_coasters=2, view_centres_xy=(_WORKSPACE_CENTRE,)
    ),
    "blocks": TaskLayout("blocks", n_objects=5, object_kind="block", view_centres_xy=(_WORKSPACE_CENTRE,)),
}


def task_layout(task: str) -> TaskLayout:
    """The layout registered under `task`; unknown names raise GppError listing the valid ones."""
    if task not in TASK_LAYOUTS:
        raise unknown_name("task", task, list(TASK_LAYOUTS))
    return TASK_LAYOUTS[task]


# ----------------------------------------------------------------------------------------------- MJCF


@dataclasses.dataclass(frozen=True)
class WorldConfig:
    """Physical and solver settings of the MJCF world.

    Defaults are chosen for fast, stable settling of small (2-22 cm) rigid objects with both backends:
    a 4 ms implicit-fast step, Newton with few iterations, pyramidal cones, condim 3 (no rolling friction:
    it doubles the constraint rows and MJX cost).
    """

    timestep: float = 0.004  # s
    integrator: str = "implicitfast"
    solver: str = "Newton"
    iterations: int = 6  # Newton converges in a few; MJX cost is linear in this
    ls_iterations: int = 6
    cone: str = "pyramidal"
    density: float = 400.0  # kg/m^3 of the full mesh; light, hollow household objects
    min_mass: float = 0.01  # kg
    max_mass: float = 1.0  # kg
    friction: tuple[float, float, float] = (0.8, 0.005, 0.0001)  # sliding, torsional, rolling
    condim: int = 3
    joint_damping: float = 0.002  # N s/m on every free dof: bleeds off slow rolling so scenes come to rest
    max_hull_vertices: int = 64  # MuJoCo maxhullvert per part (DESIGN.md: <= 64 vertices per hull)
    # "parts": the convex decomposition; "hull": one simplified convex hull per object (MJX pays per geom
    # pair: 6 decomposed household objects make ~900 mesh pairs, 6 hulls 21); "auto": parts here, and
    # gpp.sim.scenes picks hull when the physics backend is MJX
    collision_shape: str = "auto"
    # Fixtures collide only if their footprint overlaps this (x_min, x_max, y_min, y_max) [m] region
    # (None: all). Settling over the workspace never touches the packing box, and MJX pays for every pair.
    fixture_region: tuple[float, float, float, float] | None = None
    # MJX: keep at most this many contacts per step, the most penetrating ones (MJX's top-k on distance);
    # -1: all; 0: auto (`auto_contact_cap`: CONTACTS_PER_OBJECT per object in a world of objects on the table)
    max_contact_points: int = 0
    max_geom_pairs: int = -1  # MJX: collide at most this many pairs per function group (-1: all)

    def __post_init__(self) -> None:
        if self.max_hull_vertices < 4:
            raise GppError("max_hull_vertices must be >= 4")
        if self.timestep <= 0:
            raise GppError("timestep must be positive")
        if self.collision_shape not in COLLISION_SHAPES:
            raise unknown_name("collision shape", self.collision_shape, COLLISION_SHAPES)
        if self.max_contact_points < -1 or self.max_geom_pairs < -1:
            raise GppError(
                "max_contact_points and max_geom_pairs must be -1 (all), 0 (max_contact_points: auto) or "
                f"positive, got {self.max_contact_points} and {self.max_geom_pairs}"
            )


@dataclasses.dataclass(frozen=True)
class World:
    """A compiled world and where its objects live in the state vectors.

    object_qpos_adr[i]: index of object i's free joint in qpos (7 values: position, quaternion w x y z).
    object_qvel_adr[i]: index of its 6 velocities in qvel (linear world frame, angular body frame).
    """

    model: mujoco.MjModel
    xml: str
    object_body_ids: tuple[int, ...]
    object_qpos_adr: tuple[int, ...]
    object_qvel_adr: tuple[int, ...]
    fixtures: tuple[Fixture, ...]

    @property
    def n_objects(self) -> int:
        return len(self.object_body_ids)

    def qpos_from_poses(self, world_from_obj: np.ndarray, qpos0: np.ndarray | None = None) -> np.ndarray:
        """(n,4,4) object poses -> (nq,) qpos, other joints from `qpos0` (default the model's qpos0)."""
        qpos = np.array(self.model.qpos0 if qpos0 is None else qpos0, dtype=np.float64)
        for adr, pose in zip(self.object_qpos_adr, world_from_obj, strict=True):
            qpos[adr : adr + 3] = pose[:3, 3]
            qpos[adr + 3 : adr + 7] = np_matrix_to_quat(pose[:3, :3])
        return qpos

    def poses_from_qpos(self, qpos: np.ndarray) -> np.ndarray:
        """(..., nq) qpos -> (..., n, 4, 4) world_from_obj float64."""
        qpos = np.asarray(qpos, dtype=np.float64)
        adr = np.asarray(self.object_qpos_adr)
        pos = np.stack([qpos[..., a : a + 3] for a in adr], axis=-2)
        quat = np.stack([qpos[..., a + 3 : a + 7] for a in adr], axis=-2)
        quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
        w, x, y, z = (quat[..., k] for k in range(4))
        rot = np.stack(
            [
                np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
                np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
                np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
            ],
            axis=-2,
        )
        out = np.zeros(qpos.shape[:-1] + (len(adr), 4, 4))
        out[..., :3, :3] = rot
        out[..., :3, 3] = pos
        out[..., 3, 3] = 1.0
        return out

    def object_speeds(self, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(..., nv) qvel -> (linear [m/s], angular [rad/s]) speeds, each (..., n)."""
        qvel = np.asarray(qvel)
        lin = np.stack([np.linalg.norm(qvel[..., a : a + 3], axis=-1) for a in self.object_qvel_adr], axis=-1)
        ang = np.stack(
            [np.linalg.norm(qvel[..., a + 3 : a + 6], axis=-1) for a in self.object_qvel_adr], axis=-1
        )
        return lin, ang


def _fmt(values: Sequence[float] | np.ndarray) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.ravel(values))


def object_inertia(obj: ObjectModel, config: WorldConfig) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], centre of mass (3,) and inertia tensor (3,3) about it, model frame, from the full mesh.

    Uses the watertight mesh at `config.density`, falls back to its convex hull when the mesh has no
    positive volume, and rescales into [min_mass, max_mass] (inertia scales with the mass).
    """
    mesh = obj.mesh
    if not (mesh.is_volume and mesh.volume > 1e-9):
        mesh = mesh.convex_hull
    volume = max(float(mesh.volume), 1e-9)
    mass = float(np.clip(config.density * volume, config.min_mass, config.max_mass))
    com = np.asarray(mesh.center_mass, dtype=np.float64)
    inertia = np.asarray(mesh.moment_inertia, dtype=np.float64) * (mass / volume)  # trimesh: unit density
    inertia = 0.5 * (inertia + inertia.T)
    # keep the tensor physical (positive, triangle inequality) for thin parts
    eig, vec = np.linalg.eigh(inertia)
    floor = 1e-9 + 1e-3 * eig.max()
    eig = np.maximum(eig, floor)
    return mass, com, (vec * eig) @ vec.T


def _parts(obj: ObjectModel, max_vertices: int) -> tuple[trimesh.Trimesh, ...]:
    """Convex parts for collision: gpp.objects.convex_parts (the generator's parts or a cached CoACD run)."""
    from gpp.objects import convex_parts

    return tuple(convex_parts(obj, max_vertices=max_vertices))


def _object_body(index: int, obj: ObjectModel, config: WorldConfig) -> tuple[str, str]:
    """(asset xml, body xml) of object `index` at the origin."""
    mass, com, inertia = object_inertia(obj, config)
    assets, geoms = [], []
    if config.collision_shape == "hull":  # "auto" means parts unless the caller resolved it
        from gpp.objects.hulls import hull_mesh, simplify_hull_points

        parts: tuple[trimesh.Trimesh, ...] = (
            hull_mesh(simplify_hull_points(obj.mesh.vertices, config.max_hull_vertices)),
        )
    else:
        parts = _parts(obj, config.max_hull_vertices)
    for k, part in enumerate(parts):
        hull = part.convex_hull if len(part.vertices) > 3 else part
        if hull.volume < 1e-10:  # flat sliver: MuJoCo cannot compile it; the neighbours cover it
            continue
        name = f"obj{index}_part{k}"
        assets.append(
            f'<mesh name="{name}" vertex="{_fmt(hull.vertices)}" maxhullvert="{config.max_hull_vertices}"/>'
        )
        geoms.append(
            f'<geom name="{name}" type="mesh" mesh="{name}" contype="{OBJECT_CONTYPE}" '
            f'conaffinity="{OBJECT_CONAFFINITY}" condim="{config.condim}" friction="{_fmt(config.friction)}" '
            f'material="gpp_default" group="2"/>'
        )
    if not geoms:
        raise GppError(f"object {obj.name!r} has no convex part with volume; cannot simulate it")
    full = (
        f"{inertia[0, 0]:.9g} {inertia[1, 1]:.9g} {inertia[2, 2]:.9g} {inertia[0, 1]:.9g} "
        f"{inertia[0, 2]:.9g} {inertia[1, 2]:.9g}"
    )
    body = (
        f'<body name="obj{index}" pos="0 0 0">'
        f'<freejoint name="obj{index}_joint"/>'
        f'<inertial pos="{_fmt(com)}" mass="{mass:.9g}" fullinertia="{full}"/>' + "".join(geoms) + "</body>"
    )
    return "".join(assets), body


def _fixture_collides(fixture: Fixture, region: tuple[float, float, float, float] | None) -> bool:
    if region is None:
        return True
    half = fixture.size[:2] if fixture.shape == "box" else (fixture.size[0], fixture.size[0])
    x, y = fixture.pos[0], fixture.pos[1]
    return (
        x + half[0] >= region[0]
        and x - half[0] <= region[1]
        and y + half[1] >= region[2]
        and (y - half[1] <= region[3])
    )


def _fixture_geom(fixture: Fixture, config: WorldConfig) -> str:
    kind = "box" if fixture.shape == "box" else "cylinder"
    collides = _fixture_collides(fixture, config.fixture_region)
    contype, conaffinity = (FIXTURE_CONTYPE, FIXTURE_CONAFFINITY) if collides else (0, 0)
    return (
        f'<geom name="{fixture.name}" type="{kind}" size="{_fmt(fixture.size)}" pos="{_fmt(fixture.pos)}" '
        f'contype="{contype}" conaffinity="{conaffinity}" friction="{_fmt(config.friction)}" '
        'material="gpp_default" group="1"/>'
    )


# MJX's contact budget per free object for `WorldConfig.max_contact_points = 0`. MJX computes every pair's
# contact slots each step (4 per hull pair and per hull on the table: 84 for the 6-object packing scene) and
# the solver carries them all; C MuJoCo only the touching ones. Measured (fifteenth session, packing scene,
# 8-vertex hulls, from the drop to rest): at most 28 penetrating contacts in MJX (16 scenes x 600 steps) and
# 25 in C MuJoCo (64 x 1000), i.e. under 5 per object, so 6 per object keeps every touching contact there
# while the solver carries 36 instead of 84: 1.32x on the 2-core CPU (batch 32) and 1.28x on an H100 (batch
# 4096: 5.13e5 against 4.00e5 env-steps/s), moving objects no more than a 1 um nudge of the drop does
# (docs/sim.md).
CONTACTS_PER_OBJECT = 6


def auto_contact_cap(
    n_objects: int, fixtures: Sequence[Fixture], config: WorldConfig, extra_geoms: bool = False
) -> int:
    """The MJX contact cap of `max_contact_points = 0`: CONTACTS_PER_OBJECT x n_objects for a world of
    objects on the table; -1 (no cap) when a fixture collides or extra bodies (a robot) are added, whose
    contact counts were not measured. C MuJoCo ignores the cap (it has no fixed contact slots)."""
    if extra_geoms or any(_fixture_collides(f, config.fixture_region) for f in fixtures):
        return -1
    return CONTACTS_PER_OBJECT * max(int(n_objects), 1)


def contact_cap(model: mujoco.MjModel) -> int:
    """The MJX contact cap compiled into a world's model (its `max_contact_points` numeric; -1: none)."""
    for index in range(model.nnumeric):
        if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_NUMERIC, index) == "max_contact_points":
            return int(model.numeric_data[model.numeric_adr[index]])
    return -1


def world_xml(
    objects: Sequence[ObjectModel],
    fixtures: Sequence[Fixture] = (),
    config: WorldConfig = WorldConfig(),
    extra_assets: str = "",
    extra_bodies: str = "",
) -> str:
    """The MJCF text of the world (see `build_world`)."""
    assets, bodies = [], []
    for index, obj in enumerate(objects):
        asset, body = _object_body(index, obj, config)
        assets.append(asset)
        bodies.append(body)
    numeric = ""
    cap = config.max_contact_points
    if cap == 0:
        cap = auto_contact_cap(len(objects), fixtures, config, bool(extra_assets or extra_bodies))
    if cap > 0:
        numeric += f'<numeric name="max_contact_points" data="{cap}"/>'
    if config.max_geom_pairs > 0:
        numeric += f'<numeric name="max_geom_pairs" data="{config.max_geom_pairs}"/>'
    tx, ty = TABLE_HALF_EXTENT
    return (
        '<mujoco model="gpp_world">'
        '<compiler angle="radian" inertiafromgeom="false" autolimits="true"/>'
        f'<option timestep="{config.timestep}" integrator="{config.integrator}" solver="{config.solver}" '
        f'iterations="{config.iterations}" ls_iterations="{config.ls_iterations}" cone="{config.cone}">'
        '<flag eulerdamp="disable"/></option>'
        f'<default><joint damping="{config.joint_damping}"/></default>'
        f"<custom>{numeric}</custom>"
        '<asset><material name="gpp_default" rgba="0.7 0.7 0.7 1"/>'
        + "".join(assets)
        + extra_assets
        + "</asset><worldbody>"
        f'<geom name="table" type="plane" size="{tx} {ty} 0.01" pos="0 0 {frames.TABLE_Z}" '
        f'contype="{FIXTURE_CONTYPE}" conaffinity="{FIXTURE_CONAFFINITY}" friction="{_fmt(config.friction)}" '
        'material="gpp_default" group="1"/>'
        + "".join(_fixture_geom(f, config) for f in fixtures)
        + "".join(bodies)
        + extra_bodies
        + "</worldbody></mujoco>"
    )


def build_world(
    objects: Sequence[ObjectModel],
    fixtures: Sequence[Fixture] = (),
    config: WorldConfig = WorldConfig(),
    extra_assets: str = "",
    extra_bodies: str = "",
) -> World:
    """Compile the world of `objects` (free bodies at the origin) and static `fixtures`.

    extra_assets / extra_bodies: MJCF snippets inserted into <asset> and <worldbody> (the robot arm).
    Object i is body "obj{i}" with free joint "obj{i}_joint"; its pose is set through qpos.
    """
    if not objects:
        raise GppError("a world needs at least one object")
    xml = world_xml(objects, fixtures, config, extra_assets, extra_bodies)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as error:
        raise GppError(f"MuJoCo could not compile the world: {error}") from error
    body_ids, qpos_adr, qvel_adr = [], [], []
    for index in range(len(objects)):
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obj{index}")
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"obj{index}_joint")
        body_ids.append(int(body))
        qpos_adr.append(int(model.jnt_qposadr[joint]))
        qvel_adr.append(int(model.jnt_dofadr[joint]))
    return World(model, xml, tuple(body_ids), tuple(qpos_adr), tuple(qvel_adr), tuple(fixtures))
