"""`t2b serve` app on tiny real models: the API, its limits and the WebSocket stream."""

import json
import time

import numpy as np
import pytest
import soundfile as sf
from starlette.testclient import TestClient

from text2behaviour.gesture.bvh import parse_bvh
from text2behaviour.pipeline.synthesizer import Synthesizer
from text2behaviour.serve.app import create_app
from text2behaviour.serve.limits import ServeConfig

from .pipeline_models import build_models

TEXT = "Hello there, um, friend."


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    return Synthesizer.load(build_models(tmp_path_factory.mktemp("serve")))


@pytest.fixture(scope="module")
def client(synth, tmp_path_factory):
    cfg = ServeConfig(max_chars=200, max_body_bytes=2000, warmup=False, stream_lead_s=None, keep_results=3,
                      allow_hosts=("testserver",))  # the TestClient's Host
    with TestClient(create_app(synth, cfg, tmp_path_factory.mktemp("results"))) as c:
        yield c


def test_models_and_viewer(client):
    r = client.get("/api/models")
    assert r.status_code == 200
    d = r.json()
    assert d["style_names"] == ["height", "speed", "radius", "symmetry"] and d["fps"] == 20.0
    assert d["models"]["tts"]["path"].endswith("tts-tiny.safetensors") and d["limits"]["max_chars"] == 200
    page = client.get("/")
    assert page.status_code == 200 and "viewer.js" in page.text and "cdn" not in page.text.lower()
    js = client.get("/static/vendor/three.bundle.min.js")
    assert js.status_code == 200 and js.text.startswith("/* three.js") and "javascript" in js.headers["content-type"]


def test_synthesize_returns_gettable_synchronous_files(client):
    r = client.post("/api/synthesize", json={"text": TEXT, "style": {"height": 0.8}, "seed": 3, "temperature": 0.5})
    assert r.status_code == 200, r.text
    d = r.json()
    assert set(d) >= {"id", "duration_s", "wav_url", "bvh_url", "json_url", "tokens"}
    wav = client.get(d["wav_url"])
    bvh = client.get(d["bvh_url"])
    rec = client.get(d["json_url"]).json()
    assert wav.status_code == bvh.status_code == 200
    import io

    audio, sr = sf.read(io.BytesIO(wav.content))
    b = parse_bvh(bvh.text)
    assert abs(len(audio) / sr - d["duration_s"]) < 1e-6 and b.n_frames == round(d["duration_s"] * b.fps)
    assert rec["seeds"] == [3] and rec["style"]["values"] == {"height": 0.8}
    assert [t["kind"] for t in d["tokens"]].count("filler") == 1


@pytest.mark.parametrize("body, status, field", [
    ({"text": ""}, 422, "text"),
    ({"text": "x" * 201}, 413, "text"),
    ({"text": "hi", "style": {"loudness": 1}}, 422, "style"),
    ({"text": "hi", "temperature": -1}, 422, "temperature"),
    ({"text": "hi", "pace": 9}, 422, "pace"),
    ({"text": "hi", "seed": "x"}, 422, "seed"),
    ({"text": "hi", "breaths": "always"}, 422, "breaths"),
    ({"text": "hi", "speed": 2}, 422, "speed"),
    ([1, 2], 422, None),
])
def test_bad_requests_get_json_errors(client, body, status, field):
    r = client.post("/api/synthesize", json=body)
    assert r.status_code == status and r.json()["status"] == status and r.json().get("field") == field, r.text
    assert r.json()["error"]


def test_temperature_limit_and_default_are_the_clis(client):
    from text2behaviour.pipeline.options import DEFAULT_TEMPERATURE, MAX_TEMPERATURE

    limits = client.get("/api/models").json()["limits"]
    assert limits["max_temperature"] == MAX_TEMPERATURE and limits["default_temperature"] == DEFAULT_TEMPERATURE
    r = client.post("/api/synthesize", json={"text": "Hi.", "temperature": MAX_TEMPERATURE, "seed": 1})
    assert r.status_code == 200, r.text
    r = client.post("/api/synthesize", json={"text": "Hi.", "temperature": MAX_TEMPERATURE + 0.01})
    assert r.status_code == 422 and r.json()["field"] == "temperature"
    page = client.get("/").text  # the slider before /api/models answers
    assert f'max="{MAX_TEMPERATURE:g}"' in page and f'value="{DEFAULT_TEMPERATURE:g}"' in page


def test_body_limits_and_content_type(client):
    r = client.post("/api/synthesize", content=json.dumps({"text": "a " * 1500}),
                    headers={"content-type": "application/json"})
    assert r.status_code == 413 and "body" in r.json()["error"]
    r = client.post("/api/synthesize", content="{not json", headers={"content-type": "application/json"})
    assert r.status_code == 400 and "not valid JSON" in r.json()["error"]
    r = client.post("/api/synthesize", content="text=hi", headers={"content-type": "application/x-www-form-urlencoded"})
    assert r.status_code == 415


