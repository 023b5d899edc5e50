"""Stereo perception of the known objects from one pair of colour images (no Drake here).

Stages (each timed): segmentation of every object's colour in both eyes; the dense disparity
(StereoSGBM); the region centroids and their triangulation (the paper's location, kept as the fit's
starting point and for comparison); per object the paper's size, the shape that follows, a
table-plane box fit for the centre, landmarks and flags.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from perception import segmentation as seg
from perception.box_fit import BoxFit, eye_evidence, fit_box, silhouette_mask
from perception.camera import StereoRig
from perception.landmarks import landmarks
from perception.size_shape import MomentEllipse, paper_size_cm
from perception.stereo import check_rectified, disparity, make_matcher, triangulate
from relaff_drake import observation as obs
from relaff_drake.catalogue import CATALOGUE, SHAPES
from relaff_drake.frames import world_to_table_point

OCCLUDED_FRACTION = 0.03    # share of the fitted silhouette covered by other objects
MERGED_AREA_RATIO = 1.35    # region area / fitted silhouette area above which it may hold two
POOR_FIT_PX = 1.5           # robust outline residual above which no catalogue box explains it
MIN_SIGMA_CM = 0.25         # the fit's own covariance ignores model and pixel-grid errors


def shape_from_size(size_cm: float | None) -> str | None:
    """sprism, bprism or lbar from the paper's size: the nearest of the catalogue's sizes.

    The measured size is the 3D length of the region's major axis; for the prisms, seen from the
    front, that axis runs from the bottom front edge to the top back edge (the diagonal of length y
    and height z), for the bar along its length x. The class boundaries lie half-way between the
    largest size of one shape and the smallest of the next.
    """
    if size_cm is None:
        return None
    best, dist = None, np.inf
    for m in CATALOGUE.values():
        sx, sy, sz = m.size_cm
        expected = sx if m.shape == "lbar" else float(np.hypot(sy, sz))
        if abs(size_cm - expected) < dist:
            best, dist = m.shape, abs(size_cm - expected)
    return best


@dataclass
class PerceptionResult:
    """What one frame pair gave: the objects, and the intermediate products for display and tests."""

    objects: list[obs.ObservedObject]
    timings_ms: dict[str, float]
    masks: dict[str, dict[str, np.ndarray]]  # eye -> id -> 0/1 mask
    disparity: np.ndarray
    centroid_W: dict[str, np.ndarray] = field(default_factory=dict)  # triangulated region centroids
    ellipses: dict[str, MomentEllipse] = field(default_factory=dict)
    size_shape: dict[str, str | None] = field(default_factory=dict)  # shape from size alone
    fits: dict[str, BoxFit] = field(default_factory=dict)


class StereoPerceiver:
    """Perceives the objects it is told about (ids and colours) in pairs of images from ``rig``."""

    def __init__(self, rig: StereoRig, colours: dict[str, tuple[float, float, float]]):
        """
        Args:
            rig: the two eyes (intrinsics and world poses).
            colours: object id -> RGB colour in [0, 1], as in the scene.
        Raises:
            ValueError: a colour that cannot be segmented, or eyes that are not rectified.
        """
        check_rectified(rig)
        self.rig = rig
        self.ids = list(colours)
        self.classes = seg.colour_classes(colours)
        self.groups = seg.same_colour_groups(self.classes)
        self.matcher = make_matcher()

    # -- stages -------------------------------------------------------------------------------
    def segment(self, rgb: np.ndarray) -> tuple[dict[str, np.ndarray], set[str]]:
        """Each object's region (0/1 mask) in one image, and the ids whose region may hold two."""
        hsv = seg.to_hsv(rgb)
        masks, merged = {}, set()
        for group in self.groups:
            mask = seg.colour_mask(hsv, self.classes[group[0]])
            if len(group) == 1:
                masks[group[0]] = mask
                continue
            # Same-coloured objects: one region each, in image left-to-right order; too few
            # regions means some touch and merged into one.
            comps = seg.components(mask)[:len(group)]
            comps.sort(key=lambda m: np.nonzero(m)[1].mean())
            for i, oid in enumerate(sorted(group)):
                masks[oid] = comps[i] if i < len(comps) else np.zeros_like(mask)
            if len(comps) < len(group):
                merged.update(group)
        return masks, merged

    def perceive(self, left_rgb: np.ndarray, right_rgb: np.ndarray) -> PerceptionResult:
        """All objects from one frame pair (RGB uint8 images, H x W x 3)."""
        t = {}
        t0 = time.perf_counter()
        left, merged_l = self.segment(left_rgb)
        right, merged_r = self.segment(right_rgb)
        merged = merged_l | merged_r
        t["segment"] = (time.perf_counter() - t0) * 1e3

        t0 = time.perf_counter()
        disp = disparity(left_rgb, right_rgb, self.matcher)
        t["disparity"] = (time.perf_counter() - t0) * 1e3

        t0 = time.perf_counter()
        area = {eye: {i: int(m.sum()) for i, m in masks.items()} for eye, masks in (("left", left), ("right", right))}
        centroid_W = {}
        both = [i for i in self.ids if area["left"][i] and area["right"][i]]
        if both:
            cl = np.array([np.argwhere(left[i])[:, ::-1].mean(axis=0) for i in both])
            cr = np.array([np.argwhere(right[i])[:, ::-1].mean(axis=0) for i in both])
            centroid_W = dict(zip(both, triangulate(self.rig, cl, cr)))
        t["triangulate"] = (time.perf_counter() - t0) * 1e3

        t0 = time.perf_counter()
        union = {"left": np.zeros(left_rgb.shape[:2], np.uint8), "right": np.zeros(left_rgb.shape[:2], np.uint8)}
        for eye, masks in (("left", left), ("right", right)):
            for m in masks.values():
                union[eye] |= m
        result = PerceptionResult([], t, {"left": left, "right": right}, disp, centroid_W)
        for oid in self.ids:
            result.objects.append(self._object(oid, left[oid], right[oid], union, disp, centroid_W.get(oid),
                                               oid in merged, result))
        t["fit"] = (time.perf_counter() - t0) * 1e3
        t["total"] = sum(v for k, v in t.items() if k != "total")
        return result

    # -- one object ---------------------------------------------------------------------------
    def _object(self, oid, mask_l, mask_r, union, disp, centroid, merged, result) -> obs.ObservedObject:
        eyes, flags = [], []
        cams = {"left": (self.rig.left, mask_l), "right": (self.rig.right, mask_r)}
        for eye, (cam, mask) in cams.items():
            if mask.any():
                ev = eye_evidence(cam, mask, union[eye] & (1 - mask))
                if ev is not None:
                    eyes.append((eye, ev))
                if _touches_border(mask):
                    flags.append(obs.FLAG_BORDER)
        if not eyes:
            return obs.ObservedObject.missing(oid)
        if len(eyes) == 1:
            flags.append(obs.FLAG_ONE_EYE)
        if merged:
            flags.append(obs.FLAG_MERGED)

        size, ellipse = (paper_size_cm(mask_l, disp, self.rig) if mask_l.any() else (None, None))
        result.ellipses[oid] = ellipse
        shape_seen = shape_from_size(size)
        result.size_shape[oid] = shape_seen

        # Start the fit from the triangulated centroid, or from one eye's centroid on the table.
        if centroid is not None:
            start = world_to_table_point(centroid)
        else:
            eye, ev = eyes[0]
            mask = cams[eye][1]
            uv = np.argwhere(mask)[:, ::-1].mean(axis=0)
            start = world_to_table_point(ev.camera.backproject_to_plane(uv[None], 0.04)[0])
        evidence = [ev for _, ev in eyes]
        best = self._best_fit(evidence, (float(start[0]), float(start[1])), shape_seen)
        if best is None:
            return obs.ObservedObject(oid, shape_seen, None, None, size_cm=size,
                                      flags=tuple(dict.fromkeys(flags + [obs.FLAG_MISSING])))
        model_name, fit = best
        result.fits[oid] = fit

        # Occlusion and merges: compare the fitted silhouette with what each eye shows.
        for eye, ev in eyes:
            cam, mask = cams[eye]
            pred = silhouette_mask(cam, fit, mask.shape)
            n_pred = max(int(pred.sum()), 1)
            others = union[eye] & (1 - mask)
            if (pred & others).sum() / n_pred > OCCLUDED_FRACTION:
                flags.append(obs.FLAG_OCCLUDED)
            if mask.sum() / n_pred > MERGED_AREA_RATIO:
                flags.append(obs.FLAG_MERGED)
        if fit.rms_px > POOR_FIT_PX:
            flags.append(obs.FLAG_POOR_FIT)
        flags = tuple(dict.fromkeys(flags))

        sigma = max(float(np.sqrt(np.max(np.linalg.eigvalsh(fit.cov_xy_cm2)))), MIN_SIGMA_CM)
        for flag, factor in ((obs.FLAG_OCCLUDED, 3.0), (obs.FLAG_BORDER, 4.0), (obs.FLAG_ONE_EYE, 2.0),
                             (obs.FLAG_MERGED, 10.0), (obs.FLAG_POOR_FIT, 3.0)):
            if flag in flags:
                sigma *= factor
        dims = CATALOGUE[model_name].size_cm
        return obs.ObservedObject(
            oid, CATALOGUE[model_name].shape, fit.x, fit.y, fit.yaw_deg, size,
            landmarks(fit.x, fit.y, fit.yaw_deg, dims[0], dims[1]), flags, sigma, model_name)

    def _best_fit(self, evidence, xy0, shape_seen) -> tuple[str, BoxFit] | None:
        """Fit the catalogue models of the shape seen (all models when that fails) and keep the best."""
        def fits_of(shapes):
            out = []
            for name, m in CATALOGUE.items():
                if m.shape in shapes:
                    f = fit_box(evidence, m.size_cm, (xy0[0], xy0[1], 0.0))
                    if f is not None:
                        out.append((name, f))
            return out

        fits = fits_of({shape_seen}) if shape_seen else []
        if not fits or min(f.rms_px for _, f in fits) > POOR_FIT_PX:
            fits = fits_of(set(SHAPES))
        if not fits:
            return None
        return min(fits, key=lambda nf: nf[1].rms_px)


def _touches_border(mask: np.ndarray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())
