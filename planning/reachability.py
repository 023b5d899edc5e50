"""Action spaces from IK reachability (paper section 4.1): "if the exploratory arm action on an object
fails because no inverse kinematics solution was found, then that object is not in that arm's
action space".

Stored maps (``models/reachability/maps.npz``): for each arm and action kind, a boolean grid over
the table (cm) telling whether the hand's contact point can be placed there in that action's
posture (the kind's paddle face towards the stroke direction; planning/motor_skills.py). An action
on an object is reachable when every point of its hand stroke, from the pre-action pose next to the
object's landmark point to the end of the stroke, is; for the two-arm push, both hands' strokes.

    reachable(arm, kind, x, y)                         -> bool array (numpy broadcasting)
    reachable("right", "tap", x, y, distance_cm=20, size_cm=(4, 14.5), yaw_deg=0)

Defaults: an object of the sprism_a footprint (4 x 8 cm) at yaw 0, and the *shortest* paper
distance of the kind (tap 10, push 15) -- the action space of the action's start. Pass the real
size and distance for a given action (as `relaff act` does).

Regenerate the maps (after changing the robot or the skills): ``relaff reach --regenerate``.
The left arm's map is the mirror image of the right arm's (the robot model is mirror-symmetric by
construction, models/robot.py), so only the right arm is solved.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path

import numpy as np

from relaff_drake.actions import PAPER_DISTANCES_CM

MAPS_PATH = Path(__file__).resolve().parent.parent / "models" / "reachability" / "maps.npz"
# The grid over the hand contact point (table frame, cm). It reaches past the table so that
# strokes ending off the table's far edge are judged too.
GRID_X_CM = np.arange(-50.0, 50.0 + 1e-9, 2.0)
GRID_Y_CM = np.arange(0.0, 90.0 + 1e-9, 2.0)
STROKE_SAMPLE_CM = 2.0
DEFAULT_SIZE_CM = (4.0, 8.0)  # sprism_a's footprint
KINDS = ("tap", "push")


class MapsMissing(RuntimeError):
    pass


@functools.lru_cache(maxsize=4)
def load_maps(path: str = str(MAPS_PATH)) -> dict:
    """{"x": grid x (cm), "y": grid y (cm), ("right", "tap"): bool (ny, nx), ...}."""
    p = Path(path)
    if not p.exists():
        raise MapsMissing(f"{p}: no reachability maps; build them with `relaff reach --regenerate`")
    with np.load(p) as z:
        maps = {"x": z["x"], "y": z["y"]}
        for arm in ("left", "right"):
            for kind in KINDS:
                maps[(arm, kind)] = z[f"{arm}_{kind}"].astype(bool)
        for kind in KINDS:  # the left arm's postures are the right's, mirrored in x (same angles)
            q = z[f"right_{kind}_q"].astype(float)
            maps[("right", kind, "q")] = q
            maps[("left", kind, "q")] = q[:, ::-1]
    return maps


def pose_reachable(arm: str, kind: str, hx, hy, maps: dict | None = None) -> np.ndarray:
    """Whether ``arm``'s hand contact point can be at table (hx, hy) cm in ``kind``'s posture."""
    maps = maps or load_maps()
    gx, gy = maps["x"], maps["y"]
    hx, hy = np.broadcast_arrays(np.asarray(hx, float), np.asarray(hy, float))
    ix = np.rint((hx - gx[0]) / (gx[1] - gx[0])).astype(int)
    iy = np.rint((hy - gy[0]) / (gy[1] - gy[0])).astype(int)
    inside = (ix >= 0) & (ix < len(gx)) & (iy >= 0) & (iy < len(gy))
    grid = maps[(arm, kind)]
    out = np.zeros(hx.shape, dtype=bool)
    out[inside] = grid[iy[inside], ix[inside]]
    return out


def _half_extent(sx, sy, yaw_deg, along_x: bool):
    c, s = np.abs(np.cos(np.radians(yaw_deg))), np.abs(np.sin(np.radians(yaw_deg)))
    return (c * sx + s * sy) / 2.0 if along_x else (s * sx + c * sy) / 2.0


def stroke_starts(arm: str, kind: str, x, y, size_cm, yaw_deg):
    """Hand contact start points (table cm) of the action on objects at (x, y): {arm: (hx, hy)}.

    Same geometry as planning.motor_skills.hand_strokes, vectorised.
    """
    from planning.motor_skills import HAND_WIDTH_CM, PRE_ACTION_GAP_CM, TWO_ARM_MIN_SPACING_CM

    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    sx, sy = size_cm
    if kind == "tap":
        sign = 1.0 if arm == "right" else -1.0  # the right arm strikes the object's right side (-x)
        return {arm: (x - sign * (_half_extent(sx, sy, yaw_deg, True) + PRE_ACTION_GAP_CM), y)}
    hy = y - _half_extent(sx, sy, yaw_deg, False) - PRE_ACTION_GAP_CM
    if arm != "both":
        return {arm: (x, hy)}
    spacing = np.maximum(2 * _half_extent(sx, sy, yaw_deg, True) - HAND_WIDTH_CM, TWO_ARM_MIN_SPACING_CM)
    return {"left": (x + spacing / 2, hy), "right": (x - spacing / 2, hy)}


def reachable(arm: str, kind: str, x, y, distance_cm: float | None = None, size_cm=DEFAULT_SIZE_CM,
              yaw_deg: float = 0.0, maps: dict | None = None):
    """Is an object at table (x, y) cm in ``arm``'s action space for ``kind``?

    Args:
        arm: "left" | "right" | "both" ("both": the two-arm push; both hands' strokes reachable).
        kind: "tap" | "push".
        x, y: object centre(s), cm, table frame; scalars or numpy arrays (broadcast together).
        distance_cm: the stroke length; default the kind's shortest paper distance.
        size_cm: the object's footprint (x, y) cm at yaw 0 (a 3-tuple's height is ignored).
        yaw_deg: the object's yaw.
    Returns:
        A bool array of the broadcast shape (a numpy bool for scalar input).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown action kind {kind!r}; known: {', '.join(KINDS)}")
    if arm not in ("left", "right", "both") or (arm == "both" and kind != "push"):
        raise ValueError(f"{kind} takes arm {'left, right or both' if kind == 'push' else 'left or right'}, not {arm!r}")
    maps = maps or load_maps()
    D = min(PAPER_DISTANCES_CM[kind]) if distance_cm is None else float(distance_cm)
    direction = {"tap": {"right": (1.0, 0.0), "left": (-1.0, 0.0)}}.get(kind)
    starts = stroke_starts(arm, kind, x, y, tuple(size_cm)[:2], yaw_deg)
    n = max(2, int(np.ceil(D / STROKE_SAMPLE_CM)) + 1)
    ok = None
    for hand, (hx, hy) in starts.items():
        ux, uy = direction[hand] if direction else (0.0, 1.0)
        for s in np.linspace(0.0, D, n):
            r = pose_reachable(hand, kind, hx + ux * s, hy + uy * s, maps)
            ok = r if ok is None else ok & r
    return ok if ok.shape else np.bool_(ok)


