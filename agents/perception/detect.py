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

# Points below this height belong to the bench, racks, holders and the balance housing, m.
_MIN_HEIGHT_M = 0.052
# Above this the points belong to the arm (its transit height is 0.30 m; labware tops < 0.2 m).
_MAX_HEIGHT_M = 0.24
_GRID_M = 0.01
_MIN_POINTS = 12
_FIT_POINTS = 400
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
            self._fits[key] = _fit_circle(self.points, self.top_m, radius_m, self.along)
        return self._fits[key]


def flying_pixel_mask(depth_m: np.ndarray, rel: float = 0.012) -> np.ndarray:
    """True where depth is trustworthy: valid and not on a depth discontinuity.

    A pixel whose 3x3 neighbourhood spans more than ``rel`` of its range straddles an edge
    (both sides of it are dropped): its depth may mix the object with the wall behind it, and
    its back-projection would float between the two and inflate the object's height. The
    dropped band also cuts the image into regions at every depth jump, which segmentation uses.
    """
    d = np.ascontiguousarray(depth_m, dtype=np.float32)
    valid = (d > 0.05) & (d < 5.0)
    kernel = np.ones((3, 3), np.uint8)
    hi = cv2.dilate(np.where(valid, d, 0.0).astype(np.float32), kernel)
    lo = cv2.erode(np.where(valid, d, 10.0).astype(np.float32), kernel)
    return valid & ((hi - lo) <= rel * np.maximum(d, 0.1))


_RAYS: dict[tuple, np.ndarray] = {}


def _rays(h: int, w: int, fx: float, fy: float, cx: float, cy: float, rot: np.ndarray, stride: int) -> np.ndarray:
    """Per-pixel ray directions in the base frame (depth 1 along the optical axis), cached:
    the bench camera does not move, so this is computed once per calibration."""
    key = (h, w, round(fx, 6), round(fy, 6), round(cx, 6), round(cy, 6), stride, rot.round(9).tobytes())
    rays = _RAYS.get(key)
    if rays is None:
        rows, cols = np.mgrid[0:h:stride, 0:w:stride]
        cam = np.stack([(cols - cx) / fx, -(rows - cy) / fy, -np.ones_like(cols, dtype=float)], axis=-1)
        rays = (cam @ rot.T).astype(np.float64)
        if len(_RAYS) > 8:
            _RAYS.clear()
        _RAYS[key] = rays
    return rays


