"""Scene files (docs/scene-format.md): load, validate, write. Table frame, centimetres, degrees.

Every part of the system (CLI, simulator, perception output, planner, evaluation) reads scenes
through this module, and a scene that breaks the contract is refused here with a message naming the
file, the object and the reason. Nothing is moved, clipped or dropped.
"""

from __future__ import annotations

import colorsys
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from relaff_drake.errors import UserError
from relaff_drake.catalogue import (CATALOGUE, MIN_HUE_SEPARATION_DEG, MIN_SEGMENTABLE_SATURATION,
                                    MIN_SEGMENTABLE_VALUE, TABLE_X_CM, TABLE_Y_CM, hue_deg, hue_distance,
                                    palette_color, segmentable)

ID_PATTERN = re.compile(r"^[a-z][a-z0-9_]*$")
GOALS = (1, 2, 3, 4)
# Objects may touch (a tap on an object touching a neighbour is part of the paper); they overlap
# when their footprints interpenetrate by more than this.
OVERLAP_TOLERANCE_CM = 0.05

_OBJECT_FIELDS = {"id", "model", "x", "y", "yaw_deg", "color"}
_SCENE_FIELDS = {"frame", "objects", "goal", "name"}


class SceneError(UserError, ValueError):
    """A scene that breaks the contract of docs/scene-format.md."""


@dataclass(frozen=True)
class SceneObject:
    id: str
    model: str
    x: float  # cm, table frame
    y: float  # cm, table frame
    yaw_deg: float = 0.0
    color: tuple[float, float, float] = (0.5, 0.5, 0.5)

    @property
    def shape(self) -> str:
        return CATALOGUE[self.model].shape

    @property
    def size_cm(self) -> tuple[float, float, float]:
        return CATALOGUE[self.model].size_cm

    def footprint(self) -> np.ndarray:
        """The four corners (4, 2) of the object's footprint on the table, cm, counter-clockwise."""
        return footprint_corners(self.x, self.y, self.size_cm[0], self.size_cm[1], self.yaw_deg)


@dataclass(frozen=True)
class Scene:
    objects: tuple[SceneObject, ...]
    goal: int | None = None
    name: str | None = None
    source: str = "<scene>"  # where it was read from, for messages

    def object(self, object_id: str) -> SceneObject:
        for o in self.objects:
            if o.id == object_id:
                return o
        raise KeyError(f"{self.source}: no object {object_id!r} (objects: {', '.join(self.ids)})")

    @property
    def ids(self) -> list[str]:
        return [o.id for o in self.objects]

    def with_poses(self, poses: dict[str, tuple[float, float, float]]) -> "Scene":
        """A copy with new (x, y, yaw_deg) for the objects named in ``poses`` (no validation)."""
        objs = []
        for o in self.objects:
            if o.id in poses:
                x, y, yaw = poses[o.id]
                o = SceneObject(o.id, o.model, float(x), float(y), float(yaw), o.color)
            objs.append(o)
        return Scene(tuple(objs), self.goal, self.name, self.source)

    def to_dict(self) -> dict:
        d: dict = {"frame": "table"}
        if self.name is not None:
            d["name"] = self.name
        if self.goal is not None:
            d["goal"] = self.goal
        d["objects"] = [
            {"id": o.id, "model": o.model, "x": round(o.x, 4), "y": round(o.y, 4),
             "yaw_deg": round(o.yaw_deg, 4), "color": list(o.color)}
            for o in self.objects
        ]
        return d


def footprint_corners(x: float, y: float, sx: float, sy: float, yaw_deg: float) -> np.ndarray:
    """Corners (4, 2) of a box footprint of size (sx, sy) centred at (x, y), yaw CCW from above.

    The table frame is left-handed (x to the robot's left, y away), so a CCW turn seen from above
    turns +y towards +x: x' = x cos + y sin, y' = -x sin + y cos.
    """
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    local = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2.0
    rot = np.array([[c, s], [-s, c]])
    return local @ rot.T + np.array([x, y])


def footprint_penetration(a: np.ndarray, b: np.ndarray) -> float:
    """How far two convex footprints interpenetrate (cm, <= 0 when apart), separating-axis test."""
    depth = math.inf
    for poly in (a, b):
        for i in range(len(poly)):
            edge = poly[(i + 1) % len(poly)] - poly[i]
            axis = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
            pa, pb = a @ axis, b @ axis
            depth = min(depth, min(pa.max(), pb.max()) - max(pa.min(), pb.min()))
    return depth


