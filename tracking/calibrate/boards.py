"""Calibration boards: the spec string, the board's corner points, its printable image, detection.

Spec strings (what ``--board`` takes):

``checkerboard:COLSxROWS:SQUARE_M``
    A chessboard with ``COLS x ROWS`` *inner* corners (OpenCV's pattern size), squares of
    ``SQUARE_M`` metres, e.g. ``checkerboard:9x6:0.04``.
``charuco:COLSxROWS:SQUARE_M:MARKER_M:DICT[:legacy]``
    A ChArUco board of ``COLS x ROWS`` *squares* (OpenCV's ChArUco board size; it has
    ``(COLS-1) x (ROWS-1)`` inner corners), squares of ``SQUARE_M`` m, ArUco markers of
    ``MARKER_M`` m from the dictionary ``DICT`` (e.g. ``DICT_5X5_100``, or ``5X5_100``).
    ``legacy`` selects the pre-4.6 OpenCV pattern for an even row count (calib.io boards).

Board frame (metres, z = 0 on the board): x along the columns, y along the rows, as OpenCV
defines it -- checkerboard corner ``i + COLS j`` at ``(i, j) * SQUARE_M`` (origin at the first
inner corner); ChArUco corner ``id`` at OpenCV's ``getChessboardCorners()[id]`` (origin at the
outer corner of the first square).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

KINDS = ("checkerboard", "charuco")
#: Checkerboards are found in the image reduced to at most this width, px (then refined at full size).
DETECT_WIDTH = 1280
#: Fewest ChArUco corners a view must show.
MIN_CHARUCO_CORNERS = 6


def _dictionary_id(name: str) -> int:
    key = name.upper()
    key = key if key.startswith("DICT_") else f"DICT_{key}"
    value = getattr(cv2.aruco, key, None)
    if not isinstance(value, int):
        known = sorted(k for k in dir(cv2.aruco) if k.startswith("DICT_"))
        raise ValueError(f"unknown ArUco dictionary {name!r}; e.g. {', '.join(known[:6])}, ...")
    return value


def _positive(text: str, what: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"board {spec!r}: {what} must be a length > 0 in metres, got {text!r}")
    return value


@dataclass(frozen=True)
class Board:
    """A planar calibration board (see the module docstring for the spec and frames).

    Parameters
    ----------
    kind : {"checkerboard", "charuco"}
    cols, rows : int
        Checkerboard: inner corners per row / column. ChArUco: squares per row / column.
    square : float
        Side of a square, m.
    marker : float or None
        ChArUco marker side, m (< ``square``).
    dictionary : str or None
        ChArUco: OpenCV ArUco dictionary name, e.g. ``"DICT_5X5_100"``.
    legacy : bool
        ChArUco: OpenCV's pre-4.6 pattern (matters for an even number of rows).
    """

    kind: str
    cols: int
    rows: int
    square: float
    marker: float | None = None
    dictionary: str | None = None
    legacy: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"board kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        least = 2 if self.kind == "checkerboard" else 3
        if int(self.cols) < least or int(self.rows) < least:
            what = "inner corners" if self.kind == "checkerboard" else "squares"
            raise ValueError(f"a {self.kind} needs at least {least}x{least} {what}, "
                             f"got {self.cols}x{self.rows}")
        if not (np.isfinite(self.square) and self.square > 0):
            raise ValueError(f"board square must be > 0 m, got {self.square}")
        if self.kind == "charuco":
            if self.marker is None or not 0 < self.marker < self.square:
                raise ValueError(f"a ChArUco marker must be smaller than its square ({self.square} m), "
                                 f"got {self.marker}")
            _dictionary_id(self.dictionary or "")

    # ---- spec ---------------------------------------------------------------------------
    @classmethod
    def parse(cls, spec: str) -> Board:
        """A board from its spec string (``checkerboard:9x6:0.04``, ``charuco:8x6:0.04:0.03:5X5_100``)."""
        parts = str(spec).strip().split(":")
        kind = parts[0].lower()
        if kind not in KINDS:
            raise ValueError(f"--board must start with {' or '.join(KINDS)}, got {spec!r} (e.g. "
                             "checkerboard:9x6:0.04 or charuco:8x6:0.04:0.03:DICT_5X5_100)")
        n = 3 if kind == "checkerboard" else 5
        if len(parts) not in ((n,) if kind == "checkerboard" else (n, n + 1)):
            form = ("checkerboard:COLSxROWS:SQUARE_M" if kind == "checkerboard"
                    else "charuco:COLSxROWS:SQUARE_M:MARKER_M:DICT[:legacy]")
            raise ValueError(f"board {spec!r} must read {form}")
        c, sep, r = parts[1].lower().partition("x")
        if not sep or not c.isdigit() or not r.isdigit():
            raise ValueError(f"board {spec!r}: size must be COLSxROWS whole numbers, got {parts[1]!r}")
        square = _positive(parts[2], "the square side", spec)
        if kind == "checkerboard":
            return cls(kind, int(c), int(r), square)
        if len(parts) == n + 1 and parts[5].lower() != "legacy":
            raise ValueError(f"board {spec!r}: the optional last field is 'legacy', got {parts[5]!r}")
        return cls(kind, int(c), int(r), square, marker=_positive(parts[3], "the marker side", spec),
                   dictionary=parts[4], legacy=len(parts) == n + 1)

    @property
    def spec(self) -> str:
        """The spec string this board parses from."""
        head = f"{self.kind}:{self.cols}x{self.rows}:{self.square:g}"
        if self.kind == "checkerboard":
            return head
        return f"{head}:{self.marker:g}:{self.dictionary}" + (":legacy" if self.legacy else "")

    # ---- geometry -----------------------------------------------------------------------
    @cached_property
    def _charuco(self) -> cv2.aruco.CharucoBoard:
        board = cv2.aruco.CharucoBoard((self.cols, self.rows), self.square, self.marker,
                                       cv2.aruco.getPredefinedDictionary(_dictionary_id(self.dictionary)))
        board.setLegacyPattern(self.legacy)
        return board

    @cached_property
    def corners(self) -> np.ndarray:
        """Corner points (n, 3) in the board frame, m (row ``id`` is corner ``id``)."""
        if self.kind == "charuco":
            return np.asarray(self._charuco.getChessboardCorners(), dtype=np.float64).reshape(-1, 3)
        i, j = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        return np.column_stack([i.ravel() * self.square, j.ravel() * self.square,
                                np.zeros(i.size)])

    @property
    def n_corners(self) -> int:
        return len(self.corners)

    @property
    def squares_extent(self) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` of the squared area in the board frame, m."""
        if self.kind == "charuco":
            return 0.0, 0.0, self.cols * self.square, self.rows * self.square
        return -self.square, -self.square, self.cols * self.square, self.rows * self.square

    def image(self, *, pixels_per_square: int = 64, margin_squares: float = 1.0
              ) -> tuple[np.ndarray, np.ndarray]:
        """The printable board: a grey uint8 image (black squares on white, white margin).

        Returns
        -------
        image : (H, W) uint8
        board_to_image : (2, 3) ndarray
            Affine map from board-frame metres ``(x, y, 1)`` to continuous image coordinates
            (pixel centres at integers, OpenCV's convention): the edge between two squares lies
            midway between two pixel centres.
        """
        pps = int(pixels_per_square)
        if pps < 8:
            raise ValueError(f"pixels_per_square must be >= 8, got {pixels_per_square}")
        margin = int(round(margin_squares * pps))
        x0, y0, x1, y1 = self.squares_extent
        nx, ny = int(round((x1 - x0) / self.square)), int(round((y1 - y0) / self.square))
        w, h = nx * pps + 2 * margin, ny * pps + 2 * margin
        if self.kind == "charuco":
            img = self._charuco.generateImage((w, h), marginSize=margin, borderBits=1)
        else:
            jj, ii = np.mgrid[0:ny, 0:nx]
            cells = np.where((ii + jj) % 2 == 0, 0, 255).astype(np.uint8)  # first square black
            img = np.full((h, w), 255, dtype=np.uint8)
            img[margin:margin + ny * pps, margin:margin + nx * pps] = np.kron(
                cells, np.ones((pps, pps), dtype=np.uint8))
        scale = pps / self.square
        # pixel k covers [k - 1/2, k + 1/2]: the squares' outer edge (x0) is at margin - 1/2
        affine = np.array([[scale, 0.0, margin - 0.5 - scale * x0],
                           [0.0, scale, margin - 0.5 - scale * y0]])
        return img, affine

    # ---- detection ----------------------------------------------------------------------
    @property
    def grid(self) -> tuple[int, int]:
        """Corners per row and per column (the grid that :attr:`corners` is laid out on)."""
        return (self.cols, self.rows) if self.kind == "checkerboard" else (self.cols - 1, self.rows - 1)

    def detect(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Find the board's corners in a grey image.

        A checkerboard is found by :func:`cv2.findChessboardCorners` on the image reduced to at
        most :data:`DETECT_WIDTH` px wide, a ChArUco board by :class:`cv2.aruco.CharucoDetector`;
        every corner is then refined by :func:`cv2.cornerSubPix` at full resolution, in a window
        of about a third of the corner spacing.

        Returns
        -------
        (ids (k,) int, uv (k, 2) float64) or None
            Corner ids (rows of :attr:`corners`) and their sub-pixel positions (distorted
            pixels, OpenCV convention); ``None`` if the board is not found (a checkerboard must be
            seen whole; a ChArUco board needs at least :data:`MIN_CHARUCO_CORNERS` corners).
        """
        gray = np.ascontiguousarray(gray)
        if self.kind == "checkerboard":
            scale = min(1.0, DETECT_WIDTH / gray.shape[1])
            small = gray if scale == 1.0 else cv2.resize(gray, None, fx=scale, fy=scale,
                                                         interpolation=cv2.INTER_AREA)
            ok, uv = cv2.findChessboardCorners(
                small, (self.cols, self.rows),
                flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK)
            if not ok:
                return None
            ids = np.arange(self.n_corners)
            uv = (uv.reshape(-1, 2).astype(np.float64) + 0.5) / scale - 0.5
        else:
            uv, ids, _, _ = self._detector.detectBoard(gray)
            if ids is None or len(ids) < MIN_CHARUCO_CORNERS:
                return None
            ids = ids.reshape(-1).astype(int)
            uv = uv.reshape(-1, 2).astype(np.float64)
        return ids, self._refine(gray, ids, uv)

    def _refine(self, gray: np.ndarray, ids: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """cornerSubPix in a window of ~1/3 of the median spacing of grid neighbours (2-8 px half-width)."""
        cols = self.grid[0]
        pos = {int(i): p for i, p in zip(ids, uv, strict=True)}
        gaps = [np.linalg.norm(pos[i] - pos[j]) for i in pos for j in (i + 1, i + cols)
                if j in pos and (j != i + 1 or (i + 1) % cols)]
        half = int(np.clip(round(np.median(gaps) / 3.0), 2, 8)) if gaps else 3
        pts = uv.astype(np.float32).reshape(-1, 1, 2)
        cv2.cornerSubPix(gray, pts, (half, half), (-1, -1),
                         (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 1e-3))
        return pts.reshape(-1, 2).astype(np.float64)

    def edge_width(self, gray: np.ndarray, ids: np.ndarray, uv: np.ndarray) -> float:
        """Sharpness of a view: the 10-90 % width of the squares' edges, px (larger = blurrier).

        Each pair of grid neighbours bounds an edge between a black and a white square; the
        image is sampled across that edge through the pair's midpoint (bilinear, 1/4 px steps,
        over the white gap a ChArUco marker leaves), and the distance between the 10 % and 90 %
        levels is the edge's width. The view's width is the larger of the 80th percentiles over
        the edges between row and between column neighbours (a motion blurs the edges across it,
        and a turning board only its far side).
        A Gaussian blur of sigma gives 2.56 sigma (the renderer's default 0.8 px defocus:
        ~2.5 px with the pixels' own width); motion of ``b`` px across an edge adds about ``0.8 b``.
        """
        cols = self.grid[0]
        pos = {int(i): p for i, p in zip(ids, uv, strict=True)}
        reach = 0.45 if self.kind == "checkerboard" else 0.4 * (1 - self.marker / self.square)
        widths: list[list[float]] = [[], []]
        steps = np.arange(-1.0, 1.0 + 1e-9, 1.0 / 32)
        img = gray.astype(np.float32)
        for i, p in pos.items():
            for axis, j in enumerate((i + 1, i + cols)):
                if j not in pos or (axis == 0 and (i + 1) % cols == 0):
                    continue
                d = pos[j] - p
                gap = float(np.linalg.norm(d))
                if gap < 4:
                    continue
                normal = np.array([-d[1], d[0]]) / gap
                line = (p + pos[j]) / 2 + np.outer(steps * reach * gap, normal)
                prof = cv2.remap(img, line[:, 0].astype(np.float32).reshape(1, -1),
                                 line[:, 1].astype(np.float32).reshape(1, -1),
                                 cv2.INTER_LINEAR).reshape(-1)
                width = _rise_width(prof, (steps[1] - steps[0]) * reach * gap)
                if np.isfinite(width):
                    widths[axis].append(width)
        high = [float(np.percentile(w, 80)) for w in widths if w]
        return max(high) if high else float("nan")

    @cached_property
    def _detector(self) -> cv2.aruco.CharucoDetector:
        params = cv2.aruco.CharucoParameters()
        det = cv2.aruco.DetectorParameters()
        det.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        return cv2.aruco.CharucoDetector(self._charuco, params, det)


def _rise_width(profile: np.ndarray, step: float) -> float:
    """10-90 % rise distance of a monotone-ish step profile sampled every ``step`` px."""
    n = len(profile)
    lo, hi = float(np.mean(profile[: n // 8])), float(np.mean(profile[-(n // 8):]))
    if abs(hi - lo) < 10:  # no edge here (less than 10 DN of contrast)
        return float("nan")
    f = (profile - lo) / (hi - lo)
    f = np.maximum.accumulate(f)  # noise: first crossing of each level
    a = float(np.interp(0.1, f, np.arange(n)))
    b = float(np.interp(0.9, f, np.arange(n)))
    return (b - a) * step
