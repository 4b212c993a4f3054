import pytest
import torch

from text2behaviour.vocoder.discriminators import MultiPeriodDiscriminator, MultiScaleDiscriminator
from text2behaviour.vocoder.hifigan import PRESETS, HiFiGANConfig, HiFiGANGenerator
from text2behaviour.vocoder.losses import (
    MultiResolutionSTFTLoss,
    discriminator_loss,
    feature_matching_loss,
    generator_adversarial_loss,
)

# Published generator sizes (HiFi-GAN paper, Table 1), in millions of parameters.
PUBLISHED_M = {"v1": 13.92, "v2": 0.92, "v3": 1.46}


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_shapes_and_sizes(name):
    torch.manual_seed(0)
    cfg = HiFiGANConfig.preset(name)
    g = HiFiGANGenerator(cfg).eval()
    assert cfg.hop_length == 256
    g.remove_weight_norm()
    n = sum(p.numel() for p in g.parameters()) / 1e6
    assert n == pytest.approx(PUBLISHED_M[name], rel=0.02)
    with torch.no_grad():
        for frames in (1, 7):
            y = g(torch.randn(2, 80, frames) - 4)
            assert y.shape == (2, 1, frames * 256)
            assert y.abs().max() <= 1.0


def test_weight_norm_removal_keeps_output_and_plain_keys():
    torch.manual_seed(0)
    cfg = HiFiGANConfig(upsample_rates=[4, 4], upsample_kernel_sizes=[8, 8], upsample_initial_channel=32,
                        resblock_kernel_sizes=[3, 5], resblock_dilation_sizes=[[1, 3], [1, 3]], n_mels=16)
    g = HiFiGANGenerator(cfg)
    with torch.no_grad():  # also under no_grad the folded weights must stay Parameters
        for p in g.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    mel = torch.randn(1, 16, 9)
    y = g(mel)
    assert any("parametrizations" in k for k in g.state_dict())
    with torch.no_grad():
        g.remove_weight_norm()
    assert not any("parametrizations" in k for k in g.state_dict())
    assert all(isinstance(m.weight, torch.nn.Parameter) for m in g._convs())
    assert torch.allclose(g(mel), y, atol=1e-6)
    plain = HiFiGANGenerator(cfg, weight_norm=False)
    plain.load_state_dict(g.state_dict())
    assert torch.equal(plain(mel), g(mel))


@pytest.mark.parametrize(
    "bad",
    [dict(upsample_rates=[8, 8], upsample_kernel_sizes=[16]), dict(upsample_kernel_sizes=[15, 16, 4, 4]),
     dict(resblock="3")],
)
def test_bad_generator_configs(bad):
    with pytest.raises(ValueError):
        HiFiGANConfig(**bad)
    with pytest.raises(ValueError, match="preset"):
        HiFiGANConfig.preset("v9")


@pytest.mark.parametrize("length", [1000, 1024, 1031])
def test_discriminators_shapes(length):
    torch.manual_seed(0)
    mpd = MultiPeriodDiscriminator([2, 3, 5], width=4)
    msd = MultiScaleDiscriminator(scales=2, width=16)
    y = torch.randn(2, 1, length) * 0.1
    with torch.no_grad():  # shapes and loss values only
        outs, feats = mpd(y)
    assert len(outs) == 3 and all(o.shape[0] == 2 for o in outs) and all(len(f) == 6 for f in feats)
    outs2, feats2 = msd(y)
    assert len(outs2) == 2 and all(len(f) == 8 for f in feats2)
    # the adversarial losses are non-negative and zero at the ideal points
    ones = [torch.ones_like(o) for o in outs]
    zeros = [torch.zeros_like(o) for o in outs]
    assert float(discriminator_loss(ones, zeros)) == 0.0
    assert float(generator_adversarial_loss(ones)) == 0.0
    assert float(feature_matching_loss(feats, feats)) == 0.0
    assert float(discriminator_loss(outs, outs)) > 0


def test_multires_stft_loss_zero_on_equal_and_grows_with_noise():
    torch.manual_seed(0)
    loss = MultiResolutionSTFTLoss([[128, 32, 128], [256, 64, 256]])
    y = torch.sin(torch.arange(4096) * 0.05)[None]
    sc0, m0 = loss(y, y)
    assert float(sc0) == 0 and float(m0) == 0
    sc1, _ = loss(y + 0.01 * torch.randn_like(y), y)
    sc2, _ = loss(y + 0.1 * torch.randn_like(y), y)
    assert 0 < float(sc1) < float(sc2)
