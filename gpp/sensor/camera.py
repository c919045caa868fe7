"""The simulated depth camera of DESIGN.md: world-frame clouds of visible surfaces, object ids, normals.

A pinhole camera (128 x 128 px, focal 220 px, principal point 64) 0.70 m above the table looks straight
down at each of the task's view centres (the workspace; packing adds the box, blocks the row). Each
pixel-centre ray returns its first hit among the scene's triangles: the objects' full meshes (id = object
index) and the fixtures (id -1); points within 5 mm of the table are removed (the table itself is never
returned).

The batched kernel is exact ray casting organised like a rasteriser: every triangle tests the rays of a
fixed S x S pixel window around its projection (meshes are pre-subdivided so that every triangle fits its
window; overflow is detected and the scene re-rendered with the reference), and a scatter-min keeps the
nearest hit per pixel. `method="bruteforce"` tests every ray against every triangle (what mjx.ray does for
meshes) and is kept for the benchmark. `reference_clouds` is the trimesh/embree ray caster used in tests.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import trimesh

from gpp import frames
from gpp.errors import unknown_name
from gpp.sim.world import task_layout

FIXTURE_ID = -1  # ground-truth id of table, box and coaster points
_PAD_ID = -2  # padding triangles; never hit
METHODS = ("raster", "bruteforce")
BACKENDS = ("auto", "jax", "embree")
# Views a task gets besides its layout's (gpp.sim.world.TaskLayout.view_centres_xy), centres on the table [m].
# Blocks: the row (gpp.tasks.blocks: x in [-0.48, -0.30], from y = -0.18 along +y) lies outside the workspace
# view, and blocks placed there must be seen, as obstacles and as the row's end. A view centred on the row
# area covers +-0.183 m at the height of the tallest standing block (0.07 m): (0.70 - 0.07) * 64 / 220.
EXTRA_VIEW_CENTRES_XY: dict[str, tuple[tuple[float, float], ...]] = {"blocks": ((-0.39, 0.0),)}


@dataclasses.dataclass(frozen=True)
class NoiseConfig:
    """Optional sensor noise (all zero = exact). Angles in degrees (config), radians in code.

    depth_sigma: Gaussian depth noise along the ray [m]; depth_sigma_quadratic adds sigma * depth^2
    (structured-light sensors) [1/m]. dropout: probability that a pixel returns nothing.
    normal_sigma_deg: Gaussian perturbation of the normals [deg].
    """

    depth_sigma: float = 0.0
    depth_sigma_quadratic: float = 0.0
    dropout: float = 0.0
    normal_sigma_deg: float = 0.0

    @property
    def active(self) -> bool:
        return bool(self.depth_sigma or self.depth_sigma_quadratic or self.dropout or self.normal_sigma_deg)


@dataclasses.dataclass(frozen=True)
class CameraConfig:
    """Camera intrinsics, placement and rendering settings (reference values from DESIGN.md)."""

    width: int = 128  # px; reference code
    height: int = 128  # px; reference code
    focal_px: float = 220.0  # reference code
    principal_px: tuple[float, float] = (64.0, 64.0)  # (u, v); reference code
    height_above_table: float = 0.70  # m; reference code
    table_threshold: float = 0.005  # m, points this close to the table are removed; reference code
    noise: NoiseConfig = NoiseConfig()
    noise_seed: int = 0
    backend: str = "auto"  # "jax" (batched kernel), "embree" (trimesh on the host), auto: jax on GPU only
    method: str = "raster"  # JAX kernel: "raster" (windowed ray casting) or "bruteforce"
    window_px: int = 8  # raster window per triangle (S)
    scenes_per_call: int | None = None  # scenes vmapped together inside one jitted map (None: 64 GPU, 8 CPU)
    min_depth: float = 0.40  # m, nearest surface distance assumed when subdividing meshes for the window

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise unknown_name("method", self.method, METHODS)
        if self.backend not in BACKENDS:
            raise unknown_name("backend", self.backend, BACKENDS)

    def resolved_backend(self) -> str:
        """'jax' or 'embree' ('auto': jax when JAX runs on a GPU; on a CPU embree is about 10x faster)."""
        if self.backend != "auto":
            return self.backend
        return "jax" if jax.default_backend() in ("gpu", "cuda", "rocm") else "embree"

    @property
    def max_edge(self) -> float:
        """Longest triangle edge [m] that still projects inside the raster window at min_depth.

        A displacement d at depth z moves the projection by at most f |d| / z * (1 + r), r = largest
        |x/z| in the image (image half-width / focal); the window holds S pixel centres if the bbox < S - 1.
        """
        ratio = max(self.width, self.height) / 2.0 / self.focal_px
        return (self.window_px - 1) * self.min_depth / (self.focal_px * (1.0 + ratio) * 1.05)


class View(NamedTuple):
    """One camera placement: world_from_camera (4,4), camera frame x right, y down, z forward (OpenCV)."""

    world_from_camera: np.ndarray


class Cloud(NamedTuple):
    """A point cloud, world frame: points (N,3) [m], ids (N,) int32 (object index, -1 fixtures),
    normals (N,3) unit, outward; view (N,) int32 index of the view that saw each point."""

    points: np.ndarray
    ids: np.ndarray
    normals: np.ndarray
    view: np.ndarray


def view_centres_xy(task: str) -> tuple[tuple[float, float], ...]:
    """Points on the table [m, world] the task's views look down at: its layout's, then the sensor's own."""
    return tuple(task_layout(task).view_centres_xy) + EXTRA_VIEW_CENTRES_XY.get(task, ())


