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
    # MUJOCO_GL is left to the user: gpp draws with matplotlib and never opens a MuJoCo GL context, and a
    # forced "egl" makes `import mujoco` crash on machines whose EGL library is unusable.
