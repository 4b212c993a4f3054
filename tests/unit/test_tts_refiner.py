"""The mel refiner (tts/refiner.py numpy runtime, tts/refiner_model.py torch module): the two
compute the same refinement, an untrained refiner is the identity, and an output frame depends
only on the frames within steps x reach of it."""

import numpy as np
import pytest
import torch

from text2behaviour.core.errors import ArtifactError
from text2behaviour.tts.refiner import RefinerConfig, RefinerRuntime
from text2behaviour.tts.refiner_model import MelRefiner, refine

CFG = RefinerConfig(n_mels=16, channels=8, blocks=4, steps=3)


def _trained_like(seed=0):
    torch.manual_seed(seed)
    net = MelRefiner(CFG).eval()
    torch.nn.init.normal_(net.outp.weight, std=0.3)  # zero at init (the identity): give it an effect
    torch.nn.init.normal_(net.outp.bias, std=0.1)
    return net


@pytest.mark.parametrize("frames", [1, 9, 57])
@pytest.mark.parametrize("steps", [1, 3])
def test_numpy_runtime_equals_the_torch_module(frames, steps):
    net = _trained_like()
    mel = torch.randn(1, CFG.n_mels, frames, generator=torch.Generator().manual_seed(frames))
    want = refine(net, mel, steps)[0].numpy()
    got = RefinerRuntime.from_state_dict(net.state_dict(), CFG).refine(mel[0].numpy(), steps)
    assert got.shape == (CFG.n_mels, frames) and got.dtype == np.float32
    np.testing.assert_allclose(got, want, atol=2e-5)
    assert np.abs(got - mel[0].numpy()).mean() > 1e-2  # it does change the mel


def test_an_untrained_refiner_is_the_identity():
    rt = RefinerRuntime.from_state_dict(MelRefiner(CFG).state_dict(), CFG)
    mel = np.random.default_rng(0).normal(size=(CFG.n_mels, 30)).astype(np.float32)
    np.testing.assert_allclose(rt.refine(mel), mel, atol=1e-6)


def test_an_output_frame_depends_only_on_the_frames_within_its_reach():
    rt = RefinerRuntime.from_state_dict(_trained_like(1).state_dict(), CFG)
    reach = CFG.steps * CFG.reach
    mel = np.random.default_rng(1).normal(size=(CFG.n_mels, 3 * reach)).astype(np.float32)
    base = rt.refine(mel)
    t = reach  # the frame whose reach ends at frame 2 * reach
    far, near = mel.copy(), mel.copy()
    far[:, t + reach + 1:] += 1.0
    near[:, t + CFG.reach] += 1.0  # within one step's reach (at the very edge: under float32 rounding)
    np.testing.assert_allclose(rt.refine(far)[:, t], base[:, t], atol=1e-6)
    assert np.abs(rt.refine(near)[:, t] - base[:, t]).max() > 1e-6
    # so a chunk refined with `reach` frames of context each side equals the whole mel's refinement there
    np.testing.assert_allclose(rt.refine(mel[:, : t + reach + 1])[:, t], base[:, t], atol=1e-6)


def test_weights_of_another_shape_or_extra_are_refused():
    state = _trained_like().state_dict()
    with pytest.raises(ArtifactError, match="inp.weight has shape"):
        RefinerRuntime.from_state_dict(state, RefinerConfig(n_mels=16, channels=12, blocks=4))
    with pytest.raises(ArtifactError, match="unexpected"):
        RefinerRuntime.from_state_dict({**state, "extra.weight": torch.zeros(2)}, CFG)
