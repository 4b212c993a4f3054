"""The guide's Python code blocks run as written (on the shipped default models)."""

import re
from pathlib import Path

import pytest

from text2behaviour.gesture.bvh import read_bvh
from text2behaviour.gesture.defaults import DEFAULT_TEMPERATURE

GUIDE = Path(__file__).resolve().parents[2] / "docs" / "USER_GUIDE.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```", GUIDE.read_text(encoding="utf-8"), re.S | re.M)


def test_guide_has_python_blocks():
    assert BLOCKS and all(b.strip() for b in BLOCKS)


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_guide_python_block_runs(i, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(BLOCKS[i], f"{GUIDE.name} python block {i + 1}", "exec"), ns)
    if "record" in ns:  # the API example: what res.save() wrote is real and retimed to 30 fps
        rec = ns["record"]
        assert rec["files"]["bvh"] == ["hello.bvh", "hello_2.bvh"] and rec["fps"] == 30
        b = read_bvh(tmp_path / "out" / "hello.bvh")
        assert b.fps == pytest.approx(30) and b.n_frames == round(rec["duration_s"] * 30)
        assert (tmp_path / "out" / "hello.json").is_file() and (tmp_path / "out" / "hello.mp4").is_file()
        assert rec["temperature"] == DEFAULT_TEMPERATURE and rec["seeds"] == [1, 2]
    if "st" in ns:  # the stream example: st.result is the class the guide names
        from text2behaviour.pipeline.stream import StreamResult

        assert type(ns["st"].result) is StreamResult and "StreamResult" in BLOCKS[i]
    assert capsys.readouterr().out.strip()
