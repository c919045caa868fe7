"""Batched rigid-body simulation with two interchangeable backends over the same MjModel.

"mjx": MuJoCo-MJX, jit + vmap over scenes and lax.scan over steps (the fast path on a GPU).
"mujoco": C MuJoCo through `mujoco.rollout` with one MjData per thread (the fast path on a CPU, where MJX is
30-160x slower; DESIGN.md). "auto" picks mjx when JAX's default backend is a GPU, C MuJoCo otherwise.
Both take and return plain float64 NumPy state, so callers never see which one ran.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from gpp.errors import unknown_name

BACKENDS = ("auto", "mjx", "mujoco")


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    """Which simulator runs and how.

    backend: "auto" (mjx on GPU, C MuJoCo on CPU), "mjx" or "mujoco".
    n_threads: C MuJoCo threads (None: all CPU cores).
    max_state_bytes: the C rollout records every step; longer runs are split into chunks of at most
        this many bytes of recorded state.
    """

    backend: str = "auto"
    n_threads: int | None = None
    max_state_bytes: int = 200_000_000

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise unknown_name("backend", self.backend, BACKENDS)


def resolve_backend(backend: str) -> str:
    """'auto' -> 'mjx' when JAX runs on a GPU, else 'mujoco'; other names are checked and returned."""
    if backend not in BACKENDS:
        raise unknown_name("backend", backend, BACKENDS)
    if backend != "auto":
        return backend
    import jax

    return "mjx" if jax.default_backend() in ("gpu", "cuda", "rocm") else "mujoco"


def cpu_threads() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def simulate(
    model: mujoco.MjModel | Sequence[mujoco.MjModel],
    qpos: np.ndarray,
    qvel: np.ndarray,
    n_steps: int,
    config: PhysicsConfig = PhysicsConfig(),
) -> tuple[np.ndarray, np.ndarray]:
    """Step B scenes n_steps forward from (qpos, qvel) with zero controls.

    model: one MjModel shared by all scenes, or (C MuJoCo only) one per scene with equal nq / nv.
    qpos: (B, nq), qvel: (B, nv) float. Returns the final (qpos (B, nq), qvel (B, nv)) float64.
    """
    qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    qvel = np.atleast_2d(np.asarray(qvel, dtype=np.float64))
    if qpos.shape[0] != qvel.shape[0]:
        raise ValueError(f"qpos batch {qpos.shape[0]} != qvel batch {qvel.shape[0]}")
    if n_steps <= 0:
        return qpos.copy(), qvel.copy()
    backend = resolve_backend(config.backend)
    if backend == "mjx":
        if not isinstance(model, mujoco.MjModel):
            models = list(model)
            if any(m is not models[0] for m in models):
                raise ValueError("the mjx backend batches one shared model; group scenes by model first")
            model = models[0]
        return _simulate_mjx(model, qpos, qvel, int(n_steps))
    return _simulate_mujoco(model, qpos, qvel, int(n_steps), config)


# ----------------------------------------------------------------------------------------------- C MuJoCo

_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _initial_states(models: Sequence[mujoco.MjModel], qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    states = []
    data_cache: dict[int, mujoco.MjData] = {}
    for index, model in enumerate(models):
        data = data_cache.setdefault(id(model), mujoco.MjData(model))
        mujoco.mj_resetData(model, data)
        data.qpos[:] = qpos[index]
        data.qvel[:] = qvel[index]
        state = np.empty(mujoco.mj_stateSize(model, _STATE_SPEC))
        mujoco.mj_getState(model, data, state, _STATE_SPEC)
        states.append(state)
    return np.stack(states)


def _rollout_final(model, datas, state: np.ndarray, n_steps: int, max_bytes: int, pooled: bool) -> np.ndarray:
    """Final FULLPHYSICS state (B, nstate) after n_steps, recording at most max_bytes per rollout call."""
    from mujoco import rollout

    chunk = max(1, min(n_steps, max_bytes // max(1, 8 * state.shape[0] * state.shape[1])))
    done = 0
    while done < n_steps:
        steps = min(chunk, n_steps - done)
        out, _ = rollout.rollout(model, datas, state, nstep=steps, persistent_pool=pooled)
        state = np.ascontiguousarray(out[:, -1, :])
        done += steps
    return state


def _simulate_mujoco(
    model: mujoco.MjModel | Sequence[mujoco.MjModel],
    qpos: np.ndarray,
    qvel: np.ndarray,
    n_steps: int,
    config: PhysicsConfig,
) -> tuple[np.ndarray, np.ndarray]:
    batch = qpos.shape[0]
    models = [model] * batch if isinstance(model, mujoco.MjModel) else list(model)
    if len(models) != batch:
        raise ValueError(f"{len(models)} models for {batch} scenes")
    nq, nv = models[0].nq, models[0].nv
    if any(m.nq != nq or m.nv != nv for m in models):
        raise ValueError("all models of one simulate call need the same nq and nv")
    n_threads = max(1, min(config.n_threads or cpu_threads(), batch))
    state = _initial_states(models, qpos, qvel)
    # scenes of one model share a thread pool inside one rollout call; an MjData is sized for its model,
    # so different models (different meshes) run as separate rollouts on Python threads (rollout releases
    # the GIL)
    groups: dict[int, list[int]] = {}
    for index, m in enumerate(models):
        groups.setdefault(id(m), []).append(index)
    if len(groups) == 1:
        datas = [mujoco.MjData(models[0]) for _ in range(n_threads)]
        state = _rollout_final(models[0], datas, state, n_steps, config.max_state_bytes, n_threads > 1)
    else:
        from concurrent.futures import ThreadPoolExecutor

        def run(indices: list[int]) -> None:
            m = models[indices[0]]
            state[indices] = _rollout_final(
                m, [mujoco.MjData(m)], state[indices], n_steps, config.max_state_bytes, False
            )

        with ThreadPoolExecutor(max_workers=n_threads) as pool:
            list(pool.map(run, groups.values()))
    # FULLPHYSICS layout: time, qpos, qvel, ...
    return state[:, 1 : 1 + nq].copy(), state[:, 1 + nq : 1 + nq + nv].copy()


# ----------------------------------------------------------------------------------------------- MJX

_MJX_CACHE: dict[int, tuple[mujoco.MjModel, object]] = {}
# Jitted rollouts keyed by the MJX model's pytree structure (its static fields: geom types, collision data,
# sizes) and the step count, not by the MjModel object: worlds rebuilt from the same objects and fixtures
# (every `make_scenes` call builds its own) share one compiled function instead of paying MJX's ~50 s
# compilation again (the twelfth session's GPU settle rows were that compilation). At most 8 are kept.
_MJX_FNS: dict[tuple[object, int], Callable] = {}


def import_mjx():
    """`mujoco.mjx`, imported with its "Failed to import warp" banner kept off stdout."""
    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx
    return mjx


def _mjx_rollout_fn(model: mujoco.MjModel, n_steps: int) -> tuple[object, Callable]:
    """(mjx model, jitted fn(mx, qpos (B,nq), qvel (B,nv)) -> (qpos, qvel)); the device model is cached per
    MjModel, the function per model structure and n_steps (_MJX_FNS)."""
    import jax

    mjx = import_mjx()
    entry = _MJX_CACHE.get(id(model))
    if entry is None or entry[0] is not model:
        if len(_MJX_CACHE) > 8:
            _MJX_CACHE.clear()
        entry = (model, mjx.put_model(model))
        _MJX_CACHE[id(model)] = entry
    mx = entry[1]
    key = (jax.tree.structure(mx), n_steps)
    fn = _MJX_FNS.get(key)
    if fn is None:

        def one_scene(mx, qpos, qvel):
            data = mjx.make_data(mx).replace(qpos=qpos, qvel=qvel)

            def body(data, _):
                return mjx.step(mx, data), None

            data, _ = jax.lax.scan(body, data, None, length=n_steps)
            return data.qpos, data.qvel

        if len(_MJX_FNS) >= 8:
            _MJX_FNS.pop(next(iter(_MJX_FNS)))
        fn = _MJX_FNS[key] = jax.jit(jax.vmap(one_scene, in_axes=(None, 0, 0)))
    return mx, fn


def _simulate_mjx(
    model: mujoco.MjModel, qpos: np.ndarray, qvel: np.ndarray, n_steps: int
) -> tuple[np.ndarray, np.ndarray]:
    import jax.numpy as jnp

    mx, fn = _mjx_rollout_fn(model, n_steps)
    out_qpos, out_qvel = fn(mx, jnp.asarray(qpos, dtype=jnp.float32), jnp.asarray(qvel, dtype=jnp.float32))
    return np.asarray(out_qpos, dtype=np.float64), np.asarray(out_qvel, dtype=np.float64)
