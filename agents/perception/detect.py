"""Find and identify labware in an RGB-D frame.

Classic pipeline, no learned model:

1. drop *flying pixels* (depth that mixes a foreground edge with the background behind it, as
   real stereo cameras and multi-sampled renders both produce), then back-project depth into
   the robot base frame with the camera's calibration;
2. keep points above the bench and below the arm's transit height, and cluster them on a 1 cm
   occupancy grid of the bench plane (labware stands upright and apart);
3. measure each cluster: the height of its top (a robust percentile), its width across the
   line of sight, its colour, whether something nearer hides its top, and how well a cylinder
   of each catalogue radius fits the side the camera sees;
4. correct colours for the room's light (``illuminant_gain``: the catalogue is the colour chart);
5. identify: the likelihood of each catalogue entry given shape and colour, turned into a
   posterior against every other entry and an "unknown object" hypothesis, so that the
   confidence says how sure the identity is, not only how good the best fit looks;
6. locate the axis with the known-radius circle fit; the grasp point is 1 cm below the top.

Optional: fiducial tags (ArUco 4x4) on the labware, decoded with OpenCV, override colour where
a tag is seen (``agents.perception.fiducials``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from agents.perception.geometry import (  # noqa: F401 - back_project, flying_pixel_mask: also reached from here
    back_project,
    bench_points,
    fit_circle,
    flying_pixel_mask,
    occluded,
    view_axes,
)

_GRID_M = 0.01
_MIN_POINTS = 12
# Likelihood widths: height (m), width (log ratio), chromaticity (distance), brightness (log),
# cylinder-fit residual (m, on top of a floor for depth noise).
_SIGMA_HEIGHT_M = 0.007
_SIGMA_WIDTH_LOG = 0.45
_SIGMA_CHROMA = 0.035
_SIGMA_BRIGHT_LOG = 0.55
_SIGMA_FIT_M = 0.0015
# The "unknown object" hypothesis: a fit worse than ~3.2 sigma overall loses to it.
_UNKNOWN_LOGLIK = -0.5 * 3.2**2
_GAIN_STEPS = np.linspace(-0.6, 0.6, 13)  # log gain per colour channel
_SIGMA_GAIN_LOG = 0.3


@dataclass(frozen=True)
class Appearance:
    """What a piece of labware looks like: mean colour (RGB 0-255) and size (m)."""

    kind: str
    rgb: tuple[int, int, int]
    height_m: float  # top above the bench
    width_m: float  # footprint diameter
    cylinder: bool = True  # an upright cylinder of that diameter (a station's bottle-top dispenser is not)


@dataclass
class Detection:
    id: str
    kind: str
    top_centre: np.ndarray  # [x, y, z] of the top of the object's axis, base frame, m
    grasp_point: np.ndarray  # where the gripper closes: 1 cm below the top, on the axis
    confidence: float
    n_points: int
    source: str = "appearance"  # "appearance" | "fiducial"


@dataclass
class Cluster:
    """Points of one object candidate, with the measurements identification uses."""

    points: np.ndarray  # (N, 3) base frame
    pixels: np.ndarray  # (N, 2) row, col
    top_m: float
    width_m: float
    rgb: np.ndarray  # (3,) median colour, 0-255
    top_hidden: bool  # something nearer borders it in the image: top and width are lower bounds
    along: np.ndarray  # unit vector of the line of sight in the bench plane
    _fits: dict[float, tuple[np.ndarray, float]] = field(default_factory=dict, repr=False)

    def cylinder(self, radius_m: float) -> tuple[np.ndarray, float]:
        """Axis (x, y) of a cylinder of ``radius_m`` fitted to the visible side, and the RMS
        residual of the fit (m). Cached per radius."""
        key = round(radius_m, 5)
        if key not in self._fits:
            self._fits[key] = fit_circle(self.points, self.top_m, radius_m, self.along)
        return self._fits[key]


def clusters(rgb: np.ndarray, depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float, camera_to_base: np.ndarray) -> list[Cluster]:
    """Segment the frame into object candidates standing on the bench.

    Connected regions of the image first, cut wherever depth jumps (the flying-pixel band): a
    hand or a bottle in front of a tube is a region of its own even where the two touch on a
    bench map. Then regions that share a 1 cm cell of the bench plane at the same range are one
    object (a tube cut in two by a cable in front of it).
    """
    h, w = depth_m.shape
    pts, pix = bench_points(depth_m, fx, fy, cx, cy, camera_to_base, flying_pixel_mask(depth_m))
    if len(pts) == 0:
        return []
    image = np.zeros((h, w), np.uint8)
    image[pix[:, 0], pix[:, 1]] = 1
    n_regions, regions = cv2.connectedComponents(image, connectivity=8)
    region_of = regions[pix[:, 0], pix[:, 1]]
    cell = (np.floor((pts[:, 0] + 0.7) / _GRID_M).astype(np.int64) * 1000 + np.floor((pts[:, 1] + 0.45) / _GRID_M).astype(np.int64))
    rng = np.linalg.norm(pts[:, :2] - camera_to_base[:2, 3], axis=1)
    # Union-find over regions that share a bench cell at a similar range.
    parent = list(range(n_regions))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    counts = np.bincount(region_of, minlength=n_regions)
    med_range = np.bincount(region_of, weights=rng, minlength=n_regions) / np.maximum(counts, 1)
    # A cell's owner is the region of its first point; every later point of another region in
    # it proposes merging the two. Only the first proposal of each (owner, region) pair can
    # merge anything (a repeat finds the same roots, or fails the same range test), so those
    # are taken in the order of their first points: the same unions in the same order as
    # visiting every point, without a Python loop over ~15k points.
    _, first_in_cell, cell_of = np.unique(cell, return_index=True, return_inverse=True)
    owner_of = region_of[first_in_cell][cell_of.ravel()]
    crossing = np.flatnonzero(owner_of != region_of)
    if len(crossing):
        _, first_pair = np.unique(owner_of[crossing] * n_regions + region_of[crossing], return_index=True)
        firsts = crossing[np.sort(first_pair)]
        for o, r in zip(owner_of[firsts].tolist(), region_of[firsts].tolist()):
            a, b = find(o), find(r)
            if a != b and abs(med_range[o] - med_range[r]) < 0.02:
                parent[b] = a
    label = np.array([find(r) for r in range(n_regions)])[region_of]
    colours = rgb[pix[:, 0], pix[:, 1]].astype(float)
    depth_of = depth_m[pix[:, 0], pix[:, 1]]
    order = np.argsort(label, kind="stable")
    sorted_labels = label[order]
    starts = np.flatnonzero(np.r_[True, sorted_labels[1:] != sorted_labels[:-1]])
    ends = np.r_[starts[1:], len(order)]
    out: list[Cluster] = []
    for a, b in zip(starts, ends):
        idx = order[a:b]
        if len(idx) < _MIN_POINTS or counts[sorted_labels[a]] == 0:
            continue
        cp = pts[idx]
        top = float(np.percentile(cp[:, 2], 97))
        along, across = view_axes(camera_to_base, np.median(cp[:, :2], axis=0))
        s = cp[:, :2] @ across
        lo, hi = np.percentile(s, [3, 97])
        width = float(hi - lo)
        hidden = occluded(depth_m, pix[idx], depth_of[idx])
        out.append(Cluster(cp, pix[idx], top, width, np.median(colours[idx], axis=0), hidden, along))
    return out


def _shape_loglik(c: Cluster, app: Appearance) -> float:
    """log p(shape | labware): height, width, and how well a cylinder of its radius fits."""
    dh = (c.top_m - app.height_m) / _SIGMA_HEIGHT_M
    if c.top_hidden and dh < 0:
        dh *= 0.2  # the top is hidden: a lower top is what an occluder would make of it
    ratio = np.log(max(c.width_m, 1e-3) / app.width_m)
    # A partly hidden object looks narrower, never wider: narrower costs a third as much.
    dw = ratio / _SIGMA_WIDTH_LOG * (1.0 if ratio > 0 else 0.35)
    df = 0.0
    if app.cylinder:
        _, rms = c.cylinder(app.width_m / 2)
        df = max(rms - 0.001, 0.0) / _SIGMA_FIT_M
    return float(-0.5 * (dh**2 + dw**2 + df**2))


def _colour_loglik(rgb: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """log p(colour | reference) for measured ``rgb`` (..., 3) against references (M, 3).

    Chromaticity and brightness separately: a dimmer room scales brightness, not chromaticity.
    """
    s = np.maximum(rgb.sum(axis=-1, keepdims=True), 1e-6)
    chroma = rgb / s
    bright = s[..., 0] / 3.0
    rs = ref.sum(axis=-1)
    dc = np.linalg.norm(chroma[..., None, :] - ref / rs[:, None], axis=-1) / _SIGMA_CHROMA
    db = np.log(np.maximum(bright[..., None], 1.0) / np.maximum(rs / 3.0, 1.0)) / _SIGMA_BRIGHT_LOG
    return -0.5 * (dc**2 + db**2)


def log_likelihood(c: Cluster, app: Appearance, gain: np.ndarray | None = None) -> float:
    """log p(cluster | it is this labware), up to a constant shared by all entries."""
    rgb = c.rgb * (1.0 if gain is None else gain)
    return _shape_loglik(c, app) + float(_colour_loglik(rgb, np.asarray([app.rgb], dtype=float))[0])


def illuminant_gain(found: list[Cluster], catalogue: dict[str, Appearance]) -> np.ndarray:
    """Per-channel colour gain that best explains the clusters as catalogue labware.

    Colour constancy from the catalogue itself: the labware's own colours are the colour chart.
    Search a grid of log gains for the one under which the clusters look most like some
    catalogue entry (each cluster's best fit, floored at "unknown"), with a prior that keeps
    the gain near 1. A warm lamp or a dim room moves every colour the same way; one odd object
    does not, so the gain follows the room.
    """
    gain = estimate_illuminant(found, catalogue)
    return np.ones(3) if gain is None else gain


def estimate_illuminant(found: list[Cluster], catalogue: dict[str, Appearance]) -> np.ndarray | None:
    """``illuminant_gain``, or None when fewer than three clusters look like labware by shape."""
    if len(found) < 3:
        return None
    apps = list(catalogue.values())
    shape = np.array([[_shape_loglik(c, a) for a in apps] for c in found])  # (N, M)
    # Only clusters that some entry explains by shape vote on the colour of the light.
    votes = shape.max(axis=1) > -0.5 * 2.0**2
    if votes.sum() < 3:
        return None
    meas = np.array([c.rgb for c in found])[votes]
    refs = np.array([a.rgb for a in apps], dtype=float)
    g = np.stack(np.meshgrid(_GAIN_STEPS, _GAIN_STEPS, _GAIN_STEPS, indexing="ij"), axis=-1).reshape(-1, 3)
    ll = _colour_loglik(meas[None, :, :] * np.exp(g)[:, None, :], refs) + shape[votes][None]  # (G, N, M)
    fit = np.maximum(ll.max(axis=2), _UNKNOWN_LOGLIK).sum(axis=1) - 0.5 * ((g / _SIGMA_GAIN_LOG) ** 2).sum(axis=1)
    return np.exp(g[int(np.argmax(fit))])


def identify(found: list[Cluster], catalogue: dict[str, Appearance], gain: np.ndarray | None = None) -> list[tuple[Cluster, str, float]]:
    """Assign catalogue ids to clusters; returns (cluster, id, confidence).

    The confidence is the posterior of the id for its cluster (against every other id and
    "unknown"), times the square root of the cluster's share among clusters for that id (two
    clusters that both look like tube_acid cannot both be it). ``gain`` corrects measured colours
    for the room's light (see ``illuminant_gain``).
    """
    if not found or not catalogue:
        return []
    ids = list(catalogue)
    rgb = np.array([c.rgb * (1.0 if gain is None else gain) for c in found])
    colour = _colour_loglik(rgb, np.asarray([catalogue[i].rgb for i in ids], dtype=float))  # (N, M) at once
    ll = np.array([[_shape_loglik(c, catalogue[i]) for i in ids] for c in found]) + colour
    full = np.concatenate([ll, np.full((len(found), 1), _UNKNOWN_LOGLIK)], axis=1)
    post = np.exp(full - full.max(axis=1, keepdims=True))
    post /= post.sum(axis=1, keepdims=True)
    share = np.exp(ll - ll.max(axis=0, keepdims=True))
    share /= share.sum(axis=0, keepdims=True)
    conf = post[:, : len(ids)] * np.sqrt(share)
    pairs = sorted(((float(conf[ci, ii]), ci, ii) for ci in range(len(found)) for ii in range(len(ids))), reverse=True)
    taken_c: set[int] = set()
    taken_i: set[int] = set()
    out: list[tuple[Cluster, str, float]] = []
    for p, ci, ii in pairs:
        if p < 0.05 or ci in taken_c or ii in taken_i:
            continue
        taken_c.add(ci)
        taken_i.add(ii)
        out.append((found[ci], ids[ii], p))
    return out


def detect(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    camera_to_base: np.ndarray,
    catalogue: dict[str, Appearance],
    *,
    fiducials: bool = False,
    tag_map: dict[int, str] | None = None,
    gain: np.ndarray | None = None,
) -> list[Detection]:
    """Detect and identify the catalogue's objects; at most one detection per object id.

    With ``fiducials`` a decoded tag names its cluster outright (``agents.perception.fiducials``); the
    remaining clusters are identified by appearance. ``gain`` is the room light's colour gain
    when it is known already (``illuminant_gain`` of an earlier frame of the same room).
    """
    found = clusters(rgb, depth_m, fx, fy, cx, cy, camera_to_base)
    if gain is None:
        gain = illuminant_gain(found, catalogue)
    return detections(rgb, found, catalogue, gain, fiducials=fiducials, tag_map=tag_map)


def detections(
    rgb: np.ndarray,
    found: list[Cluster],
    catalogue: dict[str, Appearance],
    gain: np.ndarray,
    *,
    fiducials: bool = False,
    tag_map: dict[int, str] | None = None,
) -> list[Detection]:
    """The catalogue's objects among the frame's ``clusters``, identified under colour ``gain``."""
    assigned: list[tuple[Cluster, str, float, str]] = []
    rest, rest_cat = found, catalogue
    if fiducials:
        from agents.perception.fiducials import DEFAULT_TAG_MAP, tags_on_clusters

        tagged = tags_on_clusters(rgb, found, tag_map or DEFAULT_TAG_MAP, set(catalogue))
        for i, (obj_id, conf) in tagged.items():
            assigned.append((found[i], obj_id, conf, "fiducial"))
        named = {obj_id for obj_id, _ in tagged.values()}
        rest = [c for i, c in enumerate(found) if i not in tagged]
        rest_cat = {k: v for k, v in catalogue.items() if k not in named}
    assigned += [(c, i, p, "appearance") for c, i, p in identify(rest, rest_cat, gain)]
    out: list[Detection] = []
    for c, obj_id, conf, source in assigned:
        app = catalogue[obj_id]
        xy, _ = c.cylinder(app.width_m / 2)
        top = np.array([xy[0], xy[1], c.top_m if not c.top_hidden else max(c.top_m, app.height_m)])
        out.append(Detection(obj_id, app.kind, top, top - np.array([0.0, 0.0, 0.01]), round(conf, 4), len(c.points), source))
    out.sort(key=lambda d: -d.confidence)
    return out