def compute_maps(progress: bool = True, restarts: int = 2) -> dict:
    """Solve the right arm's IK over the grid; mirror it for the left arm.

    Rows are scanned from the robot outwards; each point first tries warm starts from its solved
    neighbours (left, below) and the home posture, then ``restarts`` random starts; then holes next
    to reachable cells are retried from every neighbour's posture (``_fill_holes``). The solved
    postures are kept (``("right", kind, "q")``: (ny, nx, 7), NaN where unreachable) so that the
    executor can start its own IK from them.

    Returns:
        The maps dict (as ``load_maps``) and the mean IK time per grid point under "ms_per_point".
    """
    from planning.motor_skills import CONTACT_HEIGHT_M, ArmIK
    from relaff_drake.frames import table_to_world_point, table_to_world_vector

    ik = ArmIK(seed=0)
    mine = ik.arm_index["right"]
    maps: dict = {"x": GRID_X_CM, "y": GRID_Y_CM}
    t0 = time.perf_counter()
    rows = range(len(GRID_Y_CM))
    if progress:
        from tqdm import tqdm

        rows = tqdm(rows, desc="IK reachability (right arm)", unit="row")
    ny, nx = len(GRID_Y_CM), len(GRID_X_CM)
    postures = {kind: np.full((ny, nx, 7), np.nan) for kind in KINDS}
    for iy in rows:
        for kind in KINDS:
            d_W = table_to_world_vector(1.0, 0.0) if kind == "tap" else table_to_world_vector(0.0, 1.0)
            P = postures[kind]
            for ix in range(nx):
                p_W = table_to_world_point(GRID_X_CM[ix], GRID_Y_CM[iy], CONTACT_HEIGHT_M * 100)
                seeds = [P[iy, ix - 1] if ix > 0 else None, P[iy - 1, ix] if iy > 0 else None]
                seeds = [s for s in seeds if s is not None and not np.isnan(s[0])]
                seeds.append(ik.q_home[mine])
                sol = None
                for k, seed7 in enumerate(seeds):
                    q = ik.q_home.copy()
                    q[mine] = seed7
                    sol = ik.solve("right", kind, p_W, d_W, q, restarts=restarts if k == len(seeds) - 1 else 0)
                    if sol is not None:
                        break
                if sol is not None:
                    P[iy, ix] = sol[mine]
    for kind in KINDS:
        _fill_holes(ik, kind, postures[kind], mine)
    n = 2 * nx * ny
    for kind in KINDS:
        ok = ~np.isnan(postures[kind][..., 0])
        maps[("right", kind)] = ok
        maps[("left", kind)] = ok[:, ::-1]  # x -> -x (GRID_X_CM is symmetric)
        # Mirrored arms take equal joint angles for mirrored poses (models/robot.py).
        maps[("right", kind, "q")] = postures[kind]
        maps[("left", kind, "q")] = postures[kind][:, ::-1]
    maps["ms_per_point"] = 1000.0 * (time.perf_counter() - t0) / n
    return maps


