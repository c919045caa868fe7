"""gpp._env: the XLA flags set before jax initialises, never overriding the user's."""

import importlib.metadata
import os

from gpp import _env


def test_flags_are_added_once_and_the_users_values_win(monkeypatch):
    monkeypatch.setattr(_env, "_jaxlib_knows_ynn_flag", lambda: True)
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    _env.configure()
    flags = os.environ["XLA_FLAGS"].split()
    assert _env._XLA_CPU_FLAG in flags and _env._XLA_YNN_FLAG in flags
    _env.configure()  # again: nothing added twice
    assert os.environ["XLA_FLAGS"].split() == flags
    mine = "--xla_cpu_experimental_ynn_fusion_type=dot --xla_cpu_enable_concurrency_optimized_scheduler=true"
    monkeypatch.setenv("XLA_FLAGS", mine)
    _env.configure()
    assert os.environ["XLA_FLAGS"] == mine


def test_the_experimental_flag_only_for_the_jaxlib_it_was_measured_with(monkeypatch):
    monkeypatch.setattr(_env, "_jaxlib_knows_ynn_flag", lambda: False)
    monkeypatch.setenv("XLA_FLAGS", "")
    _env.configure()
    assert "ynn_fusion_type" not in os.environ["XLA_FLAGS"]
    monkeypatch.undo()
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "0.11.0")
    assert not _env._jaxlib_knows_ynn_flag()
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "0.10.2")
    assert _env._jaxlib_knows_ynn_flag()
