"""BVH reader and writer (our own; no pymo).

Reads any hierarchy: any rotation order per joint, 3- or 6-channel joints (any channel order),
End Sites, tabs or spaces, CRLF or LF, scientific notation. Malformed files raise MotionError
naming the file and line. Written files parse back to the same numbers within 1e-6.

`BVH.motion` is a (frames, channels) float64 array in the file's channel order; helpers get and
set per-joint Euler rotations (degrees) and root positions.

Position channels are absolute: a joint that has them is placed by them, not by its OFFSET.
The writer therefore writes such a joint (the root) with OFFSET 0 0 0, as CMU and GENEA files
are, so readers that add the offset to the channels (three.js' BVHLoader) and those that do not
agree on where the figure stands (tests/integration/test_bvh_threejs.py).
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from text2behaviour.core.errors import MotionError
from text2behaviour.core.io import atomic_path
from text2behaviour.gesture.rotations import check_order, convert_euler, euler_to_matrix
from text2behaviour.gesture.skeleton import Skeleton, canonical_channel, forward_kinematics

__all__ = ["BVH", "read_bvh", "write_bvh", "parse_bvh", "format_bvh", "MIN_FRAME_TIME", "MAX_FRAME_TIME",
           "MAX_VALUE"]

MIN_FRAME_TIME = 1e-4  # 10 000 fps: beyond that a frame time is a corrupt file, not motion capture
MAX_FRAME_TIME = 60.0
# largest offset or channel value read (cm: 100 km; degrees: 27 000 turns): beyond it a file is
# corrupt, and forward kinematics of values near 1e308 overflows to inf and NaN
MAX_VALUE = 1e7


@dataclass
class BVH:
    """A skeleton plus motion. motion: (frames, skeleton.n_channels) float64; frame_time in s."""

    skeleton: Skeleton
    frame_time: float
    motion: np.ndarray

    def __post_init__(self) -> None:
        self.motion = np.asarray(self.motion, dtype=np.float64)
        if self.motion.ndim != 2 or self.motion.shape[1] != self.skeleton.n_channels:
            raise MotionError(
                f"motion shape {self.motion.shape} does not match {self.skeleton.n_channels} channels"
            )
        if not (MIN_FRAME_TIME <= self.frame_time <= MAX_FRAME_TIME):
            raise MotionError(f"frame time must be {MIN_FRAME_TIME:g}..{MAX_FRAME_TIME:g} s "
                              f"(at most {1 / MIN_FRAME_TIME:g} fps), got {self.frame_time}")

    # ------------------------------------------------------------------ description
    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def n_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def duration(self) -> float:
        """Seconds covered: n_frames / fps."""
        return self.n_frames * self.frame_time

    @classmethod
    def rest(cls, skeleton: Skeleton, n_frames: int, fps: float) -> BVH:
        """n_frames of the rest pose (zero rotations, position channels = offsets)."""
        return cls(skeleton, 1.0 / fps, skeleton.rest_motion(n_frames))

    def copy(self) -> BVH:
        return BVH(self.skeleton.copy(), self.frame_time, self.motion.copy())

    def with_motion(self, motion: np.ndarray, frame_time: float | None = None) -> BVH:
        return BVH(self.skeleton, self.frame_time if frame_time is None else frame_time, motion)

    # ------------------------------------------------------------------ per-joint access
    def _joint(self, joint: str | int) -> int:
        return joint if isinstance(joint, int) else self.skeleton.index(joint)

    def get_euler(self, joint: str | int, order: str | None = None) -> np.ndarray:
        """(frames, 3) rotation angles in degrees, in the joint's channel order (or `order`)."""
        j = self._joint(joint)
        cols = self.skeleton.rotation_columns(j)
        if not cols:
            raise MotionError(f"joint {self.skeleton.names[j]} has no rotation channels")
        a = self.motion[:, cols]
        own = self.skeleton.rotation_order(j)
        return a if order is None else convert_euler(a, own, check_order(order))

    def set_euler(self, joint: str | int, angles: np.ndarray, order: str | None = None) -> None:
        """Set a joint's rotation from (frames, 3) or (3,) degrees given in `order` (default: its own)."""
        j = self._joint(joint)
        cols = self.skeleton.rotation_columns(j)
        if not cols:
            raise MotionError(f"joint {self.skeleton.names[j]} has no rotation channels")
        a = np.broadcast_to(np.asarray(angles, dtype=np.float64), (self.n_frames, 3))
        own = self.skeleton.rotation_order(j)
        self.motion[:, cols] = a if order is None else convert_euler(a, check_order(order), own)

    def get_root_position(self) -> np.ndarray:
        """(frames, 3) root X, Y, Z (the offset repeated when the root has no position channels)."""
        cols = self.skeleton.position_columns(0)
        if not cols:
            return np.broadcast_to(self.skeleton.offsets[0], (self.n_frames, 3)).copy()
        return self.motion[:, cols].copy()

    def set_root_position(self, pos: np.ndarray) -> None:
        cols = self.skeleton.position_columns(0)
        if not cols:
            raise MotionError(f"root joint {self.skeleton.names[0]} has no position channels")
        self.motion[:, cols] = np.broadcast_to(np.asarray(pos, dtype=np.float64), (self.n_frames, 3))

    def rotation_matrices(self) -> np.ndarray:
        """(frames, J, 3, 3) local rotation matrices (identity for joints without rotations)."""
        out = np.broadcast_to(np.eye(3), (self.n_frames, self.skeleton.n_joints, 3, 3)).copy()
        for j in range(self.skeleton.n_joints):
            cols = self.skeleton.rotation_columns(j)
            if cols:
                out[:, j] = euler_to_matrix(self.motion[:, cols], self.skeleton.rotation_order(j))
        return out

    def positions(self) -> np.ndarray:
        """(frames, J, 3) joint world positions by forward kinematics (End Sites included)."""
        return forward_kinematics(self.skeleton, self.motion)


