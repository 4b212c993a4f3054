"""A tiny MoGlow trained for a few hundred steps on data where each style input strongly changes
the pose must follow each style input when sampled; the same check must fail when a model's
style inputs are cut (their weights zeroed), so the check can detect an ignored control."""

import copy

import pytest
import torch

from text2behaviour.gesture.model import MoGlow, MoGlowConfig

T, B = 24, 32


def _batch(g: torch.Generator):
    """style (B, T, 2) in {-1, 1} per sequence; pose dim 0 = 1.5 * style0 + noise, dims 2-3 =
    (1 + 0.8 * style1) * noise (style 1 sets the amplitude), dim 1 noise."""
    s = torch.randint(0, 2, (B, 1, 2), generator=g).float().mul(2).sub(1).expand(B, T, 2)
    n = torch.randn(B, T, 4, generator=g)
    x = torch.stack([1.5 * s[..., 0] + 0.3 * n[..., 0], 0.5 * n[..., 1],
                     (1 + 0.8 * s[..., 1]) * n[..., 2], (1 + 0.8 * s[..., 1]) * n[..., 3]], -1)
    prev = torch.cat([torch.zeros(B, 1, 4), x[:, :-1]], 1)[:, :, None]
    ctrl = torch.zeros(B, T, 3, 2)
    return x, prev, ctrl, s.contiguous()


def _train(style_skip: bool) -> MoGlow:
    torch.manual_seed(0)
    cfg = MoGlowConfig(pose_dim=4, control_dim=2, style_dim=2, prev_poses=1, control_past=1, control_future=1,
                       n_steps=2, hidden=16, cond_embed=16, pose_dropout=0.5, style_skip=style_skip)
    m = MoGlow(cfg)
    opt = torch.optim.Adam(m.parameters(), lr=1e-2)
    g = torch.Generator().manual_seed(1)
    for _ in range(300):
        x, prev, ctrl, s = _batch(g)
        loss = m.nll(x, m.condition(prev, ctrl, s, dropout=True, generator=g))
        opt.zero_grad()
        loss.backward()
        opt.step()
    return m.eval()


def _effects(m: MoGlow) -> tuple[float, float]:
    """(mean of dim 0 at style0 = +1 minus at -1, std of dims 2-3 at style1 = +1 over at -1)."""
    g = torch.Generator().manual_seed(5)
    z = torch.randn(64, 40, 4, generator=g) * 0.8
    ctrl = torch.zeros(40, 3, 2)

    def gen(s0: float, s1: float) -> torch.Tensor:
        return m.generate(z, ctrl, torch.tensor([[s0, s1]]).expand(40, 2))

    mean_gap = float(gen(1, 0)[..., 0].mean() - gen(-1, 0)[..., 0].mean())
    amp_ratio = float(gen(0, 1)[..., 2:].std() / gen(0, -1)[..., 2:].std())
    return mean_gap, amp_ratio


def _cut_style(m: MoGlow) -> None:
    """Zero every weight that reads the style inputs (embedding columns, skip columns)."""
    S = m.cfg.style_dim
    with torch.no_grad():
        m.embed[0].weight[:, -S:] = 0
        if m.skip:
            for st in m.steps:
                st.coupling.rnn.weight_ih_l0[:, -S:] = 0


@pytest.fixture(scope="module", params=[False, True], ids=["embedded", "skip"])
def trained(request):
    return _train(request.param)


def test_each_style_input_steers_the_samples(trained):
    gap, ratio = _effects(trained)
    assert gap > 1.5, f"style 0 moved dim 0 by {gap:.2f} (data: 3.0)"
    assert ratio > 2.5, f"style 1 scaled dims 2-3 by {ratio:.2f} (data: 9)"


def test_the_check_fails_when_the_style_is_ignored(trained):
    m = copy.deepcopy(trained)
    _cut_style(m)
    gap, ratio = _effects(m)
    assert abs(gap) < 1e-5 and abs(ratio - 1) < 1e-5, (gap, ratio)  # identical latents: identical samples


def test_skip_adds_the_style_to_the_condition():
    cfg = MoGlowConfig(pose_dim=4, control_dim=2, style_dim=3, prev_poses=1, control_past=0, control_future=0,
                       n_steps=1, hidden=8, cond_embed=5, style_skip=True)
    m = MoGlow(cfg)
    st = torch.randn(2, 3, 3)
    c = m.condition(torch.zeros(2, 3, 1, 4), torch.zeros(2, 3, 1, 2), st)
    assert c.shape == (2, 3, 8) and torch.equal(c[..., 5:], st)
    assert m.steps[0].coupling.rnn.input_size == 2 + 8
    old = MoGlow(MoGlowConfig(**{**cfg.__dict__, "style_skip": False}))
    assert old.condition(torch.zeros(2, 3, 1, 4), torch.zeros(2, 3, 1, 2), st).shape == (2, 3, 5)
