"""The ``render_mode="human"`` window: a matplotlib figure updated at the env's frame rate."""
from __future__ import annotations

import os
import sys

import gymnasium as gym
import numpy as np


def has_display() -> bool:
    """Whether a window can be shown (on Linux: an X11 or Wayland display is set)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


class HumanWindow:
    """Shows (H, W, 3) uint8 frames; warns once and shows nothing where there is no display."""

    def __init__(self, fps: float) -> None:
        self.fps = float(fps)
        self._window = None  # None: not opened; False: no display; (fig, image) when open

    def show(self, frame: np.ndarray) -> None:
        if self._window is None and not has_display():
            gym.logger.warn("render_mode='human' but no display is available; frames are not shown")
            self._window = False
        if self._window is False:
            return
        import matplotlib.pyplot as plt
        if self._window is None:
            plt.ion()
            fig, ax = plt.subplots()
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame))
        fig, im = self._window
        im.set_data(frame)
        fig.canvas.draw_idle()
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        if self._window not in (None, False):
            import matplotlib.pyplot as plt
            plt.close(self._window[0])
        self._window = None
