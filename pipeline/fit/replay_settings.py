"""The replay video's size and speed: constants the command line states without importing the
replay itself (:mod:`rigtwin.pipeline.fit.replay`)."""

from __future__ import annotations

__all__ = ["VIDEO_FPS", "VIDEO_FRAME_RATE_HZ", "VIDEO_RENDER_SIZE", "VIDEO_SIZE",
           "VIDEO_STRIP_PX"]

VIDEO_FPS = 15.0
"""Frames per second the video plays at."""
VIDEO_RENDER_SIZE = (480, 270)
"""Width × height [px] of the twin's render in the video."""
VIDEO_STRIP_PX = 36
"""Height [px] of the band above the video that says what it shows."""
VIDEO_SIZE = (2 * VIDEO_RENDER_SIZE[0], VIDEO_RENDER_SIZE[1] + VIDEO_STRIP_PX)
"""Width × height [px] of the video: the render beside the traces of the force and of the
robot's angle (its travel in a strike is a few hundredths of a radian, a few pixels of the render:
the trace shows it), under the band."""
VIDEO_FRAME_RATE_HZ = {"log": 15.0, "collision": 150.0}
"""Frames rendered per second of log time: a whole log in real time, one collision (a few
hundred ms, the impact itself a few ms) at 10× slow motion. The ratio to :data:`VIDEO_FPS` is
the slow-motion factor the video and the command line state."""
