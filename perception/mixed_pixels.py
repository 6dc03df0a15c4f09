"""Mixed ("flying") pixels at depth edges: dropped before anything is built on the depth.

A time-of-flight pixel that straddles a depth edge receives light from both surfaces and
reads a distance between them: a point floating in the air behind the object's outline.
The Azure Kinect drops most of them itself; a sensor or a setting that does not (or lets
some through) leaves sheets of such points along every silhouette. Perception applies the
same rule to every frame, so the result does not depend on the sensor's own filter: a
pixel whose 3 x 3 neighbourhood holds a depth more than `relative` * depth + `absolute`
away from its own, or an invalid pixel of a depth edge (one the valid depths around it
jump across, or where the surface ends with nothing in range behind it; lone dropouts do
not count), is dropped. Both halves matter: where the sensor
dropped the mixed pixel its neighbour goes for the second reason, where it let a flying
one through, for the first; either way an edge loses the same pixels, so what lies next
to an edge (the table's boundary) does not depend on which the sensor did.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from perception.frame import Frame


def _max(image: np.ndarray, size: int) -> np.ndarray:
    return cv2.dilate(image, np.ones((size, size), np.uint8), borderType=cv2.BORDER_REPLICATE)


def _min(image: np.ndarray, size: int) -> np.ndarray:
    return cv2.erode(image, np.ones((size, size), np.uint8), borderType=cv2.BORDER_REPLICATE)


def mixed_pixel_mask(depth: np.ndarray, relative: float = 0.02, absolute: float = 0.01) -> np.ndarray:
    """(H, W) bool: valid pixels of the (H, W) depth image [m] next to a depth jump or to an invalid edge pixel."""
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    valid = depth > 0
    low_fill = np.where(valid, depth, np.float32(1e6))
    high, low = _max(depth, 3), _min(low_fill, 3)
    # invalid pixels of a depth edge: the valid depths around them jump, or the surface ends
    # there (mostly invalid around: nothing within range behind it); not lone dropouts
    high5, low5 = _max(depth, 5), _min(low_fill, 5)
    jump = (low5 < 1e5) & (high5 - low5 > relative * high5 + absolute)
    mostly_invalid = cv2.blur((~valid).astype(np.float32), (5, 5), borderType=cv2.BORDER_REPLICATE) > 0.4
    edge_gap = (~valid & (jump | mostly_invalid)).astype(np.uint8)
    next_to_gap = _max(edge_gap, 3) > 0
    return valid & (next_to_gap | (np.maximum(high - depth, depth - low) > relative * depth + absolute))


def drop_mixed_pixels(frame: Frame, relative: float = 0.02, absolute: float = 0.01) -> Frame:
    """`frame` with its mixed pixels set invalid (0)."""
    mixed = mixed_pixel_mask(frame.depth, relative, absolute)
    if not mixed.any():
        return frame
    return replace(frame, depth=np.where(mixed, np.float32(0.0), frame.depth))
