import pytest
import torch

from text2behaviour.gesture.flows import ActNorm, AffineCoupling, FlowStep, InvConv1x1
from text2behaviour.gesture.model import MoGlow, MoGlowConfig


def _randomise(module, scale=0.3):
    """Move every layer away from its identity initialisation (zero output layers, ActNorm)."""
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, AffineCoupling):
                m.out.weight.copy_(torch.randn(m.out.weight.shape, generator=g) * scale)
                m.out.bias.copy_(torch.randn(m.out.bias.shape, generator=g) * scale)
            if isinstance(m, ActNorm):
                m.bias.copy_(torch.randn(m.bias.shape, generator=g))
                m.logs.copy_(torch.randn(m.logs.shape, generator=g) * 0.3)
                m.initialised.fill_(1)
    return module


def _tiny(rnn="gru", **kw):
    torch.manual_seed(1)
    cfg = MoGlowConfig(pose_dim=kw.pop("pose_dim", 6), control_dim=3, style_dim=2, prev_poses=2, control_past=1,
                       control_future=2, n_steps=3, hidden=8, rnn=rnn, cond_embed=kw.pop("cond_embed", 5), **kw)
    return _randomise(MoGlow(cfg).double()).eval()


def _cond(model, B, T, g=None):
    c = model.cfg
    prev = torch.randn(B, T, c.prev_poses, c.pose_dim, generator=g, dtype=torch.float64)
    ctrl = torch.randn(B, T, c.control_window, c.control_dim, generator=g, dtype=torch.float64)
    style = torch.randn(B, T, c.style_dim, generator=g, dtype=torch.float64)
    return model.condition(prev, ctrl, style)


@pytest.mark.parametrize("rnn", ["gru", "lstm"])
@pytest.mark.parametrize("cond_embed", [0, 5])
def test_flow_is_invertible(rnn, cond_embed):
    model = _tiny(rnn, cond_embed=cond_embed).float()
    g = torch.Generator().manual_seed(2)
    x = torch.randn(4, 7, 6, generator=g) * 2
    cond = _cond(model.double(), 4, 7, g).float()
    model.float()
    z, logdet, state = model(x, cond)
    assert z.shape == x.shape and logdet.shape == (4, 7)
    assert (z - x).abs().max() > 0.1  # not the identity
    back, _ = model.reverse(z, cond)
    assert (back - x).abs().max() < 1e-4
    # streaming the reverse frame by frame with carried state gives the same poses
    st, outs = None, []
    for t in range(7):
        o, st = model.reverse(z[:, t : t + 1], cond[:, t : t + 1], st)
        outs.append(o)
    assert (torch.cat(outs, 1) - x).abs().max() < 1e-4
    # and the forward state after the sequence equals the streamed reverse state
    s_last = state[0][0] if rnn == "lstm" else state[0]
    s_str = st[0][0] if rnn == "lstm" else st[0]
    assert (s_last - s_str).abs().max() < 1e-5


@pytest.mark.parametrize("rnn", ["gru", "lstm"])
def test_logdet_matches_autograd_jacobian(rnn):
    model = _tiny(rnn, pose_dim=3)
    g = torch.Generator().manual_seed(3)
    T, D = 3, 3
    cond = _cond(model, 1, T, g)
    x = torch.randn(1, T, D, generator=g, dtype=torch.float64)

    def f(flat):
        return model(flat.reshape(1, T, D), cond)[0].reshape(-1)

    J = torch.autograd.functional.jacobian(f, x.reshape(-1))
    sign, ref = torch.linalg.slogdet(J)
    _, logdet, _ = model(x, cond)
    assert sign != 0
    assert abs(logdet.sum().item() - ref.item()) < 1e-8
    # the Jacobian is block lower-triangular in time: frame t never depends on later frames
    assert J[:D, D:].abs().max() == 0


@pytest.mark.parametrize("layer", ["actnorm", "invconv", "step"])
def test_layer_logdets(layer):
    torch.manual_seed(4)
    D = 4
    if layer == "actnorm":
        m = _randomise(ActNorm(D)).double()
        f = lambda v: m(v)[0]  # noqa: E731
        ld = lambda v: m(v)[1]  # noqa: E731
        inv = m.reverse
    elif layer == "invconv":
        m = InvConv1x1(D).double()
        with torch.no_grad():
            m.log_s.add_(0.3)
        f, ld, inv = (lambda v: m(v)[0]), (lambda v: m(v)[1]), m.reverse
    else:
        m = _randomise(FlowStep(D, 2, 5)).double().eval()
        c = torch.randn(1, 1, 2, dtype=torch.float64)
        f = lambda v: m(v.reshape(1, 1, D), c)[0].reshape(-1)  # noqa: E731
        ld = lambda v: m(v.reshape(1, 1, D), c)[1]  # noqa: E731
        inv = lambda z: m.reverse(z.reshape(1, 1, D), c)[0].reshape(-1)  # noqa: E731
    x = torch.randn(D, dtype=torch.float64)
    J = torch.autograd.functional.jacobian(f, x)
    assert abs(torch.linalg.slogdet(J)[1].item() - ld(x).sum().item()) < 1e-10
    assert (inv(f(x)) - x).abs().max() < 1e-10