# ----------------------------------------------------------------------------- reading


class _Tokens:
    def __init__(self, lines: list[str], where: str) -> None:
        self.lines, self.where = lines, where
        self.i = 0  # line index
        self.buf: list[str] = []

    def err(self, msg: str, line: int | None = None) -> MotionError:
        return MotionError(f"{self.where}:{(self.i if line is None else line)}: {msg}")

    def next_line_tokens(self) -> list[str]:
        while self.i < len(self.lines):
            toks = self.lines[self.i].split()
            self.i += 1
            if toks:
                return toks
        raise self.err("unexpected end of file in HIERARCHY")


def _E(v: float) -> str:
    return f"{v:.0e}".replace("e+0", "e").replace("e+", "e")  # 1e7


def _float(tok: str, t: _Tokens, what: str, limit: float | None = None) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise t.err(f"non-numeric {what} {tok!r}") from None
    if not math.isfinite(v):
        raise t.err(f"non-finite {what} {tok!r}")
    if limit is not None and abs(v) > limit:
        raise t.err(f"{what} {tok} is out of range (-{_E(limit)}..{_E(limit)})")
    return v


def parse_bvh(text: str, where: str = "<string>") -> BVH:
    """Parse BVH text. `where` names the source in error messages."""
    lines = text.removeprefix("\ufeff").splitlines()  # a UTF-8 byte-order mark is no part of the file
    t = _Tokens(lines, where)
    toks = t.next_line_tokens()
    if toks[0].upper() != "HIERARCHY":
        raise t.err(f"expected HIERARCHY, got {toks[0]!r}")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    end_site: list[bool] = []
    stack: list[int] = []  # joint index per open brace
    pending: int | None = None  # joint declared, waiting for '{'
    toks = t.next_line_tokens()
    while True:
        kw = toks[0].upper()
        if kw in ("ROOT", "JOINT") or (kw == "END" and len(toks) > 1 and toks[1].upper() == "SITE"):
            if pending is not None:
                raise t.err("expected '{'")
            if kw == "ROOT" and (names or stack):
                raise t.err("more than one ROOT is not supported")
            if kw != "ROOT" and not stack:
                raise t.err(f"{toks[0]} outside a ROOT")
            parent = stack[-1] if stack else -1
            if kw == "END":
                base = f"{names[parent]}_End"
                name, k = base, 1
                while name in names:
                    name, k = f"{base}{k}", k + 1
                rest = toks[2:]
            else:
                if len(toks) < 2:
                    raise t.err(f"{toks[0]} without a name")
                name, rest = " ".join(toks[1:]), []
                if "{" in toks[1:]:
                    name = " ".join(toks[1 : toks.index("{")])
                    rest = toks[toks.index("{") :]
                if name in names:
                    raise t.err(f"duplicate joint name {name!r}")
            names.append(name)
            parents.append(parent)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            end_site.append(kw == "END")
            pending = len(names) - 1
            if rest and rest[0] == "{":
                stack.append(pending)
                pending = None
        elif kw == "{":
            if pending is None:
                raise t.err("unexpected '{'")
            stack.append(pending)
            pending = None
        elif kw == "}":
            if not stack:
                raise t.err("unbalanced '}'")
            stack.pop()
            if not stack:
                break
        elif kw == "OFFSET":
            if not stack:
                raise t.err("OFFSET outside a joint")
            if len(toks) != 4:
                raise t.err(f"OFFSET needs 3 numbers, got {len(toks) - 1}")
            offsets[stack[-1]] = [_float(x, t, "offset", MAX_VALUE) for x in toks[1:]]
        elif kw == "CHANNELS":
            if not stack or end_site[stack[-1]]:
                raise t.err("CHANNELS outside a joint")
            try:
                n = int(toks[1])
            except (IndexError, ValueError):
                raise t.err("CHANNELS needs a count") from None
            chans = toks[2:]
            if len(chans) != n:
                raise t.err(f"CHANNELS says {n} but lists {len(chans)}")
            for c in chans:
                if canonical_channel(c) is None:
                    raise t.err(f"unknown channel {c!r}")
            nrot = sum(canonical_channel(c).endswith("rotation") for c in chans)
            if nrot not in (0, 3) or n - nrot not in (0, 3):
                raise t.err(f"a joint needs 0 or 3 rotation and position channels, got {' '.join(chans)}")
            channels[stack[-1]] = chans
        else:
            raise t.err(f"unexpected {toks[0]!r} in HIERARCHY")
        toks = t.next_line_tokens()
    if not names:
        raise t.err("no ROOT joint")
    try:
        skel = Skeleton(names, parents, np.array(offsets), channels, end_site)
    except MotionError as e:
        raise t.err(str(e)) from None
    return _parse_motion(t, skel)


