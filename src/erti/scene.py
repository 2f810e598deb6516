"""Hidden-scene descriptions: the ground truth of simulations.

A :class:`Scene` is what the simulator renders and what a measurement may carry as its
ground truth: vertical walls and cylinders standing on the floor, and an optional flat
ceiling. Coordinates are in erti's frame (origin at the edge base, occluding wall along
+x at y = 0, hidden scene at y > 0, z up), in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from erti.errors import ErtiError
from erti.limits import short_repr

__all__ = [
    "MAX_ALBEDO",
    "MAX_ELEMENTS",
    "MAX_EXTENT_M",
    "MAX_NAME_LENGTH",
    "Ceiling",
    "Cylinder",
    "Scene",
    "Wall",
]

#: Largest coordinate, length or height (m) of a scene: a hidden room seen through a
#: 50 ns window lies within 7.5 m; 100 m leaves room for any simulation.
MAX_EXTENT_M = 100.0

#: Largest albedo of a scene element (albedos are relative; real surfaces are <= 1).
MAX_ALBEDO = 100.0

#: Most walls or cylinders a scene may hold.
MAX_ELEMENTS = 10_000

#: Longest scene name (characters; a file name's stem, the default name, fits).
MAX_NAME_LENGTH = 256


def _number(value: Any, key: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ErtiError(f"{source}: {key} must be a number, got {short_repr(value)}")
    try:
        value = float(value)
    except OverflowError:
        raise ErtiError(f"{source}: {key} must be a finite number, got a huge integer") from None
    if not math.isfinite(value):
        raise ErtiError(f"{source}: {key} must be finite, got {value!r}")
    return value


def _point(value: Any, key: str, source: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ErtiError(f"{source}: {key} must be a pair [x, y] in metres, got {short_repr(value)}")
    return (_number(value[0], f"{key}[0]", source), _number(value[1], f"{key}[1]", source))


def _list(value: Any, key: str, source: str) -> list:
    if value is None:
        return []
    if not isinstance(value, (list, tuple)):
        raise ErtiError(f"{source}: {key} must be a list, got {short_repr(value)}")
    if len(value) > MAX_ELEMENTS:
        raise ErtiError(f"{source}: {key} holds {len(value)} items, more than {MAX_ELEMENTS}")
    return list(value)


def _check_bounds(key: str, source: str, **values: float) -> None:
    for name, value in values.items():
        limit = MAX_ALBEDO if name == "albedo" else MAX_EXTENT_M
        unit = "" if name == "albedo" else " m"
        if abs(value) > limit:
            raise ErtiError(
                f"{source}: {key}.{name} = {value:g} is beyond the largest accepted {limit:g}{unit}"
            )


def _check_keys(d: Any, allowed: set[str], required: set[str], key: str, source: str) -> None:
    if not isinstance(d, dict):
        raise ErtiError(f"{source}: {key} must be a mapping, got {type(d).__name__}")
    unknown = sorted(str(k) for k in set(d) - allowed)
    if unknown:
        raise ErtiError(
            f"{source}: unknown key {key}.{unknown[0][:40]} (allowed: {sorted(allowed)})"
        )
    missing = sorted(required - set(d))
    if missing:
        raise ErtiError(f"{source}: missing key {key}.{missing[0]}")


@dataclass(frozen=True)
class Wall:
    """A vertical rectangle standing on the floor.

    Attributes
    ----------
    p0, p1 : tuple of float
        End points of its foot on the floor, (x, y) in metres; ``y >= 0``.
    height_m : float
        Height of its top edge above the floor (m), > 0.
    albedo : float
        Lambertian albedo (relative), >= 0.
    """

    p0: tuple[float, float]
    p1: tuple[float, float]
    height_m: float
    albedo: float = 1.0

    def validate(self, key: str = "wall", source: str = "scene") -> None:
        """Raise :class:`ErtiError` naming ``key`` if the wall is impossible."""
        if self.p0 == self.p1:
            raise ErtiError(f"{source}: {key}: p0 == p1, a wall needs two distinct end points")
        for name, p in (("p0", self.p0), ("p1", self.p1)):
            if p[1] < 0:
                raise ErtiError(f"{source}: {key}.{name} has y = {p[1]} < 0 (not hidden)")
        if not self.height_m > 0:
            raise ErtiError(f"{source}: {key}.height_m must be > 0, got {self.height_m}")
        if not self.albedo >= 0:
            raise ErtiError(f"{source}: {key}.albedo must be >= 0, got {self.albedo}")
        _check_bounds(
            key, source, x0=self.p0[0], y0=self.p0[1], x1=self.p1[0], y1=self.p1[1],
            height_m=self.height_m, albedo=self.albedo,
        )  # fmt: skip


@dataclass(frozen=True)
class Cylinder:
    """A vertical circular cylinder standing on the floor (a person, a pillar).

    Attributes
    ----------
    center : tuple of float
        Axis position (x, y) in metres.
    radius_m, height_m : float
        Radius and height (m), both > 0; the cylinder lies entirely at ``y > 0``.
    albedo : float
        Lambertian albedo (relative), >= 0.
    """

    center: tuple[float, float]
    radius_m: float
    height_m: float
    albedo: float = 1.0

    def validate(self, key: str = "cylinder", source: str = "scene") -> None:
        """Raise :class:`ErtiError` naming ``key`` if the cylinder is impossible."""
        if not self.radius_m > 0:
            raise ErtiError(f"{source}: {key}.radius_m must be > 0, got {self.radius_m}")
        if not self.height_m > 0:
            raise ErtiError(f"{source}: {key}.height_m must be > 0, got {self.height_m}")
        if not self.albedo >= 0:
            raise ErtiError(f"{source}: {key}.albedo must be >= 0, got {self.albedo}")
        _check_bounds(
            key, source, x=self.center[0], y=self.center[1], radius_m=self.radius_m,
            height_m=self.height_m, albedo=self.albedo,
        )  # fmt: skip
        if self.center[1] - self.radius_m <= 0:
            raise ErtiError(
                f"{source}: {key}: cylinder reaches y <= 0 (center y {self.center[1]}, "
                f"radius {self.radius_m}); it must stand wholly in the hidden half-plane"
            )


@dataclass(frozen=True)
class Ceiling:
    """A horizontal ceiling over the whole hidden room.

    Attributes
    ----------
    height_m : float
        Height above the floor (m), > 0.
    albedo : float
        Lambertian albedo (relative), >= 0.
    """

    height_m: float
    albedo: float = 1.0

    def validate(self, key: str = "ceiling", source: str = "scene") -> None:
        """Raise :class:`ErtiError` naming ``key`` if the ceiling is impossible."""
        if not self.height_m > 0:
            raise ErtiError(f"{source}: {key}.height_m must be > 0, got {self.height_m}")
        if not self.albedo >= 0:
            raise ErtiError(f"{source}: {key}.albedo must be >= 0, got {self.albedo}")
        _check_bounds(key, source, height_m=self.height_m, albedo=self.albedo)


@dataclass(frozen=True)
class Scene:
    """A hidden room: walls, cylinders and an optional ceiling.

    Attributes
    ----------
    walls : tuple of Wall
    cylinders : tuple of Cylinder
    ceiling : Ceiling or None
    name : str
        Free-form label (e.g. the built-in scene's name).
    """

    walls: tuple[Wall, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    ceiling: Ceiling | None = None
    name: str = ""

    def validate(self, source: str = "scene") -> None:
        """Raise :class:`ErtiError` naming the first impossible element."""
        for i, wall in enumerate(self.walls):
            wall.validate(f"walls[{i}]", source)
        for i, cyl in enumerate(self.cylinders):
            cyl.validate(f"cylinders[{i}]", source)
        if self.ceiling is not None:
            self.ceiling.validate("ceiling", source)

    def to_dict(self) -> dict:
        """Plain-data form (the YAML/JSON scene schema, without ``acquisition``)."""
        return {
            "name": self.name,
            "walls": [
                {"p0": list(w.p0), "p1": list(w.p1), "height_m": w.height_m, "albedo": w.albedo}
                for w in self.walls
            ],
            "cylinders": [
                {
                    "center": list(c.center),
                    "radius_m": c.radius_m,
                    "height_m": c.height_m,
                    "albedo": c.albedo,
                }
                for c in self.cylinders
            ],
            "ceiling": (
                None
                if self.ceiling is None
                else {"height_m": self.ceiling.height_m, "albedo": self.ceiling.albedo}
            ),
        }

    @classmethod
    def from_dict(cls, d: Any, source: str = "scene") -> Scene:
        """Build and validate a scene from its plain-data form.

        Parameters
        ----------
        d : dict
            Keys ``walls``, ``cylinders``, ``ceiling`` (each optional) and ``name``.
            Unknown keys are errors.
        source : str
            Name of the file or object, used in error messages.

        Raises
        ------
        ErtiError
            Naming the offending key.
        """
        _check_keys(d, {"name", "walls", "cylinders", "ceiling"}, set(), "scene", source)
        walls = []
        for i, w in enumerate(_list(d.get("walls"), "walls", source)):
            key = f"walls[{i}]"
            _check_keys(
                w, {"p0", "p1", "height_m", "albedo"}, {"p0", "p1", "height_m"}, key, source
            )
            walls.append(
                Wall(
                    p0=_point(w["p0"], f"{key}.p0", source),
                    p1=_point(w["p1"], f"{key}.p1", source),
                    height_m=_number(w["height_m"], f"{key}.height_m", source),
                    albedo=_number(w.get("albedo", 1.0), f"{key}.albedo", source),
                )
            )
        cylinders = []
        for i, c in enumerate(_list(d.get("cylinders"), "cylinders", source)):
            key = f"cylinders[{i}]"
            _check_keys(
                c,
                {"center", "radius_m", "height_m", "albedo"},
                {"center", "radius_m", "height_m"},
                key,
                source,
            )
            cylinders.append(
                Cylinder(
                    center=_point(c["center"], f"{key}.center", source),
                    radius_m=_number(c["radius_m"], f"{key}.radius_m", source),
                    height_m=_number(c["height_m"], f"{key}.height_m", source),
                    albedo=_number(c.get("albedo", 1.0), f"{key}.albedo", source),
                )
            )
        ceiling = None
        if d.get("ceiling") is not None:
            c = d["ceiling"]
            _check_keys(c, {"height_m", "albedo"}, {"height_m"}, "ceiling", source)
            ceiling = Ceiling(
                height_m=_number(c["height_m"], "ceiling.height_m", source),
                albedo=_number(c.get("albedo", 1.0), "ceiling.albedo", source),
            )
        name = d.get("name", "")
        if not isinstance(name, str):
            raise ErtiError(f"{source}: scene.name must be a string")
        # the name becomes the simulated measurement's source, the prefix of its messages
        if len(name) > MAX_NAME_LENGTH or not name.isprintable():
            raise ErtiError(
                f"{source}: scene.name must be one line of at most {MAX_NAME_LENGTH} printable "
                f"characters, got {short_repr(name)}"
            )
        scene = cls(walls=tuple(walls), cylinders=tuple(cylinders), ceiling=ceiling, name=name)
        scene.validate(source)
        return scene