@pytest.mark.parametrize("path", ["/static/../app.py", "/static/%2e%2e/app.py", "/static/..%2fapp.py",
                                  "/static/vendor/../../limits.py", "/api/results/../../etc/passwd",
                                  "/api/results/0123456789abcdef0123456789abcdef/..%2f..%2fapp.py",
                                  "/static//etc/passwd"])
def test_files_cannot_escape_their_folder(client, path):
    r = client.get(path)
    assert r.status_code == 404 and "import" not in r.text and "root:" not in r.text


def test_queue_refuses_when_full(synth, tmp_path):
    import asyncio

    from text2behaviour.serve.limits import HTTPError, JobQueue

    async def main():
        q = JobQueue(workers=1, max_queue=1)
        gate = asyncio.Event()

        async def job():
            async with q.slot():
                await gate.wait()

        a = asyncio.create_task(job())
        await asyncio.sleep(0)
        b = asyncio.create_task(job())
        await asyncio.sleep(0)
        assert (q.running, q.waiting) == (1, 1)
        with pytest.raises(HTTPError) as e:
            async with q.slot():
                pass
        assert e.value.status == 429
        gate.set()
        await asyncio.gather(a, b)
        assert (q.running, q.waiting) == (0, 0)

    asyncio.run(main())


def _collect(ws, style_after=None):
    head = ws.receive_json()
    assert head["type"] == "start"
    audio, motion, events = [], [], []
    while True:
        m = ws.receive_json()
        events.append(m["type"])
        if m["type"] == "audio":
            pcm = np.frombuffer(ws.receive_bytes(), "<f4")
            assert m["start_sample"] == sum(map(len, audio)) and len(pcm) == m["n_samples"]
            audio.append(pcm)
        elif m["type"] == "motion":
            assert m["start_frame"] == sum(map(len, motion))
            motion.append(np.asarray(m["frames"]))
            if style_after is not None and len(motion) == 1:
                ws.send_json({"type": "style", "style": style_after})
        elif m["type"] in ("done", "error"):
            return head, np.concatenate(audio), np.concatenate(motion), m, events


def test_stream_is_in_order_gap_free_and_matches_its_files(client):
    with client.websocket_connect("/api/stream") as ws:
        ws.send_json({"type": "start", "text": "Hello there. [breath] How are you, my friend?", "seed": 2})
        head, audio, motion, done, events = _collect(ws)
    assert done["type"] == "done", done
    sr, fps = head["sample_rate"], head["fps"]
    assert events.index("audio") < events.index("motion")
    assert motion.shape == (round(len(audio) / sr * fps), head["channels"])
    assert done["n_frames"] == len(motion) and abs(done["duration_s"] - len(audio) / sr) < 1e-9
    assert 0 < done["timings"]["tts"] <= done["timings"]["vocoder"] <= done["timings"]["first_motion"]
    import io

    wav, _ = sf.read(io.BytesIO(client.get(done["wav_url"]).content), dtype="float32")
    b = parse_bvh(client.get(done["bvh_url"]).text)
    assert len(wav) == len(audio) and np.abs(wav - audio).max() < 1e-4  # 16-bit wav of the same samples
    assert np.abs(b.motion - motion).max() < 2e-4
    assert parse_bvh(head["bvh_header"]).skeleton.names == b.skeleton.names


def _duration_synth(synth):
    """The serve fixture's vocoder and gesture model behind an untrained tiny duration TTS."""
    import torch

    from text2behaviour.tts.inference import TTS
    from text2behaviour.tts.model import DurationTacotron, DurationTacotronConfig

    t = synth.tts
    torch.manual_seed(0)
    cfg = DurationTacotronConfig.preset("tiny", n_symbols=len(t.symbols), n_mels=t.config.n_mels)
    return Synthesizer(TTS.from_model(DurationTacotron(cfg).eval(), cfg, t.symbols, t.melspec), synth.vocoder,
                       synth.gesture_model)


