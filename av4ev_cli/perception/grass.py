"""The paper's grass mask: G = [0.6 g - b >= tau] after a Gaussian blur, then open, then close.

Values are on the paper's 0-255 scale. The blur is applied to the feature instead of the three
colour channels: the feature is linear in (b, g), so blur(0.6 g - b) = 0.6 blur(g) - blur(b)
(up to the paper's rounding of the blurred image to integers), at a third of the cost.
``feature="abs-bg"`` is the 2024 code's |b - g| > tau, offered for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from av4ev_cli.errors import InputError

_PAPER = np.array([[-1.0, 0.6, 0.0]], dtype=np.float32)  # BGR order
_ABS_BG = np.array([[1.0, -1.0, 0.0]], dtype=np.float32)


MAX_KERNEL_PX = 99  # the largest kernel a calibration file holds (a scaled calibration may have more)


def odd_px(k: int, where: str, most: int | None = None) -> int:
    """``k`` if it is an odd number of pixels from 1 (to ``most``, if given), else InputError naming ``where``."""
    if k < 1 or k % 2 == 0 or (most is not None and k > most):
        upto = f"from 1 to {most}" if most is not None else ">= 1"
        raise InputError(f"must be an odd number of pixels {upto}, got {k}", where)
    return k


@dataclass
class GrassMask:
    """Mask maker with its kernels built once. ``feature`` is ``paper`` or ``abs-bg``."""

    tau: float
    blur_px: int = 5
    open_px: int = 5
    close_px: int = 9
    feature: str = "paper"
    _open_k: np.ndarray = field(init=False, repr=False)
    _close_k: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        import cv2

        if not np.isfinite(self.tau):
            raise InputError(f"must be a finite number, got {self.tau}", "tau")
        odd_px(self.blur_px, "blur_px")
        odd_px(self.open_px, "open_px")
        odd_px(self.close_px, "close_px")
        if self.feature not in ("paper", "abs-bg"):
            raise InputError(f"expected one of paper, abs-bg, got {self.feature!r}", "feature")
        self._open_k = cv2.getStructuringElement(cv2.MORPH_RECT, (self.open_px, self.open_px))
        self._close_k = cv2.getStructuringElement(cv2.MORPH_RECT, (self.close_px, self.close_px))

    @property
    def pad_px(self) -> int:
        """Rows of context a crop needs above the part it keeps (the kernels' reach)."""
        return self.blur_px // 2 + self.open_px // 2 + self.close_px // 2

    def value(self, bgr: np.ndarray) -> np.ndarray:
        """The blurred feature (float32, 0-255 scale) of a BGR uint8 frame."""
        import cv2

        m = _PAPER if self.feature == "paper" else _ABS_BG
        f = cv2.transform(bgr.astype(np.float32), m)
        if self.blur_px > 1:
            f = cv2.GaussianBlur(f, (self.blur_px, self.blur_px), 0)
        if self.feature == "abs-bg":
            f = np.abs(f)
        return f

    def threshold(self, value: np.ndarray, tau: float | None = None) -> np.ndarray:
        """Raw mask (uint8 0/255) of a feature image: >= tau (paper) or > tau (abs-bg)."""
        import cv2

        t = self.tau if tau is None else tau
        op = cv2.CMP_GE if self.feature == "paper" else cv2.CMP_GT
        return cv2.compare(value, float(t), op)  # type: ignore[call-overload]

    def clean(self, raw: np.ndarray) -> np.ndarray:
        """Open, then close (rectangular kernels)."""
        import cv2

        m = raw
        if self.open_px > 1:
            m = cv2.morphologyEx(m, cv2.MORPH_OPEN, self._open_k)
        if self.close_px > 1:
            m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, self._close_k)
        return m

    def __call__(self, bgr: np.ndarray, tau: float | None = None) -> np.ndarray:
        """Grass mask (uint8, 255 = grass) of a BGR uint8 frame."""
        return self.clean(self.threshold(self.value(bgr), tau))
