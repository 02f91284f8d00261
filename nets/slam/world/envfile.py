"""The environment JSON format: find a file, parse it, check its schema.

This module knows only the *file* (keys, types, version); whether the geometry makes sense (finite
coordinates, no zero-length edges, places clear of obstacles) is checked by
:class:`nets.slam.world.geometry.Environment`, so that environments built in code are held to the same
rules. Both raise :class:`InvalidEnvironment` with messages that start with the file they came from.

Format (see ``docs/environments.md`` for the full description and a copyable example)::

    {"format": "neuromesh-env", "version": 1, "name": "...", "description": "...",
     "bounds": [xmin, ymin, xmax, ymax],            # optional; default 4 m x 4 m centred on place 0
     "places": [[x, y], ...],
     "obstacles": [{"name": "...", "points": [[x, y], ...], "closed": true}, ...]}
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

FORMAT = "neuromesh-env"
VERSION = 1
BUILTIN = ("1", "2", "3", "4", "maze")

_TOP_KEYS = {"format", "version", "name", "description", "bounds", "places", "obstacles"}
_TOP_REQUIRED = {"format", "version", "name", "places", "obstacles"}
_OBSTACLE_KEYS = {"name", "points", "closed"}


class InvalidEnvironment(ValueError):
    """An environment file or definition that cannot be used; the message names file, item and value."""


def locate(name_or_path: str | Path) -> tuple[str, str]:
    """Return (source label, JSON text) for a built-in name or a file path."""
    key = str(name_or_path)
    if key in BUILTIN:
        ref = resources.files("nets.slam").joinpath("envs", f"{key}.json")
        return f"nets/slam/envs/{key}.json", ref.read_text(encoding="utf-8")
    path = Path(key)
    if path.suffix == ".json" or len(path.parts) > 1:  # meant as a file
        if path.is_dir():
            raise InvalidEnvironment(f"environment file {key!r} is a directory")
        if not path.exists():
            raise InvalidEnvironment(f"environment file {key!r} does not exist (built-in: {', '.join(BUILTIN)})")
    if not path.is_file():
        raise InvalidEnvironment(
            f"unknown environment {key!r}: give one of {', '.join(BUILTIN)} or the path of a .json file"
        )
    try:
        return str(path), path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InvalidEnvironment(f"{path}: cannot read: {e}") from e


def parse(text: str, source: str) -> dict[str, Any]:
    """Parse and schema-check an environment file; return the fields for ``Environment``.

    Coordinates are returned as given (numbers); their finiteness and the geometry are checked later.
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise InvalidEnvironment(f"{source}: not valid JSON: {e}") from e
    if not isinstance(data, dict):
        raise InvalidEnvironment(f"{source}: the top level must be a JSON object, got {type(data).__name__}")
    _check_keys(data, _TOP_KEYS, _TOP_REQUIRED, source)
    if data["format"] != FORMAT:
        raise InvalidEnvironment(f"{source}: format is {data['format']!r}, expected {FORMAT!r}")
    if data["version"] != VERSION or isinstance(data["version"], bool):
        raise InvalidEnvironment(f"{source}: version {data['version']!r}, this reader knows version {VERSION}")
    name = _string(data["name"], f"{source}: name")
    description = _string(data.get("description", ""), f"{source}: description")
    bounds = None
    if "bounds" in data:
        bounds = _numbers(data["bounds"], f"{source}: bounds")
        if len(bounds) != 4:
            raise InvalidEnvironment(f"{source}: bounds must be [xmin, ymin, xmax, ymax], got {data['bounds']!r}")
    places = _points(data["places"], source, "places", "place")
    obstacles = data["obstacles"]
    if not isinstance(obstacles, list):
        raise InvalidEnvironment(f"{source}: obstacles must be a list, got {type(obstacles).__name__}")
    parsed = [_obstacle(ob, i, source) for i, ob in enumerate(obstacles)]
    return dict(name=name, description=description, bounds=bounds, places=places, obstacles=parsed, source=source)


def _obstacle(ob: Any, index: int, source: str) -> dict[str, Any]:
    where = f"{source}: {obstacle_label(index, '')}"
    if not isinstance(ob, dict):
        raise InvalidEnvironment(f"{where}: must be an object with 'points', got {type(ob).__name__}")
    name = _string(ob.get("name", ""), f"{where}: name")
    where = f"{source}: {obstacle_label(index, name)}"
    _check_keys(ob, _OBSTACLE_KEYS, {"points"}, where)
    closed = ob.get("closed", False)
    if not isinstance(closed, bool):
        raise InvalidEnvironment(f"{where}: closed must be true or false, got {closed!r}")
    points = _points(ob["points"], where, "points", "point")
    return dict(name=name, points=points, closed=closed)


def obstacle_label(index: int, name: str) -> str:
    """How messages name an obstacle: by index, and by name when it has one."""
    return f"obstacle {index} ({name!r})" if name else f"obstacle {index}"


def _check_keys(obj: dict, allowed: set[str], required: set[str], where: str) -> None:
    unknown = sorted(set(obj) - allowed)
    if unknown:
        raise InvalidEnvironment(f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})")
    missing = sorted(required - set(obj))
    if missing:
        raise InvalidEnvironment(f"{where}: missing key {missing[0]!r}")


def _string(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise InvalidEnvironment(f"{where} must be a string, got {value!r}")
    return value


def _numbers(value: Any, where: str) -> list[float]:
    if not isinstance(value, list):
        raise InvalidEnvironment(f"{where} must be a list of numbers, got {value!r}")
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise InvalidEnvironment(f"{where}[{i}] must be a number, got {v!r}")
    return [float(v) for v in value]


def _points(value: Any, where: str, field: str, item: str) -> list[list[float]]:
    if not isinstance(value, list):
        raise InvalidEnvironment(f"{where}: {field} must be a list of [x, y] pairs, got {value!r}")
    out = []
    for i, p in enumerate(value):
        xy = _numbers(p, f"{where}: {item} {i}")
        if len(xy) != 2:
            raise InvalidEnvironment(f"{where}: {item} {i} must be [x, y], got {p!r}")
        out.append(xy)
    return out
