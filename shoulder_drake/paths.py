"""Where the package finds its data.

The model data (``sdf/``) is installed with the package as ``shoulder_drake.sdf``.
The public reference data (``../shared/reference`` from the project root) is never
part of the package; it is looked up only by tests and optional tooling, and may be
absent, in which case :func:`reference_dir` returns ``None``.
"""

from __future__ import annotations

import os
import tomllib
from importlib import resources
from pathlib import Path

#: Environment variable that points at a reference-data folder elsewhere.
REFERENCE_ENV = "SHOULDER_DRAKE_REFERENCE"


def data_dir() -> Path:
    """The folder of the model data (``sdf/``), wherever the package is installed."""
    return Path(str(resources.files("shoulder_drake.sdf")))


def data_file(name: str) -> Path:
    """Path of one model-data file, e.g. ``data_file("shoulder.sdf")``."""
    return data_dir() / name


def project_root() -> Path:
    """The source checkout's root (the folder holding ``pyproject.toml``)."""
    return Path(__file__).resolve().parents[1]


def reference_dir() -> Path | None:
    """The public reference data (``../shared/reference``), or ``None`` where absent.

    ``$SHOULDER_DRAKE_REFERENCE`` overrides the default location.
    """
    env = os.environ.get(REFERENCE_ENV)
    candidates = [Path(env)] if env else []
    candidates.append(project_root().parent / "shared" / "reference")
    for path in candidates:
        if path.is_dir():
            return path
    return None


def read_toml(path: Path | str, error: type[Exception], what: str) -> dict:
    """The TOML document at ``path``; a missing, unreadable or malformed file raises ``error`` with a
    message that names the file (``what``: the kind of file, for the message)."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: cannot read {what}: file not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