def test_actnorm_data_init_and_buffer():
    a = ActNorm(3)
    a.train()
    x = torch.randn(50, 10, 3) * torch.tensor([1.0, 5.0, 0.1]) + torch.tensor([3.0, -1.0, 2.0])
    z, _ = a(x)
    flat = z.reshape(-1, 3)
    assert flat.mean(0).abs().max() < 1e-4 and (flat.std(0, unbiased=False) - 1).abs().max() < 1e-4
    assert "initialised" in a.state_dict() and int(a.initialised) == 1
    b = ActNorm(3)
    b.load_state_dict(a.state_dict())
    b.train()
    b(torch.randn(4, 2, 3))  # a loaded, initialised layer is not re-initialised
    assert torch.equal(b.bias, a.bias)


def test_student_t_prior_is_a_density():
    model = _tiny(prior="student_t", student_df=5.0)
    z = torch.linspace(-60, 60, 200001, dtype=torch.float64)[:, None, None].expand(-1, 1, 6)[:, :, :1]
    # per-dimension density integrates to 1 (check on one dimension via a one-dim model view)
    import math
    nu = 5.0
    c = math.lgamma((nu + 1) / 2) - math.lgamma(nu / 2) - 0.5 * math.log(nu * math.pi)
    dens = torch.exp(c - (nu + 1) / 2 * torch.log1p(z[:, 0, 0] ** 2 / nu))
    assert abs(float(torch.trapezoid(dens, z[:, 0, 0])) - 1) < 1e-3
    full = model.log_prior(torch.zeros(1, 1, 6, dtype=torch.float64))
    assert abs(float(full) - 6 * c) < 1e-12


def test_cached_inverse_follows_parameter_updates():
    torch.manual_seed(5)
    m = InvConv1x1(4).eval()
    z = torch.randn(3, 4)
    with torch.no_grad():
        a = m.reverse(z)
        m.log_s.add_(0.5)  # an optimiser step / load_state_dict changes the weights in place
        b = m.reverse(z)
        ref = z @ torch.linalg.inv(m.weight()).T
    assert (a - b).abs().max() > 1e-3 and (b - ref).abs().max() < 1e-6


def test_generate_inverts_teacher_forced_forward():
    """Streaming generation builds its condition from its own outputs exactly as training builds
    it from the data: feeding it the latents of a sequence gives the sequence back."""
    model = _tiny("gru")
    c = model.cfg
    g = torch.Generator().manual_seed(6)
    T, D, P = 12, c.pose_dim, c.prev_poses
    x = torch.randn(T, D, generator=g, dtype=torch.float64)
    padded = torch.cat([torch.zeros(P, D, dtype=torch.float64), x])
    prev = torch.stack([padded[t : t + P] for t in range(T)])  # (T, P, D): oldest first
    ctrl = torch.randn(T, c.control_window, c.control_dim, generator=g, dtype=torch.float64)
    style = torch.randn(T, c.style_dim, generator=g, dtype=torch.float64)
    with torch.no_grad():
        z, _, _ = model(x[None], model.condition(prev[None], ctrl[None], style[None]))
        out = model.generate(z.expand(2, -1, -1), ctrl, style)
    assert (out - x).abs().max() < 1e-9


def test_masked_nll_ignores_padding_after_the_clip():
    model = _tiny("lstm")
    g = torch.Generator().manual_seed(7)
    cond = _cond(model, 1, 9, g)
    x = torch.randn(1, 9, 6, generator=g, dtype=torch.float64)
    mask = (torch.arange(9) < 5).double()[None]
    padded = x.clone()
    padded[:, 5:] = 0.0
    ref = model.nll(x[:, :5], cond[:, :5])
    assert abs(model.nll(padded, cond, mask).item() - ref.item()) < 1e-12


def test_actnorm_compiles_without_a_graph_break_once_initialised_and_reinitialises_after_loading():
    import torch._dynamo as dynamo

    x = torch.randn(4, 5, 3, generator=torch.Generator().manual_seed(0)) * 2 + 1
    a = ActNorm(3)
    a.train()
    a(x)
    assert dynamo.explain(a)(x).graph_break_count == 0  # the buffer is no longer read per forward
    a.load_state_dict(ActNorm(3).state_dict())  # an uninitialised state: the next batch initialises again
    a(3 * x)
    assert torch.allclose(-a.bias.detach(), (3 * x).reshape(-1, 3).mean(0), atol=1e-5)
