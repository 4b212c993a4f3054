"""The TTS architecture registry: one TTSArch per `arch` name of a run config or artifact.

    arch = get_arch("durations")          # or arch_of(model_config) / arch_of(artifact.config)
    cfg = arch.config_cls(**arch.presets["small"], n_symbols=..., n_mels=...)
    model = arch.model_cls(cfg)

An entry holds the config class and presets (tts/configs.py), the name of its torch model class
in tts/model.py (imported when `model_cls` is first asked for, so that looking up an arch needs
no torch), the batched decoder (tts/decoding.py), whether tts/runtime.py has a numpy inference
path for it, and the training hooks (TTSTask in tts/train.py delegates to them). To add an architecture:
write its config and model (tts/model.py conventions), a decoder returning DecodedChunk, a
training step, and register a TTSArch here; nothing else tests the arch name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from text2behaviour.core.errors import ConfigError, InputError
from text2behaviour.tts.configs import DURATION_PRESETS, PRESETS, DurationTacotronConfig, TacotronConfig
from text2behaviour.tts.decoding import DecodedChunk, decode_attention, decode_durations

__all__ = ["TTSArch", "ARCHS", "DEFAULT_ARCH", "get_arch", "arch_of", "DecodedChunk"]

DEFAULT_ARCH = "attention"  # artifacts and configs without an `arch` field


@dataclass(frozen=True)
class TTSArch:
    """name; config_cls/presets; model: the torch class's name in tts/model.py (model_cls);
    decode(tts, seqs, pace) -> [DecodedChunk];
    paces_itself: the model scales its own durations by pace (else TTS time-scales the mel);
    numpy: tts/runtime.py runs its inference without torch (the default engine on the CPU);
    training_step(task, batch, step) -> losses; teacher_forward(task, model, batch) -> outputs
    with an "alignment" (B, S, L) for the evaluation plots, labelled `teacher_label`;
    param_groups(task) -> optimiser groups or None (one group); check_data(dataset)."""

    name: str
    config_cls: type
    model: str
    presets: dict[str, dict]
    decode: Callable[..., list[DecodedChunk]]
    paces_itself: bool
    numpy: bool
    training_step: Callable[[Any, dict, int], dict]
    teacher_forward: Callable[[Any, Any, dict], dict]
    teacher_label: str
    param_groups: Callable[[Any], dict | None] = lambda task: None
    check_data: Callable[[Any], None] = lambda data: None

    @property
    def model_cls(self) -> type:
        """The torch model class (imports torch)."""
        from text2behaviour.tts import model

        return getattr(model, self.model)


# ---------------------------------------------------------------------------- attention (Tacotron 2)


def _attention_step(task, b: dict, step: int) -> dict:
    from text2behaviour.tts.losses import tacotron_loss

    p = task.cfg.teacher.at(step)
    out = task.modules["tacotron"](b["ids"], b["token_lens"], b["mels"], self_feed=p)
    losses = tacotron_loss(out, b, task.cfg.loss, task.model_cfg.r, step)
    return {**losses, "self_feed": p} if p > 0 else losses


def _attention_forward(task, model, b: dict) -> dict:
    return model(b["ids"], b["token_lens"], b["mels"])


# ---------------------------------------------------------------------------- durations


def _durations_forward(task, model, b: dict) -> dict:
    from text2behaviour.tts.losses import alignment_log_prior, anchor_log_prior

    sigma, anchor = task.cfg.loss.align_prior_sigma, task.cfg.loss.align_anchor
    prior = (alignment_log_prior(b["token_pos"], b["mel_lens"], b["mels"].shape[2], sigma)
             if sigma > 0 else None)
    if anchor > 0 and any(b.get("anchors") or []):
        a = anchor_log_prior(b["anchors"], b["mels"].shape[2], b["ids"].shape[1], anchor, b["mels"].device)
        prior = a if prior is None else prior + a
    return model(b["ids"], b["token_lens"], b["mels"], b["mel_lens"], log_prior=prior, pitch=b.get("pitch"),
                 voiced=b.get("voiced"))


def _durations_step(task, b: dict, step: int) -> dict:
    from text2behaviour.tts.losses import duration_model_loss

    out = _durations_forward(task, task.modules["tacotron"], b)
    return duration_model_loss(out, b, task.cfg.loss, step)


def _durations_groups(task) -> dict:
    model = task.modules["tacotron"]
    aligner = {id(p) for p in model.aligner.parameters()}
    return {"main": [{"params": [p for p in model.parameters() if id(p) not in aligner]},
                     {"params": list(model.aligner.parameters()),
                      "lr": task.cfg.train.lr * task.cfg.loss.align_lr_scale}]}


def _durations_check(data) -> None:
    # the alignment search gives every token (end symbol included) >= 1 frame
    short = [it["id"] for it in data.items if it["frames"] < len(it["tokens"]) + 1]
    if short:
        raise InputError(f"{data.root}: {len(short)} utterance(s) have fewer mel frames than tokens "
                         f"(first: {short[0]}); arch 'durations' needs at least one frame per token")


ARCHS: dict[str, TTSArch] = {
    "attention": TTSArch("attention", TacotronConfig, "Tacotron", PRESETS, decode_attention, False, False,
                         _attention_step, _attention_forward, "teacher forced"),
    "durations": TTSArch("durations", DurationTacotronConfig, "DurationTacotron", DURATION_PRESETS,
                         decode_durations, True, True, _durations_step, _durations_forward, "aligner",
                         _durations_groups, _durations_check),
}


def get_arch(name: str) -> TTSArch:
    if name not in ARCHS:
        raise ConfigError(f"arch: unknown {name!r}; choose {', '.join(ARCHS)}")
    return ARCHS[name]


def arch_of(config: Any) -> TTSArch:
    """The TTSArch of a model config object or an artifact's config dict."""
    name = config.get("arch", DEFAULT_ARCH) if isinstance(config, dict) else getattr(config, "arch", DEFAULT_ARCH)
    return get_arch(name)
