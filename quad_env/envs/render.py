"""Rendering of an episode: the flown 3D path against the dashed reference.

``render_mode="rgb_array"`` draws with matplotlib's Agg canvas into an (H, W, 3) uint8
array; ``render_mode="human"`` draws the same figure in an interactive matplotlib window
(on a non-interactive backend such as Agg it draws without showing). matplotlib is
imported on the first render only.
"""

from __future__ import annotations

import numpy as np


class TrajectoryRenderer:
    """A matplotlib figure with a 3D axis, redrawn on each :meth:`draw`.

    Parameters
    ----------
    interactive : bool
        True for the "human" mode (a window, updated with ``plt.pause``); False draws
        off-screen on an Agg canvas.
    size : (int, int)
        Width and height of the frame in pixels.
    """

    def __init__(self, interactive: bool = False, size: tuple[int, int] = (480, 400), title: str = ""):
        import matplotlib

        self.interactive = bool(interactive)
        dpi = 80
        figsize = (size[0] / dpi, size[1] / dpi)
        if self.interactive:
            import matplotlib.pyplot as plt

            self._plt = plt
            self.figure = plt.figure(figsize=figsize, dpi=dpi)
            self._shown = matplotlib.get_backend().lower() not in ("agg", "pdf", "ps", "svg", "cairo", "template")
            if self._shown:
                plt.ion()
                plt.show(block=False)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self._plt = None
            self.figure = Figure(figsize=figsize, dpi=dpi)
            FigureCanvasAgg(self.figure)
            self._shown = False
        self.axis = self.figure.add_subplot(111, projection="3d")
        self.title = title

    def draw(self, path: np.ndarray, reference: np.ndarray, label: str = "", time: float = 0.0) -> np.ndarray:
        """Draw ``path`` (T, 3) (solid) against ``reference`` (M, 3) (dashed); return the RGB frame."""
        ax = self.axis
        ax.cla()
        ref = np.asarray(reference, dtype=float).reshape(-1, 3)
        p = np.asarray(path, dtype=float).reshape(-1, 3)
        if ref.size:
            ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "--", color="0.45", linewidth=1.0, label=f"reference ({label})")
        if p.size:
            ax.plot(p[:, 0], p[:, 1], p[:, 2], "-", color="tab:blue", linewidth=1.5, label="quadrotor")
            ax.scatter(p[-1:, 0], p[-1:, 1], p[-1:, 2], color="tab:red", s=18)
        both = np.concatenate([a for a in (ref, p) if a.size]) if (ref.size or p.size) else np.zeros((1, 3))
        lo = both.min(axis=0)
        hi = both.max(axis=0)
        centre = 0.5 * (lo + hi)
        half = max(0.5 * float(np.max(hi - lo)), 0.25)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_title(f"{self.title}  t = {time:.2f} s", fontsize=9)
        ax.legend(loc="upper left", fontsize=7)
        canvas = self.figure.canvas
        canvas.draw()
        frame = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
        if self._shown:
            self._plt.pause(0.001)
        return frame

    def close(self) -> None:
        if self._plt is not None:
            self._plt.close(self.figure)
        self.figure = None
