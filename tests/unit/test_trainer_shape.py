"""Every trainer has the one entry shape of docs/ARCHITECTURE.md ("A trainer"), and a config
object passes through load_train_config unchanged unless overridden."""

import importlib
import inspect
from dataclasses import is_dataclass

import pytest

from text2behaviour.core.config import to_dict
from text2behaviour.core.errors import ConfigError
from text2behaviour.core.train import TrainConfig, TrainResult

TRAINERS = {
    "tts": ("text2behaviour.tts.train", "TTSTrainConfig"),
    "gesture": ("text2behaviour.gesture.train", "GestureTrainConfig"),
    "vocoder": ("text2behaviour.vocoder.train", "VocoderTrainConfig"),
    "fgd": ("text2behaviour.evaluation.fgd", "FGDTrainConfig"),
}


@pytest.mark.parametrize("kind", sorted(TRAINERS))
def test_one_entry_shape(kind):
    mod_name, cfg_name = TRAINERS[kind]
    mod = importlib.import_module(mod_name)
    cls = getattr(mod, cfg_name)
    assert is_dataclass(cls) and isinstance(cls().train, TrainConfig)
    sig = inspect.signature(mod.train)
    assert list(sig.parameters) == ["config", "data", "run_dir", "overrides", "progress"]
    assert sig.parameters["overrides"].default is None and sig.parameters["progress"].default is True
    assert sig.return_annotation in (TrainResult, "TrainResult")
    assert list(inspect.signature(mod.load_train_config).parameters) == ["config", "overrides"]
    assert callable(mod.export_checkpoint)
    for old in ("train_gesture", "train_vocoder", "train_fgd", "load_run_config"):
        assert not hasattr(mod, old), f"{mod_name}.{old} is the old shape"


@pytest.mark.parametrize("kind", sorted(TRAINERS))
def test_load_train_config_takes_an_object_a_file_or_none(kind, tmp_path):
    from text2behaviour.core.config import save_config

    mod = importlib.import_module(TRAINERS[kind][0])
    cfg = mod.load_train_config(None, ["train.max_steps=7"])
    assert cfg.train.max_steps == 7
    again = mod.load_train_config(cfg)
    assert to_dict(again) == to_dict(cfg)
    assert mod.load_train_config(cfg, ["train.lr=0.5"]).train.lr == 0.5 and cfg.train.lr != 0.5
    path = save_config(tmp_path / "c.toml", cfg)
    assert to_dict(mod.load_train_config(path)) == to_dict(cfg)
    with pytest.raises(ConfigError, match="unknown config key 'train.max_stpes'"):
        mod.load_train_config(cfg, ["train.max_stpes=3"])


def test_vocoder_quick_mode_is_the_config_flag(tmp_path):
    from text2behaviour.vocoder.train import QUICK_DEFAULTS, load_train_config

    assert not load_train_config(None).quick
    via_set = load_train_config(None, ["quick=true"])
    (tmp_path / "q.toml").write_text("quick = true\nsegment_size = 2048\n")
    via_file = load_train_config(tmp_path / "q.toml")
    assert via_set.quick and via_set.segment_size == QUICK_DEFAULTS["segment_size"]
    assert via_file.quick and via_file.segment_size == 2048  # the file wins over the quick defaults
    assert via_file.train.max_steps == via_set.train.max_steps == QUICK_DEFAULTS["train"]["max_steps"]
