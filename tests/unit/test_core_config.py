from dataclasses import dataclass, field
from typing import Literal

import pytest

from text2behaviour.core.config import apply_overrides, from_dict, load_config, save_config, to_dict
from text2behaviour.core.errors import ConfigError


@dataclass
class Model:
    hidden: int = 64
    dropout: float = 0.1
    cell: Literal["lstm", "gru"] = "lstm"
    layers: list[int] = field(default_factory=lambda: [1, 2])


@dataclass
class Run:
    name: str = "x"
    model: Model = field(default_factory=Model)
    seed: int | None = None
    use_gpu: bool = False


def test_overrides_are_typed():
    cfg = apply_overrides(Run, Run(), ["model.hidden=128", "model.dropout=0", "name=abc", "seed=3", "use_gpu=true"])
    assert cfg.model.hidden == 128 and cfg.model.dropout == 0.0 and isinstance(cfg.model.dropout, float)
    assert cfg.name == "abc" and cfg.seed == 3 and cfg.use_gpu is True
    assert apply_overrides(Run, Run(), ["model.layers=[3, 4]"]).model.layers == [3, 4]


@pytest.mark.parametrize(
    "override, message",
    [
        ("model.hiden=3", "unknown config key 'model.hiden'; did you mean 'hidden'?"),
        ("modle.hidden=3", "unknown config key 'modle'; did you mean 'model'?"),
        ("model.hidden=1.5", "model.hidden: expected an integer"),
        ("model.cell=rnn", "model.cell: 'rnn' is not one of 'lstm', 'gru'"),
        ("use_gpu=3", "use_gpu: expected true or false"),
        ("model.hidden", "must look like key.path=value"),
    ],
)
def test_bad_overrides(override, message):
    with pytest.raises(ConfigError) as e:
        apply_overrides(Run, Run(), [override])
    assert message in str(e.value)


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_file_round_trip(tmp_path, suffix):
    cfg = Run(name="r", model=Model(hidden=7, cell="gru"), seed=5)
    p = save_config(tmp_path / f"c{suffix}", cfg)
    assert load_config(Run, p) == cfg
    assert to_dict(load_config(Run, p, ["model.hidden=9"]))["model"]["hidden"] == 9


def test_bad_file(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[model]\nhiden = 3\n")
    with pytest.raises(ConfigError, match="c.toml: unknown config key 'model.hiden'"):
        load_config(Run, p)
    p.write_text("not = = toml")
    with pytest.raises(ConfigError, match="cannot parse config"):
        load_config(Run, p)
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(Run, tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="expected a table"):
        from_dict(Run, {"model": 3})
