"""Tacotron-style acoustic models: symbols -> log-mel frames.

`Tacotron` (Tacotron 2: attention + autoregressive decoder, r frames per decoder step) and
`DurationTacotron` (a non-attentive Tacotron: the same encoder, token durations from a duration
predictor, a parallel convolutional decoder; durations for training come from an alignment
learner trained jointly, so no external aligner is needed).

Mels here are in the model's (normalised) space, (B, n_mels, T) at the MelSpec frame rate;
denormalisation and stopping policy live in inference.py. State is explicit: `decode_step`
takes and returns a DecoderState, so inference can batch, stop and split as it likes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from text2behaviour.tts.configs import DURATION_PRESETS, PRESETS, DurationTacotronConfig, TacotronConfig
from text2behaviour.tts.layers import (
    AlignmentLearner,
    ConvBlock,
    DynamicConvAttention,
    LocationSensitiveAttention,
    Prenet,
    expand_by_durations,
    init_weights,
    monotonic_alignment,
    sequence_mask,
    token_pitch,
)

__all__ = ["TacotronConfig", "Tacotron", "DecoderState", "PRESETS", "DurationTacotronConfig", "DurationTacotron",
           "DURATION_PRESETS"]


@dataclass
class DecoderState:
    """Recurrent state of the decoder for a batch (all (B, ...) tensors)."""

    att_h: torch.Tensor
    att_c: torch.Tensor
    dec_h: torch.Tensor
    dec_c: torch.Tensor
    context: torch.Tensor  # (B, Dm)
    weights: torch.Tensor  # (B, N) last attention weights
    cum: torch.Tensor  # (B, N) cumulative attention
    memory: torch.Tensor  # (B, N, Dm) encoder outputs
    keys: torch.Tensor | None  # (B, N, A)
    mask: torch.Tensor  # (B, N) bool

    def select(self, idx: torch.Tensor) -> DecoderState:
        """Keep batch rows `idx`."""
        return DecoderState(**{f.name: (None if getattr(self, f.name) is None else getattr(self, f.name)[idx])
                               for f in dataclasses.fields(self)})


class Encoder(nn.Module):
    """(B, N) ids -> (B, N, 2 * enc_lstm) memory."""

    def __init__(self, cfg: TacotronConfig) -> None:
        super().__init__()
        self.embed = nn.Embedding(cfg.n_symbols, cfg.embed_dim, padding_idx=0)
        chans = [cfg.embed_dim] + [cfg.enc_conv_channels] * cfg.enc_conv_layers
        self.convs = nn.Sequential(*[ConvBlock(a, b, cfg.enc_kernel, "relu", cfg.dropout)
                                     for a, b in zip(chans[:-1], chans[1:], strict=False)])
        self.lstm = nn.LSTM(chans[-1], cfg.enc_lstm, batch_first=True, bidirectional=True)

    def forward(self, tokens: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        # zero the padding after every conv, so an utterance encodes the same alone or in a batch
        m = sequence_mask(lengths.to(tokens.device), tokens.shape[1]).unsqueeze(1)
        x = self.embed(tokens).transpose(1, 2)
        for conv in self.convs:
            x = conv(x) * m
        x = x.transpose(1, 2)
        packed = nn.utils.rnn.pack_padded_sequence(x, lengths.cpu(), batch_first=True, enforce_sorted=False)
        out, _ = self.lstm(packed)
        out, _ = nn.utils.rnn.pad_packed_sequence(out, batch_first=True, total_length=tokens.shape[1])
        return out


class _MelModel(nn.Module):
    """What both acoustic models share: the postnet and a parameter count."""

    postnet: nn.Sequential

    def postnet_residual(self, mel: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """(B, n_mels, T) -> refined (B, n_mels, T) = mel + postnet(mel). With mask (B, 1, T)
        (as from DurationTacotron.decode), activations past each utterance's end are zeroed
        after every layer."""
        if mask is None:
            return mel + self.postnet(mel)
        x = mel
        for blk in self.postnet:
            x = blk(x) * mask
        return mel + x

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


def _postnet(cfg) -> nn.Sequential:
    chans = [cfg.n_mels] + [cfg.postnet_channels] * (cfg.postnet_layers - 1)
    blocks = [ConvBlock(a, b, cfg.postnet_kernel, "tanh", cfg.dropout)
              for a, b in zip(chans[:-1], chans[1:], strict=False)]
    blocks.append(ConvBlock(chans[-1], cfg.n_mels, cfg.postnet_kernel, "none", cfg.dropout))
    return nn.Sequential(*blocks)


class Tacotron(_MelModel):
    def __init__(self, cfg: TacotronConfig) -> None:
        super().__init__()
        self.cfg = cfg
        dm = 2 * cfg.enc_lstm
        self.encoder = Encoder(cfg)
        self.prenet = Prenet(cfg.n_mels, list(cfg.prenet), cfg.prenet_dropout)
        self.att_rnn = nn.LSTMCell(cfg.prenet[-1] + dm, cfg.att_rnn)
        if cfg.attention == "dca":
            self.attention = DynamicConvAttention(cfg.att_rnn, cfg.att_dim, *cfg.dca_static, *cfg.dca_dynamic,
                                                  cfg.dca_prior_taps, cfg.dca_alpha, cfg.dca_beta)
        else:
            self.attention = LocationSensitiveAttention(cfg.att_rnn, dm, cfg.att_dim, cfg.loc_filters, cfg.loc_kernel)
        self.dec_rnn = nn.LSTMCell(cfg.att_rnn + dm, cfg.dec_rnn)
        self.proj = nn.Linear(cfg.dec_rnn + dm, cfg.n_mels * cfg.r)
        self.gate = nn.Linear(cfg.dec_rnn + dm, 1)
        self.postnet = _postnet(cfg)

    # ------------------------------------------------------------------ pieces
    def encode(self, tokens: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """(B, N) ids, (B,) lengths -> (B, N, Dm) memory."""
        return self.encoder(tokens, lengths)

    def init_state(self, memory: torch.Tensor, lengths: torch.Tensor) -> DecoderState:
        b, n, dm = memory.shape
        mask = sequence_mask(lengths.to(memory.device), n)
        z = memory.new_zeros
        w0 = init_weights(z(b, n), mask)
        return DecoderState(z(b, self.cfg.att_rnn), z(b, self.cfg.att_rnn), z(b, self.cfg.dec_rnn),
                            z(b, self.cfg.dec_rnn), z(b, dm), w0, w0.clone(), memory, self.attention.keys(memory),
                            mask)

    def decode_step(self, prev_frame: torch.Tensor, s: DecoderState) -> tuple[torch.Tensor, torch.Tensor, DecoderState]:
        """One decoder step. prev_frame (B, n_mels) -> frames (B, r, n_mels), gate logit (B,), new state."""
        x = self.prenet(prev_frame)
        att_h, att_c = self.att_rnn(torch.cat([x, s.context], -1), (s.att_h, s.att_c))
        q = F.dropout(att_h, self.cfg.att_dropout, self.training)
        context, w = self.attention(q, s.memory, s.keys, s.weights, s.cum, s.mask)
        dec_h, dec_c = self.dec_rnn(torch.cat([q, context], -1), (s.dec_h, s.dec_c))
        h = torch.cat([F.dropout(dec_h, self.cfg.dec_dropout, self.training), context], -1)
        frames = self.proj(h).view(-1, self.cfg.r, self.cfg.n_mels)
        gate = self.gate(h).squeeze(-1)
        return frames, gate, DecoderState(att_h, att_c, dec_h, dec_c, context, w, s.cum + w, s.memory, s.keys, s.mask)

    # ------------------------------------------------------------------ teacher forcing
    def forward(self, tokens: torch.Tensor, token_lens: torch.Tensor, mels: torch.Tensor,
                self_feed: float = 0.0) -> dict[str, torch.Tensor]:
        """Teacher-forced pass.

        tokens (B, N) ids, token_lens (B,), mels (B, n_mels, T) with T a multiple of r.
        self_feed: probability, per utterance and decoder step, of feeding the model's own
        previous frame (detached) instead of the ground truth (scheduled sampling), so that the
        decoder learns to read from attention rather than to extrapolate true frames.
        Returns mel (B, n_mels, T) before and mel_post after the postnet, gate (B, T / r)
        logits, alignment (B, T / r, N).
        """
        r = self.cfg.r
        b, nm, t = mels.shape
        if t % r:
            raise ValueError(f"mel length {t} is not a multiple of r={r}")
        memory = self.encode(tokens, token_lens)
        s = self.init_state(memory, token_lens)
        # decoder input at step k: the last frame of group k - 1 (zeros for k = 0)
        first = mels.new_zeros(b, nm, 1)
        prev = torch.cat([first, mels[:, :, r - 1 : -1 : r]], dim=2) if t > r else first
        outs, gates, aligns = [], [], []
        fr = None
        for k in range(t // r):
            x = prev[:, :, k]
            if self_feed > 0.0 and fr is not None:
                own = torch.rand(b, 1, device=mels.device) < self_feed
                x = torch.where(own, fr[:, -1].detach(), x)
            fr, g, s = self.decode_step(x, s)
            outs.append(fr)
            gates.append(g)
            aligns.append(s.weights)
        mel = torch.cat(outs, dim=1).transpose(1, 2)  # (B, T, n_mels) -> (B, n_mels, T)
        return {"mel": mel, "mel_post": self.postnet_residual(mel), "gate": torch.stack(gates, 1),
                "alignment": torch.stack(aligns, 1)}


def _token_predictor(cfg: DurationTacotronConfig, dm: int,
                     kernel: int | None = None) -> tuple[nn.Sequential, nn.Linear]:
    """A per-token (or per-frame) scalar predictor over dm-channel inputs: dur_layers x (Conv1d +
    BN + ReLU, width `kernel`, default dur_kernel) -> linear."""
    chans = [dm] + [cfg.dur_channels] * cfg.dur_layers
    convs = nn.Sequential(*[ConvBlock(a, b, kernel or cfg.dur_kernel, "relu", cfg.dur_dropout)
                            for a, b in zip(chans[:-1], chans[1:], strict=False)])
    return convs, nn.Linear(chans[-1], 1)


def _per_token(convs: nn.Sequential, out: nn.Linear, memory: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, N, Dm) memory through a _token_predictor, padding zeroed after every block -> (B, N)."""
    m = mask.unsqueeze(1).float()
    x = memory.transpose(1, 2)
    for blk in convs:
        x = blk(x) * m
    return out(x.transpose(1, 2)).squeeze(-1)


