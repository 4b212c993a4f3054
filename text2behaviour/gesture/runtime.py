"""MoGlow sampling in numpy: the default gesture engine on the CPU (no torch import).

    rt = MoGlowRuntime.from_artifact(art, cfg)   # art = load_artifact(path, "gesture", numpy=True)
    s = rt.sampler(n)                            # n samples; previous poses and GRU state carried
    x = s.run(z, windows, style)                 # z (n, T, D), windows (T, W, C), style (T, S) | None

The computation of `MoGlow.step` frame by frame (gesture/model.py, gesture/flows.py: condition,
then for each flow step in reverse the GRU coupling, the inverse 1x1 and ActNorm), for
single-layer GRU couplings (the shipped configuration; others run on torch). Prepared at load:
the inverse 1x1 times exp(-logs) as one matrix, the coupling's output rows ordered shifts then
scales with the +2 in the bias, every step's GRU input weights for the condition side by side.
What does not depend on the sampled poses is computed for a block of frames in one product
before the frame loop: the control and style part of the condition embedding and the style
skip's share of every coupling's GRU input. Per frame, the eight GRUs' recurrent products are one
stacked product (they depend on the previous frame's states only), and the loop runs on buffers
allocated once per call, every step an in-place ufunc or matmul with out= (~22 numpy calls per
flow step); the r, z gates' and the coupling scales' weights are halved at load (exact in
float32), so each sigmoid starts at its tanh. tests/unit/test_gesture_runtime.py holds it to
MoGlow.step within float32 rounding (shipped and tiny random models).
"""

from __future__ import annotations

import numpy as np

from text2behaviour.core.artifacts import Artifact
from text2behaviour.core.numpy_nn import Weights, linear
from text2behaviour.gesture.configs import MoGlowConfig

__all__ = ["MoGlowRuntime", "RuntimeSampler", "supported"]

BLOCK = 256  # frames whose pose-independent products are computed together (bounded memory)


def supported(cfg: MoGlowConfig) -> bool:
    """Whether this runtime runs the config (single-layer GRU couplings)."""
    return cfg.single_gru


