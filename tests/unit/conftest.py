"""Fixtures shared by the unit tests."""

import pytest
import torch

from text2behaviour.gesture.inference import GestureModel
from text2behaviour.gesture.model import MoGlow, MoGlowConfig
from text2behaviour.gesture.representation import MotionRepresentation, RepresentationConfig
from text2behaviour.gesture.synthetic import humanoid_skeleton


@pytest.fixture(scope="module")
def gm():
    """A tiny untrained MoGlow on the humanoid skeleton (27 control bands, 4 styles), built afresh
    per test module from seed 0."""
    sk = humanoid_skeleton()
    dim = MotionRepresentation(sk, RepresentationConfig()).dim
    torch.manual_seed(0)
    cfg = MoGlowConfig(pose_dim=dim, control_dim=27, style_dim=4, n_steps=2, hidden=16, cond_embed=16,
                       control_past=2, control_future=6, prev_poses=3)
    model = MoGlow(cfg)
    with torch.no_grad():  # away from the near-identity initialisation, so control and style matter
        for step in model.steps:
            step.coupling.out.weight.normal_(0, 0.05)
    return GestureModel.from_model(model, skeleton=sk, fps=20.0)
