"""Choosing tau: a sweep against ground-truth masks (mean IoU), or Otsu on the feature.

IoU, precision and recall are counted on the rows of the frame the BEV uses (the crop of
:class:`~av4ev_cli.perception.pipeline.Perception`); the sky and the far distance do not count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from av4ev_cli import parse
from av4ev_cli.errors import InputError
from av4ev_cli.perception.pipeline import Perception


@dataclass
class Row:
    """One tau of a sweep. ``iou`` is the mean over the frames; precision and recall are pooled."""

    tau: float
    iou: float
    precision: float
    recall: float

    def as_json(self) -> dict:
        return {"tau": self.tau, "iou": round(self.iou, 5), "precision": round(self.precision, 5),
                "recall": round(self.recall, 5)}


def parse_range(text: str, where: str) -> np.ndarray:
    """``"A:B"`` or ``"A:B:STEP"`` (default step 1) -> the taus A, A+STEP, ..., B."""
    a, b, *rest = parse.numbers(text, where, "A:B or A:B:STEP such as 0:80", (2, 3), sep=":")
    step = rest[0] if rest else 1.0
    if step <= 0 or b < a:
        raise InputError(f"expected A <= B and STEP > 0, got {text!r}", where)
    span = (b - a) / step + 1e-9  # inf for A and B near the float limits
    if not span < 2001:
        many = f"{math.floor(span) + 1}" if math.isfinite(span) else "too many"
        raise InputError(f"{many} values, expected at most 2001; use a larger STEP", where)
    n = math.floor(span) + 1
    return a + step * np.arange(n)


def sweep(pipes: list[Perception], frames: list[np.ndarray], truths: list[np.ndarray], taus: np.ndarray) -> list[Row]:
    """Mean IoU, precision and recall of the cleaned mask at each tau. ``pipes[i]`` fits ``frames[i]``."""
    values = [p.grass.value(p.crop(f)) for p, f in zip(pipes, frames, strict=True)]
    gts = [t[p.row0:p.row1] > 0 for p, t in zip(pipes, truths, strict=True)]
    rows = []
    for tau in taus:
        ious, tp_all, fp_all, fn_all = [], 0, 0, 0
        for p, v, gt in zip(pipes, values, gts, strict=True):
            pred = p.grass.clean(p.grass.threshold(v, float(tau))) > 0
            tp = int(np.count_nonzero(pred & gt))
            fp = int(np.count_nonzero(pred & ~gt))
            fn = int(np.count_nonzero(~pred & gt))
            union = tp + fp + fn
            ious.append(tp / union if union else 1.0)
            tp_all, fp_all, fn_all = tp_all + tp, fp_all + fp, fn_all + fn
        prec = tp_all / (tp_all + fp_all) if tp_all + fp_all else 1.0
        rec = tp_all / (tp_all + fn_all) if tp_all + fn_all else 1.0
        rows.append(Row(float(tau), float(np.mean(ious)), prec, rec))
    return rows


def best(rows: list[Row]) -> Row:
    """The row of highest mean IoU (the middle one of a plateau)."""
    ious = np.array([r.iou for r in rows])
    top = np.nonzero(ious >= ious.max() - 1e-12)[0]
    return rows[int(top[len(top) // 2])]


def otsu(values: list[np.ndarray], lo: float = -255.0, hi: float = 255.0, bin_width: float = 0.5) -> float:
    """Otsu's threshold of the pooled feature values (maximal between-class variance)."""
    edges = np.arange(lo, hi + bin_width, bin_width)
    hist = np.zeros(len(edges) - 1)
    for v in values:
        hist += np.histogram(np.clip(v, lo, hi - 1e-6), bins=edges)[0]
    total = hist.sum()
    if total == 0:
        raise InputError("no pixels to threshold", "images")
    centres = 0.5 * (edges[:-1] + edges[1:])
    w0 = np.cumsum(hist)
    m0 = np.cumsum(hist * centres)
    mt = m0[-1]
    w1 = total - w0
    with np.errstate(divide="ignore", invalid="ignore"):
        between = (mt * w0 / total - m0) ** 2 / (w0 * w1 / total)
    between[~np.isfinite(between)] = -1
    if between.max() <= 0:
        raise InputError("the feature has a single value in every frame; nothing to separate", "images")
    k = int(np.argmax(between))
    return float(edges[k + 1])


def auto_table(pipes: list[Perception], frames: list[np.ndarray], taus: list[float]) -> list[dict]:
    """For each tau: the grass share of the cropped rows and the mean number of hit rays."""
    out = []
    values = [p.grass.value(p.crop(f)) for p, f in zip(pipes, frames, strict=True)]
    for tau in taus:
        share, hits = [], []
        for p, v in zip(pipes, values, strict=True):
            m = p.grass.clean(p.grass.threshold(v, tau))
            share.append(float(np.count_nonzero(m)) / m.size)
            hits.append(int(np.count_nonzero(p.scan_mask(m, v, tau).status == 0)))
        out.append({"tau": round(float(tau), 3), "grass_share": round(float(np.mean(share)), 5),
                    "hit_rays": round(float(np.mean(hits)), 2)})
    return out