class MoGlowRuntime:
    """A MoGlow's sampling weights, prepared for numpy."""

    numpy = True  # GestureModel and MotionStream test this to pick the numpy path

    def __init__(self, cfg: MoGlowConfig, w: Weights) -> None:
        if not supported(cfg):
            raise ValueError("the numpy gesture engine runs single-layer GRU couplings only")
        c = self.cfg = cfg
        d, hid, k = c.pose_dim, c.hidden, c.n_steps
        self.d1 = d // 2
        pd, wc, s = c.prev_poses * d, c.control_window * c.control_dim, c.style_dim
        self.pd = pd
        raw = pd + wc + s
        self.embed = c.cond_embed > 0
        skip = bool(c.style_skip and s and self.embed)
        cond_dim = (c.cond_embed + (s if skip else 0)) if self.embed else raw
        steps, w_cond = [], []
        for i in range(k):
            p = f"steps.{i}"
            logs = w(f"{p}.actnorm.logs", d).astype(np.float64)
            bias = w(f"{p}.actnorm.bias", d)
            w(f"{p}.actnorm.initialised")
            inv_t = np.linalg.inv(self._invconv_weight(w, f"{p}.invconv", d)).T
            mix = (inv_t * np.exp(-logs)[None, :]).astype(np.float32)
            q = f"{p}.coupling.rnn"
            w_ih = w(f"{q}.weight_ih_l0", 3 * hid, self.d1 + cond_dim)
            w_out, b_out = linear(w, f"{p}.coupling.out", hid, 2 * (d - self.d1))
            order = np.r_[0 : 2 * (d - self.d1) : 2, 1 : 2 * (d - self.d1) : 2]  # shifts, then scales
            b_out = b_out[order] + np.r_[np.zeros(d - self.d1), np.full(d - self.d1, 2.0)].astype(np.float32)
            steps.append((np.ascontiguousarray(w_ih[:, : self.d1].T), np.ascontiguousarray(w(f"{q}.weight_hh_l0",
                          3 * hid, hid).T), w(f"{q}.bias_hh_l0", 3 * hid), np.ascontiguousarray(w_out[:, order]),
                          b_out, mix, bias))
            w_cond.append((w_ih[:, self.d1 :], w(f"{q}.bias_ih_l0", 3 * hid)))
        # sigmoid(x) = (1 + tanh(x / 2)) / 2: every term of the r, z gates' and the scales' pre-activations
        # is halved here, which is exact in float32 (a power of two), so the frame loop starts at the tanh
        half = np.r_[np.full(2 * hid, 0.5), np.ones(hid)].astype(np.float32)
        half_out = np.r_[np.ones(d - self.d1), np.full(d - self.d1, 0.5)].astype(np.float32)
        self.w_hh = np.stack([s[1] * half for s in steps])  # (K, H, 3H): one product for all steps' h
        self.b_hh = np.stack([s[2] * half for s in steps])[:, None]  # (K, 1, 3H)
        self.steps = [(w_z * half, self.w_hh[i], self.b_hh[i, 0], w_out * half_out, b_out * half_out, mix, bias)
                      for i, (w_z, _, _, w_out, b_out, mix, bias) in enumerate(steps)]
        gi_w = np.concatenate([a for a, _ in w_cond], axis=0).T * np.tile(half, k)  # (cond_dim, K * 3H)
        self.gi_b = np.concatenate([b for _, b in w_cond]) * np.tile(half, k)
        if self.embed:
            we, self.emb_b = linear(w, "embed.0", raw, c.cond_embed)  # (raw, E)
            self.emb_prev, self.emb_static = we[:pd], we[pd:]
            self.gi_dyn = np.ascontiguousarray(gi_w[: c.cond_embed])
            self.gi_static = np.ascontiguousarray(gi_w[c.cond_embed :]) if skip else None  # the style skip
        else:  # the raw condition feeds the couplings: poses dynamic, control and style static
            self.gi_dyn, self.gi_static = np.ascontiguousarray(gi_w[:pd]), np.ascontiguousarray(gi_w[pd:])
        w.finish(ignore=("num_batches_tracked", "perm", "sign_s", "lower_mask", "eye"))

    @staticmethod
    def _invconv_weight(w: Weights, p: str, d: int) -> np.ndarray:
        """InvConv1x1.weight() in float64: P (L * mask + I) (U * mask^T + diag(sign * exp(log_s)))."""
        perm, sign = w(f"{p}.perm", d, d).astype(np.float64), w(f"{p}.sign_s", d).astype(np.float64)
        mask = np.tril(np.ones((d, d)), -1)
        lower = w(f"{p}.lower", d, d) * mask + np.eye(d)
        upper = w(f"{p}.upper", d, d) * mask.T + np.diag(sign * np.exp(w(f"{p}.log_s", d).astype(np.float64)))
        return perm @ lower @ upper

    @classmethod
    def from_artifact(cls, art: Artifact, cfg: MoGlowConfig) -> MoGlowRuntime:
        return cls(cfg, Weights(art, "gesture model"))

    @classmethod
    def from_state_dict(cls, state: dict, cfg: MoGlowConfig, name: str = "<state dict>") -> MoGlowRuntime:
        """From a torch state dict (tensors or arrays): e.g. a model in memory, for tests."""
        return cls(cfg, Weights.from_state_dict(state, "gesture", "gesture model", name))

    def sampler(self, n: int) -> RuntimeSampler:
        return RuntimeSampler(self, n)