def camera_views(task: str, config: CameraConfig = CameraConfig()) -> list[View]:
    """The task's views: one per view centre (`view_centres_xy`), looking straight down."""
    views = []
    for cx, cy in view_centres_xy(task):
        pose = np.eye(4)
        pose[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # columns: cam axes
        pose[:3, 3] = (cx, cy, frames.TABLE_Z + config.height_above_table)
        views.append(View(pose))
    return views


def camera_json(task: str, config: CameraConfig = CameraConfig()) -> dict:
    """Camera parameters as JSON-ready data (recorded in scene.json)."""
    return {
        "width": config.width,
        "height": config.height,
        "focal_px": config.focal_px,
        "principal_px": list(config.principal_px),
        "table_threshold": config.table_threshold,
        "noise": dataclasses.asdict(config.noise),
        "views": [{"world_from_camera": v.world_from_camera.tolist()} for v in camera_views(task, config)],
        "camera_frame": "x right, y down, z forward (OpenCV); pixel centres at integer + 0.5",
    }


def pixel_rays(config: CameraConfig) -> np.ndarray:
    """(H*W, 3) ray directions in the camera frame, z = 1 (so ray length t is the depth), row-major."""
    u = np.arange(config.width) + 0.5
    v = np.arange(config.height) + 0.5
    uu, vv = np.meshgrid(u, v)
    return np.stack(
        [
            (uu - config.principal_px[0]) / config.focal_px,
            (vv - config.principal_px[1]) / config.focal_px,
            np.ones_like(uu),
        ],
        axis=-1,
    ).reshape(-1, 3)


# ----------------------------------------------------------------------------------------------- triangles


@functools.lru_cache(maxsize=512)
def _subdivided(
    mesh_key: str, max_edge: float, vertices: bytes, faces: bytes
) -> tuple[np.ndarray, np.ndarray]:
    v = np.frombuffer(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.frombuffer(faces, dtype=np.int64).reshape(-1, 3)
    v2, f2 = trimesh.remesh.subdivide_to_size(v, f, max_edge=max_edge, max_iter=20)
    return np.asarray(v2, dtype=np.float64), np.asarray(f2, dtype=np.int64)


def _mesh_triangles(mesh: trimesh.Trimesh, max_edge: float | None, key: str) -> np.ndarray:
    """(T,3,3) triangles of a mesh (own frame), subdivided to max_edge when given."""
    vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    if max_edge is not None:
        vertices, faces = _subdivided(key, float(max_edge), vertices.tobytes(), faces.tobytes())
    return vertices[faces]


def scene_triangles(
    scene, max_edge: float | None = None, fixtures: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame triangles of a scene: (T,3,3) float64 and (T,) int32 ids (object index, -1 fixtures).

    max_edge: subdivide object meshes to this edge length [m] (cached per mesh). fixtures: include the
    fixtures' meshes (the JAX kernels intersect fixtures analytically instead, see `fixture_arrays`).
    """
    tris, ids = [], []
    for index, (obj, pose) in enumerate(zip(scene.objects, scene.world_from_obj, strict=True)):
        local = _mesh_triangles(obj.mesh, max_edge, obj.mesh_hash)
        tris.append(local @ pose[:3, :3].T + pose[:3, 3])
        ids.append(np.full(len(local), index, dtype=np.int32))
    if fixtures:
        for fixture in scene.fixtures:
            mesh = fixture.mesh()
            tris.append(mesh.vertices[mesh.faces])
            ids.append(np.full(len(mesh.faces), FIXTURE_ID, dtype=np.int32))
    return np.concatenate(tris), np.concatenate(ids)


def fixture_arrays(scene, n_boxes: int, n_cylinders: int) -> tuple[np.ndarray, np.ndarray]:
    """Analytic fixtures, padded: boxes (n_boxes, 2, 3) [lo, hi] corners and cylinders (n_cylinders, 5)
    (centre x, centre y, radius, z low, z high) [m], world frame. Padding boxes have lo > hi (never hit),
    padding cylinders radius 0."""
    boxes = np.zeros((n_boxes, 2, 3), dtype=np.float64)
    boxes[:, 0], boxes[:, 1] = 1.0, -1.0
    cylinders = np.zeros((n_cylinders, 5), dtype=np.float64)
    nb = nc = 0
    for f in scene.fixtures:
        pos, size = np.asarray(f.pos), np.asarray(f.size)
        if f.shape == "box":
            boxes[nb] = (pos - size, pos + size)
            nb += 1
        else:
            cylinders[nc] = (pos[0], pos[1], size[0], pos[2] - size[1], pos[2] + size[1])
            nc += 1
    return boxes, cylinders


def fixture_counts(scenes: Sequence) -> tuple[int, int]:
    """Largest number of box and of cylinder fixtures over scenes (at least 1 each, for static shapes)."""
    boxes = max(sum(f.shape == "box" for f in s.fixtures) for s in scenes)
    cylinders = max(sum(f.shape == "cylinder" for f in s.fixtures) for s in scenes)
    return max(1, boxes), max(1, cylinders)


# ----------------------------------------------------------------------------------------------- kernels


def _ray_triangle(direction: jnp.ndarray, tri: jnp.ndarray) -> jnp.ndarray:
    """Möller-Trumbore from the camera origin: direction (3,), tri (3,3) camera frame -> t (inf on miss).

    Barycentric tests allow a 1e-6 slack so that rays through shared edges never fall through cracks.
    """
    v0, v1, v2 = tri[0], tri[1], tri[2]
    e1, e2 = v1 - v0, v2 - v0
    p = jnp.cross(direction, e2)
    det = jnp.dot(e1, p)
    ok = jnp.abs(det) >= 1e-14
    inv = 1.0 / jnp.where(ok, det, 1.0)
    s = -v0
    a = jnp.dot(s, p) * inv
    q = jnp.cross(s, e1)
    b = jnp.dot(direction, q) * inv
    t = jnp.dot(e2, q) * inv
    eps = 1e-6
    hit = ok & (a >= -eps) & (b >= -eps) & (a + b <= 1.0 + eps) & (t > 1e-6)
    return jnp.where(hit, t, jnp.inf)


def _triangles_raster(tris_cam, usable, rays, width, height, focal, principal, window):
    """Nearest triangle per pixel by windowed ray casting -> (depth (P,), tri index (P,) or -1, overflow)."""
    z = tris_cam[..., 2]
    zs = jnp.where(usable[:, None], z, 1.0)
    u = focal * tris_cam[..., 0] / zs + principal[0]
    v = focal * tris_cam[..., 1] / zs + principal[1]
    # pixel centres (i + 0.5) inside the projected bbox; a little slack keeps centres on the bbox edge
    slack = 1e-3
    i0 = jnp.ceil(jnp.min(u, axis=-1) - 0.5 - slack).astype(jnp.int32)
    j0 = jnp.ceil(jnp.min(v, axis=-1) - 0.5 - slack).astype(jnp.int32)
    i1 = jnp.floor(jnp.max(u, axis=-1) - 0.5 + slack).astype(jnp.int32)
    j1 = jnp.floor(jnp.max(v, axis=-1) - 0.5 + slack).astype(jnp.int32)
    on_image = usable & (i1 >= 0) & (j1 >= 0) & (i0 < width) & (j0 < height)
    overflow = jnp.sum(on_image & ((i1 - i0 + 1 > window) | (j1 - j0 + 1 > window)))
    offsets = jnp.arange(window, dtype=jnp.int32)
    pi = i0[:, None, None] + offsets[None, None, :]  # (T, S, S) column index
    pj = j0[:, None, None] + offsets[None, :, None]  # (T, S, S) row index
    inside = on_image[:, None, None] & (pi >= 0) & (pi < width) & (pj >= 0) & (pj < height)
    inside &= (pi <= i1[:, None, None]) & (pj <= j1[:, None, None])
    pixel = jnp.where(inside, pj * width + pi, 0)
    directions = rays[pixel]  # (T, S, S, 3)
    t = jax.vmap(jax.vmap(jax.vmap(_ray_triangle, in_axes=(0, None)), in_axes=(0, None)))(
        directions, tris_cam
    )
    t = jnp.where(inside, t, jnp.inf)
    n_pixels = width * height
    tri_index = jnp.broadcast_to(jnp.arange(tris_cam.shape[0], dtype=jnp.int32)[:, None, None], t.shape)
    flat_pixel, flat_t, flat_tri = pixel.reshape(-1), t.reshape(-1), tri_index.reshape(-1)
    depth = jnp.full((n_pixels,), jnp.inf, dtype=t.dtype).at[flat_pixel].min(flat_t)
    winner = jnp.isfinite(flat_t) & (flat_t == depth[flat_pixel])
    best = jnp.full((n_pixels,), -1, dtype=jnp.int32).at[flat_pixel].max(jnp.where(winner, flat_tri, -1))
    return depth, best, overflow


def _triangles_bruteforce(tris_cam, usable, rays, ray_chunk: int = 1024):
    """Nearest triangle per pixel, every ray against every triangle (how mjx.ray treats meshes)."""

    def one_ray(direction):
        t = jax.vmap(_ray_triangle, in_axes=(None, 0))(direction, tris_cam)
        t = jnp.where(usable, t, jnp.inf)
        k = jnp.argmin(t)
        return t[k], jnp.where(jnp.isfinite(t[k]), k, -1).astype(jnp.int32)

    depth, best = jax.lax.map(jax.vmap(one_ray), rays.reshape(-1, ray_chunk, 3))
    return depth.reshape(-1), best.reshape(-1), jnp.zeros((), jnp.int32)


def _fixtures_hit(rays_world, origin, boxes, cylinders):
    """Nearest analytic fixture hit per ray -> (t (P,), normal (P,3) world). Rays (P,3) world, t scale."""
    inv = 1.0 / jnp.where(jnp.abs(rays_world) < 1e-12, 1e-12, rays_world)  # (P,3)

    def box_hit(box):
        t0 = (box[0] - origin) * inv
        t1 = (box[1] - origin) * inv
        tmin, tmax = jnp.minimum(t0, t1), jnp.maximum(t0, t1)
        enter, leave = jnp.max(tmin, axis=-1), jnp.min(tmax, axis=-1)
        axis = jnp.argmax(tmin, axis=-1)
        hit = (enter <= leave) & (enter > 1e-6) & jnp.all(box[0] <= box[1])
        normal = -jax.nn.one_hot(axis, 3) * jnp.sign(rays_world)
        return jnp.where(hit, enter, jnp.inf), normal

    def cylinder_hit(cyl):
        cx, cy, radius, zlo, zhi = cyl[0], cyl[1], cyl[2], cyl[3], cyl[4]
        dx, dy, dz = rays_world[:, 0], rays_world[:, 1], rays_world[:, 2]
        ox, oy, oz = origin[0] - cx, origin[1] - cy, origin[2]
        # caps (the camera is above, but handle both)
        t_cap = jnp.where(dz < 0, zhi - oz, zlo - oz) / jnp.where(jnp.abs(dz) < 1e-12, 1e-12, dz)
        rx, ry = ox + t_cap * dx, oy + t_cap * dy
        cap_ok = (rx * rx + ry * ry <= radius * radius) & (t_cap > 1e-6)
        # side
        a = dx * dx + dy * dy
        b = 2.0 * (ox * dx + oy * dy)
        c = ox * ox + oy * oy - radius * radius
        disc = b * b - 4.0 * a * c
        t_side = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) / jnp.maximum(2.0 * a, 1e-20)
        zs = oz + t_side * dz
        side_ok = (disc >= 0) & (a > 1e-20) & (zs >= zlo) & (zs <= zhi) & (t_side > 1e-6)
        t_c = jnp.where(cap_ok, t_cap, jnp.inf)
        t_s = jnp.where(side_ok, t_side, jnp.inf)
        use_side = t_s < t_c
        side_n = jnp.stack([ox + t_side * dx, oy + t_side * dy, jnp.zeros_like(dx)], axis=-1)
        side_n = side_n / jnp.maximum(jnp.linalg.norm(side_n, axis=-1, keepdims=True), 1e-12)
        cap_n = jnp.stack([jnp.zeros_like(dz), jnp.zeros_like(dz), -jnp.sign(dz)], axis=-1)
        valid = radius > 0
        t = jnp.where(valid, jnp.minimum(t_c, t_s), jnp.inf)
        return t, jnp.where(use_side[:, None], side_n, cap_n)

    t_box, n_box = jax.vmap(box_hit)(boxes)  # (F,P), (F,P,3)
    t_cyl, n_cyl = jax.vmap(cylinder_hit)(cylinders)
    t_all = jnp.concatenate([t_box, t_cyl], axis=0)
    n_all = jnp.concatenate([n_box, n_cyl], axis=0)
    k = jnp.argmin(t_all, axis=0)
    return jnp.take_along_axis(t_all, k[None], axis=0)[0], jnp.take_along_axis(
        n_all, k[None, :, None], axis=0
    )[0]


def render_view(
    tris_world: jnp.ndarray,
    tri_ids: jnp.ndarray,
    boxes: jnp.ndarray,
    cylinders: jnp.ndarray,
    world_from_camera: jnp.ndarray,
    rays: jnp.ndarray,
    config: CameraConfig,
):
    """One view of one scene.

    tris_world: (T,3,3) float32 world frame; tri_ids: (T,) int32 object index (-2 = padding); boxes (Fb,2,3),
    cylinders (Fc,5) analytic fixtures (see `fixture_arrays`); world_from_camera (4,4); rays (P,3) camera
    frame with z = 1, P = H*W. Returns points (P,3) world, ids (P,), normals (P,3) world, valid (P,) and the
    number of triangles that overflowed the raster window (pixels may be missing when > 0).
    """
    rot, trans = world_from_camera[:3, :3], world_from_camera[:3, 3]
    tris_cam = (tris_world - trans) @ rot  # camera_from_world applied to every vertex
    usable = (tri_ids != _PAD_ID) & jnp.all(tris_cam[..., 2] > 1e-3, axis=-1)
    if config.method == "raster":
        depth, best, overflow = _triangles_raster(
            tris_cam,
            usable,
            rays,
            config.width,
            config.height,
            config.focal_px,
            config.principal_px,
            config.window_px,
        )
    else:
        depth, best, overflow = _triangles_bruteforce(tris_cam, usable, rays)
    rays_world = rays @ rot.T
    t_fix, n_fix = _fixtures_hit(rays_world, trans, boxes, cylinders)
    safe = jnp.maximum(best, 0)
    tri = tris_cam[safe]
    n_tri = jnp.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n_tri = n_tri / jnp.maximum(jnp.linalg.norm(n_tri, axis=-1, keepdims=True), 1e-20)
    n_tri = jnp.where((jnp.sum(n_tri * rays, axis=-1) > 0)[:, None], -n_tri, n_tri) @ rot.T
    object_first = (best >= 0) & (depth <= t_fix)
    t = jnp.where(object_first, depth, t_fix)
    hit = jnp.isfinite(t)
    points = trans + rays_world * jnp.where(hit, t, 0.0)[:, None]
    normals = jnp.where(object_first[:, None], n_tri, n_fix)
    ids = jnp.where(object_first, tri_ids[safe], FIXTURE_ID)
    valid = hit & (points[:, 2] > frames.TABLE_Z + config.table_threshold)
    return points, ids, normals, valid, overflow


def _apply_noise(key, points, normals, valid, world_from_camera, noise: NoiseConfig):
    k_depth, k_drop, k_normal = jax.random.split(key, 3)
    origin = world_from_camera[:3, 3]
    offset = points - origin
    depth = jnp.linalg.norm(offset, axis=-1, keepdims=True)
    sigma = noise.depth_sigma + noise.depth_sigma_quadratic * depth**2
    direction = offset / jnp.maximum(depth, 1e-9)
    points = points + direction * sigma * jax.random.normal(k_depth, depth.shape)
    if noise.dropout > 0:
        valid = valid & (jax.random.uniform(k_drop, valid.shape) >= noise.dropout)
    if noise.normal_sigma_deg > 0:
        normals = normals + math.radians(noise.normal_sigma_deg) * jax.random.normal(k_normal, normals.shape)
        normals = normals / jnp.linalg.norm(normals, axis=-1, keepdims=True)
    return points, normals, valid


@functools.lru_cache(maxsize=16)
def _batched_renderer(config: CameraConfig, n_views: int):
    """jit(map over scenes, vmapped in groups of scenes_per_call) of all views of a scene."""
    rays = jnp.asarray(pixel_rays(config), dtype=jnp.float32)

    def one_scene(tris, ids, boxes, cylinders, views, key):
        outs = [render_view(tris, ids, boxes, cylinders, views[k], rays, config) for k in range(n_views)]
        points, obj_ids, normals, valid, overflow = (jnp.stack(x) for x in zip(*outs, strict=True))
        if config.noise.active:
            keys = jax.random.split(key, n_views)
            points, normals, valid = jax.vmap(
                lambda k, p, n, m, w: _apply_noise(k, p, n, m, w, config.noise)
            )(keys, points, normals, valid, views)
        return points, obj_ids, normals, valid, overflow

    def batched(*arrays):
        on_gpu = jax.default_backend() in ("gpu", "cuda", "rocm")
        per_call = config.scenes_per_call or (64 if on_gpu else 8)
        return jax.lax.map(lambda x: one_scene(*x), arrays, batch_size=per_call)

    return jax.jit(batched)


def _bucket(n: int) -> int:
    """Pad triangle counts to a few sizes so that jit sees few shapes."""
    return max(1024, 1 << (int(n) - 1).bit_length()) if n <= 65536 else int(math.ceil(n / 32768) * 32768)


def render_padded(scenes: Sequence, config: CameraConfig = CameraConfig()):
    """Batched JAX render of scenes with the same number of views.

    Returns NumPy (points (B,V,P,3), ids (B,V,P), normals (B,V,P,3), valid (B,V,P), overflow (B,V)),
    float32 world frame, P = H*W pixels per view.
    """
    if not scenes:
        raise ValueError("no scenes to render")
    n_views = len(camera_views(scenes[0].task, config))
    max_edge = config.max_edge if config.method == "raster" else None
    per_scene = [scene_triangles(s, max_edge, fixtures=False) for s in scenes]
    size = _bucket(max(len(t) for t, _ in per_scene))
    n_boxes, n_cylinders = fixture_counts(scenes)
    batch = len(scenes)
    tris = np.zeros((batch, size, 3, 3), dtype=np.float32)
    ids = np.full((batch, size), _PAD_ID, dtype=np.int32)
    boxes = np.zeros((batch, n_boxes, 2, 3), dtype=np.float32)
    cylinders = np.zeros((batch, n_cylinders, 5), dtype=np.float32)
    views = np.zeros((batch, n_views, 4, 4), dtype=np.float32)
    keys = []
    for b, ((t, i), scene) in enumerate(zip(per_scene, scenes, strict=True)):
        scene_views = camera_views(scene.task, config)
        if len(scene_views) != n_views:
            raise ValueError("render_padded needs scenes with the same number of views; use render_clouds")
        tris[b, : len(t)] = t
        ids[b, : len(i)] = i
        boxes[b], cylinders[b] = fixture_arrays(scene, n_boxes, n_cylinders)
        views[b] = np.stack([v.world_from_camera for v in scene_views])
        keys.append(jax.random.fold_in(jax.random.PRNGKey(config.noise_seed), int(scene.seed) & 0x7FFFFFFF))
    fn = _batched_renderer(config, n_views)
    out = fn(*(jnp.asarray(x) for x in (tris, ids, boxes, cylinders, views)), jnp.stack(keys))
    return tuple(np.asarray(x) for x in out)


def strip(points, ids, normals, valid) -> Cloud:
    """Host helper: (V, P, ...) padded arrays of one scene -> Cloud of its valid points."""
    view = np.broadcast_to(np.arange(valid.shape[0], dtype=np.int32)[:, None], valid.shape)
    mask = np.asarray(valid, dtype=bool)
    return Cloud(
        np.asarray(points)[mask].astype(np.float32),
        np.asarray(ids)[mask].astype(np.int32),
        np.asarray(normals)[mask].astype(np.float32),
        view[mask],
    )


def render_clouds(scenes: Sequence, config: CameraConfig = CameraConfig()) -> list[Cloud]:
    """Depth-sensor clouds of scenes (any tasks), one Cloud per scene.

    backend "jax": batched per task on the accelerator; a scene whose triangles overflow the raster window
    (a surface nearer than config.min_depth) is rendered with the trimesh reference instead, with a warning.
    backend "embree": the host reference ray caster, scene by scene, with the same noise model.
    """
    if config.resolved_backend() == "embree":
        clouds_ref = reference_clouds(scenes, config)
        if not config.noise.active:
            return clouds_ref
        return [_noisy_host(c, s, config) for c, s in zip(clouds_ref, scenes, strict=True)]
    clouds: list[Cloud | None] = [None] * len(scenes)
    by_task: dict[str, list[int]] = {}
    for index, scene in enumerate(scenes):
        by_task.setdefault(scene.task, []).append(index)
    for indices in by_task.values():
        points, ids, normals, valid, overflow = render_padded([scenes[i] for i in indices], config)
        for b, index in enumerate(indices):
            if overflow[b].any():
                warnings.warn(
                    f"scene {index}: {int(overflow[b].sum())} triangles exceed the {config.window_px}px "
                    f"raster window (surface nearer than min_depth={config.min_depth} m); "
                    "using the reference ray caster",
                    stacklevel=2,
                )
                clouds[index] = reference_clouds([scenes[index]], config)[0]
            else:
                clouds[index] = strip(points[b], ids[b], normals[b], valid[b])
    return clouds  # type: ignore[return-value]


def _noisy_host(cloud: Cloud, scene, config: CameraConfig) -> Cloud:
    """NumPy version of the noise model for host-rendered clouds (seeded by noise_seed and scene seed)."""
    noise = config.noise
    rng = np.random.default_rng([config.noise_seed, int(scene.seed) & 0x7FFFFFFF])
    origins = np.stack([v.world_from_camera[:3, 3] for v in camera_views(scene.task, config)])[cloud.view]
    offset = cloud.points.astype(np.float64) - origins
    depth = np.linalg.norm(offset, axis=1, keepdims=True)
    sigma = noise.depth_sigma + noise.depth_sigma_quadratic * depth**2
    points = cloud.points + offset / np.maximum(depth, 1e-9) * sigma * rng.standard_normal(depth.shape)
    normals = cloud.normals.astype(np.float64)
    if noise.normal_sigma_deg > 0:
        normals = normals + math.radians(noise.normal_sigma_deg) * rng.standard_normal(normals.shape)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    keep = rng.uniform(size=len(points)) >= noise.dropout
    return Cloud(
        points[keep].astype(np.float32), cloud.ids[keep], normals[keep].astype(np.float32), cloud.view[keep]
    )


# ----------------------------------------------------------------------------------------------- reference


def reference_clouds(scenes: Sequence, config: CameraConfig = CameraConfig()) -> list[Cloud]:
    """trimesh (embree when installed) ray casting of the same camera: the reference for tests/benchmarks.

    Noise is not applied. Float64 on the host, one scene at a time.
    """
    rays_cam = pixel_rays(config)
    clouds = []
    for scene in scenes:
        tris, tri_ids = scene_triangles(scene, None)
        mesh = trimesh.Trimesh(tris.reshape(-1, 3), np.arange(len(tris) * 3).reshape(-1, 3), process=False)
        intersector = mesh.ray
        parts = []
        for v_index, view in enumerate(camera_views(scene.task, config)):
            rot, origin = view.world_from_camera[:3, :3], view.world_from_camera[:3, 3]
            dirs = rays_cam @ rot.T
            unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
            tri = intersector.intersects_first(np.broadcast_to(origin, unit.shape), unit)
            hit = tri >= 0
            # exact intersection with the hit triangle's plane (embree returns only the index here)
            corners = tris[tri[hit]]
            normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
            normal /= np.linalg.norm(normal, axis=1, keepdims=True)
            t = np.einsum("ij,ij->i", corners[:, 0] - origin, normal) / np.einsum(
                "ij,ij->i", unit[hit], normal
            )
            points = origin + unit[hit] * t[:, None]
            normal = np.where((np.einsum("ij,ij->i", normal, unit[hit]) > 0)[:, None], -normal, normal)
            keep = points[:, 2] > frames.TABLE_Z + config.table_threshold
            parts.append((points[keep], tri_ids[tri[hit]][keep], normal[keep], np.full(keep.sum(), v_index)))
        clouds.append(
            Cloud(
                np.concatenate([p[0] for p in parts]).astype(np.float32),
                np.concatenate([p[1] for p in parts]).astype(np.int32),
                np.concatenate([p[2] for p in parts]).astype(np.float32),
                np.concatenate([p[3] for p in parts]).astype(np.int32),
            )
        )
    return clouds
