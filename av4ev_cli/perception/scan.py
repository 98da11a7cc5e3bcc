"""The paper's 2-D depth scan: 361 rays, -90..+90 deg in 0.5 deg steps, from the reference point.

Angles are counter-clockwise from the heading (vehicle x forward, y left). A ray is sampled every
``step_px`` BEV pixels from the reference pixel out to the maximum range; it is scanned only where
it lies in the seen area (BEV cells the camera sees). Status and range of each ray:

* ``hit``: grass on the ray; range half a step before the first grass sample (the edge lies
  between the last track sample and the first grass sample), or the entry point if the ray
  enters the seen area on grass;
* ``free``: no grass up to the maximum range; range = the maximum range;
* ``unseen``: the ray left the seen area first; range = where it left (NaN if it never entered).

Everything static (sample positions, entry and exit, image indices) is computed once; a frame
costs one gather and one ``minimum.reduceat``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HIT, FREE, UNSEEN = 0, 1, 2
STATUS_NAMES = ("hit", "free", "unseen")
N_RAYS = 361
REFINE_BACK = REFINE_AHEAD = 16  # samples looked at around a hit for the sub-sample edge
LEVEL_EVERY = 8  # every 8th scanned sample gives the levels
MIN_STEP = 8.0  # feature units: smaller level differences fall back to the crossing of tau
_OFFS = np.arange(-REFINE_BACK, REFINE_AHEAD + 1)  # the refinement window, samples from the hit
_PREF = np.abs(np.arange(len(_OFFS) - 1) - (REFINE_BACK - 1))[None, :]  # crossings nearer the mask's edge first


def ray_angles_rad() -> np.ndarray:
    """The 361 scan angles, -pi/2..pi/2 in 0.5 deg steps, counter-clockwise from the heading."""
    return np.deg2rad(np.linspace(-90.0, 90.0, N_RAYS))


@dataclass
class ScanResult:
    """One scan: ``ranges_m`` (NaN: never entered the seen area) and ``status`` codes per ray."""

    angles_rad: np.ndarray
    ranges_m: np.ndarray
    status: np.ndarray  # int8: HIT, FREE, UNSEEN

    def status_names(self) -> list[str]:
        return [STATUS_NAMES[int(s)] for s in self.status]

    def as_json(self) -> dict:
        return {
            "angles_rad": [round(float(a), 6) for a in self.angles_rad],
            "ranges_m": [None if not np.isfinite(r) else round(float(r), 4) for r in self.ranges_m],
            "status": self.status_names(),
        }


class RayCaster:
    """Precomputed rays over a flat mask.

    ``seen`` (n_rays, n_samples): is each sample in the seen area; ``flat_index`` (same shape):
    the mask's flat index of each sample (any value where not seen); ``sample_xy`` (n_rays,
    n_samples, 2): its exact position in the mask's image, for the sub-sample refinement.
    Built once (a loop over rays here is fine); a call has no loop.
    """

    def __init__(self, sample_r_m: np.ndarray, seen: np.ndarray, flat_index: np.ndarray, max_range_m: float,
                 angles_rad: np.ndarray, sample_xy: np.ndarray | None = None) -> None:
        n_rays, n_s = seen.shape
        self.angles_rad = angles_rad
        self.max_range_m = float(max_range_m)
        self.r = sample_r_m.astype(np.float64)
        self.step_m = float(self.r[1] - self.r[0]) if n_s > 1 else 0.0
        k = np.arange(n_s)
        any_seen = seen.any(axis=1)
        entry = np.where(any_seen, seen.argmax(axis=1), n_s)
        after = seen | (k[None, :] < entry[:, None])  # still inside (or not yet entered)
        exit_ = np.where((~after).any(axis=1), (~after).argmax(axis=1), n_s)
        self.entry, self.exit = entry, exit_
        self.entered = any_seen
        rays = np.nonzero(any_seen)[0]
        self.rays = rays
        lengths = exit_[rays] - entry[rays]
        self.starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.intp)
        ks = [np.arange(entry[i], exit_[i]) for i in rays]
        kk = np.concatenate(ks) if ks else np.zeros(0, np.intp)
        rr = np.repeat(rays, lengths)
        self.k = kk.astype(np.int32)
        self.index = flat_index[rr, kk].astype(np.intp)
        self.index_levels = np.ascontiguousarray(self.index[::LEVEL_EVERY])  # the samples the levels are read at
        # Runs of samples that read the same mask pixel (most far samples do): a ray's first grass sample is the
        # first sample of its first grass run, so the hit search reads each run once.
        new_run = np.ones(len(kk), dtype=bool)
        new_run[1:] = self.index[1:] != self.index[:-1]
        if len(kk):  # (every entered ray has a sample)
            new_run[self.starts] = True
        self.run_index, self.run_k = self.index[new_run], self.k[new_run]
        self.run_starts = ((np.cumsum(new_run) - 1)[self.starts] if len(kk) else self.starts).astype(np.intp)
        # Sub-pixel refinement: each sample's exact position in the mask's image (float32, x and y apart).
        xy = None if sample_xy is None else sample_xy[rr, kk].astype(np.float32)
        self.xs = None if xy is None else np.ascontiguousarray(xy[:, 0])
        self.ys = None if xy is None else np.ascontiguousarray(xy[:, 1])
        self.ray_start = np.zeros(n_rays, dtype=np.intp)
        self.ray_start[rays] = self.starts
        self.ray_end = self.ray_start.copy()
        self.ray_end[rays] = self.starts + lengths
        self.n_samples = int(len(kk))
        self.big = np.int32(n_s + 1)
        # Static part of the answer.
        self.base_status = np.full(n_rays, UNSEEN, dtype=np.int8)
        self.base_range = np.full(n_rays, np.nan)
        free = any_seen & (exit_ >= n_s)
        self.base_status[free] = FREE
        self.base_range[free] = self.max_range_m
        left = any_seen & (exit_ < n_s)
        self.base_range[left] = self.r[np.minimum(exit_[left], n_s - 1)]

    def __call__(self, mask_flat: np.ndarray, value: np.ndarray | None = None, tau: float = 0.0,
                 levels: tuple[float, float] | None = None) -> ScanResult:
        """Scan a flat mask (nonzero = grass) laid out as the precomputed indices expect.

        With ``value`` (the blurred feature image the mask came from), each hit is moved to where
        the feature, interpolated along the ray, crosses half way between the track and grass
        ``levels`` (measured on the samples when not given; ``tau`` when they are too close).
        """
        status = self.base_status.copy()
        ranges = self.base_range.copy()
        if self.n_samples:
            vals = mask_flat.take(self.run_index)  # (take: several times faster than fancy indexing here)
            first = np.minimum.reduceat(np.where(vals != 0, self.run_k, self.big), self.run_starts)
            hit = first < self.big
            rays = self.rays[hit]
            kf = first[hit]
            r = self.r[kf] - 0.5 * self.step_m
            at_entry = kf == self.entry[rays]
            r[at_entry] = self.r[kf[at_entry]]
            if value is not None and self.xs is not None and len(rays):
                if levels is None:
                    levels = self._levels(value, mask_flat)
                r = self._refine(rays, kf, r, at_entry, value, tau, levels)
            status[rays] = HIT
            ranges[rays] = r
        return ScanResult(self.angles_rad, ranges, status)

    def _levels(self, value: np.ndarray, mask_flat: np.ndarray) -> tuple[float, float] | None:
        """(mean feature on track, on grass) over the scanned samples: the frame's two levels."""
        sub = mask_flat.take(self.index_levels) != 0  # every LEVEL_EVERY-th sample is enough for two means
        n_sub = int(np.count_nonzero(sub))
        if n_sub == 0 or n_sub == len(sub):
            return None
        fv = value.reshape(-1).take(self.index_levels)
        s_all = float(fv.sum(dtype=np.float64))
        s_on = float(np.dot(fv, sub.astype(np.float32)))
        return (s_all - s_on) / (len(sub) - n_sub), s_on / n_sub

    def _refine(self, rays: np.ndarray, kf: np.ndarray, r: np.ndarray, at_entry: np.ndarray, value: np.ndarray,
                tau: float, levels: tuple[float, float] | None) -> np.ndarray:
        """Sub-sample hit ranges from the blurred feature, bilinear, on samples kf-16..kf+16.

        The edge is where the feature crosses the middle of its two levels (``levels``: the
        mean feature on track and on grass over the scanned samples), the usual sub-pixel step locator: that is
        where the blurred profile of a sharp edge is half way, whatever tau is. Of several
        crossings the one nearest the mask's edge wins; with none in the window the mask's
        estimate stays. Where the levels are less than ``MIN_STEP`` apart, the crossing of tau
        is used. Far away one image row spans several samples, hence the wide window.
        """
        import cv2

        assert self.xs is not None and self.ys is not None
        first = self.ray_start[rays]
        start, end = first[:, None], self.ray_end[rays][:, None] - 1
        j = (first + (kf - self.entry[rays]))[:, None] + _OFFS[None, :]
        valid = (j >= start) & (j <= end)
        jc = np.minimum(np.maximum(j, start), end).ravel()
        v = cv2.remap(value, self.xs.take(jc).reshape(1, -1), self.ys.take(jc).reshape(1, -1), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE).reshape(j.shape).astype(np.float64)
        level = 0.5 * (levels[0] + levels[1]) if levels is not None and levels[1] - levels[0] >= MIN_STEP else tau
        a, b = v[:, :-1], v[:, 1:]
        cross = (a < level) & (b >= level) & valid[:, :-1] & valid[:, 1:]
        best = np.where(cross, _PREF, _PREF + 10_000).argmin(axis=1)  # the crossing nearest the mask's edge
        row = np.arange(len(rays))
        ok = cross[row, best] & ~at_entry
        va, vb = a[row, best], b[row, best]
        step = vb - va
        frac = np.minimum(np.maximum((level - va) / np.where(step == 0, 1.0, step), 0.0), 1.0)
        k_cross = kf + _OFFS[best] + frac
        out = r.copy()
        out[ok] = k_cross[ok] * self.step_m
        return out