def _number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SceneError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def parse_scene(data, source: str = "<scene>") -> Scene:
    """A validated Scene from parsed JSON ``data``; SceneError names ``source``, object and reason."""
    if not isinstance(data, dict):
        raise SceneError(f"{source}: a scene is a JSON object, got {type(data).__name__}")
    unknown = set(data) - _SCENE_FIELDS
    if unknown:
        raise SceneError(f"{source}: unknown scene field(s) {sorted(unknown)}; allowed: {sorted(_SCENE_FIELDS)}")
    if data.get("frame", "table") != "table":
        raise SceneError(f"{source}: frame must be 'table', got {data.get('frame')!r}")
    goal = data.get("goal")
    if goal is not None and (isinstance(goal, bool) or goal not in GOALS):
        raise SceneError(f"{source}: goal must be one of {list(GOALS)}, got {goal!r}")
    name = data.get("name")
    if name is not None and not isinstance(name, str):
        raise SceneError(f"{source}: name must be a string, got {name!r}")
    raw = data.get("objects")
    if not isinstance(raw, list) or not raw:
        raise SceneError(f"{source}: 'objects' must be a non-empty list")

    ids: list[str] = []
    for i, o in enumerate(raw):
        if not isinstance(o, dict):
            raise SceneError(f"{source}: objects[{i}] must be a JSON object")
        oid = o.get("id")
        if not isinstance(oid, str) or not ID_PATTERN.match(oid):
            raise SceneError(
                f"{source}: objects[{i}]: id {oid!r} is not a lowercase identifier "
                "(a letter, then letters, digits or '_')"
            )
        if oid in ids:
            raise SceneError(f"{source}: object {oid!r}: id repeats (objects[{ids.index(oid)}] and objects[{i}])")
        ids.append(oid)
    order = {oid: rank for rank, oid in enumerate(sorted(ids))}

    objects: list[SceneObject] = []
    for o, oid in zip(raw, ids):
        where = f"{source}: object {oid!r}"
        unknown = set(o) - _OBJECT_FIELDS
        if unknown:
            raise SceneError(f"{where}: unknown field(s) {sorted(unknown)}; allowed: {sorted(_OBJECT_FIELDS)}")
        model = o.get("model")
        if not isinstance(model, str) or model not in CATALOGUE:
            raise SceneError(f"{where}: unknown model {model!r}; known models: {', '.join(CATALOGUE)}")
        for key in ("x", "y"):
            if key not in o:
                raise SceneError(f"{where}: missing field {key!r}")
        try:
            x = _number(o["x"], "x")
            y = _number(o["y"], "y")
            yaw = _number(o.get("yaw_deg", 0.0), "yaw_deg")
        except SceneError as e:
            raise SceneError(f"{where}: {e}") from None
        if "color" in o:
            c = o["color"]
            if (not isinstance(c, list) or len(c) != 3
                    or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 1 for v in c)):
                raise SceneError(f"{where}: color must be a list of three numbers in [0, 1], got {c!r}")
            color = tuple(float(v) for v in c)
            if not segmentable(color):
                _, sat, val = colorsys.rgb_to_hsv(*color)
                raise SceneError(f"{where}: color {c!r} is too grey or dark for colour segmentation (needs HSV "
                                 f"saturation >= {MIN_SEGMENTABLE_SATURATION} and value >= {MIN_SEGMENTABLE_VALUE}; "
                                 f"it has {sat:.2f} and {val:.2f})")
        else:
            try:
                color = palette_color(order[oid])
            except ValueError as e:
                raise SceneError(f"{where}: {e}") from None
        objects.append(SceneObject(oid, model, x, y, yaw, color))

    for i, a in enumerate(objects):  # perception tells the objects apart by colour alone
        for b in objects[i + 1:]:
            apart = hue_distance(hue_deg(a.color), hue_deg(b.color))
            if apart < MIN_HUE_SEPARATION_DEG:
                raise SceneError(f"{source}: object {b.id!r}: its color {list(b.color)} is {apart:.1f} degrees of hue "
                                 f"from object {a.id!r}'s {list(a.color)}; colour segmentation needs "
                                 f"{MIN_HUE_SEPARATION_DEG:g} (each object its own colour)")
    for obj in objects:
        corners = obj.footprint()
        if (corners[:, 0].min() < TABLE_X_CM[0] or corners[:, 0].max() > TABLE_X_CM[1]
                or corners[:, 1].min() < TABLE_Y_CM[0] or corners[:, 1].max() > TABLE_Y_CM[1]):
            raise SceneError(
                f"{source}: object {obj.id!r}: lies off the table (footprint x "
                f"[{corners[:, 0].min():.1f}, {corners[:, 0].max():.1f}], y [{corners[:, 1].min():.1f}, "
                f"{corners[:, 1].max():.1f}] cm; the table is x {list(TABLE_X_CM)}, y {list(TABLE_Y_CM)})"
            )
    for i, a in enumerate(objects):
        for b in objects[i + 1:]:
            depth = footprint_penetration(a.footprint(), b.footprint())
            if depth > OVERLAP_TOLERANCE_CM:
                raise SceneError(f"{source}: object {b.id!r}: overlaps object {a.id!r} by {depth:.2f} cm")
    return Scene(tuple(objects), goal, name, source)


def _read_json(path: Path):
    try:
        text = path.read_text()
    except OSError as e:
        raise SceneError(f"{path}: cannot read: {e.strerror}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise SceneError(f"{path}:{e.lineno}:{e.colno}: not valid JSON: {e.msg}") from None


def load_scene(path: str | Path) -> Scene:
    """Read and validate one scene file."""
    path = Path(path)
    return parse_scene(_read_json(path), str(path))


def load_scene_list(path: str | Path) -> list[Scene]:
    """Read a scene list (a JSON array of scenes); a bad scene is named by its index."""
    path = Path(path)
    data = _read_json(path)
    if not isinstance(data, list):
        raise SceneError(f"{path}: a scene list is a JSON array of scenes, got {type(data).__name__}")
    return [parse_scene(s, f"{path}[{i}]") for i, s in enumerate(data)]


def save_scene(scene: Scene, path: str | Path) -> None:
    Path(path).write_text(json.dumps(scene.to_dict(), indent=2) + "\n")


def save_scene_list(scenes: list[Scene], path: str | Path) -> None:
    Path(path).write_text(json.dumps([s.to_dict() for s in scenes], indent=2) + "\n")
