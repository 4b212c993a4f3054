"""find_pairs: which audio each BVH of a gesture corpus pairs with."""

import pytest

from text2behaviour.core.errors import InputError
from text2behaviour.gesture.data import find_pairs


def _touch(d, *names):
    for n in names:
        (d / n).parent.mkdir(parents=True, exist_ok=True)
        (d / n).write_bytes(b"x")


def test_t2b_samples_pair_with_their_recording(tmp_path):
    _touch(tmp_path, "p08.wav", "p08.bvh", "p08_2.bvh", "p08_3.bvh", "p08.json", "p08.mp4",
           "sub/take_2.bvh", "sub/take_2.wav", "sub/take.wav", "q.flac", "q_12.bvh")
    got = {b.relative_to(tmp_path).as_posix(): w.name for b, w in find_pairs(tmp_path)}
    assert got == {"p08.bvh": "p08.wav", "p08_2.bvh": "p08.wav", "p08_3.bvh": "p08.wav",
                   "sub/take_2.bvh": "take_2.wav",  # its own audio comes first
                   "q_12.bvh": "q.flac"}


@pytest.mark.parametrize("bvh,wav", [("take_1.bvh", "take.wav"), ("take_2.bvh", "other.wav"),
                                     ("take.bvh", "take_2.wav")])
def test_unpaired_bvh_is_a_one_line_error(tmp_path, bvh, wav):
    _touch(tmp_path, bvh, wav)
    with pytest.raises(InputError, match=f"{bvh}: no audio file"):
        find_pairs(tmp_path)
