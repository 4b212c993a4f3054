"""The TTS model configs and presets, torch-free: tts/model.py builds the torch modules from them,
tts/runtime.py the numpy inference path (so loading a model for inference needs no torch); and
InferenceConfig, the settings of chunking, batching and stopping at inference."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

__all__ = ["TacotronConfig", "PRESETS", "DurationTacotronConfig", "DURATION_PRESETS", "InferenceConfig"]


@dataclass
class TacotronConfig:
    n_symbols: int = 100
    n_mels: int = 80
    r: int = 3  # frames per decoder step
    embed_dim: int = 256
    enc_conv_layers: int = 3
    enc_conv_channels: int = 256
    enc_kernel: int = 5
    enc_lstm: int = 128  # per direction
    prenet: list[int] = field(default_factory=lambda: [128, 128])
    prenet_dropout: float = 0.5
    att_rnn: int = 256
    dec_rnn: int = 256
    attention: Literal["location", "dca"] = "location"
    att_dim: int = 128
    loc_filters: int = 32
    loc_kernel: int = 31
    dca_static: tuple[int, int] = (8, 21)  # filters, taps
    dca_dynamic: tuple[int, int] = (8, 21)
    dca_prior_taps: int = 11
    dca_alpha: float = 0.1
    dca_beta: float = 0.9
    postnet_layers: int = 5
    postnet_channels: int = 256
    postnet_kernel: int = 5
    dropout: float = 0.5  # encoder/postnet convs
    att_dropout: float = 0.1
    dec_dropout: float = 0.1

    def __post_init__(self) -> None:
        if self.r < 1:
            raise ValueError(f"model.r must be >= 1, got {self.r}")
        if self.attention not in ("location", "dca"):
            raise ValueError(f"model.attention must be 'location' or 'dca', got {self.attention!r}")
        self.dca_static = tuple(self.dca_static)
        self.dca_dynamic = tuple(self.dca_dynamic)

    @classmethod
    def preset(cls, name: str, **overrides) -> TacotronConfig:
        return _from_preset(cls, PRESETS, name, overrides)


def _from_preset(cls, presets: dict[str, dict], name: str, overrides: dict):
    if name not in presets:
        raise ValueError(f"unknown preset {name!r}; choose {', '.join(presets)}")
    return cls(**{**presets[name], **overrides})


PRESETS: dict[str, dict] = {
    # tests: aligns on toy data in seconds
    "tiny": dict(r=2, embed_dim=32, enc_conv_layers=1, enc_conv_channels=32, enc_lstm=32, prenet=[32, 32],
                 prenet_dropout=0.0, att_rnn=64, dec_rnn=64, att_dim=32, loc_filters=8, loc_kernel=15,
                 postnet_layers=2, postnet_channels=32, dropout=0.0, att_dropout=0.0, dec_dropout=0.0),
    # laptop: < 5 M parameters, trainable on 2 CPU cores
    "small": dict(r=3),
    # paper scale (Tacotron 2 sizes; r = 2 for robust alignment)
    "base": dict(r=2, embed_dim=512, enc_conv_channels=512, enc_lstm=256, prenet=[256, 256], att_rnn=1024,
                 dec_rnn=1024, att_dim=128, postnet_channels=512),
}


@dataclass
class DurationTacotronConfig:
    arch: Literal["durations"] = "durations"
    n_symbols: int = 100
    n_mels: int = 80
    embed_dim: int = 192
    enc_conv_layers: int = 3
    enc_conv_channels: int = 192
    enc_kernel: int = 5
    enc_lstm: int = 96  # per direction
    dur_layers: int = 2
    dur_channels: int = 192
    dur_kernel: int = 3
    dec_channels: int = 192
    dec_kernel: int = 5
    dec_dilations: list[int] = field(default_factory=lambda: [1, 2, 4, 1, 2, 4])
    align_dim: int = 80
    align_temperature: float = 0.01  # RAD-TTS uses 0.0005 on raw log-mels; ours are normalised to unit variance
    align_channels: int = 0  # width of the aligner's query network; 0 = n_mels (training only: not used to speak)
    postnet_layers: int = 3
    postnet_channels: int = 128
    postnet_kernel: int = 5
    dropout: float = 0.2  # encoder/postnet convs
    dec_dropout: float = 0.0  # measured: decoder dropout masks cost a third of a CPU training step
    dur_dropout: float = 0.1
    # the explicit F0 path (FastPitch-style): a per-token pitch predictor beside the duration
    # predictor, its value embedded into the decoder's input (tts/pitch.py; docs/tts.md)
    pitch: bool = False
    pitch_kernel: int = 3  # width of the pitch embedding's convolution over tokens
    # ... and the pitch contour frame by frame (needs `pitch`): a predictor over the decoder's
    # input frames, its value embedded into them; trained on the measured contour (docs/tts.md)
    pitch_frames: bool = False
    pitch_frame_kernel: int = 5  # width of the frame predictor's and the frame embedding's convolutions

    @property
    def receptive_field(self) -> int:
        """Frames each side that one output frame of the decoder + postnet (and the contour path)
        depends on: what chunked synthesis must decode past a cut (torch and numpy engines alike)."""
        contour = (self.pitch_frame_kernel // 2) * (self.dur_layers + 1) if self.pitch_frames else 0
        decoder = (self.dec_kernel // 2) * sum(self.dec_dilations)
        return contour + decoder + (self.postnet_kernel // 2) * self.postnet_layers

    def __post_init__(self) -> None:
        if self.arch != "durations":
            raise ValueError(f"model.arch must be 'durations' for this model, got {self.arch!r}")
        if self.pitch_frames and not self.pitch:
            raise ValueError("model.pitch_frames needs model.pitch = true (the per-token pitch path it refines)")
        if self.pitch_frame_kernel < 1 or self.pitch_frame_kernel % 2 == 0:
            raise ValueError(f"model.pitch_frame_kernel must be an odd integer >= 1 (length-preserving), "
                             f"got {self.pitch_frame_kernel}")
        if self.pitch_kernel < 1 or self.pitch_kernel % 2 == 0:
            raise ValueError(f"model.pitch_kernel must be an odd integer >= 1 (length-preserving), "
                             f"got {self.pitch_kernel}")
        if not self.dec_dilations or min(self.dec_dilations) < 1:
            raise ValueError(f"model.dec_dilations must be a non-empty list of integers >= 1, got {self.dec_dilations}")

    @property
    def r(self) -> int:
        """Frames per output step: one (alignments and timings are per frame)."""
        return 1

    @classmethod
    def preset(cls, name: str, **overrides) -> DurationTacotronConfig:
        return _from_preset(cls, DURATION_PRESETS, name, overrides)


DURATION_PRESETS: dict[str, dict] = {
    "tiny": dict(embed_dim=32, enc_conv_layers=1, enc_conv_channels=32, enc_lstm=32, dur_layers=1, dur_channels=32,
                 dec_channels=32, dec_dilations=[1, 2], align_dim=16, postnet_layers=2, postnet_channels=32,
                 dropout=0.0, dec_dropout=0.0, dur_dropout=0.0),
    "small": dict(),  # 2.7 M parameters; trains on 2 CPU cores (recipes/demo/tts_durations.toml)
    "base": dict(embed_dim=512, enc_conv_channels=512, enc_lstm=256, dur_channels=256, dec_channels=512,
                 dec_dilations=[1, 2, 4, 8, 1, 2, 4, 8], postnet_layers=5, postnet_channels=512),
}


@dataclass
class InferenceConfig:
    """How TTS splits text (tts/chunks.py), batches chunks (TTS.decode) and stops the attention
    model's decoder (tts/decoding.py)."""

    gate_threshold: float = 0.5
    min_read: float = 0.9  # fraction of tokens the attention must pass before a stop counts
    end_tail: int = 2  # "last tokens": argmax within the final end_tail + 1 positions (end symbol included)
    end_hold_steps: int = 10  # stop after this many steps on the last tokens even without the gate
    max_frames_per_token: float = 25.0  # cap: frames per input token ...
    cap_margin_frames: int = 40  # ... plus this margin
    max_chunk_tokens: int = 150
    min_chunk_tokens: int = 20  # do not split at a breath before this many tokens
    batch_size: int = 8
    sentence_pause_s: float = 0.25
    # the shortest a duration model may make these tokens, seconds (before pace): fillers as long
    # as natural ones (issue 29: uh 0.2-0.5 s, um 0.3-0.7 s; bdl predicted um at 0.24-0.28 s)
    min_token_s: dict[str, float] = field(default_factory=lambda: {"[uh]": 0.22, "[um]": 0.32})
    attend_min: float = 0.2  # a token counts as attended with this much total attention (or as argmax once)
