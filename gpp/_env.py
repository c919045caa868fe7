"""Process-wide settings that must be in place before jax or mujoco initialise."""

import os

# MJX on CPU can deadlock at batch >= 16 with several mesh objects unless the concurrency-optimised
# scheduler is off (DESIGN.md, "Measured on these machines").
_XLA_CPU_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler=false"


def configure() -> None:
    """Set XLA flags once; respects values the user already set."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_enable_concurrency_optimized_scheduler" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " " + _XLA_CPU_FLAG).strip()
    # Compiled kernels persist across processes: on a 2-core CPU the feasibility and judge kernels take
    # minutes to compile, and every `gpp` call would pay that again. Set JAX_COMPILATION_CACHE_DIR to move it.
    os.environ.setdefault(
        "JAX_COMPILATION_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "gpp", "jax")
    )
    # MUJOCO_GL is left to the user: gpp draws with matplotlib and never opens a MuJoCo GL context, and a
    # forced "egl" makes `import mujoco` crash on machines whose EGL library is unusable.
