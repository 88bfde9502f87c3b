"""The vocabulary of SUMO's XML files, as every reader of them in the package spells it.

A SUMO file may put its elements in a namespace (``{http://sumo.dlr.de/xsd/...}vehicle``) or
not; :func:`local_tag` is the element name either way.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

#: elements that define one vehicle each: the ego is one of these
ONE_VEHICLE_TAGS = ("vehicle", "trip")
#: every element that puts vehicles into the simulation (a flow, many)
DEMAND_TAGS = ONE_VEHICLE_TAGS + ("flow",)


def local_tag(tag) -> str:
    """An element's name without its namespace; "" for a comment or processing instruction
    (whose ``tag`` is a function, in a tree parsed with comments kept)."""
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def params_of(elem: ET.Element) -> dict[str, str]:
    """The ``<param key=... value=...>`` children of an element, key -> value."""
    return {p.get("key", ""): p.get("value", "") for p in elem if local_tag(p.tag) == "param"}
