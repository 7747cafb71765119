"""YAML documents of the package's data files (room, map), read with errors that name the file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml


def load(path: str | os.PathLike[str], error: type[ValueError] = ValueError) -> Any:
    """The YAML document in ``path``.

    Raises ``error`` ``'<path>: cannot be read: ...'`` or ``'<path>: not valid YAML: ...'``.
    """
    p = Path(path)
    try:
        return yaml.safe_load(p.read_text(encoding='utf-8'))
    except OSError as exc:
        raise error(f'{p}: cannot be read: {exc.strerror or exc}') from None
    except yaml.YAMLError as exc:
        raise error(f'{p}: not valid YAML: {exc}') from None
