"""Process-wide settings that must be in place before jax or mujoco initialise."""

import os

# MJX on CPU can deadlock at batch >= 16 with several mesh objects unless the concurrency-optimised
# scheduler is off (DESIGN.md, "Measured on these machines").
_XLA_CPU_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
# Ours (twenty-eighth session): XLA:CPU fuses matrix products with their neighbours into YNNPACK kernels;
# leaving the reductions out of those fusions runs the SP networks' max pools as XLA's own reductions, which
# on the 2-core AMX CPU takes the planner's sp scoring of 500 grasps from 101-146 ms to 84-100 ms
# (docs/planning.md). Same numbers: a max is exact in any order. Experimental flags come and go, and XLA
# stops the process on a flag it does not know, so it is set only for the jaxlib releases it was measured
# with.
_XLA_YNN_FLAG = "--xla_cpu_experimental_ynn_fusion_type=-reduce"
_YNN_FLAG_JAXLIB = ("0.10.",)


def _jaxlib_knows_ynn_flag() -> bool:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("jaxlib").startswith(_YNN_FLAG_JAXLIB)
    except PackageNotFoundError:
        return False


def configure() -> None:
    """Set XLA flags once; respects values the user already set."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_enable_concurrency_optimized_scheduler" not in flags:
        flags = (flags + " " + _XLA_CPU_FLAG).strip()
    if "xla_cpu_experimental_ynn_fusion_type" not in flags and _jaxlib_knows_ynn_flag():
        flags = (flags + " " + _XLA_YNN_FLAG).strip()
    os.environ["XLA_FLAGS"] = flags
    # Compiled kernels persist across processes: on a 2-core CPU the feasibility and judge kernels take
    # minutes to compile, and every `gpp` call would pay that again. Set JAX_COMPILATION_CACHE_DIR to move it.
    os.environ.setdefault(
        "JAX_COMPILATION_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "gpp", "jax")
    )
    # MUJOCO_GL is left to the user: gpp draws with matplotlib and never opens a MuJoCo GL context, and a
    # forced "egl" makes `import mujoco` crash on machines whose EGL library is unusable.
