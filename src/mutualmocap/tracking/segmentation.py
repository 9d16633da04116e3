"""People cut out of a level depth image: the C++ :cpp:class:`PersonSegmenter` (floor removal
by the horizontal floor of a level image, connected components in 3-D, pieces standing on one
spot merged, person-sized groups kept). Parameters and reasons: docs/body-tracker.md."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _core
from ..camera import Intrinsics

__all__ = ["PersonSegment", "PersonSegmenter", "check_depth_image"]


@dataclass(frozen=True)
class PersonSegment:
    """One person in the label image: ``id`` its pixels' value; centroid, low, high: the
    camera-frame centroid and bounding box (metres); box: (x0, y0, x1, y1) pixels, inclusive."""

    id: int
    pixels: int
    area_m2: float
    centroid: tuple[float, float, float]
    low: tuple[float, float, float]
    high: tuple[float, float, float]
    box: tuple[int, int, int, int]


def check_depth_image(depth_m, intrinsics: Intrinsics, name: str = "depth_m") -> np.ndarray:
    """``depth_m`` as a C-contiguous float32 (H, W) array of metres matching ``intrinsics``;
    a clear error naming ``name`` otherwise. Non-finite and negative values are errors: a
    depth image marks "no measurement" with 0."""
    if not isinstance(depth_m, np.ndarray):
        raise TypeError(f"{name}: expected a numpy array (H, W) of float32 metres, got {type(depth_m).__name__}")
    if depth_m.dtype != np.float32:
        raise TypeError(f"{name}: expected dtype float32 (metres; 0 = no measurement), got {depth_m.dtype}")
    if depth_m.shape != intrinsics.shape:
        raise ValueError(f"{name}: expected shape {intrinsics.shape} (height, width) to match the intrinsics, "
                         f"got {depth_m.shape}")
    depth_m = np.ascontiguousarray(depth_m)
    # min and max carry a NaN through, so these two passes also catch NaN (and +-inf)
    if not (depth_m.min() >= 0.0 and depth_m.max() < np.inf):
        raise ValueError(f"{name}: expected finite depths >= 0 metres (0 = no measurement), "
                         "found NaN, infinite or negative values")
    return depth_m


class PersonSegmenter:
    """Segments people in depth images of one camera (``intrinsics``)."""

    def __init__(self, intrinsics: Intrinsics, *, floor_margin_m: float = 0.05, max_range_m: float = 6.0,
                 step_m: float = 0.04, step_per_m2: float = 0.01, min_area_m2: float = 0.06,
                 min_height_m: float = 0.45, max_height_m: float = 2.5, max_width_m: float = 1.5,
                 min_top_above_floor_m: float = 0.9, min_floor_width_m: float = 1.2,
                 min_piece_area_m2: float = 0.004, merge_gap_m: float = 0.3, merge_distance_m: float = 0.45):
        if not isinstance(intrinsics, Intrinsics):
            raise TypeError(f"intrinsics: expected mutualmocap.Intrinsics, got {type(intrinsics).__name__}")
        self.intrinsics = intrinsics
        self._core = _core.PersonSegmenter(*intrinsics.as_tuple(), floor_margin_m, max_range_m, step_m, step_per_m2,
                                           min_area_m2, min_height_m, max_height_m, max_width_m,
                                           min_top_above_floor_m, min_floor_width_m, min_piece_area_m2, merge_gap_m,
                                           merge_distance_m)
        self._labels = np.zeros(intrinsics.shape, np.uint8)
        self._rows = np.zeros((255, 16), np.float64)
        self.floor_y_m: float | None = None

    def segment(self, depth_m) -> tuple[np.ndarray, list[PersonSegment]]:
        """(labels, people): labels (H, W) uint8, each person's pixels its id (0 elsewhere; a
        new array each call), and the people, left to right. Sets ``floor_y_m`` (camera y of
        the floor, metres below the camera; None when no floor was seen)."""
        return self._segment_checked(check_depth_image(depth_m, self.intrinsics))

    def _segment_checked(self, depth_m: np.ndarray) -> tuple[np.ndarray, list[PersonSegment]]:
        """:meth:`segment` of an image that :func:`check_depth_image` has already passed
        (the tracker checks its input once for both stages)."""
        found, floor_y, count = self._core.segment(depth_m, self._labels, self._rows)
        self.floor_y_m = float(floor_y) if found else None
        people = []
        for row in self._rows[:count]:
            people.append(PersonSegment(int(row[0]), int(row[1]), float(row[2]), tuple(row[3:6]), tuple(row[6:9]),
                                        tuple(row[9:12]), tuple(int(v) for v in row[12:16])))
        return self._labels.copy(), people
