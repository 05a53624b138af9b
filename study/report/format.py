"""Number formatting and escaping for the report (every number on the page goes through :func:`_num`)."""

from __future__ import annotations

import html
import math
from typing import Any

import numpy as np

__all__ = ["ROUND_OFF_LEVEL", "ReportError", "esc", "num", "deg", "angle_text"]


class ReportError(ValueError):
    """results.json or the time series lack what the report needs."""


def _esc(text: Any) -> str:
    return html.escape(str(text), quote=True)


#: Metrics (errors, integrals, energies, in their SI units) smaller than this in magnitude are floating-point
#: round-off of an exact zero (the corrected laws on their own model): far below the integrators' accuracy
#: (relative 1e-3 to 1e-6), so the tables print them as "0 (round-off)" rather than as data.
ROUND_OFF_LEVEL = 1e-12


def _num(value, digits: int = 4) -> str:
    """A number for the page: ``digits`` significant digits, never ``nan``."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, str):
        return _esc(value)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    value = float(value)
    if math.isnan(value):
        raise ReportError("NaN reached the report")
    if math.isinf(value):
        return "∞" if value > 0 else "−∞"
    if value == 0.0:
        return "0"
    magnitude = abs(value)
    text = f"{value:.{digits}g}" if 1e-3 <= magnitude < 1e6 else f"{value:.{digits - 1}e}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}×10<sup>{int(exponent)}</sup>"
    return text.replace("-", "−")


def _fixed(value: float, decimals: int = 4) -> str:
    """Fixed-point with ``decimals`` (the paper's format), scientific when huge."""
    value = float(value)
    if math.isnan(value):
        raise ReportError("NaN reached the report")
    if abs(value) >= 1e6:
        return _num(value, 5)
    return f"{value:.{decimals}f}".replace("-", "−")


def _signed(value: float, decimals: int = 4) -> str:
    text = _fixed(value, decimals)
    return text if text.startswith("−") else "+" + text


esc, num = _esc, _num


def deg(radians: float) -> float:
    """Degrees of an angle in radians."""
    return float(radians) * 180.0 / math.pi


def angle_text(radians, digits: int = 4, rate: bool = False) -> str:
    """An angle as ``"0.1234 rad (7.07°)"`` (the rad value is the one in results.json)."""
    unit = "rad/s" if rate else "rad"
    deg_unit = "°/s" if rate else "°"
    return f"{_num(radians, digits)} {unit} ({_num(deg(radians), 3)}{deg_unit})"