def _fill_holes(ik, kind: str, P: np.ndarray, mine, max_passes: int = 4) -> None:
    """Retry every unreachable cell next to a reachable one from each neighbour's posture.

    One row-scan misses cells where the warm start sits in the wrong posture branch (gaps between
    the two finger modes); a neighbour's solution usually reaches them.
    """
    from planning.motor_skills import CONTACT_HEIGHT_M
    from relaff_drake.frames import table_to_world_point, table_to_world_vector

    d_W = table_to_world_vector(1.0, 0.0) if kind == "tap" else table_to_world_vector(0.0, 1.0)
    ny, nx = P.shape[:2]
    tried: set = set()
    for _ in range(max_passes):
        ok = ~np.isnan(P[..., 0])
        added = 0
        for iy, ix in zip(*np.nonzero(~ok)):
            neighbours = [(iy + a, ix + b) for a in (-1, 0, 1) for b in (-1, 0, 1)
                          if (a or b) and 0 <= iy + a < ny and 0 <= ix + b < nx and ok[iy + a, ix + b]]
            p_W = table_to_world_point(GRID_X_CM[ix], GRID_Y_CM[iy], CONTACT_HEIGHT_M * 100)
            for cell in neighbours:
                if (iy, ix, cell) in tried:
                    continue
                tried.add((iy, ix, cell))
                q = ik.q_home.copy()
                q[mine] = P[cell]
                sol = ik.solve("right", kind, p_W, d_W, q, restarts=0)
                if sol is not None:
                    P[iy, ix] = sol[mine]
                    added += 1
                    break
        if not added:
            return


def seed_posture(arm: str, kind: str, hx: float, hy: float, maps: dict | None = None):
    """The stored 7 joint angles of ``arm`` for its contact point near table (hx, hy) cm, or None."""
    try:
        maps = maps or load_maps()
    except MapsMissing:
        return None
    gx, gy = maps["x"], maps["y"]
    ix = int(round((hx - gx[0]) / (gx[1] - gx[0])))
    iy = int(round((hy - gy[0]) / (gy[1] - gy[0])))
    if not (0 <= ix < len(gx) and 0 <= iy < len(gy)):
        return None
    q = maps[(arm, kind, "q")][iy, ix]
    return None if np.isnan(q[0]) else q.copy()


def save_maps(maps: dict, path: Path = MAPS_PATH) -> Path:
    assert np.allclose(maps["x"], -maps["x"][::-1]), "the mirror needs a grid symmetric in x"
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"{arm}_{kind}": maps[(arm, kind)] for arm in ("left", "right") for kind in KINDS}
    arrays.update({f"right_{kind}_q": maps[("right", kind, "q")].astype(np.float32) for kind in KINDS})
    np.savez_compressed(path, x=maps["x"], y=maps["y"], **arrays)
    load_maps.cache_clear()
    return path
