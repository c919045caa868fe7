"""What machine this process runs on, as benchmark records and dtype choices need it: the CPU's model name and
flags from /proc/cpuinfo (Linux; empty elsewhere), and the JAX devices."""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any


def _cpuinfo_field(name: str, cpuinfo: str | Path) -> str | None:
    """The value of the first `name : value` line of cpuinfo (None where the file or the line is missing)."""
    try:
        text = Path(cpuinfo).read_text()
    except OSError:
        return None
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == name:
            return value.strip()
    return None


def cpu_model(cpuinfo: str | Path = "/proc/cpuinfo") -> str:
    """The CPU's model name ("AMD EPYC", "Intel(R) Xeon(R) Platinum 8488C", ...), else platform.processor()
    (often empty on Linux, hence cpuinfo first)."""
    return _cpuinfo_field("model name", cpuinfo) or platform.processor()


def cpu_flags(cpuinfo: str | Path = "/proc/cpuinfo") -> frozenset[str]:
    """The CPU's feature flags (cpuinfo's first "flags" line; empty where it is missing)."""
    return frozenset((_cpuinfo_field("flags", cpuinfo) or "").split())


def machine_record() -> dict[str, Any]:
    """The machine fields every `eval/bench_*.py` JSON carries: JAX backend and devices, the OS, the CPU's
    model and the cores this process may use (timings are comparable only between equal records)."""
    import jax

    return {
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "machine": platform.platform(),
        "processor": cpu_model(),
        "cpu_cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
    }
