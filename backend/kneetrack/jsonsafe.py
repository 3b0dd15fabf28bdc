"""One converter from numpy-laden results to plain JSON values, used by the CLI's --json,
the service's stored summaries and the live messages."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def json_safe(value: Any) -> Any:
    """Numpy scalars/arrays -> Python; NaN/inf -> None (JSON has no NaN); tuples -> lists;
    anything else unknown -> its str()."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if math.isfinite(f) else None
    if value is None or isinstance(value, (int, str)):
        return value
    return str(value)
