"""GestureModel: a trained MoGlow plus everything needed to turn speech into BVH.

    g = GestureModel.from_artifact("gesture.safetensors")
    motions = g.sample(wav, sr, style={"height": 0.85}, seed=0, n_samples=2)  # (2, frames, D)
    write_bvh("out.bvh", g.to_bvh(motions[0]))

Sampling streams frame by frame with carried recurrent state; all samples run as one batch,
in numpy by default on the CPU (gesture/runtime.py; engine "torch": gesture/sampler.py).
Sample i draws its latents from numpy's default_rng(seed + i), so it is reproducible on its
own. The output has exactly round(len(wav) / sr * fps) frames: control windows are padded
with silence features beyond the audio (no look-ahead truncation).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from text2behaviour.core.config import from_dict
from text2behaviour.core.errors import ArtifactError, InputError
from text2behaviour.core.features import num_frames
from text2behaviour.core.filters import gaussian_smooth
from text2behaviour.gesture.bvh import BVH
from text2behaviour.gesture.configs import MoGlowConfig
from text2behaviour.gesture.control import (
    ControlConfig,
    context_windows,
    silence_features,
    speech_features,
)
from text2behaviour.gesture.defaults import DEFAULT_SMOOTHING, DEFAULT_TEMPERATURE
from text2behaviour.gesture.meta import GestureMeta
from text2behaviour.gesture.representation import (
    FeatureStats,
    MotionRepresentation,
    RepresentationConfig,
)
from text2behaviour.gesture.skeleton import Skeleton
from text2behaviour.gesture.style import StyleQuantiles, style_to_input
from text2behaviour.gesture.timing import check_gain

__all__ = ["GestureModel", "default_meta", "latents", "DEFAULT_TEMPERATURE"]


def default_meta(cfg: MoGlowConfig, skeleton: Skeleton, fps: float = 20.0,
                 representation: RepresentationConfig | None = None,
                 style_names: list[str] | None = None, name: str = "untrained") -> dict[str, Any]:
    """Metadata for an untrained model (identity normalisation, uniform style quantiles)."""
    rep = MotionRepresentation(skeleton, representation or RepresentationConfig())
    if rep.dim != cfg.pose_dim:
        raise InputError(f"representation has {rep.dim} channels, the model config pose_dim={cfg.pose_dim}")
    names = list(style_names if style_names is not None else ["height", "speed", "radius", "symmetry"][: cfg.style_dim])
    if len(names) != cfg.style_dim:
        raise InputError(f"{len(names)} style names for style_dim={cfg.style_dim}")
    ctrl = ControlConfig(past=cfg.control_past, future=cfg.control_future)
    if ctrl.n_features != cfg.control_dim:
        raise InputError(f"control features have {ctrl.n_features} channels, "
                         f"the model config control_dim={cfg.control_dim}")
    ident = lambda d: FeatureStats(np.zeros(d), np.ones(d), np.ones(d, bool)).to_dict()  # noqa: E731
    levels = np.linspace(0, 1, 101)
    quant = StyleQuantiles(names, levels, np.tile(levels, (len(names), 1)))
    from text2behaviour.core.config import to_dict

    return GestureMeta(
        config=to_dict(cfg), name=name, fps=fps, skeleton=skeleton.to_dict(), representation=rep.to_dict(),
        pose_stats=ident(rep.dim), control=ctrl.to_dict(), control_stats=ident(ctrl.n_features),
        style={"names": names, "window_s": 4.0, "left_hand": "", "right_hand": "", "quantiles": quant.to_dict()},
        root_position=skeleton.offsets[0].tolist()).to_dict()


def latents(cfg: MoGlowConfig, n_frames: int, n_samples: int, temperature: float, seed: int) -> np.ndarray:
    """(n_samples, n_frames, D) float32 prior draws x temperature; sample i from default_rng(seed + i)."""
    z = np.zeros((n_samples, n_frames, cfg.pose_dim), np.float32)
    if temperature > 0:
        for i in range(n_samples):
            g = np.random.default_rng(seed + i)
            shape = (n_frames, cfg.pose_dim)
            e = g.standard_t(cfg.student_df, shape) if cfg.prior == "student_t" else g.standard_normal(shape)
            z[i] = e * temperature
    return z


class GestureModel:
    """Inference wrapper; attributes fps, style_names, meta, skeleton, representation. `model`
    is a torch MoGlow or a numpy MoGlowRuntime (gesture/runtime.py, `engine` "numpy")."""

    def __init__(self, model, meta: dict[str, Any], device: str = "cpu") -> None:
        self.engine = "numpy" if getattr(model, "numpy", False) else "torch"
        if self.engine == "torch":
            import torch

            self.device = torch.device(device)
            self.model = model.to(self.device).eval()
        else:
            self.model, self.device = model, "cpu"
        self.meta = meta
        p = GestureMeta.from_dict(meta).parts()
        self.fps, self.skeleton, self.representation = p.fps, p.skeleton, p.representation
        self.pose_stats, self.control_cfg, self.control_stats = p.pose_stats, p.control, p.control_stats
        self.quantiles, self.root_position = p.quantiles, p.root_position
        self.calibration = p.calibration  # StyleCalibration or None (gesture/calibration.py)
        self.timing = p.timing  # SpeechTiming or None (gesture/timing.py)
        self.style_names: list[str] = p.style_names
        if not (math.isfinite(self.fps) and 0 < self.fps <= 1000):
            raise ArtifactError(f"gesture metadata: fps must be in (0, 1000], got {meta['fps']!r}")
        c = model.cfg
        if (c.pose_dim != self.pose_stats.dim or c.control_dim != self.control_stats.dim
                or c.style_dim != len(self.style_names)):
            raise ArtifactError("gesture model dimensions do not match its stored statistics")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_artifact(cls, path: str | os.PathLike, device: str = "cpu", engine: str = "auto") -> GestureModel:
        """engine: "numpy" (gesture/runtime.py, no torch), "torch", or "auto": numpy when the
        runtime supports the config (single-layer GRU couplings) and the device is the CPU."""
        from text2behaviour.core.artifacts import build_model, load_artifact
        from text2behaviour.core.numpy_nn import choose_engine
        from text2behaviour.gesture import runtime

        engine = choose_engine(engine, path, "gesture", device,
                               lambda c: runtime.supported(from_dict(MoGlowConfig, c, "config")), "gesture")
        art = load_artifact(path, kind="gesture", device=device, numpy=engine == "numpy")
        art.require(*GestureMeta.REQUIRED,
                    types={"fps": (int, float), "skeleton": dict, "representation": dict, "pose_stats": dict,
                           "control": dict, "control_stats": dict, "style": dict})
        try:
            cfg = from_dict(MoGlowConfig, art.config, "config")
        except (TypeError, ValueError, InputError) as e:
            raise ArtifactError(f"{path}: bad gesture model config ({e})") from e
        if engine == "numpy":
            model = runtime.MoGlowRuntime.from_artifact(art, cfg)
        else:
            from text2behaviour.gesture.model import MoGlow

            model = build_model(art, lambda: MoGlow(cfg), "gesture model")
        try:
            return cls(model, art.meta, device)
        except ArtifactError as e:
            raise ArtifactError(f"{path}: {e}") from e

    @classmethod
    def from_model(cls, model, meta: dict[str, Any] | None = None, skeleton: Skeleton | None = None,
                   fps: float = 20.0, representation: RepresentationConfig | None = None,
                   device: str = "cpu") -> GestureModel:
        """Wrap an in-memory model; without `meta`, identity statistics for `skeleton` (tests)."""
        if meta is None:
            if skeleton is None:
                raise InputError("from_model needs meta or a skeleton")
            meta = default_meta(model.cfg, skeleton, fps, representation)
        return cls(model, meta, device)

    # ------------------------------------------------------------------ style
    def clamp_style(self, style: dict[str, float] | None, units: str = "quantile") -> tuple[dict[str, float], dict]:
        """The style values sampling uses: physical values clamped to the training range (the
        quantile table's ends); quantiles as given. Returns (values, {name: requested} of the
        clamped ones). Unknown names and quantiles outside 0..1 raise InputError."""
        out, clamped = {}, {}
        for name, v in (style or {}).items():
            if name not in self.style_names:
                raise InputError(f"unknown style {name!r}; this model knows: {', '.join(self.style_names) or '(none)'}")
            v = float(v)
            if units == "physical":
                row = self.quantiles.values[self.style_names.index(name)]
                c = float(np.clip(v, row.min(), row.max()))
                if c != v:
                    clamped[name] = v
                v = c
            elif not (np.isfinite(v) and 0.0 <= v <= 1.0):
                raise InputError(f"style {name!r}: quantiles must lie in 0..1, got {v:.3g}")
            out[name] = v
        return out, clamped

    def temperature_factor(self, style: dict[str, float] | None, units: str = "quantile") -> float:
        """The factor the calibration map puts on the sampling temperature for this (constant)
        style: the smallest of the given controls' (1.0 without a map with factors)."""
        factor = self._style_plan(1, style, units, None)[1]
        return 1.0 if factor is None else float(factor[0])

    def check_style(self, style: dict | None, units: str = "quantile", curve: bool = False) -> None:
        """Raise InputError for unknown style names, bad units or values, before any synthesis."""
        if not style:
            if units not in ("quantile", "physical"):
                raise InputError(f"style units must be 'quantile' or 'physical', got {units!r}")
            return
        if curve:  # every value of every column (a style curve's points, each column as long)
            cols = {k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in style.items()}
            self._style_inputs(len(next(iter(cols.values()))), None, units, cols)
        else:
            self._style_inputs(1, style, units, None)

    def _style_inputs(self, n: int, style: dict[str, float] | None, units: str,
                      curve: dict[str, np.ndarray] | None) -> np.ndarray:
        return self._style_plan(n, style, units, curve)[0]

    def timing_offsets(self, wav: np.ndarray, sr: int, n: int, gain: float | None = None) -> np.ndarray | None:
        """(n,) the speech timing's offsets of its control's requested quantile for this audio
        (gesture/timing.py), or None when the model has none or the gain is 0. gain: instead of
        the artifact's (0: off)."""
        return self.timing.offsets(wav, sr, self.fps, n, gain) if self.timing_on(gain) else None

    def timing_on(self, gain: float | None = None) -> bool:
        """Whether the speech moves the style: the model has a speech timing and the gain (None:
        the artifact's) is not 0."""
        return self.timing is not None and (self.timing.gain if gain is None else gain) != 0

    def _style_plan(self, n: int, style: dict[str, float] | None, units: str,
                    curve: dict[str, np.ndarray] | None,
                    offsets: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """((n, S) model style inputs, (n,) temperature factors or None for 1 everywhere).
        offsets (n,): added to the speech timing control's requested quantile (clipped to 0..1)."""
        if units not in ("quantile", "physical"):
            raise InputError(f"style units must be 'quantile' or 'physical', got {units!r}")
        valid = ", ".join(self.style_names) or "(none)"
        q = np.full((n, len(self.style_names)), 0.5)
        requested: dict[str, np.ndarray] = {}  # a control in both style and curve: the curve's values
        for src, vals in (("style", style or {}), ("style curve", curve or {})):
            for name, v in vals.items():
                if name not in self.style_names:
                    raise InputError(f"unknown {src} {name!r}; this model knows: {valid}")
                arr = np.asarray(v, dtype=np.float64)
                if src == "style curve":
                    if arr.ndim != 1 or len(arr) != n:
                        raise InputError(f"style curve {name!r} has {arr.size} values, expected {n} (one per frame)")
                elif arr.ndim != 0:
                    raise InputError(f"style {name!r} must be one number (use a style curve for per-frame values)")
                if units == "physical":
                    arr = self.quantiles.to_quantile(name, arr)
                elif not np.isfinite(arr).all() or np.any((arr < 0) | (arr > 1)):
                    raise InputError(f"style {name!r}: quantiles must lie in 0..1, "
                                     f"got {arr.min():.3g}..{arr.max():.3g}")
                requested[name] = arr
        if offsets is not None:  # the speech moves its control (given or not) over time
            name = self.timing.control
            requested[name] = np.clip(requested.get(name, 0.5) + offsets, 0.0, 1.0)
        # a given control goes through the artifact's calibration map; one not given stays at the
        # neutral input (0.5 -> 0) and factor 1, so unstyled output does not depend on the map
        cal, factor = self.calibration, None
        for name, arr in requested.items():
            q[:, self.style_names.index(name)] = cal.apply(name, arr) if cal else arr
            if cal is not None and cal.temperature is not None:
                f = np.broadcast_to(cal.temperature_factor(name, arr), (n,))
                factor = f if factor is None else np.minimum(factor, f)
        if factor is not None and np.all(factor == 1.0):
            factor = None
        return style_to_input(q), factor

    # ------------------------------------------------------------------ sampling
    def control_windows(self, wav: np.ndarray, sr: int, n: int) -> np.ndarray:
        """(n, W, C) normalised control windows, padded with silence beyond the audio."""
        c = self.model.cfg
        feats = self.control_stats.normalize(speech_features(wav, sr, self.fps, self.control_cfg, n_frames=n))
        pad = self.control_stats.normalize(silence_features(self.control_cfg))
        return context_windows(feats, c.control_past, c.control_future, pad)

    def sample(self, wav: np.ndarray, sr: int, style: dict[str, float] | None = None,
               style_units: str = "quantile", style_curve: dict[str, np.ndarray] | None = None,
               temperature: float = DEFAULT_TEMPERATURE, seed: int = 0, n_samples: int = 1,
               num_threads: int | None = 1, smoothing: float = DEFAULT_SMOOTHING,
               timing: float | None = None) -> np.ndarray:
        """Waveform -> (n_samples, round(len(wav)/sr*fps), D) float32 representation features
        (pass one sample to to_bvh). temperature scales the latent (0: the zero latent), times
        the calibration map's factor for the given style (gesture/calibration.py);
        smoothing > 0 filters the sampled features over time with a zero-phase Gaussian of that
        standard deviation in frames (edges: the end frames repeated).

        num_threads: torch CPU threads for the streaming loop, restored afterwards. Per-frame
        ops are tiny, so more threads gain nothing and, on a loaded machine, cost up to 50x
        (measured, docs/gesture.md); None leaves torch's setting alone. The numpy engine runs
        on one thread of its own.

        timing: the speech timing's gain (gesture/timing.py): None the artifact's, 0 off."""
        if self.engine == "torch" and num_threads is not None and self.device.type == "cpu":
            import torch

            old = torch.get_num_threads()
            if old != num_threads:
                torch.set_num_threads(num_threads)
                try:
                    return self.sample(wav, sr, style, style_units, style_curve, temperature, seed, n_samples, None,
                                       smoothing, timing)
                finally:
                    torch.set_num_threads(old)

        if n_samples < 1:
            raise InputError(f"n_samples must be >= 1, got {n_samples}")
        if not temperature >= 0:
            raise InputError(f"temperature must be >= 0, got {temperature}")
        if not smoothing >= 0:
            raise InputError(f"smoothing must be >= 0 frames, got {smoothing}")
        check_gain(timing)
        wav = np.asarray(wav, dtype=np.float32)
        if not sr > 0:
            raise InputError(f"sample rate must be positive, got {sr}")
        n = num_frames(len(wav) / sr, self.fps)
        st, factor = self._style_plan(n, style, style_units, style_curve, self.timing_offsets(wav, sr, n, timing))
        c = self.model.cfg
        if n == 0:
            return np.zeros((n_samples, 0, self.representation.dim), np.float32)
        ctrl = self.control_windows(wav, sr, n)
        z = latents(c, n, n_samples, temperature, seed)
        if factor is not None:  # the calibration's lower temperature where the style asks for it
            z *= factor.astype(np.float32)[None, :, None]
        if self.engine == "numpy":
            out = self.model.sampler(n_samples).run(z, ctrl, st if c.style_dim else None)
        else:
            out = self._sample_torch(z, ctrl, st)
        if smoothing > 0 and n > 1:
            out = gaussian_smooth(out.astype(np.float64), smoothing, axis=1)
        return self.pose_stats.denormalize(out).astype(np.float32)

    def _sample_torch(self, z: np.ndarray, ctrl: np.ndarray, st: np.ndarray) -> np.ndarray:
        import torch

        from text2behaviour.gesture.sampler import generate

        dev = self.device
        with torch.inference_mode():
            stt = torch.from_numpy(st).to(dev) if self.model.cfg.style_dim else None
            ct = torch.from_numpy(np.ascontiguousarray(ctrl, np.float32)).to(dev)
            return generate(self.model, torch.from_numpy(z).to(dev), ct, stt).cpu().numpy()

    def foot_planter(self):
        """A gesture.feet.FootPlanter for one take when this model moves the legs (its
        representation selects a leg joint), else None."""
        from text2behaviour.gesture.feet import FootPlanter, find_legs

        legs = {j for leg in find_legs(self.representation.skeleton) for j in leg}
        if not legs & set(self.representation.joints):
            return None
        return FootPlanter(self.representation.skeleton, self.fps)

    def to_bvh(self, sample: np.ndarray, plant=True) -> BVH:
        """(frames, D) sample -> full-skeleton BVH at self.fps (unmodelled joints at rest).
        Where the model moves the legs their contacts are held (gesture/feet.py): `plant` True
        for a whole take, False not, or a FootPlanter carried from the take's earlier frames."""
        s = np.asarray(sample)
        if s.ndim == 3 and s.shape[0] == 1:
            s = s[0]
        bvh = self.representation.decode(s, self.fps, root_position=self.root_position)
        planter = self.foot_planter() if plant is True else plant or None
        if planter is not None:
            bvh.motion = planter(bvh.motion)
        return bvh
