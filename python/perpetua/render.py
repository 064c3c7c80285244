"""Views of the world for ``render()``: a top view as an RGB image, and as
text. The x axis runs right, y up; the z of UAVs and bubbles is not drawn
(the image darkens a UAV with its height)."""

from __future__ import annotations

import numpy as np

#: Pixels per way-point spacing in the image.
SCALE = 48

_BACKGROUND = (245, 245, 240)
_GRID = (200, 200, 195)
_AVAILABLE = (60, 170, 75)
_POPPED = (190, 190, 190)
_UAVS = [(40, 90, 200), (210, 60, 50), (230, 160, 30), (130, 60, 170), (40, 160, 170), (120, 120, 40)]


class TopView:
    """Draws the world of `core` (a ``perpetua._core.Core``)."""

    def __init__(self, core):
        self._core = core
        (self._origin, self._spacing) = core.grid_geometry
        self._size = core.grid_size
        self._bubbles = [np.asarray(p, dtype=float) for p in core.bubble_positions]
        self._uavs = core.uavs

    def _pixel(self, x: float, y: float) -> tuple[int, int]:
        """(row, column) of a point: one spacing of margin around the grid."""
        col = (x - self._origin[0]) / self._spacing + 1.0
        row = (self._size[1] - 1) - (y - self._origin[1]) / self._spacing + 1.0
        return int(round(row * SCALE)), int(round(col * SCALE))

    def rgb(self) -> np.ndarray:
        """The top view, (height, width, 3) uint8."""
        nx, ny, nz = self._size
        image = np.empty(((ny + 1) * SCALE + 1, (nx + 1) * SCALE + 1, 3), dtype=np.uint8)
        image[:] = _BACKGROUND
        for ix in range(nx):
            _, c = self._pixel(self._origin[0] + ix * self._spacing, self._origin[1])
            image[SCALE // 2 : -SCALE // 2, c] = _GRID
        for iy in range(ny):
            r, _ = self._pixel(self._origin[0], self._origin[1] + iy * self._spacing)
            image[r, SCALE // 2 : -SCALE // 2] = _GRID
        state = np.asarray(self._core.state())
        rows, cols = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]

        def disc(x: float, y: float, radius: float, colour) -> None:
            r, c = self._pixel(x, y)
            image[(rows - r) ** 2 + (cols - c) ** 2 <= radius**2] = colour

        bubbles = state[3 * self._uavs : -1].reshape(-1, 2)
        for position, (available, _) in zip(self._bubbles, bubbles):
            disc(position[0], position[1], SCALE * 0.3, _AVAILABLE if available else _POPPED)
        top = self._origin[2] + (nz - 1) * self._spacing
        for u in range(self._uavs):
            x, y, z = state[3 * u : 3 * u + 3]
            shade = 1.0 - 0.4 * float(np.clip((z - self._origin[2]) / max(top - self._origin[2], 1e-9), 0.0, 1.0))
            colour = tuple(int(v * shade) for v in _UAVS[u % len(_UAVS)])
            disc(x, y, SCALE * 0.2, colour)
        return image

    def text(self) -> str:
        """The top view as text: ``0``, ``1`` ... a UAV's nearest way-point,
        ``B`` an available bubble, ``b`` a popped one, ``.`` a way-point."""
        nx, ny, _ = self._size
        state = np.asarray(self._core.state())
        cells = [["." for _ in range(nx)] for _ in range(ny)]

        def cell(x: float, y: float) -> tuple[int, int]:
            ix = int(np.clip(round((x - self._origin[0]) / self._spacing), 0, nx - 1))
            iy = int(np.clip(round((y - self._origin[1]) / self._spacing), 0, ny - 1))
            return iy, ix

        bubbles = state[3 * self._uavs : -1].reshape(-1, 2)
        for position, (available, _) in zip(self._bubbles, bubbles):
            iy, ix = cell(position[0], position[1])
            cells[iy][ix] = "B" if available else "b"
        for u in range(self._uavs):
            iy, ix = cell(state[3 * u], state[3 * u + 1])
            cells[iy][ix] = str(u % 10)
        rows = [" ".join(row) for row in reversed(cells)]
        pops = " ".join(f"uav_{u}={p}" for u, p in enumerate(self._core.pops()))
        return "\n".join([f"t = {state[-1]:.2f} s  pops: {pops}", *rows]) + "\n"
