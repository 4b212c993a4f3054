"""Stick-figure preview video of a skeleton, with the audio muxed in by ffmpeg.

Frames are rasterised directly with Pillow (no plotting library) into raw yuv420p planes and
piped to ffmpeg, which only encodes them (StickFigureCanvas). The picture: a white square
view of the skeleton seen from 25 degrees to the side (see `project`), bones as round-capped
dark-blue strokes, joints as red dots, a grey ground line at the lowest point of the motion,
the title top left and the clock (seconds) top right. The view is fixed for the whole clip:
the motion's 2-D bounding box, centred, with 20 % margin.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from text2behaviour.core.errors import DependencyError, InputError
from text2behaviour.core.io import atomic_path
from text2behaviour.pipeline.ffmpeg_video import (
    audio_codecs,
    check_ffmpeg,
    encode_frames,
    ffmpeg_command,
    missing_encoder,
    x264_threads,
)

__all__ = ["render_stick_figure", "checked_positions", "project", "StickFigureCanvas"]

BONE_RGB = (0x1F, 0x4E, 0x79)
JOINT_RGB = (0xC0, 0x39, 0x2B)
GROUND_RGB = (0x99, 0x99, 0x99)
TEXT_RGB = (0, 0, 0)
WHITE_RGB = (255, 255, 255)
# Sizes in pixels for a 480-pixel frame (they scale with the frame's shorter side): the
# stroke, dot and font sizes of the former matplotlib preview (3 pt bones, 3 pt dots, 9 pt
# text at 100 dpi).
_BONE_PX, _JOINT_PX, _GROUND_PX, _FONT_PX = 4.2, 5.6, 1.4, 12.5


def project(positions: np.ndarray, yaw_deg: float = 25.0) -> np.ndarray:
    """(frames, J, 3) Y-up positions -> (frames, J, 2) orthographic view, rotated by `yaw_deg`
    about the vertical axis so that depth (forward/back gestures) stays visible."""
    a = np.deg2rad(yaw_deg)
    x = positions[..., 0] * np.cos(a) + positions[..., 2] * np.sin(a)
    return np.stack([x, positions[..., 1]], axis=-1)


def _font(px: float):
    """DejaVu Sans (matplotlib's font, found without importing matplotlib), else Pillow's own."""
    from PIL import ImageFont

    candidates = []
    spec = importlib.util.find_spec("matplotlib")
    if spec is not None and spec.submodule_search_locations:
        for loc in spec.submodule_search_locations:
            candidates.append(Path(loc) / "mpl-data" / "fonts" / "ttf" / "DejaVuSans.ttf")
    candidates.append(Path("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"))
    for c in candidates:
        if c.is_file():
            return ImageFont.truetype(str(c), size=max(1, round(px)))
    return ImageFont.load_default(size=px)


def _ycbcr(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    """8-bit RGB -> BT.601 limited-range Y, Cb, Cr (what ffmpeg assumes for yuv420p input)."""
    r, g, b = rgb
    return (16 + (65.481 * r + 128.553 * g + 24.966 * b) / 255,
            128 + (-37.797 * r - 74.203 * g + 112.0 * b) / 255,
            128 + (112.0 * r - 93.786 * g - 18.214 * b) / 255)


class StickFigureCanvas:
    """Draws the frames of one clip straight into yuv420p planes.

    The figure is drawn on the luma plane, each colour with its own luma value (white,
    bone, joint and ground luma are distinct), so the chroma planes follow from the luma by a
    lookup table at every second pixel (the one a nearest-neighbour halving keeps: the lower
    right pixel of each 2x2 block). The planes live in one buffer reused for every frame.
    Black text is drawn last, anti-aliased, on the luma plane only (its chroma is neutral).
    xy: (frames, J, 2) projected positions (data units, Y up), used to fix the view.
    """

    def __init__(self, xy: np.ndarray, parents: list[int], size: tuple[int, int] = (480, 480),
                 title: str | None = None) -> None:
        from PIL import Image, ImageDraw

        self.w, self.h = int(size[0]), int(size[1])
        lo, hi = xy.reshape(-1, 2).min(0), xy.reshape(-1, 2).max(0)
        centre, span = (lo + hi) / 2, float(np.max(hi - lo)) * 0.6 + 1e-6
        side = min(self.w, self.h)  # equal aspect: a square view centred in the frame
        self._scale = side / (2 * span)
        self._offset = np.array([self.w / 2 - centre[0] * self._scale, self.h / 2 + centre[1] * self._scale])
        k = side / 480.0
        self._bone_w = max(1, round(_BONE_PX * k))
        # Every bone ends at a joint and the joint dot is wider than the stroke: the dots are
        # the bones' round caps.
        self._dot_r = max(_JOINT_PX * k / 2, self._bone_w / 2)
        self._font = _font(_FONT_PX * k)
        self._bones = [(p, j) for j, p in enumerate(parents) if p >= 0]
        self._text_y = 0.03 * self.h
        self._title = title or ""
        ycc = {c: tuple(int(round(v)) for v in _ycbcr(c)) for c in (WHITE_RGB, BONE_RGB, JOINT_RGB, GROUND_RGB)}
        self._luma = {c: v[0] for c, v in ycc.items()}
        if len(set(self._luma.values())) != len(self._luma):
            raise InputError("render: the palette's colours need distinct luma values")
        lut_cb, lut_cr = [128] * 256, [128] * 256
        for y, cb, cr in ycc.values():
            lut_cb[y], lut_cr[y] = cb, cr
        self._lut_cb, self._lut_cr = lut_cb, lut_cr
        self._text_luma = int(round(_ycbcr(TEXT_RGB)[0]))
        bg = Image.new("L", (self.w, self.h), self._luma[WHITE_RGB])
        self.ground_row = int(round(float(self.pixels(np.array([0.0, lo[1]]))[1])))
        ImageDraw.Draw(bg).line((0, self.ground_row, self.w, self.ground_row), fill=self._luma[GROUND_RGB],
                                width=max(1, round(_GROUND_PX * k)))
        self._background = bg
        # One reused yuv420p frame buffer; the luma plane is also the Pillow image drawn on
        # (frombuffer shares the memory; it is marked read-only only to protect foreign buffers)
        n = self.w * self.h
        self._frame = np.empty(n + 2 * (n // 4), np.uint8)
        self._y = self._frame[:n].reshape(self.h, self.w)
        self._cb = self._frame[n : n + n // 4].reshape(self.h // 2, self.w // 2)
        self._cr = self._frame[n + n // 4 :].reshape(self.h // 2, self.w // 2)
        self._img = Image.frombuffer("L", (self.w, self.h), self._y, "raw", "L", 0, 1)
        self._img.readonly = 0
        self._draw = ImageDraw.Draw(self._img)
        self._lut = (np.array(lut_cb, np.uint8), np.array(lut_cr, np.uint8))
        # Cb and Cr of each luma as the two bytes of one little-endian uint16
        self._lut_cbcr = (self._lut[0].astype("<u2") | (self._lut[1].astype("<u2") << 8)).astype("<u2")
        self._shapes = _core_shapes(self._draw, self._bone_w, self._dot_r)
        if self._shapes is not None:  # the core's ink values of the two luma levels
            ink = self._draw.draw.draw_ink
            self._inks = (ink(self._luma[BONE_RGB]), ink(self._luma[JOINT_RGB]))
        bg_y = np.asarray(bg)
        self._bg_y = bg_y
        # chroma of the background; per frame only the figure's bounding box is looked up again
        self._bg_c = (self._lut[0][bg_y[1::2, 1::2]], self._lut[1][bg_y[1::2, 1::2]])
        self._reach = self._dot_r + self._bone_w + 2  # beyond the joints' pixels: dots, strokes, rounding
        # The title never changes: when it cannot touch the figure (the view keeps a 20 %
        # margin), it is drawn on the background once; its pixels stay out of the chroma
        # lookups (chroma is taken before any text is drawn, as for the clock).
        self._title_drawn = False
        if self._title:
            box = self._draw.textbbox((0.02 * self.w, self._text_y), self._title, font=self._font, anchor="la")
            fig_top = min(self.pixels(np.array([0.0, hi[1]]))[1], self.pixels(np.array([0.0, lo[1]]))[1])
            if box[3] + 2 < fig_top - self._reach:
                self._y[:] = bg_y
                self._draw.text((0.02 * self.w, self._text_y), self._title, fill=self._text_luma, font=self._font,
                                anchor="la")
                self._bg_y = self._y.copy()
                self._title_drawn = True

    def pixels(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) data coordinates (Y up) -> (..., 2) pixel coordinates (Y down)."""
        return np.stack([xy[..., 0] * self._scale + self._offset[0], self._offset[1] - xy[..., 1] * self._scale], -1)

    def frame(self, xy: np.ndarray, seconds: float) -> memoryview:
        """(J, 2) projected positions of one frame -> one raw yuv420p frame (Y, then Cb, Cr at
        half size). The memory is reused by the next call: write or copy it first."""
        self._y[:] = self._bg_y
        d = self._draw
        px = self.pixels(xy).tolist()
        bone, joint = self._luma[BONE_RGB], self._luma[JOINT_RGB]
        r = self._dot_r
        if self._shapes is not None:  # Pillow's own drawing calls, without ImageDraw's per-call checks
            lines, ellipse = self._shapes
            bone, joint, bw = self._inks[0], self._inks[1], self._bone_w
            for p, j in self._bones:
                lines((*px[p], *px[j]), bone, bw)
            for x, y in px:
                ellipse((x - r, y - r, x + r, y + r), joint, 1)
        else:
            for p, j in self._bones:
                d.line((*px[p], *px[j]), fill=bone, width=self._bone_w)
            for x, y in px:
                d.ellipse((x - r, y - r, x + r, y + r), fill=joint)
        # chroma: the palette colour of the pixel a nearest-neighbour halving keeps of each 2x2
        # block (luma row and column 2 i + 1), inside the figure's box; the background's elsewhere
        self._cb[:], self._cr[:] = self._bg_c
        a = np.asarray(px)
        x0, y0 = np.floor(a.min(0) - self._reach).astype(int)
        x1, y1 = np.ceil(a.max(0) + self._reach).astype(int)
        i0, i1 = max(0, (y0 - 1) // 2), min(self.h // 2, y1 // 2 + 1)
        j0, j1 = max(0, (x0 - 1) // 2), min(self.w // 2, x1 // 2 + 1)
        if i0 < i1 and j0 < j1:
            sub = self._y[2 * i0 + 1 : 2 * i1 : 2, 2 * j0 + 1 : 2 * j1 : 2]
            both = np.take(self._lut_cbcr, sub).view(np.uint8)  # one lookup for Cb and Cr
            self._cb[i0:i1, j0:j1] = both[:, 0::2]
            self._cr[i0:i1, j0:j1] = both[:, 1::2]
        ty, tl = self._text_luma, self._text_y
        if self._title and not self._title_drawn:
            d.text((0.02 * self.w, tl), self._title, fill=ty, font=self._font, anchor="la")
        d.text((self.w - 0.02 * self.w, tl), f"{seconds:5.2f} s", fill=ty, font=self._font, anchor="ra")
        return memoryview(self._frame)

    def planes(self, xy: np.ndarray, seconds: float):
        """(J, 2) projected positions of one frame -> (Y, Cb, Cr) PIL "L" images, (w, h) and
        (w/2, h/2): the planes of `frame`, copied."""
        from PIL import Image

        self.frame(xy, seconds)
        return (Image.fromarray(self._y.copy()), Image.fromarray(self._cb.copy()), Image.fromarray(self._cr.copy()))

    def rgb(self, xy: np.ndarray, seconds: float) -> np.ndarray:
        """One frame as (h, w, 3) uint8 RGB, decoded from its planes as a player would (for
        stills and tests)."""
        yp, cbp, crp = (np.asarray(p, dtype=np.float32) for p in self.planes(xy, seconds))
        up = np.ones((2, 2), np.float32)
        yf = (yp - 16) * (255 / 219)
        cbf = np.kron(cbp - 128, up) * (255 / 224)
        crf = np.kron(crp - 128, up) * (255 / 224)
        rgb = np.stack([yf + 1.402 * crf, yf - 0.344136 * cbf - 0.714136 * crf, yf + 1.772 * cbf], -1)
        return np.rint(rgb).clip(0, 255).astype(np.uint8)


def _built(proc, make):
    """make(), stopping the ffmpeg `proc` if that fails."""
    try:
        return make()
    except BaseException:
        proc.kill()
        proc.wait()
        raise


def _core_shapes(draw, width: int, r: float):
    """(draw_lines, draw_ellipse) of Pillow's drawing core, the calls ImageDraw.line and
    ImageDraw.ellipse make, when they draw exactly what those do (checked here on a scratch
    image, once per canvas); None otherwise, and the frames are drawn through ImageDraw."""
    from PIL import Image, ImageDraw

    core = getattr(draw, "draw", None)
    try:
        a, b = Image.new("L", (32, 32), 255), Image.new("L", (32, 32), 255)
        da, db = ImageDraw.Draw(a), ImageDraw.Draw(b)
        da.line((3.3, 4.6, 27.2, 21.9), fill=40, width=width)
        da.ellipse((15.5 - r, 9.25 - r, 15.5 + r, 9.25 + r), fill=90)
        db.draw.draw_lines((3.3, 4.6, 27.2, 21.9), db.draw.draw_ink(40), width)
        db.draw.draw_ellipse((15.5 - r, 9.25 - r, 15.5 + r, 9.25 + r), db.draw.draw_ink(90), 1)
        if a.tobytes() == b.tobytes() and core is not None:
            return core.draw_lines, core.draw_ellipse
    except (AttributeError, TypeError, ValueError):
        pass
    return None


def checked_positions(positions: np.ndarray, parents: list[int]) -> np.ndarray:
    """(frames, J, 3) finite positions as float64, one parent per joint; InputError otherwise."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 3 or pos.shape[0] == 0:
        raise InputError(f"render: expected (frames, joints, 3) positions, got shape {pos.shape}")
    if len(parents) != pos.shape[1]:
        raise InputError(f"render: {len(parents)} parents for {pos.shape[1]} joints")
    if not np.isfinite(pos).all():
        raise InputError("render: joint positions contain NaN or infinite values")
    return pos


def render_stick_figure(
    positions: np.ndarray,
    parents: list[int],
    fps: float,
    out_path: str | os.PathLike,
    audio_path: str | os.PathLike | None = None,
    size: tuple[int, int] = (480, 480),
    title: str | None = None,
) -> Path:
    """Write an H.264 mp4 of the skeleton, `fps` frames per second, audio (if any) as MP3
    (AAC where ffmpeg has no LAME encoder).

    positions: (frames, J, 3) joint positions in any unit, Y up. parents[j] = -1 for the root.
    The video lasts frames / fps seconds, exactly the motion's duration.
    """
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise DependencyError("ffmpeg not found; install it with: apt-get install -y ffmpeg")
    pos = checked_positions(positions, parents)
    w, h = size
    if w % 2 or h % 2 or w <= 0 or h <= 0:
        raise InputError(f"render: size must be positive and even (yuv420p), got {w}x{h}")
    xy = project(pos)

    with atomic_path(out_path, suffix=".mp4") as tmp:
        canvas = None
        audio = None if audio_path is None else Path(audio_path).resolve()
        for codec in audio_codecs(audio):  # MP3, then AAC where this ffmpeg has no LAME (it stops at start-up)
            cmd = ffmpeg_command(ffmpeg, (w, h), fps, pos.shape[0], Path(tmp).resolve(), audio, x264_threads(), codec)
            # ffmpeg starts first: its start-up (loading its libraries, ~0.1 s of CPU) runs on the
            # other core while the canvas is built; a 1 MiB pipe lets drawing run frames ahead.
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
            canvas = canvas or _built(proc, lambda: StickFigureCanvas(xy, parents, size, title))
            rc, err = encode_frames(proc, canvas, xy, fps)
            if rc == 0 or audio is None or not missing_encoder(err, codec):
                break
        check_ffmpeg(rc, err, out_path)
    return Path(out_path)
