"""H.264 MP4 writing with PyAV/libx264 (yuv420p), with exact frame timestamps."""

from __future__ import annotations

import os
from fractions import Fraction

import av
import cv2
import numpy as np


def frame_rate(fps: float) -> Fraction:
    """``fps`` as an exact-enough fraction (e.g. 120 -> 120/1, 29.97 -> 2997/100)."""
    return Fraction(float(fps)).limit_denominator(100000)


#: RGB weights whose top-left-anchored value at (2i, 2j) is the chroma sample at H.264's default
#: siting (rows 2i and 2i + 1 alike; columns 2j - 1, 2j, 2j + 1 weighted 1:2:1)
CHROMA_SITING_KERNEL = np.array([[0.125, 0.25, 0.125], [0.125, 0.25, 0.125]], np.float32)


class VideoWriter:
    """Write RGB frames to an H.264 MP4, frame ``k`` at container time ``k / fps`` s.

    RGB is converted to BT.601 limited-range yuv420p with OpenCV (what decoders assume for
    untagged streams), encoded by libx264 with ``crf`` and ``preset``.

    Parameters
    ----------
    path : path-like
        Output ``.mp4``.
    image_size : (int, int)
        Width, height in pixels (even).
    fps : float
        Frames per second.
    crf : int
        libx264 constant rate factor (0 lossless ... 51; 18 is visually lossless).
    preset : str
        libx264 preset (``ultrafast`` ... ``veryslow``).
    bitrate : float, optional
        Cap on the bitrate, kbit/s (libx264 VBV ``maxrate`` with a 0.5 s ``bufsize``), as a
        phone encodes; ``crf`` still sets the quality where the cap leaves room.
    sited_chroma : bool
        Filter the chroma as a camera's or an encoder's scaler does, each sample at H.264's
        default siting (:data:`CHROMA_SITING_KERNEL`: where decoders and ``tracking.video``
        place it); without, OpenCV's I420 conversion takes each 2x2 block's top-left pixel
        (its colour 0.5 px above where it is read, thin coloured features aliased). The
        ``field`` scene uses it; the clean scene's figures are of the plain conversion.
    """

    def __init__(self, path: str | os.PathLike, image_size: tuple[int, int], fps: float, *,
                 crf: int = 18, preset: str = "ultrafast", bitrate: float | None = None,
                 sited_chroma: bool = False) -> None:
        self.sited_chroma = bool(sited_chroma)
        self.width, self.height = (int(v) for v in image_size)
        if self.width % 2 or self.height % 2:
            raise ValueError(f"H.264 yuv420p needs an even image size, got {self.width}x{self.height}")
        self.rate = frame_rate(fps)
        self.container = av.open(os.fspath(path), mode="w")
        self.stream = self.container.add_stream("libx264", rate=self.rate)
        self.stream.width, self.stream.height = self.width, self.height
        self.stream.pix_fmt = "yuv420p"
        self.stream.codec_context.time_base = 1 / self.rate
        self.stream.options = {"crf": str(int(crf)), "preset": str(preset)}
        if bitrate is not None:
            kbit = max(int(round(bitrate)), 2)
            self.stream.options = {**self.stream.options, "maxrate": f"{kbit}k", "bufsize": f"{kbit // 2}k"}
        cc = self.stream.codec_context
        # BT.601 (SMPTE 170M) limited range: the matrix cv2.COLOR_RGB2YUV_I420 uses
        cc.color_primaries, cc.color_trc, cc.colorspace, cc.color_range = 6, 6, 6, 1
        self.count = 0

    def write(self, rgb: np.ndarray) -> None:
        """Encode one (H, W, 3) uint8 RGB frame."""
        if rgb.shape != (self.height, self.width, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"frame must be ({self.height}, {self.width}, 3) uint8, "
                             f"got {rgb.shape} {rgb.dtype}")
        yuv = cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420)
        if self.sited_chroma:
            # the chroma of the RGB averaged over each block's two rows and over the columns
            # (2j - 1, 2j, 2j + 1) weighted 1:2:1, not of the block's top-left pixel
            avg = cv2.filter2D(rgb.astype(np.float32), -1, CHROMA_SITING_KERNEL, anchor=(1, 0),
                               borderType=cv2.BORDER_REPLICATE)
            sited = cv2.cvtColor(np.clip(np.rint(avg), 0, 255).astype(np.uint8), cv2.COLOR_RGB2YUV_I420)
            yuv[self.height:] = sited[self.height:]
        frame = av.VideoFrame.from_ndarray(yuv, format="yuv420p")
        frame.pts = self.count
        frame.time_base = 1 / self.rate
        for packet in self.stream.encode(frame):
            self.container.mux(packet)
        self.count += 1

    def close(self) -> None:
        """Flush the encoder and close the file."""
        for packet in self.stream.encode():
            self.container.mux(packet)
        self.container.close()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is None:
            self.close()
        else:
            self.container.close()