class DurationTacotron(_MelModel):
    """Non-attentive Tacotron: encoder -> durations -> length regulation -> parallel decoder."""

    def __init__(self, cfg: DurationTacotronConfig) -> None:
        super().__init__()
        self.cfg = cfg
        dm = 2 * cfg.enc_lstm
        self.encoder = Encoder(cfg)
        self.duration, self.duration_out = _token_predictor(cfg, dm)
        self.aligner = AlignmentLearner(cfg.n_mels, cfg.embed_dim, cfg.align_dim, cfg.align_temperature,
                                        cfg.align_channels or None)
        if cfg.pitch:  # the duration predictor's shape (built after the aligner: other models' seeded init unchanged)
            self.pitch, self.pitch_out = _token_predictor(cfg, dm)
            self.pitch_embed = nn.Conv1d(1, dm, cfg.pitch_kernel, padding=cfg.pitch_kernel // 2)
            nn.init.zeros_(self.pitch_embed.weight)  # starts as the model without it (a warm start keeps its output)
            nn.init.zeros_(self.pitch_embed.bias)
        if cfg.pitch_frames:  # the contour within tokens: predicted from the decoder's input frames
            k = cfg.pitch_frame_kernel
            self.frame_pitch, self.frame_pitch_out = _token_predictor(cfg, cfg.dec_channels, k)
            self.frame_pitch_embed = nn.Conv1d(1, cfg.dec_channels, k, padding=k // 2)
            nn.init.zeros_(self.frame_pitch_embed.weight)  # a warm start from a model without it speaks as it did
            nn.init.zeros_(self.frame_pitch_embed.bias)
        self.dec_in = nn.Linear(dm + 2, cfg.dec_channels)
        self.dec_blocks = nn.ModuleList(ConvBlock(cfg.dec_channels, cfg.dec_channels, cfg.dec_kernel, "relu",
                                                  cfg.dec_dropout, dilation=d) for d in cfg.dec_dilations)
        self.dec_out = nn.Linear(cfg.dec_channels, cfg.n_mels)
        self.postnet = _postnet(cfg)

    def encode(self, tokens: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """(B, N) ids, (B,) lengths -> (B, N, Dm) memory."""
        return self.encoder(tokens, lengths)

    def log_durations(self, memory: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(B, N, Dm) memory, (B, N) bool mask -> (B, N) predicted log(1 + frames) per token."""
        return _per_token(self.duration, self.duration_out, memory, mask)

    def predict_pitch(self, memory: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(B, N, Dm) memory, (B, N) bool mask -> (B, N) predicted normalised log F0 per token."""
        return _per_token(self.pitch, self.pitch_out, memory, mask) * mask

    def add_pitch(self, memory: torch.Tensor, pitch: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """memory (B, N, Dm) + the embedding of each token's pitch (B, N) (padding zeroed)."""
        e = self.pitch_embed((pitch * mask).unsqueeze(1)).transpose(1, 2)
        return memory + e * mask.unsqueeze(-1)

    def decode(self, memory: torch.Tensor, durations: torch.Tensor, t_max: int | None = None,
               frame_pitch: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """memory (B, N, Dm), durations (B, N) frames -> mel before the postnet (B, n_mels, T),
        the (B, 1, T) float mask of frames within each utterance, and with `cfg.pitch_frames`
        the (B, T) predicted pitch contour (else None). Activations past an utterance's end are
        zeroed after every layer, so a batch decodes as its items alone. frame_pitch (B, T): the
        contour to embed instead of the predicted one (training's teacher forcing)."""
        frames, pos, valid = expand_by_durations(memory, durations, t_max)
        m = valid.unsqueeze(1).float()
        x = self.dec_in(torch.cat([frames, pos], -1)).transpose(1, 2) * m
        contour = None
        if self.cfg.pitch_frames:
            contour = _per_token(self.frame_pitch, self.frame_pitch_out, x.transpose(1, 2), valid) * valid
            p = contour if frame_pitch is None else frame_pitch[:, : x.shape[2]] * valid
            x = x + self.frame_pitch_embed(p.unsqueeze(1)) * m
        for blk in self.dec_blocks:
            x = (x + blk(x)) * m
        return self.dec_out(x.transpose(1, 2)).transpose(1, 2) * m, m, contour

    def forward(self, tokens: torch.Tensor, token_lens: torch.Tensor, mels: torch.Tensor, mel_lens: torch.Tensor,
                log_prior: torch.Tensor | None = None, pitch: torch.Tensor | None = None,
                voiced: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Training pass with durations from the aligner's monotonic alignment search.

        tokens (B, N), token_lens (B,), mels (B, n_mels, T), mel_lens (B,) (each >= its token
        count), log_prior (B, T, N) optional alignment prior. Returns mel / mel_post
        (B, n_mels, T), log_dur (B, N) predicted, durations (B, N) from the alignment,
        align_logp (B, T, N) soft log alignment, alignment (B, T, N) hard. With `cfg.pitch`,
        pitch / voiced (B, T) are each frame's normalised log F0 and voicing (TTSDataset.collate):
        the decoder is given each token's mean over the alignment (teacher forcing), returned as
        pitch_target beside the predictor's pitch_pred (B, N).
        """
        memory = self.encode(tokens, token_lens)
        mask = sequence_mask(token_lens, tokens.shape[1])
        logp = self.aligner(mels, self.encoder.embed(tokens), mask, log_prior)
        hard = monotonic_alignment(logp, mel_lens, token_lens)
        durations = hard.sum(1)
        log_dur = self.log_durations(memory, mask)
        extra = {}
        if self.cfg.pitch:
            if pitch is None or voiced is None:
                raise ValueError("model.pitch needs the frames' pitch: prepare the data with `t2b prepare tts --pitch`")
            target = token_pitch(pitch, voiced, hard) * mask
            extra = {"pitch_pred": self.predict_pitch(memory, mask), "pitch_target": target}
            memory = self.add_pitch(memory, target, mask)
        mel, m, contour = self.decode(memory, durations, mels.shape[2], pitch if self.cfg.pitch_frames else None)
        if contour is not None:
            extra["frame_pitch_pred"], extra["frame_pitch_target"] = contour, pitch
        return {"mel": mel, "mel_post": self.postnet_residual(mel, m), "log_dur": log_dur,
                "durations": durations, "align_logp": logp, "alignment": hard, **extra}

    @torch.no_grad()
    def infer(self, tokens: torch.Tensor, token_lens: torch.Tensor, pace: float = 1.0,
              t_max: int | None = None, min_frames: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """tokens (B, N), token_lens (B,) -> mel_post (B, n_mels, T), durations (B, N) frames
        (>= 1 for every real token, so every token is spoken, and >= min_frames (B, N) before the
        pace), mel_lens (B,). t_max decodes only the first t_max frames: all but the last
        `receptive_field` of them equal the full decode's."""
        memory = self.encode(tokens, token_lens)
        mask = sequence_mask(token_lens, tokens.shape[1])
        d = torch.expm1(self.log_durations(memory, mask)).clamp_min(1.0)
        if min_frames is not None:
            d = torch.maximum(d, min_frames.to(d.dtype))
        d = torch.round(d / pace).clamp_min(1.0) * mask
        if self.cfg.pitch:
            memory = self.add_pitch(memory, self.predict_pitch(memory, mask), mask)
        mel = self.postnet_residual(*self.decode(memory, d, t_max)[:2])
        return {"mel_post": mel, "durations": d, "mel_lens": d.sum(1).long()}

    @property
    def receptive_field(self) -> int:
        """Frames each side that one output frame of the decoder + postnet depends on."""
        return self.cfg.receptive_field