def _parse_motion(t: _Tokens, skel: Skeleton) -> BVH:
    def header(prefix: str) -> str:
        try:
            toks = t.next_line_tokens()
        except MotionError:
            raise t.err(f"truncated file: missing '{prefix}'") from None
        line = " ".join(toks)
        if not line.lower().startswith(prefix.lower()):
            raise t.err(f"expected '{prefix}', got {line!r}")
        return line[len(prefix) :].strip()

    header("MOTION")
    raw = header("Frames:")
    try:
        n_frames = int(raw)
    except ValueError:
        raise t.err(f"bad frame count {raw!r}") from None
    if n_frames < 0:
        raise t.err(f"bad frame count {n_frames}")
    raw = header("Frame Time:")
    frame_time = _float(raw, t, "frame time")
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:
        raise t.err(f"frame time must be {MIN_FRAME_TIME:g}..{MAX_FRAME_TIME:g} s, got {raw}")
    first = t.i  # 0-based index of the first motion line
    rows = [(k, s) for k, s in enumerate(t.lines[first:], start=first + 1) if s.strip()]
    nc = skel.n_channels
    data = None
    if len(rows) == n_frames:
        try:  # fast path: one conversion for the whole block
            flat = np.array(" ".join(s for _, s in rows).split(), dtype=np.float64)
            if flat.size == n_frames * nc and np.isfinite(flat).all() and not (np.abs(flat) > MAX_VALUE).any():
                data = flat.reshape(n_frames, nc)
        except ValueError:
            pass
    if data is None:  # find the offending line
        for k, s in rows[:n_frames]:
            toks = s.split()
            if len(toks) != nc:
                raise t.err(f"frame has {len(toks)} values, the hierarchy declares {nc} channels", k)
            for x in toks:
                try:
                    v = float(x)
                except ValueError:
                    raise t.err(f"non-numeric value {x!r}", k) from None
                if not math.isfinite(v):
                    raise t.err(f"non-finite value {x!r}", k)
                if abs(v) > MAX_VALUE:
                    raise t.err(f"value {x} is out of range (-{_E(MAX_VALUE)}..{_E(MAX_VALUE)})", k)
        if len(rows) < n_frames:
            raise t.err(f"truncated MOTION: header says {n_frames} frames, file has {len(rows)}", len(t.lines))
        raise t.err(f"MOTION has {len(rows)} frame lines, header says {n_frames}", rows[n_frames][0])
    return BVH(skel, frame_time, data.reshape(n_frames, nc))


