"""Number formatting and escaping for the report (every number on the page goes through :func:`num`)."""

from __future__ import annotations

import html
import math
from typing import Any

import numpy as np

__all__ = ["ROUND_OFF_LEVEL", "ReportError", "esc", "num", "fixed", "signed", "deg", "angle_text", "labelled_value"]


class ReportError(ValueError):
    """results.json or the time series lack what the report needs."""


def esc(text: Any) -> str:
    """``text`` escaped for HTML (quotes included)."""
    return html.escape(str(text), quote=True)


#: Metrics (errors, integrals, energies, in their SI units) smaller than this in magnitude are floating-point
#: round-off of an exact zero (the corrected laws on their own model): far below the integrators' accuracy
#: (relative 1e-3 to 1e-6), so the tables print them as "0 (round-off)" rather than as data.
ROUND_OFF_LEVEL = 1e-12


def num(value, digits: int = 4) -> str:
    """A number for the page: ``digits`` significant digits, never ``nan``."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, str):
        return esc(value)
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


def fixed(value: float, decimals: int = 4) -> str:
    """Fixed-point with ``decimals`` (the paper's format), scientific when huge."""
    value = float(value)
    if math.isnan(value):
        raise ReportError("NaN reached the report")
    if abs(value) >= 1e6:
        return num(value, 5)
    return f"{value:.{decimals}f}".replace("-", "−")


def signed(value: float, decimals: int = 4) -> str:
    """:func:`fixed` with its sign, ``+`` included."""
    text = fixed(value, decimals)
    return text if text.startswith("−") else "+" + text


def deg(radians: float) -> float:
    """Degrees of an angle in radians."""
    return float(radians) * 180.0 / math.pi


def angle_text(radians, digits: int = 4, rate: bool = False) -> str:
    """An angle as ``"0.1234 rad (7.07°)"`` (the rad value is the one in results.json)."""
    unit = "rad/s" if rate else "rad"
    deg_unit = "°/s" if rate else "°"
    return f"{num(radians, digits)} {unit} ({num(deg(radians), 3)}{deg_unit})"


def labelled_value(value, label: str) -> str:
    """``value`` with the unit of its ``label``: :func:`angle_text` for "[rad]" or "[rad/s]", else :func:`num`."""
    if label.endswith(("[rad]", "[rad/s]")):
        return angle_text(value, rate=label.endswith("[rad/s]"))
    return num(value)
