"""The density correction's local scope: the window it solves on (docs/method.md stage 2).

The window is the triggered cells dilated by `margin` cells in every
direction (a box of 2 margin + 1 cells around each, corners included),
restricted to the cells the global solve would take. Outside the window
q = 0, as in air: over-dense cells push their excess out through the window's
edge into the fluid around it, as the global solve pushes it through the
whole fluid (docs/method.md says why this boundary and not a closed one).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def dilate(cells: np.ndarray, margin: int) -> np.ndarray:
    """`cells` grown by `margin` cells along each axis in turn (a box dilation), clipped at the domain."""
    if margin == 0:
        return cells.copy()
    return ndimage.maximum_filter(cells.astype(np.uint8), size=2 * margin + 1, mode="constant", cval=0) > 0


def local_window(triggered: np.ndarray, solve: np.ndarray, margin: int) -> np.ndarray:
    """The local scope's solve cells: the cells of `solve` within `margin` cells of a triggered one."""
    return solve & dilate(triggered & solve, margin)