def read_bvh(path: str | os.PathLike) -> BVH:
    """Read a BVH file. Raises MotionError naming the file and line on malformed input."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise MotionError(f"{p}: file not found") from None
    except IsADirectoryError:
        raise MotionError(f"{p}: is a folder, not a BVH file") from None
    except OSError as e:
        raise MotionError(f"{p}: cannot read ({e.strerror or e})") from None
    return parse_bvh(text, str(p))


# ----------------------------------------------------------------------------- writing


def _fmt(v: float) -> str:
    return f"{v:.6f}"


def _header(bvh: BVH) -> str:
    """The HIERARCHY and MOTION header lines of `bvh`, up to and including the Frame Time line."""
    sk = bvh.skeleton
    if not np.isfinite(bvh.motion).all():
        raise MotionError("motion contains NaN or infinite values; refusing to write it")
    out = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        if sk.end_site[j]:
            out.append(f"{ind}End Site")
        else:
            out.append(f"{ind}{'ROOT' if sk.parents[j] < 0 else 'JOINT'} {sk.names[j]}")
        out.append(ind + "{")
        off = np.zeros(3) if sk.position_columns(j) else sk.offsets[j]  # positions are absolute
        out.append(f"{ind}\tOFFSET " + " ".join(_fmt(x) for x in off))
        if not sk.end_site[j]:
            out.append(f"{ind}\tCHANNELS {len(sk.channels[j])} " + " ".join(sk.channels[j]).rstrip())
        for c in sk.children(j):
            emit(c, depth + 1)
        out.append(ind + "}")

    emit(0, 0)
    out += ["MOTION", f"Frames: {bvh.n_frames}", f"Frame Time: {bvh.frame_time:.8g}"]
    return "\n".join(out) + "\n"


def _write_rows(f, bvh: BVH, precision: int) -> None:
    """The motion rows of `bvh` into the text file f (one line per frame)."""
    if bvh.n_frames and bvh.skeleton.n_channels:
        np.savetxt(f, bvh.motion, fmt=f"%.{precision}f", delimiter=" ")
    elif bvh.n_frames:
        f.write("\n" * bvh.n_frames)


def format_bvh(bvh: BVH, precision: int = 6) -> str:
    """BVH text for `bvh` (tabs, LF line ends, `precision` decimals)."""
    head = _header(bvh)
    buf = io.StringIO()
    _write_rows(buf, bvh, precision)
    return head + buf.getvalue()


def write_bvh(path: str | os.PathLike, bvh: BVH, precision: int = 6) -> Path:
    """Write `bvh` atomically (temporary file + rename, fsynced before the rename), the same
    text as format_bvh; the rows go to the file as they are formatted (no whole-file string)."""
    head = _header(bvh)
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.write(head)
            _write_rows(f, bvh, precision)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)
