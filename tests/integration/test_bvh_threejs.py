"""Our BVH read by three.js' BVHLoader under node (the most common web client): it must put
every joint where our forward kinematics does, and the shipped model's feet on the floor.
Skipped, with the reason, without node/npm; three comes from the npm registry once into a cache
folder ($T2B_NPM_CACHE, default ~/.cache/text2behaviour)."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from text2behaviour.gesture.bvh import format_bvh, parse_bvh

THREE = "0.187.0"
SCRIPT = """
import { readFileSync } from 'node:fs';
import { AnimationMixer, Vector3 } from 'three';
import { BVHLoader } from 'three/addons/loaders/BVHLoader.js';
const text = readFileSync(process.argv[2], 'utf8');
const frameTime = Number(/Frame Time:\\s*(\\S+)/.exec(text)[1]);
const { skeleton, clip } = new BVHLoader().parse(text);
const root = skeleton.bones[0];
const mixer = new AnimationMixer(root);
mixer.clipAction(clip).play();
const frames = JSON.parse(process.argv[3]);
const positions = frames.map((f) => {
  mixer.setTime(f * frameTime);
  root.updateMatrixWorld(true);
  return skeleton.bones.map((b) => b.getWorldPosition(new Vector3()).toArray());
});
console.log(JSON.stringify({ names: skeleton.bones.map((b) => b.name), positions }));
"""

pytestmark = pytest.mark.skipif(not (shutil.which("node") and shutil.which("npm")),
                                reason="node and npm are not installed (make sysdeps installs them)")


@pytest.fixture(scope="module")
def three_dir():
    root = Path(os.environ.get("T2B_NPM_CACHE", Path.home() / ".cache" / "text2behaviour")) / f"three-{THREE}"
    if not (root / "node_modules" / "three" / "package.json").is_file():
        root.mkdir(parents=True, exist_ok=True)
        r = subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--silent", "--prefix", str(root),
                            f"three@{THREE}"], capture_output=True, text=True, timeout=300)
        if r.returncode != 0:
            pytest.skip(f"npm could not install three@{THREE}: {r.stderr.strip()[-300:]}")
    (root / "bvh_positions.mjs").write_text(SCRIPT)
    return root


def _threejs_positions(three_dir, bvh_path, frames):
    r = subprocess.run(["node", str(three_dir / "bvh_positions.mjs"), str(bvh_path), json.dumps(frames)],
                       capture_output=True, text=True, timeout=120, cwd=three_dir)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(r.stdout)
    return d["names"], np.asarray(d["positions"])


def test_shipped_model_bvh_stands_on_the_floor_in_threejs(three_dir, tmp_path):
    from text2behaviour.gesture.inference import GestureModel
    from text2behaviour.pipeline.synthesizer import find_model

    g = GestureModel.from_artifact(find_model("gesture"))
    sr = 16000
    t = np.arange(3 * sr) / sr
    wav = (0.1 * np.sin(2 * np.pi * 140 * t) * (0.5 + 0.5 * np.sin(2 * np.pi * 2 * t))).astype(np.float32)
    bvh = g.to_bvh(g.sample(wav, sr, seed=0, temperature=0.8)[0])
    path = tmp_path / "utt.bvh"
    path.write_text(format_bvh(bvh))
    assert "ROOT" in path.read_text() and "\tOFFSET 0.000000 0.000000 0.000000\n\tCHANNELS 6" in path.read_text()
    frames = [0, 17, bvh.n_frames - 1]
    names, three = _threejs_positions(three_dir, path, frames)
    ours = parse_bvh(path.read_text()).positions()[frames]
    assert len(names) == ours.shape[1]
    height = float(np.ptp(ours[0, :, 1]))
    # three.js places every joint where we do (file precision: 6 decimals)
    assert np.abs(three - ours).max() < 1e-4 * height
    # and the feet are on the floor (y = 0 up), not ~1 m above it as with OFFSET 0 95 0
    lowest = three[:, :, 1].min(axis=1)
    assert np.all(np.abs(lowest) < 0.05 * height), (lowest, height)
