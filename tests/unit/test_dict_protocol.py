"""One dict protocol (core.config): numpy-array fields, nested dataclasses, DictMixin methods,
and the metadata of the shipped artifacts reading back into the typed classes unchanged."""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from text2behaviour.core.config import DictMixin, from_dict, to_dict
from text2behaviour.core.errors import ConfigError, InputError

MODELS = Path(__file__).resolve().parents[2] / "text2behaviour" / "assets" / "models"


@dataclass
class Table(DictMixin):
    dict_name = "table"
    names: list[str]
    values: np.ndarray
    scale: float = 1.0

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=np.float64).reshape(len(self.names), -1)


@dataclass
class Outer:
    table: Table
    mask: np.ndarray = field(default_factory=lambda: np.zeros(2, bool))


def test_array_fields_round_trip_as_lists():
    t = Table(["a", "b"], np.arange(6).reshape(2, 3) / 4)
    d = t.to_dict()
    assert d == {"names": ["a", "b"], "values": [[0.0, 0.25, 0.5], [0.75, 1.0, 1.25]], "scale": 1.0}
    back = Table.from_dict(d)
    assert back.values.dtype == np.float64 and np.array_equal(back.values, t.values)
    o = Outer(t, np.array([True, False]))
    od = to_dict(o)
    assert od["mask"] == [True, False] and od["table"]["values"][1][2] == 1.25
    o2 = from_dict(Outer, od)
    assert isinstance(o2.table, Table) and o2.mask.dtype == bool and np.array_equal(o2.table.values, t.values)


def test_array_and_missing_field_errors_name_the_field():
    with pytest.raises(ConfigError, match=r"table\.values: expected a list of numbers, got 'x'"):
        Table.from_dict({"names": ["a"], "values": "x"})
    with pytest.raises(ConfigError, match="table: missing field.s. values"):
        Table.from_dict({"names": ["a"]})
    with pytest.raises(ConfigError, match="unknown config key 'table.valuse'"):
        Table.from_dict({"names": ["a"], "valuse": [1.0]})
    with pytest.raises(ConfigError, match=r"table\.values: not an array"):
        Table.from_dict({"names": ["a", "b"], "values": [[1.0], [1.0, 2.0]]})


def test_typed_classes_reject_bad_dicts():
    from text2behaviour.gesture.representation import FeatureStats
    from text2behaviour.gesture.skeleton import Skeleton

    with pytest.raises(InputError, match="skeleton: missing field.s. parents"):
        Skeleton.from_dict({"names": ["Hips"], "offsets": [[0, 0, 0]], "channels": [["Xposition"]]})
    with pytest.raises(InputError, match="equal-length"):
        FeatureStats.from_dict({"mean": [0.0, 1.0], "std": [1.0], "keep": [True]})
    with pytest.raises(InputError, match="finite"):
        FeatureStats.from_dict({"mean": [float("nan")], "std": [1.0], "keep": [True]})


@pytest.mark.skipif(not (MODELS / "gesture-demo.safetensors").is_file(), reason="no shipped gesture model")
def test_shipped_gesture_metadata_reads_and_writes_back_unchanged():
    """The on-disk format is the format: each part of the shipped artifact's metadata parses into
    its class and that class writes exactly the stored dict again."""
    from text2behaviour.core.artifacts import load_artifact
    from text2behaviour.gesture.control import ControlConfig
    from text2behaviour.gesture.meta import GestureMeta
    from text2behaviour.gesture.representation import FeatureStats, MotionRepresentation
    from text2behaviour.gesture.skeleton import Skeleton
    from text2behaviour.gesture.style import StyleQuantiles

    meta = load_artifact(MODELS / "gesture-demo.safetensors", kind="gesture").meta
    skel = Skeleton.from_dict(meta["skeleton"])
    assert skel.to_dict() == meta["skeleton"]
    assert MotionRepresentation.from_dict(skel, meta["representation"]).to_dict() == meta["representation"]
    for k in ("pose_stats", "control_stats"):
        assert FeatureStats.from_dict(meta[k]).to_dict() == meta[k]
    assert ControlConfig.from_dict(meta["control"]).to_dict() == meta["control"]
    assert StyleQuantiles.from_dict(meta["style"]["quantiles"]).to_dict() == meta["style"]["quantiles"]
    assert GestureMeta.from_dict(meta).to_dict() == meta
    GestureMeta.from_dict(meta).parts()


@pytest.mark.skipif(not (MODELS / "tts-demo.safetensors").is_file(), reason="no shipped TTS model")
def test_shipped_tts_metadata_reads_and_writes_back_unchanged():
    from text2behaviour.core.artifacts import load_artifact
    from text2behaviour.core.features import MelSpec
    from text2behaviour.tts.archs import arch_of
    from text2behaviour.tts.text.frontend import FrontendConfig

    art = load_artifact(MODELS / "tts-demo.safetensors", kind="tts")
    assert MelSpec.from_dict(art.meta["melspec"]).to_dict() == art.meta["melspec"]
    assert to_dict(from_dict(FrontendConfig, art.meta["frontend"])) == art.meta["frontend"]
    back = to_dict(from_dict(arch_of(art.config).config_cls, art.config))
    # fields added after the artifact was written come back at their defaults, nothing else changes
    newer = {"align_channels": 0, "pitch_frames": False, "pitch_frame_kernel": 5}
    assert {k: v for k, v in back.items() if k not in art.config} == {k: v for k, v in newer.items()
                                                                     if k not in art.config}
    assert {k: back[k] for k in art.config} == art.config
