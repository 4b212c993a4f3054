import numpy as np
import pytest

from text2behaviour.core.errors import MotionError
from text2behaviour.gesture.bvh import BVH, format_bvh, parse_bvh, read_bvh, write_bvh
from text2behaviour.gesture.skeleton import Skeleton
from text2behaviour.gesture.synthetic import humanoid_skeleton, synthetic_motion

SMALL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0.0 1.0E+01 0
\tCHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
\tJOINT Chest
\t{
\t\tOFFSET 0 5 -1.5e-1
\t\tCHANNELS 3 Xrotation Zrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 2 0
\t\t}
\t}
\tJOINT Leg
\t{
\t  OFFSET 1 -4 0
\t  CHANNELS 6 Zrotation Yrotation Xrotation Xposition Yposition Zposition
\t  End Site
\t  {
\t    OFFSET 0 -4 0
\t  }
\t}
}
MOTION
Frames: 2
Frame Time: 3.3333333e-02
1 2 3 10 20 30 4 5 6 7 8 9 1.5 2.5 3.5
-1e-3 2E2 3 10 20 30 4 5 6 7 8 9 1.5 2.5 3.5
"""


def test_parse_small_with_crlf_tabs_and_scientific():
    for text in (SMALL, SMALL.replace("\n", "\r\n")):
        b = parse_bvh(text, "small.bvh")
        sk = b.skeleton
        assert sk.names == ["Hips", "Chest", "Chest_End", "Leg", "Leg_End"]
        assert sk.parents == [-1, 0, 1, 0, 3]
        assert sk.end_site == [False, False, True, False, True]
        assert [sk.rotation_order(j) for j in range(5)] == ["YXZ", "XZY", None, "ZYX", None]
        assert sk.offsets[0, 1] == 10.0 and sk.offsets[1, 2] == pytest.approx(-0.15)
        assert b.n_frames == 2 and b.fps == pytest.approx(30.0)
        assert b.motion[1, 0] == pytest.approx(-1e-3) and b.motion[1, 1] == 200.0
        assert np.allclose(b.get_euler("Leg"), [[7, 8, 9]] * 2)
        assert np.allclose(b.get_root_position()[0], [1, 2, 3])
        assert sk.position_columns(3) == [12, 13, 14]


@pytest.mark.parametrize("orders", ["ZXY", "XYZ", "YZX"])
def test_round_trip(tmp_path, orders):
    b = synthetic_motion(30, fps=24, seed=1, amplitude=170, skeleton=humanoid_skeleton(orders))
    p = write_bvh(tmp_path / "a.bvh", b)
    c = read_bvh(p)
    assert c.skeleton.names == b.skeleton.names and c.skeleton.channels == b.skeleton.channels
    # joints placed by position channels are written with OFFSET 0 0 0; the others keep theirs
    moved = [j for j in range(b.skeleton.n_joints) if b.skeleton.position_columns(j)]
    assert moved == [0] and np.abs(c.skeleton.offsets[0]).max() == 0 and np.abs(b.skeleton.offsets[0]).max() > 1
    assert np.abs(c.skeleton.offsets[1:] - b.skeleton.offsets[1:]).max() < 1e-6
    assert np.abs(c.motion - b.motion).max() < 1e-5
    assert np.abs(c.positions() - b.positions()).max() < 1e-4
    assert c.frame_time == pytest.approx(b.frame_time, rel=1e-7)
    # and a second round trip is exact text
    assert format_bvh(c) == format_bvh(read_bvh(write_bvh(tmp_path / "b.bvh", c)))
    assert not list(tmp_path.glob("*.tmp"))


def test_small_round_trip_keeps_channel_layout(tmp_path):
    b = parse_bvh(SMALL)
    c = read_bvh(write_bvh(tmp_path / "s.bvh", b))
    assert c.skeleton.channels == b.skeleton.channels
    assert np.abs(c.motion - b.motion).max() < 1e-6
    assert np.abs(c.positions() - b.positions()).max() < 1e-6  # Leg too has position channels
    assert "JOINT Leg\n\t{\n\t\tOFFSET 0.000000 0.000000 0.000000\n" in format_bvh(b)


def _lines(text):
    return text.split("\n")


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda s: s.rsplit("\n", 2)[0] + "\n", r"small.bvh:\d+: truncated MOTION"),
        (lambda s: s.replace("1.5 2.5 3.5\n-1e-3", "1.5 2.5\n-1e-3"), r"small.bvh:28: frame has 14 values"),
        (lambda s: s.replace("-1e-3 2E2", "-1e-3 nan"), r"small.bvh:29: non-finite value 'nan'"),
        (lambda s: s.replace("-1e-3 2E2", "-1e-3 abc"), r"small.bvh:29: non-numeric value 'abc'"),
        (lambda s: s.replace("CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation"), r"small.bvh:9: CHANNELS says 4"),
        (lambda s: s.replace("OFFSET 1 -4 0", "OFFSET 1 x 0"), r"small.bvh:17: non-numeric offset"),
        (lambda s: s.split("MOTION")[0], r"small.bvh:\d+: truncated file: missing 'MOTION'"),
        (lambda s: s.replace("Frames: 2", "Frames: two"), r"small.bvh:\d+: bad frame count"),
        (lambda s: s.replace("Xrotation Zrotation Yrotation", "Xrotation Zrotation Wrotation"), "unknown channel"),
        (lambda s: s.replace("HIERARCHY", "HIERARCHX"), "small.bvh:1: expected HIERARCHY"),
    ],
)
def test_malformed_files_raise_with_file_and_line(mutate, match):
    with pytest.raises(MotionError, match=match):
        parse_bvh(mutate(SMALL), "small.bvh")


def test_read_missing_file(tmp_path):
    with pytest.raises(MotionError, match="not found"):
        read_bvh(tmp_path / "none.bvh")


def test_set_euler_with_other_order_converts():
    b = synthetic_motion(5, seed=2)
    a = np.array([10.0, 20.0, 30.0])
    b.set_euler("LeftArm", a, order="XYZ")
    assert np.allclose(b.get_euler("LeftArm", order="XYZ"), a)
    b.set_root_position([1, 2, 3])
    assert np.allclose(b.get_root_position(), [[1, 2, 3]] * 5)


def test_writer_refuses_nan(tmp_path):
    b = synthetic_motion(3)
    b.motion[1, 4] = np.nan
    with pytest.raises(MotionError, match="NaN"):
        write_bvh(tmp_path / "x.bvh", b)
    assert not (tmp_path / "x.bvh").exists()


def test_zero_frames_round_trip(tmp_path):
    sk = Skeleton(["A"], [-1], np.zeros((1, 3)), [["Zrotation", "Xrotation", "Yrotation"]])
    b = BVH(sk, 0.05, np.zeros((0, 3)))
    c = read_bvh(write_bvh(tmp_path / "z.bvh", b))
    assert c.n_frames == 0 and c.skeleton.names == ["A"]