def back_project(depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float, camera_to_base: np.ndarray, stride: int = 1, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pixels -> 3-D points in the base frame (MuJoCo/OpenGL camera: looks along -z, y up).

    Returns the points (N, 3) and the (row, col) of each, subsampled by ``stride``.
    """
    h, w = depth_m.shape
    d = depth_m[::stride, ::stride]
    valid = (d > 0.05) & (d < 5.0)
    if mask is not None:
        valid &= mask[::stride, ::stride]
    rows, cols = np.nonzero(valid)
    rays = _rays(h, w, fx, fy, cx, cy, camera_to_base[:3, :3], stride)[rows, cols]
    pts = rays * d[rows, cols].astype(np.float64)[:, None] + camera_to_base[:3, 3]
    return pts, np.stack([rows * stride, cols * stride], axis=1)


def _bench_points(depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float, camera_to_base: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``back_project`` of the trustworthy pixels, kept where an object on the bench can be.

    The same points as back-projecting every pixel and filtering, computed in two passes: the
    height of every pixel first (one channel), the full point only for the few percent of pixels
    at labware height (most of a frame is table and wall).
    """
    h, w = depth_m.shape
    rays = _rays(h, w, fx, fy, cx, cy, camera_to_base[:3, :3], 1)
    d = depth_m.astype(np.float64)
    z = rays[..., 2] * d + camera_to_base[2, 3]
    cand = (depth_m > 0.05) & (depth_m < 5.0) & mask & (z > _MIN_HEIGHT_M) & (z < _MAX_HEIGHT_M)
    flat = np.flatnonzero(cand)
    pts = rays.reshape(-1, 3)[flat] * d.reshape(-1)[flat][:, None] + camera_to_base[:3, 3]
    keep = (np.abs(pts[:, 0]) < 0.7) & (pts[:, 1] > -0.45) & (pts[:, 1] < 0.5)
    flat = flat[keep]
    return pts[keep], np.stack([flat // w, flat % w], axis=1)


def _view_axes(camera_to_base: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors in the bench plane: along the line of sight to ``xy`` and across it."""
    along = np.asarray(xy, dtype=float) - camera_to_base[:2, 3]
    n = float(np.linalg.norm(along))
    along = along / n if n > 1e-9 else np.array([0.0, 1.0])
    return along, np.array([along[1], -along[0]])


def _fit_circle(points: np.ndarray, top_m: float, radius_m: float, along: np.ndarray) -> tuple[np.ndarray, float]:
    """Known-radius circle fit to the side surface (Gauss-Newton on sum (|p - c| - r)^2).

    Started one radius behind the side's median depth. Unbiased where the centre of the
    visible top face is not: the face's far rim borders the background and loses its pixels to
    the flying-pixel filter, pulling a face centroid ~3 mm toward the camera. The face centroid
    is the fallback for a side too hidden to fit.
    """
    side = points[points[:, 2] < top_m - 0.005]
    if len(side) < 8:
        return _face_centre(points, top_m, radius_m, along), 0.0
    if len(side) > _FIT_POINTS:
        side = side[:: len(side) // _FIT_POINTS + 1]  # evenly thinned: the fit needs a few hundred
    s = side[:, :2]
    centre = np.median(s, axis=0) + along * radius_m
    for _ in range(10):
        d = s - centre
        dist = np.linalg.norm(d, axis=1)
        ok = dist > 1e-6
        if ok.sum() < 3:
            break
        jac = -d[ok] / dist[ok, None]
        step = _least_squares_2(jac, -(dist[ok] - radius_m))
        centre = centre + np.clip(step, -0.01, 0.01)
        if float(np.linalg.norm(step)) < 1e-5:
            break
    res = np.linalg.norm(s - centre, axis=1) - radius_m
    # Only the near half of a cylinder is visible: points behind the axis mean it is no cylinder.
    behind = np.clip((s - centre) @ along, 0.0, None)
    return centre, float(np.sqrt(np.mean(res**2) + np.mean(behind**2)))


def _least_squares_2(jac: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Least-squares step of a two-parameter fit from its 2x2 normal equations (what
    ``np.linalg.lstsq`` returns, at a tenth of its cost for a few hundred rows)."""
    a, b = jac[:, 0], jac[:, 1]
    saa, sab, sbb = float(a @ a), float(a @ b), float(b @ b)
    ra, rb = float(a @ rhs), float(b @ rhs)
    det = saa * sbb - sab * sab
    if abs(det) < 1e-12 * max(saa * sbb, 1e-30):
        step, *_ = np.linalg.lstsq(jac, rhs, rcond=None)  # degenerate: points on a line
        return step
    return np.array([(sbb * ra - sab * rb) / det, (saa * rb - sab * ra) / det])


def _face_centre(points: np.ndarray, top_m: float, radius_m: float, along: np.ndarray) -> np.ndarray:
    """Axis from the visible part of the top face alone (the side is hidden).

    The face's rims border depth jumps and lose pixels, so its centroid is biased. The axis
    lies within one radius of every face point: along and across the line of sight, take the
    middle of the interval that this leaves ([far - r, near + r]).
    """
    face = points[points[:, 2] > top_m - 0.004]
    if len(face) == 0:
        face = points
    across = np.array([along[1], -along[0]])
    a, c = face[:, :2] @ along, face[:, :2] @ across
    mid_a = 0.5 * ((a.max() - radius_m) + (a.min() + radius_m))
    mid_c = 0.5 * ((c.max() - radius_m) + (c.min() + radius_m))
    return mid_a * along + mid_c * across


def _occluded(depth_m: np.ndarray, pixels: np.ndarray, cluster_depth: np.ndarray) -> bool:
    """Whether something nearer to the camera borders the cluster in the image.

    Looks at a 4-px ring around the cluster's pixels: if a good share of it is at least 2 cm
    nearer than the cluster, part of the object may be hidden behind it, and its visible top
    and width are lower bounds only.
    """
    r0, c0 = pixels.min(axis=0) - 5
    r1, c1 = pixels.max(axis=0) + 6
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1), depth_m.shape[0]), min(int(c1), depth_m.shape[1])
    mask = np.zeros((r1 - r0, c1 - c0), np.uint8)
    mask[pixels[:, 0] - r0, pixels[:, 1] - c0] = 1
    ring = (cv2.dilate(mask, np.ones((9, 9), np.uint8)) > 0) & (mask == 0)
    d = depth_m[r0:r1, c0:c1][ring]
    d = d[d > 0.05]
    if len(d) == 0:
        return False
    return bool((d < float(np.median(cluster_depth)) - 0.02).mean() > 0.12)


def clusters(rgb: np.ndarray, depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float, camera_to_base: np.ndarray) -> list[Cluster]:
    """Segment the frame into object candidates standing on the bench.

    Connected regions of the image first, cut wherever depth jumps (the flying-pixel band): a
    hand or a bottle in front of a tube is a region of its own even where the two touch on a
    bench map. Then regions that share a 1 cm cell of the bench plane at the same range are one
    object (a tube cut in two by a cable in front of it).
    """
    h, w = depth_m.shape
    pts, pix = _bench_points(depth_m, fx, fy, cx, cy, camera_to_base, flying_pixel_mask(depth_m))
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
    owner: dict[int, int] = {}
    for c, r in zip(cell.tolist(), region_of.tolist()):
        o = owner.setdefault(c, r)
        if o != r:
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
        along, across = _view_axes(camera_to_base, np.median(cp[:, :2], axis=0))
        s = cp[:, :2] @ across
        width = float(np.percentile(s, 97) - np.percentile(s, 3))
        hidden = _occluded(depth_m, pix[idx], depth_of[idx])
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
