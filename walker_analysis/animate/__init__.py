"""``walker animate``: a bag or an offline run as a GIF or MP4 (pure: no rclpy).

:mod:`.track` (what is shown, over sim time), :mod:`.sources` (from a bag, from the engine),
:mod:`.render` (one matplotlib Agg canvas, drawn once per frame), :mod:`.writers` (GIF via Pillow,
MP4 via imageio-ffmpeg), :mod:`.cli` (the command).
"""

from __future__ import annotations

from walker_analysis.animate.errors import AnimateError
from walker_analysis.animate.track import Push, Swap, Track, track_from_samples

__all__ = ["AnimateError", "Push", "Swap", "Track", "track_from_samples"]
