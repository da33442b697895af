"""Writing a list of RGB frames [H, W, 3] uint8 as a GIF (Pillow) or an MP4 (the ``ffmpeg`` program, where installed)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np


def write_video(frames: list[np.ndarray], path: Path, fps: float = 5.0) -> Path:
    """Write ``frames`` to ``path`` (.gif or .mp4); returns the path."""
    if not frames:
        raise ValueError("no frames to write")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.ascontiguousarray(f, dtype=np.uint8)) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
        return path
    if suffix != ".mp4":
        raise ValueError(f"{path}: a video is written as .gif or .mp4")
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise RuntimeError(f"{path}: writing .mp4 needs the ffmpeg program (apt-get install ffmpeg); .gif needs "
                           "nothing more")
    h, w = frames[0].shape[:2]
    w2, h2 = w - w % 2, h - h % 2  # yuv420p needs even sizes
    cmd = [ffmpeg, "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", str(fps), "-i", "-", "-vf", f"crop={w2}:{h2}:0:0", "-pix_fmt", "yuv420p", "-vcodec", "libx264",
           str(path)]
    data = b"".join(np.ascontiguousarray(f[:h, :w, :3], dtype=np.uint8).tobytes() for f in frames)
    subprocess.run(cmd, input=data, check=True)
    return path
