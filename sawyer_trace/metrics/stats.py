"""A running statistic of a non-negative quantity: sum of squares, count and maximum, so that RMS and maximum
come out of chunks reduced one at a time (``rms = sqrt(sum_sq / count)``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Stat:
    """Running sum of squares, count and maximum of a non-negative quantity."""

    sum_sq: float = 0.0
    count: int = 0
    max: float = 0.0

    def add(self, values: np.ndarray) -> None:
        if len(values):
            self.sum_sq += float(np.dot(values, values))
            self.count += len(values)
            self.max = max(self.max, float(values.max()))

    @property
    def rms(self) -> float:
        return math.sqrt(self.sum_sq / self.count) if self.count else 0.0
