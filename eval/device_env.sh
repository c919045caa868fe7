# Sourced by the device-call scripts (eval/gpu_session.sh, train/perception_gpu_job.sh, train/sp_gpu_job.sh,
# train/sp_gpu_variants.sh), from the repository root: the environment they run in and, when the machine lacks
# them, the wheels of .whl/ installed to /tmp/site. /tmp/site stays while the machine is warm, so a call that
# follows on the same machine needs no .whl in its carry, which leaves room for weights.
export MUJOCO_GL=disable  # no GL context is needed; the image's EGL is unusable from the wheels
export PYTHONPATH=/tmp/site:$PWD JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
if ! python3 -c "import mujoco, flax, optax, trimesh, tyro, rich" 2>/dev/null; then
  if ! ls .whl/*.whl >/dev/null 2>&1; then
    echo "error: the dependencies are not installed on this machine and .whl/ is empty: carry [\".whl\"]" >&2
    exit 1
  fi
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl || exit 1
fi
