"""gesture_inputs: the recordings of a folder, a glob or one file, and their output names."""

import pytest

from text2behaviour.core.errors import InputError
from text2behaviour.pipeline.gesture_batch import gesture_inputs, is_many


def _touch(d, *names):
    for n in names:
        (d / n).parent.mkdir(parents=True, exist_ok=True)
        (d / n).write_bytes(b"x")


def test_folder_glob_and_single_file(tmp_path):
    _touch(tmp_path, "b.wav", "a.FLAC", "c.ogg", "notes.txt", "x.bvh", "sub/d.wav", "my take.wav", "t[1].wav")
    got = [(i["id"], i["audio"].rsplit("/", 1)[-1]) for i in gesture_inputs(tmp_path)]
    assert got == [("a", "a.FLAC"), ("b", "b.wav"), ("c", "c.ogg"), ("my_take", "my take.wav"), ("t_1_", "t[1].wav")]
    assert is_many(tmp_path) and is_many(str(tmp_path / "*.wav")) and not is_many(tmp_path / "b.wav")
    deep = [i["id"] for i in gesture_inputs(str(tmp_path / "**" / "*.wav"))]
    assert deep == ["b", "my_take", "d", "t_1_"]  # sorted by path, sub/d.wav included
    assert [i["id"] for i in gesture_inputs(tmp_path / "t[1].wav")] == ["t_1_"]  # a real file wins over a glob
    assert not is_many(tmp_path / "t[1].wav")


@pytest.mark.parametrize("spec,msg", [("missing.wav", "audio file not found"), ("*.mp3", "matches no audio"),
                                      ("empty", "no audio files")])
def test_nothing_to_do_is_a_one_line_error(tmp_path, spec, msg):
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=msg):
        gesture_inputs(str(tmp_path / spec))


def test_two_recordings_with_one_name_are_refused(tmp_path):
    _touch(tmp_path, "a b.wav", "a_b.wav")
    with pytest.raises(InputError, match="would both write a_b.bvh"):
        gesture_inputs(tmp_path)
