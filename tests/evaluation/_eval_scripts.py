"""Import a script of eval/ or train/ (folders of scripts, not packages) as a module, for the tests of its
functions."""

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]
EVAL = ROOT / "eval"


def load_script(path: Path) -> ModuleType:
    """The script at path as a module named after its file, registered in sys.modules (dataclasses look it
    up there)."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def load_eval_script(name: str) -> ModuleType:
    """eval/<name>.py as a module named `name`."""
    return load_script(EVAL / f"{name}.py")


def load_train_script(name: str) -> ModuleType:
    """train/<name>.py as a module named `name`."""
    return load_script(ROOT / "train" / f"{name}.py")