class RuntimeSampler:
    """n samples streamed frame by frame; previous poses (zero: the mean pose) and GRU state
    (zero) carried between `run` calls, so consecutive calls equal one call on all frames."""

    def __init__(self, rt: MoGlowRuntime, n: int) -> None:
        c = rt.cfg
        self.rt, self.n = rt, int(n)
        self.prev = np.zeros((self.n, rt.pd), np.float32)  # oldest pose first
        self.hs = np.zeros((c.n_steps, self.n, c.hidden), np.float32)  # every step's GRU state
        self.h = list(self.hs)  # views, updated in place

    def _static(self, windows: np.ndarray, style: np.ndarray | None) -> tuple[np.ndarray | None, np.ndarray]:
        """Per frame of a block: the embedding's control + style pre-activation (T, E) (None
        without an embedding) and every coupling's pose-independent GRU input (T, K * 3H)."""
        rt, t = self.rt, windows.shape[0]
        flat = windows.reshape(t, -1).astype(np.float32, copy=False)
        if style is not None:
            flat = np.concatenate([flat, style.reshape(t, -1).astype(np.float32, copy=False)], axis=1)
        gi = np.broadcast_to(rt.gi_b, (t, rt.gi_b.size))
        if not rt.embed:
            return None, gi + flat @ rt.gi_static
        if rt.gi_static is not None:
            gi = gi + style.reshape(t, -1).astype(np.float32) @ rt.gi_static
        return flat @ rt.emb_static + rt.emb_b, gi

    def run(self, z: np.ndarray, windows: np.ndarray, style: np.ndarray | None = None) -> np.ndarray:
        """z (n, T, D) latents, windows (T, W, C) control windows, style (T, S) (when the model
        has style inputs) -> (n, T, D) float32 poses (normalised features)."""
        rt, c = self.rt, self.rt.cfg
        if c.style_dim and style is None:
            raise ValueError(f"this model needs {c.style_dim} style value(s) per frame")
        t_all, n, k, hid = windows.shape[0], self.n, c.n_steps, c.hidden
        g3, d1, d, pd = 3 * hid, rt.d1, c.pose_dim, rt.pd
        d2 = d - d1
        z = np.asarray(z, np.float32)
        # every buffer of the frame loop allocated once, with the views each step uses
        hist = np.empty((n, pd + t_all * d), np.float32)  # previous poses, then every frame's pose
        hist[:, :pd] = self.prev
        gh = np.empty((k, n, g3), np.float32)
        gi_all = np.empty((n, k * g3), np.float32)
        e = np.empty((n, c.cond_embed), np.float32)
        gi = np.empty((n, g3), np.float32)
        xs = [(x, x[:, :d1], x[:, d1:]) for x in (np.empty((n, d), np.float32), np.empty((n, d), np.float32))]
        o = np.empty((n, 2 * d2), np.float32)
        rz, nn, o_shift, o_scale = gi[:, : 2 * hid], np.empty((n, hid), np.float32), o[:, :d2], o[:, d2:]
        r_gate, z_gate, gi_n = rz[:, :hid], rz[:, hid:], gi[:, 2 * hid :]
        plan = [(w_z, gi_all[:, i * g3 : (i + 1) * g3], gh[i, :, : 2 * hid], gh[i, :, 2 * hid :], self.h[i],
                 w_out, b_out, mix, bias) for i, (w_z, _, _, w_out, b_out, mix, bias) in enumerate(rt.steps)][::-1]
        tiny, half = np.float32(1e-6), np.float32(0.5)
        for b0 in range(0, t_all, BLOCK):
            b1 = min(b0 + BLOCK, t_all)
            emb, gi_static = self._static(windows[b0:b1], None if style is None else style[b0:b1])
            for t in range(b1 - b0):
                prev = hist[:, (b0 + t) * d : (b0 + t) * d + pd]
                if rt.embed:
                    np.matmul(prev, rt.emb_prev, out=e)
                    e += emb[t]
                    np.tanh(e, out=e)
                    np.matmul(e, rt.gi_dyn, out=gi_all)
                else:
                    np.matmul(prev, rt.gi_dyn, out=gi_all)
                gi_all += gi_static[t]
                np.matmul(self.hs, rt.w_hh, out=gh)  # the GRU's recurrent products, all steps at once
                gh += rt.b_hh
                (x, z1, z2), nxt = xs
                x[...] = z[:, b0 + t]
                for w_z, gi_i, gh_rz, gh_n, h, w_out, b_out, mix, bias in plan:
                    np.matmul(z1, w_z, out=gi)
                    gi += gi_i
                    rz += gh_rz  # halved: rz is (r, z) * 2 - 1 after the tanh
                    np.tanh(rz, out=rz)
                    rz += 1
                    rz *= half
                    np.multiply(r_gate, gh_n, out=nn)
                    nn += gi_n
                    np.tanh(nn, out=nn)
                    h -= nn  # h' = n + z (h - n), in the state's buffer
                    h *= z_gate
                    h += nn
                    np.matmul(h, w_out, out=o)
                    o += b_out
                    np.tanh(o_scale, out=o_scale)  # halved: the coupling's scale is sigmoid + 1e-6
                    o_scale += 1
                    o_scale *= half
                    o_scale += tiny
                    np.divide(z2, o_scale, out=z2)  # x becomes the coupling's output (z1, (z2 / scale) - shift)
                    z2 -= o_shift
                    np.matmul(x, mix, out=nxt[0])
                    (x, z1, z2), nxt = nxt, (x, z1, z2)
                    x -= bias
                hist[:, pd + (b0 + t) * d : pd + (b0 + t + 1) * d] = x
        self.prev = hist[:, t_all * d :].copy()
        return np.ascontiguousarray(hist[:, pd:].reshape(n, t_all, d))
