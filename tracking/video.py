"""Streaming video reading with PyAV: one frame at a time, timestamps from the container.

Frame times come from each frame's presentation timestamp (``pts * time_base``, seconds,
relative to the first frame), so variable-frame-rate footage is handled; the flight time of a
frame is ``camera.time_offset + pts_time``. Memory is constant in clip length.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np


@dataclass(frozen=True)
class VideoInfo:
    """What the container says about a video stream.

    Attributes
    ----------
    path : Path
    width, height : int
        Frame size, pixels.
    n_frames : int
        Frame count from the container header (0 if unknown; the decoder is the authority).
    fps : float
        Average frame rate from the header, frames/s (``nan`` if unknown).
    codec : str
    """

    path: Path
    width: int
    height: int
    n_frames: int
    fps: float
    codec: str


@dataclass(frozen=True)
class Frame:
    """One decoded frame.

    Attributes
    ----------
    index : int
        Position of the frame in decode order after sorting by pts (0-based).
    t : float
        Presentation time relative to the first frame, s.
    image : ndarray, (h, w) uint8
        Luma plane (the stream's Y values for YUV video; grey otherwise).
    planes : (ndarray, ndarray) of (ceil(h/2), ceil(w/2)) uint8, or None
        The 4:2:0 chroma planes U (Cb), V (Cr) when read with ``colour=True`` (other pixel
        formats are converted to 4:2:0), views of the decoded frame where its rows are
        unpadded; None for luma-only reading. Sample ``(i, j)`` of a plane sits at luma
        position ``u = 2 j, v = 2 i + 0.5`` (H.264's default chroma siting).
    """

    index: int
    t: float
    image: np.ndarray
    planes: tuple[np.ndarray, np.ndarray] | None = None

    @functools.cached_property
    def chroma(self) -> np.ndarray | None:
        """The chroma planes stacked, (2, ceil(h/2), ceil(w/2)) uint8 (a copy made on first
        use), or None."""
        return None if self.planes is None else np.stack(self.planes)


def _open(path: str | os.PathLike) -> av.container.InputContainer:
    path = Path(path)
    if not path.exists():
        raise ValueError(f"video file {path} does not exist")
    if not path.is_file():
        raise ValueError(f"video path {path} is not a file")
    if path.stat().st_size == 0:
        raise ValueError(f"video file {path} is empty")
    try:
        container = av.open(os.fspath(path), mode="r")
    except (av.FFmpegError, UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{path} is not a readable video file ({type(exc).__name__})") from None
    if not container.streams.video:
        container.close()
        raise ValueError(f"{path} contains no video stream")
    return container


def probe_video(path: str | os.PathLike) -> VideoInfo:
    """Read the header of a video file.

    Raises
    ------
    ValueError
        Missing file, not a video, or no video stream.
    """
    container = _open(path)
    try:
        s = container.streams.video[0]
        cc = s.codec_context
        if not cc.width or not cc.height:
            raise ValueError(f"{path} has a video stream without a frame size (not a video?)")
        rate = s.average_rate or s.guessed_rate
        return VideoInfo(path=Path(path), width=int(cc.width), height=int(cc.height),
                         n_frames=int(s.frames or 0),
                         fps=float(rate) if rate else float("nan"), codec=str(cc.name))
    finally:
        container.close()


_PLANAR_YUV = {"yuv420p", "yuvj420p", "yuv422p", "yuvj422p", "yuv444p", "yuvj444p", "nv12", "nv21"}


_YUV420 = {"yuv420p", "yuvj420p"}


def _plane(frame: av.VideoFrame, i: int, width: int, height: int) -> np.ndarray:
    """Plane ``i`` as (height, width) uint8: a view of the decoded frame's own buffer (which it
    keeps alive) when its rows are unpadded, else a copy."""
    plane = frame.planes[i]
    buf = np.frombuffer(plane, dtype=np.uint8).reshape(-1, plane.line_size)
    y = buf[:height, :width]
    return y if plane.line_size == width else y.copy()


def _luma(frame: av.VideoFrame) -> np.ndarray:
    """The luma plane as (h, w) uint8: the Y plane itself for planar YUV (no colour
    conversion, no copy when its rows are unpadded), else a grey conversion."""
    if frame.format.name in _PLANAR_YUV:
        return _plane(frame, 0, frame.width, frame.height)
    return frame.to_ndarray(format="gray")


def _chroma(frame: av.VideoFrame) -> tuple[np.ndarray, np.ndarray]:
    """The 4:2:0 chroma planes U, V, each (ceil(h/2), ceil(w/2)) uint8 (:func:`_plane`); other
    formats are converted by FFmpeg (full-range JPEG YUV stays full range)."""
    if frame.format.name not in _YUV420:
        full = frame.format.name.startswith("yuvj")
        frame = frame.reformat(format="yuvj420p" if full else "yuv420p")
    w2, h2 = (frame.width + 1) // 2, (frame.height + 1) // 2
    return _plane(frame, 1, w2, h2), _plane(frame, 2, w2, h2)


def iter_frames(path: str | os.PathLike, *, threads: bool = True,
                colour: bool = False) -> Iterator[Frame]:
    """Yield the frames of a video as grey images, streaming (constant memory).

    Parameters
    ----------
    path : path-like
        Video file (any container/codec FFmpeg reads).
    threads : bool
        Let the decoder use frame/slice threads (PyAV ``thread_type = "AUTO"``).
    colour : bool
        Also give each frame's 4:2:0 chroma planes (:attr:`Frame.planes`).

    Yields
    ------
    Frame
        Index, presentation time (s, relative to the first frame), luma plane (and chroma).

    Raises
    ------
    ValueError
        Missing/non-video file, a file with no decodable frame, or one whose data ends early
        (truncated) before any frame could be decoded.
    """
    container = _open(path)
    try:
        stream = container.streams.video[0]
        if threads:
            stream.thread_type = "AUTO"
        tb = stream.time_base or Fraction(1, 1)
        t0: float | None = None
        index = 0
        last_t = -np.inf
        try:
            for frame in container.decode(stream):
                pts = frame.pts if frame.pts is not None else frame.dts
                if pts is None:
                    t_abs = (index / float(stream.average_rate)) if stream.average_rate else index
                else:
                    t_abs = float(pts * tb)
                if t0 is None:
                    t0 = t_abs
                t = t_abs - t0
                if t <= last_t:  # repeated / non-monotone pts: keep strictly increasing times
                    t = last_t + 1e-6
                last_t = t
                yield Frame(index=index, t=t, image=_luma(frame),
                            planes=_chroma(frame) if colour else None)
                index += 1
        except av.FFmpegError as exc:
            if index == 0:
                raise ValueError(f"{path}: no frame could be decoded ({type(exc).__name__}: "
                                 f"truncated or corrupt file)") from None
            # a truncated tail: stop cleanly at the last good frame
            return
        if index == 0:
            raise ValueError(f"{path} has no decodable frames (empty or truncated video)")
    finally:
        container.close()