@pytest.mark.parametrize("arch", ["attention", "durations"])
def test_streamed_audio_and_motion_equal_offline_work_on_the_same_mel(synth, arch):
    """No seams: the streamed audio is the whole mel vocoded at once (GriffinLimVocoder.generate_at_numpy);
    the streamed motion is GestureModel.sample of that audio with its defaults (smoothing included).
    A duration TTS decodes the first audio block's mel on its own first (TTS.first_frames)."""

    from text2behaviour.pipeline.options import SynthesisOptions
    from text2behaviour.pipeline.stream import BehaviourStream

    text = ("Hello there, how are you today, my good friend, and how is the family? [breath] "
            "I am fine, thank you. And you?")
    o = SynthesisOptions(seed=3, temperature=0.7, style={"height": 0.3}, pace=0.25 if arch == "durations" else 1.0)
    synth = _duration_synth(synth) if arch == "durations" else synth
    st = BehaviourStream(synth, text, o)
    head = synth.tts.first_frames(text, st.vocoder.first + st.vocoder.ctx, pace=o.pace, seed=3)
    assert (head is None) == (arch == "attention")
    kinds = [ev["type"] for ev in st]
    res = st.result
    assert kinds.count("audio") >= 3 and kinds.count("motion") >= 3  # several blocks, so several seams
    wav = synth.vocoder.generate_at_numpy(res.speech.mel, 0)  # the block vocoder's (numpy) engine
    assert len(res.speech.wav) == len(wav) and np.abs(res.speech.wav - wav).max() < 1e-4
    g = synth.gesture_model
    offline = g.sample(res.speech.wav, res.speech.sample_rate, style={"height": 0.3}, temperature=0.7, seed=3)
    assert res.motions.shape == offline.shape and np.abs(res.motions - offline).max() < 1e-4
    assert set(st.timings) == {"tts", "vocoder", "first_motion", "first_motion_cpu"}
    assert 0 < st.timings["tts"] <= st.timings["vocoder"] <= st.timings["first_motion"]


def test_stream_style_change_and_errors(client):
    text = "Hello there. [breath] How are you, my friend? I am fine."
    with client.websocket_connect("/api/stream") as ws:
        ws.send_json({"text": text, "seed": 1, "style": {"height": 0.1}})
        _, _, base, _, _ = _collect(ws)
    with client.websocket_connect("/api/stream") as ws:
        ws.send_json({"text": text, "seed": 1, "style": {"height": 0.1}})
        _, _, changed, done, _ = _collect(ws, style_after={"height": 0.95})
    rec = client.get(done["json_url"]).json()
    (change,) = rec["style"]["changes"]
    k = change["frame"]
    assert change["values"] == {"height": 0.95} and 0 < k < len(base)
    # the new style drives frames k on; the smoothing (4 frames each way) blends the 4 before
    r = 4
    assert np.abs(changed[: k - r] - base[: k - r]).max() < 1e-9
    assert np.abs(changed[k - r : k] - base[k - r : k]).max() > 0 and np.abs(changed[k:] - base[k:]).max() > 1e-3
    with client.websocket_connect("/api/stream") as ws:
        ws.send_json({"text": "hi", "temperature": "hot"})
        m = ws.receive_json()
        assert m["type"] == "error" and m["field"] == "temperature" and m["status"] == 422


def test_a_client_that_leaves_mid_stream_frees_its_worker(client):
    srv = client.app.state.server
    before = {d.name for d in srv.results.iterdir()}
    with client.websocket_connect("/api/stream") as ws:
        ws.send_json({"text": "Hello there. [breath] How are you, my friend? I am fine, thank you.", "seed": 4})
        assert ws.receive_json()["type"] == "start"
    for _ in range(200):  # the stream notices the cancel at its next chunk or motion block
        if srv.queue.running == 0:
            break
        time.sleep(0.05)
    assert srv.queue.running == 0 and srv.queue.waiting == 0
    assert {d.name for d in srv.results.iterdir()} == before  # cancelled: it wrote no result
    r = client.post("/api/synthesize", json={"text": "Hi."})
    assert r.status_code == 200


def test_a_stream_records_the_calibration_maps_temperature_factor(synth):
    """A streamed result names the factor of its starting style, and each mid-stream change its own."""
    import copy

    from text2behaviour.gesture.calibration import StyleCalibration
    from text2behaviour.gesture.inference import GestureModel
    from text2behaviour.gesture.meta import GestureMeta
    from text2behaviour.pipeline.options import SynthesisOptions
    from text2behaviour.pipeline.stream import BehaviourStream

    g = synth.gesture_model
    cal = StyleCalibration(["height"], [0.0, 0.5, 1.0], [[0.0, 0.5, 1.0]], temperature=[[1.0, 1.0, 0.5]])
    mapped = copy.copy(synth)
    mapped.gesture_model = GestureModel(g.model, GestureMeta.from_dict({**g.meta, "style_calibration": cal.to_dict()})
                                        .to_dict())
    text = "Hello there. [breath] How are you, my friend? I am fine, thank you."
    recs = []
    for start, change in ((1.0, 0.5), (0.5, 1.0)):
        st = BehaviourStream(mapped, text, SynthesisOptions(seed=1, style={"height": start}))
        for ev in st:
            if ev["type"] == "motion" and not st.changes:
                st.set_style({"height": change})
        assert st.result.synthesizer is mapped and st.result.style["changes"][0]["values"] == {"height": change}
        recs.append(st.result.style)
    assert recs[0]["temperature_factor"] == 0.5 and "temperature_factor" not in recs[0]["changes"][0]
    assert "temperature_factor" not in recs[1] and recs[1]["changes"][0]["temperature_factor"] == 0.5
