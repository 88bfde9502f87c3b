"""The valid range of a parameter, declared beside its field and its default.

A field of a parameters dataclass is declared ``name: float = param(default, Range, unit,
meaning)``: its valid range, its unit (SI, angles in rad; '' where it has none) and its meaning
in one line live in the field's metadata, where :func:`check_ranges` validates it and
``aif-sumo params`` prints it from.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass


class ParamRangeError(ValueError):
    """A parameter outside its valid range; ``name`` is the parameter to blame."""

    def __init__(self, name: str, message: str):
        super().__init__(message)
        self.name = name


@dataclass(frozen=True)
class Range:
    """The valid values of a numeric parameter: ``lo`` to ``hi``, each end open or closed."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    nan_ok: bool = False  # NaN has a meaning (v_des: the ego's departure speed)

    def __contains__(self, value) -> bool:
        v = float(value)
        if math.isnan(v):
            return self.nan_ok
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def __str__(self) -> str:
        text = f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        return text + " or nan" if self.nan_ok else text


def span(lo, hi, lo_open=False, **kw) -> Range:
    """:class:`Range` ``lo`` to ``hi``, the low end open with ``lo_open``."""
    return Range(lo, hi, lo_open, **kw)


def param(default, valid: Range | None, unit: str, meaning: str):
    """A dataclass field with its ``default``, its ``valid`` range (None for a non-number), its
    ``unit`` and its one-line ``meaning`` (:func:`field_info`)."""
    return dataclasses.field(default=default,
                             metadata={"range": valid, "unit": unit, "meaning": meaning})


def field_info(f: dataclasses.Field) -> tuple[Range | None, str, str]:
    """The range, unit and meaning a field was declared with (:func:`param`)."""
    return f.metadata.get("range"), f.metadata.get("unit", ""), f.metadata.get("meaning", "")


def check_ranges(params) -> None:
    """ParamRangeError for the first numeric field of a params dataclass outside its range."""
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        rng = field_info(f)[0]
        if rng is None:
            raise ParamRangeError(f.name, f"{f.name} has no documented valid range (param)")
        if isinstance(value, float) and f.type in (int, "int"):
            raise ParamRangeError(f.name, f"{f.name} must be an integer, got {value!r}")
        if value not in rng:
            raise ParamRangeError(f.name, f"{f.name} must be in {rng}, got {value!r}")
