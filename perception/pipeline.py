"""Stereo perception of the known objects from one pair of colour images (no Drake here).

Stages (each timed): segmentation of every object's colour in both eyes; the dense disparity
(StereoSGBM); the region centroids and their triangulation (the paper's location, kept as the fit's
starting point and for comparison); per object the paper's size, the shape that follows, a
table-plane box fit for the centre, landmarks and flags.

The shape: the paper's size gives the first guess, and the catalogue boxes of that shape are fitted
to the outlines. The disparity of plain paint is noisy (the size's error reaches 5 cm now and then),
so when no box of that shape explains the outline, the other shapes' boxes are fitted too and the
best-fitting box decides. The reported shape is that box's. A push may knock a prism over: when no
upright box explains the outline, the boxes lying on a side are fitted too (the fit's dims say how
the box rests). A fit that still explains nothing reports a sigma as large as a tilt could make its
error (issue 7; docs/benchmarks.md "Issue 7: perception's poor fits").
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from perception import segmentation as seg
from perception.box_fit import BoxFit, box_corners_W, eye_evidence, fit_box, silhouette, silhouette_mask
from perception.camera import StereoRig
from perception.landmarks import landmarks
from perception.size_shape import MomentEllipse, paper_size_cm
from perception.stereo import DISPARITY_IMAGE_SCALE, check_rectified, disparity, make_matcher, triangulate
from relaff_drake import observation as obs
from relaff_drake.catalogue import CATALOGUE, SHAPES
from relaff_drake.frames import table_to_world_point, world_to_table_point

OCCLUDED_FRACTION = 0.03    # share of the fitted silhouette covered by other objects
MERGED_AREA_RATIO = 1.35    # region area / fitted silhouette area above which it may hold two
POOR_FIT_PX = 1.5           # robust outline residual above which no catalogue box explains it
GOOD_COST_PX = 0.6          # outline cost (BoxFit.cost_px) of a box that explains its region:
                            # right models score 0.2-0.4 px here, a wrong shape 0.9 px and more
WRONG_BASIN_COST_PX = 1.5   # ... above which the fit is lost (a wrong yaw basin: 2 px and more);
                            # a sibling of the right shape, a centimetre off, scores 0.4-0.9 px
SIBLING_ITERATIONS = 3      # LM steps for the second model of a shape, from the first one's pose
# No box resting on the table explains a poor fit's outline: in the physics loop such a box leans
# on a neighbour or is half hidden by the hand, and its fitted centre was 2.6-3.2 cm off while the
# fit's covariance, the two eyes' separate fits (within 0.5 cm of each other) and refits without
# the worst-fitting outline points (within 0.3 cm) all looked sure: the error is the model's, shared
# by every point. A box tilted by t about a base edge moves its centre by h/2 sin(t) over the
# table, so half the fitted height is what such a detection can promise.
POOR_FIT_SIGMA_OF_HEIGHT = 0.5
AMBIGUOUS_COST_PX = 0.1     # rival fits this close in cost explain the outline as well as the best
MIN_SIGMA_CM = 0.25         # the fit's own covariance ignores model and pixel-grid errors
# An occluded object's sigma is the fit's times this. Its centre is as good as a clean one's (the
# physics evaluation: 635 occluded detections, median error 0.02 cm, p95 0.11 cm) except for a 1%
# tail of 2-4 cm that no Gaussian width covers; the earlier factor of 3 (0.75 cm) bought nothing
# for that tail and let the filter's prediction pull beliefs off good sightings (replaying the 120
# physics episodes' estimator: beliefs more than 1 cm off 50 with 3, 22 with 1.5, 22 with 1).
OCCLUDED_SIGMA_FACTOR = 1.5
MAX_SIGMA_CM = 50.0         # "anywhere on the table": a degenerate fit says no more than that


# The faces a box can rest on, as which of its (x, y, z) sizes stand vertical: upright (z), on
# its side (x up: the prisms' usual fall, 4 cm thick) and on its end (y up). Yaw is fitted, so a
# footprint and the same footprint turned by 90 degrees are one face.
RESTING_FACES = ((0, 1, 2), (2, 1, 0), (0, 2, 1))


def resting_dims(size_cm, face: int) -> tuple[float, float, float]:
    """The (footprint x, footprint y, height) of a box of ``size_cm`` resting on face ``face``."""
    return tuple(float(size_cm[i]) for i in RESTING_FACES[face])


def is_upright(model_name: str, fit: BoxFit) -> bool:
    """Whether ``fit`` poses the model standing on its base (False: lying on a side)."""
    return tuple(fit.dims_cm) == resting_dims(CATALOGUE[model_name].size_cm, 0)


def expected_size_cm(model_name: str) -> float:
    """The paper's size a catalogue model should measure, seen from the front (cm).

    The size is the 3D length of the region's major axis: for the prisms, seen from the front,
    that axis runs from the bottom front edge to the top back edge (the diagonal of the box's y
    length and its height z); for the bar it runs along its length x.
    """
    sx, sy, sz = CATALOGUE[model_name].size_cm
    return sx if CATALOGUE[model_name].shape == "lbar" else float(np.hypot(sy, sz))


def shape_from_size(size_cm: float | None) -> str | None:
    """sprism, bprism or lbar from the paper's size: the shape of the catalogue model whose
    expected size (expected_size_cm) is nearest."""
    if size_cm is None:
        return None
    best = min(CATALOGUE, key=lambda name: abs(size_cm - expected_size_cm(name)))
    return CATALOGUE[best].shape


@dataclass
class PerceptionResult:
    """What one frame pair gave: the objects, and the intermediate products for display and tests."""

    objects: list[obs.ObservedObject]
    timings_ms: dict[str, float]
    regions: dict[str, dict[str, seg.Region]]  # eye -> id -> region
    disparity: np.ndarray
    centroid_W: dict[str, np.ndarray] = field(default_factory=dict)  # triangulated region centroids
    ellipses: dict[str, MomentEllipse] = field(default_factory=dict)
    size_shape: dict[str, str | None] = field(default_factory=dict)  # shape from size alone
    fits: dict[str, BoxFit] = field(default_factory=dict)
    cpu_ms: dict[str, float] = field(default_factory=dict)  # process CPU time per stage (all threads)
    candidates: dict[str, list[tuple[str, BoxFit]]] = field(default_factory=dict)  # every fit made

    def object(self, object_id: str) -> obs.ObservedObject:
        return next(o for o in self.objects if o.id == object_id)


class StereoPerceiver:
    """Perceives the objects it is told about (ids and colours) in pairs of images from ``rig``."""

    def __init__(self, rig: StereoRig, colours: dict[str, tuple[float, float, float]],
                 disparity_scale: float = DISPARITY_IMAGE_SCALE):
        """
        Args:
            rig: the two eyes (intrinsics and world poses).
            colours: object id -> RGB colour in [0, 1], as in the scene.
            disparity_scale: SGBM runs on the images downscaled by this (1.0: full resolution).
        Raises:
            ValueError: a colour that cannot be segmented, or eyes that are not rectified.
        """
        check_rectified(rig)
        self.rig = rig
        self.ids = list(colours)
        self.classes = seg.colour_classes(colours)
        self.groups = seg.same_colour_groups(self.classes)
        self.disparity_scale = disparity_scale
        self.matcher = make_matcher(disparity_scale)

    # -- stages -------------------------------------------------------------------------------
    def segment(self, rgb: np.ndarray) -> tuple[dict[str, seg.Region], set[str]]:
        """Each object's region in one image, and the ids whose region may hold two objects."""
        hsv = seg.to_hsv(rgb)
        shape = rgb.shape[:2]
        u, v, w, h = seg.coloured_box(hsv)
        crop = hsv[v:v + h, u:u + w]
        found, merged = {}, set()
        for group in self.groups:
            pieces = seg.regions(seg.colour_mask(crop, self.classes[group[0]]), (u, v), shape) if w and h else []
            if len(group) == 1:
                found[group[0]] = seg.union(pieces, shape)
                continue
            # Same-coloured objects: one region each, in image left-to-right order; fewer regions
            # than objects means some touch and merged into one.
            pieces = sorted(pieces[:len(group)], key=lambda r: r.centroid()[0])
            for i, oid in enumerate(sorted(group)):
                found[oid] = pieces[i] if i < len(pieces) else seg.Region.empty(shape)
            if len(pieces) < len(group):
                merged.update(group)
        return found, merged

    def _owner_image(self, found: dict[str, seg.Region], shape) -> np.ndarray:
        """int16 image: the index (in self.ids) of the object owning each pixel, -1 for none."""
        owner = np.full(shape, -1, np.int16)
        for k, oid in enumerate(self.ids):
            r = found[oid]
            if r.area:
                view = owner[r.v0:r.v0 + r.mask.shape[0], r.u0:r.u0 + r.mask.shape[1]]
                view[r.mask > 0] = k
        return owner

    def perceive(self, left_rgb: np.ndarray, right_rgb: np.ndarray) -> PerceptionResult:
        """All objects from one frame pair (RGB uint8 images, H x W x 3)."""
        clock = _StageClock()
        left, merged_l = self.segment(left_rgb)
        right, merged_r = self.segment(right_rgb)
        merged = merged_l | merged_r
        owners = {"left": self._owner_image(left, left_rgb.shape[:2]),
                  "right": self._owner_image(right, right_rgb.shape[:2])}
        clock.lap("segment")

        disp = disparity(left_rgb, right_rgb, self.matcher, self.disparity_scale)
        clock.lap("disparity")

        centroid_W = {}
        both = [i for i in self.ids if left[i].area and right[i].area]
        if both:
            cl = np.array([left[i].centroid() for i in both])
            cr = np.array([right[i].centroid() for i in both])
            centroid_W = dict(zip(both, triangulate(self.rig, cl, cr)))
        clock.lap("triangulate")

        result = PerceptionResult([], clock.wall_ms, {"left": left, "right": right}, disp, centroid_W,
                                  cpu_ms=clock.cpu_ms)
        for k, oid in enumerate(self.ids):
            result.objects.append(self._object(k, oid, left[oid], right[oid], owners, disp,
                                               centroid_W.get(oid), oid in merged, result))
        clock.lap("fit")
        clock.total()
        return result

    # -- one object ---------------------------------------------------------------------------
    def _object(self, k, oid, reg_l, reg_r, owners, disp, centroid, merged, result) -> obs.ObservedObject:
        eyes, flags = [], []
        cams = {"left": (self.rig.left, reg_l), "right": (self.rig.right, reg_r)}
        for eye, (cam, reg) in cams.items():
            if not reg.area:
                continue
            (u0, v0, u1, v1) = _box_around(reg, owners[eye].shape, pad=NEAR_PAD_PX)
            own_roi = owners[eye][v0:v1, u0:u1]
            others = ((own_roi >= 0) & (own_roi != k)).astype(np.uint8)
            ev = eye_evidence(cam, (own_roi == k).astype(np.uint8), others, (u0, v0), owners[eye].shape)
            if ev is not None:
                eyes.append((eye, ev))
            if reg.touches_border():
                flags.append(obs.FLAG_BORDER)
        if not eyes:
            missing = obs.ObservedObject.missing(oid)
            if merged:  # a same-coloured neighbour's region may hold this object
                missing = obs.ObservedObject(oid, None, None, None, flags=(obs.FLAG_MISSING, obs.FLAG_MERGED))
            return missing
        if len(eyes) == 1:
            flags.append(obs.FLAG_ONE_EYE)
        if merged:
            flags.append(obs.FLAG_MERGED)

        size, ellipse = paper_size_cm(reg_l, disp, self.rig) if reg_l.area else (None, None)
        result.ellipses[oid] = ellipse
        shape_seen = shape_from_size(size)
        result.size_shape[oid] = shape_seen

        # Where the fit starts, for a box of height h: the visible surface's centroid lies on the
        # way from the body centre towards the eyes (above and in front of it), so follow the ray
        # from the eyes through the triangulated centroid (one eye: through the region's
        # centroid) down to the height of the body centre, h / 2.
        if centroid is not None:
            origin = (self.rig.left.position_W + self.rig.right.position_W) / 2.0
            direction = centroid - origin
        else:
            eye, ev = eyes[0]
            origin = ev.camera.position_W
            direction = ev.camera.rays_W(cams[eye][1].centroid()[None])[0]

        def start_xy(height_cm: float) -> tuple[float, float]:
            z = table_to_world_point(0.0, 0.0, height_cm / 2.0)[2]
            p = origin + (z - origin[2]) / direction[2] * direction
            t = world_to_table_point(p)
            return float(t[0]), float(t[1])

        evidence = [ev for _, ev in eyes]
        best = self._best_fit(evidence, start_xy, shape_seen, result.candidates.setdefault(oid, []))
        if best is None:
            return obs.ObservedObject(oid, shape_seen, None, None, size_cm=size,
                                      flags=tuple(dict.fromkeys(flags + [obs.FLAG_MISSING])))
        model_name, fit = best
        result.fits[oid] = fit

        # Occlusion and merges: compare the fitted silhouette with what each eye shows.
        for eye, ev in eyes:
            cam, reg = cams[eye]
            poly = silhouette(cam, box_corners_W(fit.x, fit.y, fit.yaw_deg, fit.dims_cm))
            h, w = owners[eye].shape
            u0 = int(max(0, min(np.floor(poly[:, 0].min()), reg.u0)))
            v0 = int(max(0, min(np.floor(poly[:, 1].min()), reg.v0)))
            u1 = int(min(w, max(np.ceil(poly[:, 0].max()) + 1, reg.u0 + reg.mask.shape[1])))
            v1 = int(min(h, max(np.ceil(poly[:, 1].max()) + 1, reg.v0 + reg.mask.shape[0])))
            if u1 <= u0 or v1 <= v0:
                continue
            roi = owners[eye][v0:v1, u0:u1]
            pred = silhouette_mask(cam, fit, roi.shape, (u0, v0))
            n_pred = max(int(pred.sum()), 1)
            if int(((roi >= 0) & (roi != k) & (pred > 0)).sum()) / n_pred > OCCLUDED_FRACTION:
                flags.append(obs.FLAG_OCCLUDED)
            if reg.area / n_pred > MERGED_AREA_RATIO:
                flags.append(obs.FLAG_MERGED)
        if fit.rms_px > POOR_FIT_PX:
            flags.append(obs.FLAG_POOR_FIT)
        elif fit.cost_px > WRONG_BASIN_COST_PX:
            # Most of the outline fits, a part lies far off: something that is none of the known
            # objects covers it (the robot's hand, seen in the physics loop).
            flags.append(obs.FLAG_OCCLUDED)
        flags = tuple(dict.fromkeys(flags))

        sigma = float(np.sqrt(np.max(np.linalg.eigvalsh(fit.cov_xy_cm2))))
        sigma = min(max(sigma, MIN_SIGMA_CM) if np.isfinite(sigma) else MAX_SIGMA_CM, MAX_SIGMA_CM)
        for flag, factor in ((obs.FLAG_OCCLUDED, OCCLUDED_SIGMA_FACTOR), (obs.FLAG_BORDER, 4.0), (obs.FLAG_ONE_EYE, 2.0),
                             (obs.FLAG_MERGED, 10.0), (obs.FLAG_POOR_FIT, 3.0)):
            if flag in flags:
                sigma = min(sigma * factor, MAX_SIGMA_CM)
        # Another box (model, resting face or yaw basin) that explains the outline as well but sits
        # elsewhere: the outline cannot tell them apart (a hidden part could belong to either).
        rivals = [np.hypot(f.x - fit.x, f.y - fit.y) for _, f in result.candidates.get(oid, [])
                  if f.cost_px <= fit.cost_px + AMBIGUOUS_COST_PX]
        sigma = min(max([sigma] + rivals), MAX_SIGMA_CM)
        if obs.FLAG_POOR_FIT in flags:
            upright_height = CATALOGUE[model_name].size_cm[2]
            sigma = min(max(sigma, POOR_FIT_SIGMA_OF_HEIGHT * upright_height), MAX_SIGMA_CM)
        dims = fit.dims_cm  # the footprint as it rests (a box knocked over lies on a side)
        return obs.ObservedObject(
            oid, CATALOGUE[model_name].shape, fit.x, fit.y, fit.yaw_deg, size,
            landmarks(fit.x, fit.y, fit.yaw_deg, dims[0], dims[1]), flags, sigma, model_name)

    def _best_fit(self, evidence, start_xy, shape_seen, tried: list) -> tuple[str, BoxFit] | None:
        """Fit the catalogue models of the shape seen; when none explains the outline well, fit
        the other shapes' models too; keep the model with the lowest outline cost.

        A model whose sibling (same shape, a centimetre longer or shorter) has found the object
        starts at the sibling's pose and needs a few steps; otherwise it starts at
        ``start_xy(height_cm)`` (the triangulated centroid taken down its ray to the box's
        mid-height) with yaw 0 (the fit converges for |yaw| up to ~45 degrees) and, if that fit is
        lost, again from a quarter turn. When no upright box explains the outline either, every
        model is fitted lying on each of its sides (RESTING_FACES); the fit's dims say which.
        """
        discarded = []  # fits from a second start that lost (kept to count the work)

        def fit_model(name, sibling, dims):
            if sibling is not None:
                return fit_box(evidence, dims, (sibling.x, sibling.y, sibling.yaw_deg),
                               iterations=SIBLING_ITERATIONS)
            xy0 = start_xy(dims[2])
            f = fit_box(evidence, dims, (xy0[0], xy0[1], 0.0))
            if f is None or f.cost_px > WRONG_BASIN_COST_PX:
                g = fit_box(evidence, dims, (xy0[0], xy0[1], 90.0))
                if g is not None and (f is None or g.cost_px < f.cost_px):
                    f, g = g, f
                if g is not None:
                    discarded.append((name, g))
            return f

        def fits_of(shapes, face=0):
            out = []
            for name, m in CATALOGUE.items():
                if m.shape not in shapes:
                    continue
                dims = resting_dims(m.size_cm, face)
                near = [f for n, f in out if CATALOGUE[n].shape == m.shape and f.cost_px <= WRONG_BASIN_COST_PX]
                f = fit_model(name, near[0] if near else None, dims)
                if f is not None:
                    out.append((name, f))
            return out

        fits = fits_of({shape_seen}) if shape_seen else []
        if not fits or min(f.cost_px for _, f in fits) > GOOD_COST_PX:
            fits += fits_of(set(SHAPES) - {shape_seen})
        # A box a push knocked over lies on a side: no upright box explains its outline, and the
        # best upright one sits centimetres off (mostly in depth). Try the models on their sides,
        # the shape seen first, until one explains the outline.
        order = ([{shape_seen}] if shape_seen else []) + [set(SHAPES) - {shape_seen}]
        for face in range(1, len(RESTING_FACES)):
            for shapes in order:
                if fits and min(f.cost_px for _, f in fits) <= GOOD_COST_PX:
                    break
                fits += fits_of(shapes, face)
        tried.extend(fits + discarded)
        if not fits:
            return None
        return min(fits, key=lambda nf: nf[1].cost_px)


class _StageClock:
    """Wall-clock and process CPU time per stage, in ms (CPU time tells the work on a shared machine)."""

    def __init__(self):
        self.wall_ms: dict[str, float] = {}
        self.cpu_ms: dict[str, float] = {}
        self._wall, self._cpu = time.perf_counter(), time.process_time()

    def lap(self, stage: str) -> None:
        wall, cpu = time.perf_counter(), time.process_time()
        self.wall_ms[stage] = (wall - self._wall) * 1e3
        self.cpu_ms[stage] = (cpu - self._cpu) * 1e3
        self._wall, self._cpu = wall, cpu

    def total(self) -> None:
        self.wall_ms["total"] = sum(self.wall_ms.values())
        self.cpu_ms["total"] = sum(self.cpu_ms.values())


NEAR_PAD_PX = 4  # the crop around a region reaches this far, to see neighbours touching it


def _box_around(reg: seg.Region, shape, pad: int) -> tuple[int, int, int, int]:
    h, w = shape
    return (max(0, reg.u0 - pad), max(0, reg.v0 - pad),
            min(w, reg.u0 + reg.mask.shape[1] + pad), min(h, reg.v0 + reg.mask.shape[0] + pad))
