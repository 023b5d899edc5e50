"""Pictures of a perception result: both eyes, the segmentation and the disparity, with detections.

Landmark colours follow the paper's Figure 3: cyan the centre, black the near ("bottom") point,
magenta the right point, blue the left point; the fitted box's silhouette is drawn in white.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from perception.box_fit import box_corners_W, silhouette
from perception.camera import PinholeCamera
from perception.pipeline import PerceptionResult
from relaff_drake.frames import table_to_world_point

# BGR, for OpenCV drawing
_CYAN, _BLACK, _MAGENTA, _BLUE, _WHITE = (255, 255, 0), (0, 0, 0), (255, 0, 255), (255, 0, 0), (255, 255, 255)
_LANDMARK_COLOURS = {"near": _BLACK, "right": _MAGENTA, "left": _BLUE}


def _draw_detections(bgr: np.ndarray, camera: PinholeCamera, result: PerceptionResult) -> np.ndarray:
    out = bgr.copy()
    for o in result.objects:
        fit = result.fits.get(o.id)
        if fit is None or o.x is None:
            continue
        poly = silhouette(camera, box_corners_W(fit.x, fit.y, fit.yaw_deg, fit.dims_cm))
        cv2.polylines(out, [np.round(poly).astype(np.int32)], True, _WHITE, 1, cv2.LINE_AA)
        h = fit.dims_cm[2]
        centre = camera.project(table_to_world_point(o.x, o.y, h / 2))
        cv2.circle(out, tuple(int(round(c)) for c in centre), 3, _CYAN, -1)
        for name, (lx, ly) in o.landmarks.items():
            p = camera.project(table_to_world_point(lx, ly, h / 2))
            cv2.circle(out, tuple(int(round(c)) for c in p), 3, _LANDMARK_COLOURS[name], -1)
        label = o.id + ("" if not o.flags else " " + ",".join(o.flags))
        anchor = tuple(int(round(c)) for c in poly.min(axis=0) - [0, 4])
        cv2.putText(out, label, anchor, cv2.FONT_HERSHEY_SIMPLEX, 0.4, _WHITE, 1, cv2.LINE_AA)
    return out


def segmentation_image(result: PerceptionResult, colours: dict, eye: str = "left") -> np.ndarray:
    """Each object's region painted in its own colour on black (BGR)."""
    regions = result.regions[eye]
    shape = next(iter(regions.values())).image_shape if regions else (1, 1)
    out = np.zeros(shape + (3,), np.uint8)
    for oid, reg in regions.items():
        if reg.area:
            rgb = np.array(colours[oid]) * 255
            out[reg.full() > 0] = rgb[::-1].astype(np.uint8)
    return out


def disparity_image(disp: np.ndarray) -> np.ndarray:
    """The disparity as a false-colour BGR image (black where no match)."""
    valid = np.isfinite(disp)
    out = np.zeros(disp.shape + (3,), np.uint8)
    if valid.any():
        lo, hi = np.percentile(disp[valid], [1, 99])
        scaled = np.clip((disp - lo) / max(hi - lo, 1e-6) * 255, 0, 255)
        out = cv2.applyColorMap(np.nan_to_num(scaled).astype(np.uint8), cv2.COLORMAP_JET)
        out[~valid] = 0
    return out


def save_images(directory: str | Path, left_rgb, right_rgb, result: PerceptionResult, rig, colours) -> list[Path]:
    """Write left.png, right.png, segmentation.png and disparity.png (detections drawn) to ``directory``.

    Returns:
        The paths written.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    images = {
        "left.png": _draw_detections(cv2.cvtColor(left_rgb, cv2.COLOR_RGB2BGR), rig.left, result),
        "right.png": _draw_detections(cv2.cvtColor(right_rgb, cv2.COLOR_RGB2BGR), rig.right, result),
        "segmentation.png": _draw_detections(segmentation_image(result, colours, "left"), rig.left, result),
        "disparity.png": _draw_detections(disparity_image(result.disparity), rig.left, result),
    }
    paths = []
    for name, img in images.items():
        p = d / name
        if not cv2.imwrite(str(p), img):
            raise OSError(f"cannot write {p}")
        paths.append(p)
    return paths
