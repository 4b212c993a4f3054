"""The adversarial corpus: one row per hostile input, run through the CLI in-process.

Every row must end with its expected exit code and, when it fails, exactly one line
`error: ...` naming the input (never exit 70, never a traceback). Placeholders in argv:
{tmp} (the case's folder), {models} (tiny real models), {shipped} (the shipped models).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from . import hostile as H


@dataclass
class Case:
    id: str
    argv: list[str]
    codes: tuple[int, ...] = (2,)
    message: str | None = None  # must appear in the error line (or the output on success)
    setup: Callable[[Path, Path], None] | None = None  # (tmp, models)
    env: dict[str, str] = field(default_factory=dict)
    check: Callable[[Path], None] | None = None  # extra assertions on the case folder


CASES: list[Case] = []


def add(*a, **kw) -> None:
    CASES.append(Case(*a, **kw))


def write(name: str, content: str | bytes) -> Callable[[Path, Path], None]:
    def setup(tmp: Path, models: Path) -> None:
        p = tmp / name
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)

    return setup


SYNTH = ["synth", "-o", "{tmp}/out", "--models", "{models}", "--no-video"]

# ---------------------------------------------------------------- option values, checked up front
for flag, vals in {
    "--seed": ["-5", "-1", str(2**32), str(2**64), str(10**30)],
    "--samples": ["0", "-1", "65", "1000000000"],
    "--temperature": ["1e30", "-1", "nan", "inf", "-inf", "5.01"],
    "--pace": ["0", "-1", "100", "nan", "inf", "0.1"],
}.items():
    for v in vals:
        add(f"synth{flag}={v}", [*SYNTH, "hello", flag, v], (2,), flag)
for v in ["-5", str(2**40)]:
    add(f"tts--seed={v}", ["tts", "hello", "-o", "{tmp}/a.wav", "--models", "{models}", "--seed", v], (2,), "--seed")
for v in ["0", "nan", "9"]:
    add(f"tts--pace={v}", ["tts", "hello", "-o", "{tmp}/a.wav", "--models", "{models}", "--pace", v], (2,), "--pace")
for flag, v in [("--seed", "-3"), ("--samples", "0"), ("--temperature", "1e30"), ("--temperature", "nan")]:
    add(
        f"gesture{flag}={v}",
        ["gesture", "{tmp}/a.wav", "-o", "{tmp}/g", "--models", "{models}", flag, v, "--no-video"],
        (2,),
        flag,
        setup=lambda t, m: H.wav(t / "a.wav"),
    )
add("seed+samples-overflow", [*SYNTH, "hi", "--seed", str(2**32 - 1), "--samples", "2"], (2,), "--seed")
for flag, v in [
    ("--breaths", "sometimes"),
    ("--fillers", "ALL"),
    ("--style-units", "metres"),
    ("--breaths", ""),
    ("--vocoder", "wavenet"),
]:
    add(f"synth{flag}={v or 'empty'}", [*SYNTH, "hello", flag, v], (2,), flag)

# ---------------------------------------------------------------- output names
for i, n in enumerate(
    ["utt\n", "../up", "a/b", "", ".hidden", "-dash", "x" * 121, "naïve", "a b", "con:1", "utt\r", "\x00"]
):
    add(f"name-{i}", [*SYNTH, "hello", "--name", n], (2,), "output name")

# ---------------------------------------------------------------- style
for i, st in enumerate(
    [
        "wiggle=0.5",
        "height=high",
        "height",
        "height=nan",
        "height=inf",
        "height=1e309",
        "height=0.5,height=0.6",
        "height=1.5",
        "height=-0.1",
        "=0.5",
        "speed=0.2,,bogus=1",
    ]
):
    add(f"style-{i}", [*SYNTH, "hello", "--style", st], (2,), "style")
add("style-physical-unknown", [*SYNTH, "hello", "--style", "wiggle=3", "--style-units", "physical"], (2,), "wiggle")
for i, (content, msg) in enumerate(
    [
        ("", "no rows"),
        ("height\n0.5\n", "'time' column"),
        ("time\n0\n1\n", "no control columns"),
        ("time,height\n0,x\n", "not a number"),
        ("time,height\n1,0.5\n0,0.6\n", "increase"),
        ("time,wiggle\n0,0.5\n1,0.6\n", "wiggle"),
        (b"time,height\n0,\xff\xfe\n", "CSV"),
    ]
):
    add(f"style-curve-{i}", [*SYNTH, "hello", "--style-curve", "{tmp}/c.csv"], (2,), msg, setup=write("c.csv", content))
add("style-curve-missing", [*SYNTH, "hello", "--style-curve", "{tmp}/none.csv"], (2,), "not found")

# ---------------------------------------------------------------- text sources and sizes
add("text-empty", [*SYNTH, "   "], (2,), "text is empty")
add("text-file-missing", [*SYNTH, "--text-file", "{tmp}/no.txt"], (2,), "not found")
add("text-file-folder", [*SYNTH, "--text-file", "{tmp}"], (2,), "not found")
add(
    "text-file-binary",
    [*SYNTH, "--text-file", "{tmp}/t.txt"],
    (2,),
    "not UTF-8",
    setup=write("t.txt", b"\xff\xfe\x00h"),
)
add("text-file-empty", [*SYNTH, "--text-file", "{tmp}/t.txt"], (2,), "text is empty", setup=write("t.txt", ""))
add("text-and-file", [*SYNTH, "hi", "--text-file", "{tmp}/t.txt"], (2,), "not both", setup=write("t.txt", "x"))
add("text-over-limit", [*SYNTH, "word " * 30], (2,), "T2B_MAX_TEXT_CHARS", env={"T2B_MAX_TEXT_CHARS": "100"})
add("text-limit-env-bad", [*SYNTH, "hi"], (2,), "T2B_MAX_TEXT_CHARS", env={"T2B_MAX_TEXT_CHARS": "-4"})
add("text-only-emoji", [*SYNTH, "\U0001f600\U0001f600"], (2,), "nothing to read")
add("text-only-punct", [*SYNTH, "?!..."], (2,), "nothing to read")
for i, t in enumerate(["[pause=99]", "[pause=-1]", "[pause=abc]", "[breath=2]", "[pause=1e309]", "[pause=nan]"]):
    add(f"markup-{i}", [*SYNTH, f"hello {t} there"], (2,), "markup")
# the front end on its own (`t2b text`): hostile but readable text works and stays one command
for i, t in enumerate(
    [
        "7" * 5000,
        "$" + "9" * 4400,
        "1," * 3000,
        "x" * 5000,
        "a-" * 2000,
        "www." * 800,
        "UM UH ERM",
        "\x00\x01\x07 bell",
        "\u202e\u200b hidden",
        "e\u0301" * 500,
        "12:99 13/45/2020",
        "-" * 3000,
        "[pause] " * 300,
        "9" * 20 + "th",
        "1e309",
        "\ufffd" * 10,
    ]
):
    add(f"text-cmd-{i}", ["text", "--json", "--", t], (0, 2))
add("text-cmd-caps-fillers", ["text", "UM, UH, yes", "--json"], (0,), '"[um]"')
add("text-cmd-bad-mode", ["text", "hi", "--breaths", "lots"], (2,), "breaths")

# ---------------------------------------------------------------- model folders and model files
add("models-missing-dir", [*SYNTH, "hello", "--models", "{tmp}/nowhere"], (2,), "models folder not found")
add("models-missing-dir-models-cmd", ["models", "--models", "{tmp}/nowhere"], (2,), "not found")
add("models-is-a-file", [*SYNTH, "hello", "--models", "{tmp}/f"], (2,), "must be a folder", setup=write("f", "x"))
add(
    "models-empty-dir",
    ["synth", "hi", "-o", "{tmp}/o", "--models", "{tmp}/m", "--no-video"],
    (0, 3),
    setup=lambda t, m: (t / "m").mkdir(),
)
add(
    "vocoder-not-artifact",
    [*SYNTH, "hello", "--vocoder", "{tmp}/v.safetensors"],
    (3,),
    "v.safetensors",
    setup=write("v.safetensors", "not a model"),
)
add("vocoder-missing-path", [*SYNTH, "hello", "--vocoder", "{tmp}/none.safetensors"], (2,), "--vocoder")


def _hostile_tts(name: str, kind: str, fn, msg: str | None = None) -> None:
    """A hostile tts artifact in its own folder: synth exit 3 naming the file; models lists it; inspect never 70."""

    def setup(tmp: Path, models: Path) -> None:
        (tmp / "m").mkdir()
        src = models / ("tts-tiny.safetensors" if kind == "tts" else "gesture-tiny.safetensors")
        dst = tmp / "m" / f"{kind}-bad.safetensors"
        fn(src, dst)
        if kind == "tts":
            (tmp / "m" / "gesture-tiny.safetensors").symlink_to(models / "gesture-tiny.safetensors")
        else:
            (tmp / "m" / "tts-tiny.safetensors").symlink_to(models / "tts-tiny.safetensors")

    add(
        f"artifact-{kind}-{name}",
        ["synth", "hi", "-o", "{tmp}/o", "--models", "{tmp}/m", "--no-video"],
        (3,),
        msg or f"{kind}-bad.safetensors",
        setup=setup,
    )
    add(
        f"artifact-{kind}-{name}-models",
        ["models", "--models", "{tmp}/m"],
        (0,),
        f"{kind}-bad.safetensors",
        setup=setup,
    )
    add(
        f"artifact-{kind}-{name}-inspect",
        ["inspect", f"{{tmp}}/m/{kind}-bad.safetensors", "--json"],
        (0, 3),
        setup=setup,
    )


def raw(b: bytes):
    return lambda s, d: d.write_bytes(b)


def meta(f):
    return lambda s, d: H.mutate_meta(s, d, f)


def header(f):
    return lambda s, d: H.mutate_header(s, d, f)


def setk(path: str, value):
    def f(m):
        node = m
        keys = path.split(".")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value

    return f


def delk(key: str):
    return lambda m: m.pop(key)


def hdr_set(field_: str, value):
    def f(h):
        h[H.first_tensor(h)][field_] = value

    return f


def huge_header_len(s: Path, d: Path) -> None:
    d.write_bytes((2**62).to_bytes(8, "little") + b"{}")


def truncate_half(s: Path, d: Path) -> None:
    b = s.read_bytes()
    d.write_bytes(b[: len(b) // 2])


for name, fn in {
    "empty": raw(b""),
    "seven-bytes": raw(b"\x01" * 7),
    "huge-header-len": huge_header_len,
    "garbage-header": raw(b"\x10\x00\x00\x00\x00\x00\x00\x00" + b"\xff" * 16),
    "header-list": lambda s, d: H.write_raw(d, [], b""),
    "header-string": lambda s, d: H.write_raw(d, "x", b""),
    "header-number": lambda s, d: H.write_raw(d, 5, b""),
    "header-deep": lambda s, d: H.write_raw(d, None, b"", b"[" * 5000 + b"]" * 5000),
    "metadata-list": header(lambda h: h.__setitem__("__metadata__", [1])),
    "metadata-missing": header(lambda h: h.pop("__metadata__")),
    "t2b-number": header(lambda h: h["__metadata__"].__setitem__("t2b", 5)),
    "t2b-bad-json": header(lambda h: h["__metadata__"].__setitem__("t2b", "{not json")),
    "t2b-deep": header(lambda h: h["__metadata__"].__setitem__("t2b", "[" * 5000 + "]" * 5000)),
    "meta-list": lambda s, d: H.mutate_meta(s, d, lambda m: [m], replace=True),
    "meta-no-config": meta(delk("config")),
    "config-string": meta(setk("config", "big")),
    "config-list": meta(setk("config", [1, 2])),
    "kind-number": meta(setk("kind", 7)),
    "version-string": meta(setk("format_version", "1")),
    "version-99": meta(setk("format_version", 99)),
    "tensor-no-offsets": header(lambda h: h[H.first_tensor(h)].pop("data_offsets")),
    "tensor-not-dict": header(lambda h: h.__setitem__(H.first_tensor(h), [1, 2])),
    "tensor-dtype": header(hdr_set("dtype", "F128")),
    "tensor-shape-neg": header(hdr_set("shape", [-1, 4])),
    "tensor-shape-str": header(hdr_set("shape", "big")),
    "tensor-shape-huge": header(hdr_set("shape", [10**12, 10**6])),
    "tensor-offsets-beyond": header(hdr_set("data_offsets", [0, 10**12])),
    "tensor-offsets-reversed": header(hdr_set("data_offsets", [8, 0])),
    "tensor-offsets-float": header(hdr_set("data_offsets", [0.0, 4.5])),
    "truncated": truncate_half,
    "tensor-missing": header(lambda h: h.pop(H.first_tensor(h))),
    "config-huge-int": None,
    "config-shape-mismatch": None,
    "config-unknown-key": meta(setk("config.wobble", 1)),
    "config-wrong-type": None,
    "folder": lambda s, d: d.mkdir(),
}.items():
    if fn is not None:
        _hostile_tts(name, "tts", fn)
        if name in ("meta-no-config", "tensor-shape-huge", "truncated", "metadata-missing", "kind-number"):
            _hostile_tts(name, "gesture", fn)

_hostile_tts("config-huge-int", "tts", meta(setk("config.embed_dim", 10**9)), "out of range")
_hostile_tts("config-shape-mismatch", "tts", meta(setk("config.embed_dim", 17)))
_hostile_tts("config-wrong-type", "tts", meta(setk("config.embed_dim", "big")))
_hostile_tts("config-arch", "tts", meta(setk("config.arch", "transformer")))
_hostile_tts("n-symbols", "tts", meta(lambda m: m["symbols"].pop()))
_hostile_tts("symbols-string", "tts", meta(setk("symbols", "abc")))
_hostile_tts("symbols-no-pad", "tts", meta(lambda m: m["symbols"].__setitem__(0, "q")))
_hostile_tts("symbols-missing", "tts", meta(delk("symbols")))
_hostile_tts("stats-short", "tts", meta(lambda m: m["stats"]["mel_mean"].pop()), "stats.mel_mean")
_hostile_tts("stats-nan", "tts", meta(lambda m: m["stats"]["mel_std"].__setitem__(3, float("nan"))), "stats.mel_std")
_hostile_tts("stats-zero-std", "tts", meta(lambda m: m["stats"].__setitem__("mel_std", [0.0] * 80)), "stats.mel_std")
_hostile_tts("stats-list", "tts", meta(setk("stats", [1, 2])))
_hostile_tts("melspec-nfft-huge", "tts", meta(setk("melspec.n_fft", 10**9)))
_hostile_tts("melspec-sr-zero", "tts", meta(setk("melspec.sample_rate", 0)))
_hostile_tts("melspec-string", "tts", meta(setk("melspec", "default")))
_hostile_tts("melspec-unknown", "tts", meta(setk("melspec.colour", "red")))
_hostile_tts("melspec-nmels", "tts", meta(setk("melspec.n_mels", 64)))
_hostile_tts("melspec-float-hop", "tts", meta(setk("melspec.hop_length", 256.5)))
_hostile_tts("frontend-list", "tts", meta(setk("frontend", [1])))
_hostile_tts("frontend-unknown", "tts", meta(setk("frontend.colour", 1)))
_hostile_tts(
    "kind-gesture",
    "tts",
    lambda s, d: d.write_bytes(s.parent.joinpath("gesture-tiny.safetensors").read_bytes()),
    "expected a 'tts' artifact",
)
for name, f in {
    "fps-zero": setk("fps", 0),
    "fps-nan": setk("fps", float("nan")),
    "fps-string": setk("fps", "20"),
    "fps-huge": setk("fps", 1e9),
    "skeleton-missing": delk("skeleton"),
    "skeleton-list": setk("skeleton", []),
    "pose-stats-short": lambda m: m["pose_stats"]["mean"].pop(),
    "style-list": setk("style", []),
    "style-names-number": setk("style.names", 4),
    "quantiles-missing": lambda m: m["style"].pop("quantiles"),
    "hidden-huge": setk("config.hidden", 10**8),
    "pose-dim": setk("config.pose_dim", 7),
    "control-stats-string": setk("control_stats", "x"),
    "rnn-unknown": setk("config.rnn", "tcn"),
}.items():
    _hostile_tts(name, "gesture", meta(f))

# ---------------------------------------------------------------- audio and motion inputs
add(
    "gesture-not-audio",
    ["gesture", "{tmp}/x.wav", "--models", "{models}", "-o", "{tmp}/g"],
    (2,),
    "x.wav",
    setup=write("x.wav", "not audio"),
)
add(
    "gesture-empty-audio",
    ["gesture", "{tmp}/e.wav", "--models", "{models}", "-o", "{tmp}/g"],
    (2,),
    "e.wav",
    setup=write("e.wav", b""),
)
add("gesture-missing-audio", ["gesture", "{tmp}/none.wav", "--models", "{models}", "-o", "{tmp}/g"], (2,), "none.wav")
add(
    "gesture-colon-name",
    ["gesture", "{tmp}/take1:final.wav", "--models", "{models}", "-o", "{tmp}/g"],
    (0,),
    setup=lambda t, m: H.wav(t / "take1:final.wav"),
    check=lambda t: (t / "g" / "take1_final.mp4").stat().st_size > 0 and (t / "g" / "take1_final.bvh").is_file(),
)
add(
    "gesture-nan-audio",
    ["gesture", "{tmp}/n.wav", "--models", "{models}", "-o", "{tmp}/g", "--no-video"],
    (0, 2),
    setup=lambda t, m: H.wav(t / "n.wav", value=float("nan"), subtype="FLOAT"),
)
add(
    "vocode-in-place",
    ["vocode", "{tmp}/a.wav", "-o", "{tmp}/a.wav"],
    (2,),
    "overwrite the input",
    setup=lambda t, m: H.wav(t / "a.wav"),
)
add(
    "vocode-in-place-via-dots",
    ["vocode", "{tmp}/a.wav", "-o", "{tmp}/./a.wav"],
    (2,),
    "overwrite",
    setup=lambda t, m: H.wav(t / "a.wav"),
)
add(
    "vocode-three-hours",
    ["vocode", "{tmp}/long.wav", "-o", "{tmp}/b.wav"],
    (2,),
    "more than the 3600 s",
    setup=lambda t, m: H.long_wav_header(t / "long.wav", 3 * 3600),
)
add(
    "vocode-iters-huge",
    ["vocode", "{tmp}/a.wav", "-o", "{tmp}/b.wav", "--iters", "100000000"],
    (2,),
    "--iters",
    setup=lambda t, m: H.wav(t / "a.wav"),
)
add(
    "vocode-iters-float",
    ["vocode", "{tmp}/a.wav", "-o", "{tmp}/b.wav", "--iters", "1e8"],
    (2,),
    "--iters",
    setup=lambda t, m: H.wav(t / "a.wav"),
)
add(
    "vocode-iters-negative",
    ["vocode", "{tmp}/a.wav", "-o", "{tmp}/b.wav", "--iters", "-1"],
    (2,),
    "--iters",
    setup=lambda t, m: H.wav(t / "a.wav"),
)
add(
    "vocode-not-wav-out",
    ["vocode", "{tmp}/a.wav", "-o", "{tmp}/b.mp3"],
    (2,),
    ".wav",
    setup=lambda t, m: H.wav(t / "a.wav"),
)
add(
    "vocode-tiny",
    ["vocode", "{tmp}/a.wav", "-o", "{tmp}/b.wav"],
    (2,),
    "too short",
    setup=lambda t, m: H.wav(t / "a.wav", seconds=0.001),
)
for i, (ft, msg) in enumerate(
    [
        ("1e-320", "frame time"),
        ("0", "frame time"),
        ("-1", "frame time"),
        ("nan", "frame time"),
        ("inf", "frame time"),
        ("1e9", "frame time"),
        ("abc", "frame time"),
    ]
):
    add(f"bvh-frametime-{i}", ["inspect", "{tmp}/m.bvh", "--json"], (2,), msg, setup=write("m.bvh", H.bvh_text(ft)))
    add(
        f"render-frametime-{i}",
        ["render", "{tmp}/m.bvh", "-o", "{tmp}/m.mp4"],
        (2,),
        msg,
        setup=write("m.bvh", H.bvh_text(ft)),
    )
for i, (text, msg) in enumerate(
    [
        (H.bvh_text(frames=5, rows=2), "m.bvh"),
        ("garbage", "m.bvh"),
        ("", "m.bvh"),
        (H.bvh_text().replace("MOTION", "MOTON"), "m.bvh"),
        (H.bvh_text().replace("Frames: 3", "Frames: -3"), "frame count"),
        (H.bvh_text().replace("CHANNELS 3", "CHANNELS 300"), "m.bvh"),
        (b"\xff\xfe" + H.bvh_text().encode(), "m.bvh"),
    ]
):
    add(f"bvh-broken-{i}", ["inspect", "{tmp}/m.bvh"], (2,), msg, setup=write("m.bvh", text))
add(
    "bvh-deep-hierarchy",
    ["inspect", "{tmp}/m.bvh"],
    (0, 2),
    setup=write("m.bvh", "HIERARCHY\nROOT a\n" + "{\nJOINT b\n" * 3000),
)
add(
    "render-colon-audio",
    ["render", "{tmp}/m.bvh", "--audio", "{tmp}/take1:final.wav", "-o", "{tmp}/r.mp4"],
    (0,),
    setup=lambda t, m: (write("m.bvh", H.bvh_text(frames=20))(t, m), H.wav(t / "take1:final.wav")),
    check=lambda t: (t / "r.mp4").stat().st_size > 1000,
)
add(
    "render-concat-audio",
    ["render", "{tmp}/m.bvh", "--audio", "{tmp}/concat:a.wav|b.wav", "-o", "{tmp}/r.mp4"],
    (0,),
    setup=lambda t, m: (write("m.bvh", H.bvh_text(frames=20))(t, m), H.wav(t / "concat:a.wav|b.wav")),
)
add("render-not-mp4", ["render", "{tmp}/m.bvh", "-o", "{tmp}/r.avi"], (2,), ".mp4", setup=write("m.bvh", H.bvh_text()))
add("inspect-unknown-suffix", ["inspect", "{tmp}/x.doc"], (2,), "cannot inspect", setup=write("x.doc", "x"))
add("inspect-missing", ["inspect", "{tmp}/x.bvh"], (2,), "not found")

# ---------------------------------------------------------------- configs
for i, (name, content, msg) in enumerate(
    [
        ("c.toml", b"\xff\xfe = 1", "not UTF-8"),
        ("c.json", "[" * 5000 + "]" * 5000, "config"),
        ("c.toml", "a" + ".a" * 1500 + " = 1", "config"),
        ("c.json", "[1, 2]", "must be a table"),
        ("c.toml", "fps = 0", "fps"),
        ("c.toml", "fps = inf", "finite"),
        ("c.toml", "fps = nan", "finite"),
        ("c.toml", "fps = 'fast'", "fps"),
        ("c.toml", "wobble = 1", "wobble"),
        ("c.toml", "fps = 1e9", "fps"),
    ]
):
    add(
        f"config-file-{i}",
        ["prepare", "gesture", "{tmp}/corpus", "-o", "{tmp}/p", "--config", f"{{tmp}}/{name}"],
        (2,),
        msg,
        setup=write(name, content),
    )
for i, (override, msg) in enumerate(
    [
        ("fps=0", "fps"),
        ("fps=inf", "finite"),
        ("fps=nan", "finite"),
        ("fps=-20", "fps"),
        ("control.past=x", "control.past"),
        ("nope.deep=1", "nope"),
        ("fps", "key.path=value"),
    ]
):
    add(f"config-set-{i}", ["prepare", "gesture", "{tmp}/corpus", "-o", "{tmp}/p", "--set", override], (2,), msg)
for i, v in enumerate(["0", "-1", "nan", "inf"]):
    add(
        f"evaluate-fps-{i}",
        ["evaluate", "gesture", "--ref", "{tmp}/r", "--sys", "{tmp}/s", "-o", "{tmp}/e", "--fps", v],
        (2,),
        "--fps",
        setup=lambda t, m: [(t / d).mkdir() for d in ("r", "s")],
    )
add(
    "evaluate-bin-width",
    ["evaluate", "gesture", "--ref", "{tmp}/r", "--sys", "{tmp}/s", "-o", "{tmp}/e", "--bin-width", "0"],
    (2,),
    "--bin-width",
    setup=lambda t, m: [(t / d).mkdir() for d in ("r", "s")],
)


# ---------------------------------------------------------------- batch files
def summary(tmp: Path) -> dict:
    return json.loads((tmp / "b" / "summary.json").read_text())


def failed_at(*lines: int, done: int = 0, name: str = "p"):
    def check(tmp: Path) -> None:
        s = summary(tmp)
        where = sorted(int(f["where"].rsplit(":", 1)[1]) for f in s["failed"])
        assert where == sorted(lines), s
        assert len(s["done"]) == done, s

    return check


BATCH = ["batch", "{tmp}/p.jsonl", "-o", "{tmp}/b", "--models", "{models}", "--no-video"]
J = json.dumps
for i, (lines, bad) in enumerate(
    [
        (["{not json", J({"text": "x", "seed": -1})], [1, 2]),
        (["[1, 2]", '"just a string"', "42"], [1, 2, 3]),
        ([J({"text": "x", "seed": 1e400})], [1]),  # json writes Infinity
        (
            [J({"text": "x", "samples": 1.5}), J({"text": "y", "seed": 2.0}), J({"text": "z", "samples": True})],
            [1, 2, 3],
        ),
        (
            [
                J({"text": "x", "temperature": 1e30}),
                J({"text": "y", "pace": 0}),
                J({"text": "z", "temperature": "hot"}),
            ],
            [1, 2, 3],
        ),
        ([J({"text": "x", "colour": "red"}), J({"id": "../x", "text": "y"}), J({"id": "a\n", "text": "y"})], [1, 2, 3]),
        ([J({"id": "a", "text": "x", "seed": -2}), J({"id": "a", "text": "y", "seed": -3})], [1, 2]),
        ([J({"text": ""}), J({"text": 5}), J({"id": [1], "text": "x"}), J({"text": None})], [1, 2, 3, 4]),
        (["[" * 5000 + "]" * 5000, J({"text": "x", "style": "nope=1", "seed": -1})], [1, 2]),
        ([J({"text": "x", "seed": str(2**70)}), J({"text": "x", "samples": 0})], [1, 2]),
    ]
):
    add(
        f"batch-jsonl-{i}",
        BATCH,
        (1,),
        "failed",
        setup=write("p.jsonl", "\n".join(lines) + "\n"),
        check=failed_at(*bad),
    )
add(
    "batch-one-bad-rest-done",
    BATCH,
    (1,),
    "failed",
    setup=write("p.jsonl", "\n".join(["{broken", J({"id": "ok", "text": "Hello, um, yes."})]) + "\n"),
    check=failed_at(1, done=1),
)
add(
    "batch-duplicate-id-second-fails",
    BATCH,
    (1,),
    "duplicate",
    setup=write("p.jsonl", "\n".join([J({"id": "a", "text": "Hi."}), J({"id": "a", "text": "Hi again."})]) + "\n"),
    check=failed_at(2, done=1),
)
add(
    "batch-csv-bom",
    ["batch", "{tmp}/p.csv", "-o", "{tmp}/b", "--models", "{models}", "--no-video"],
    (0,),
    setup=write("p.csv", "\ufeffid,text,seed\nx1,Hello there.,3\n".encode()),
    check=lambda t: summary(t)["done"] == ["x1"] and (t / "b" / "x1.wav").is_file(),
)
add(
    "batch-upper-TXT",
    ["batch", "{tmp}/P.TXT", "-o", "{tmp}/b", "--models", "{models}", "--no-video"],
    (0,),
    setup=write("P.TXT", "# comment\nHello there.\n"),
    check=lambda t: summary(t)["done"] == ["0001"],
)
add(
    "batch-csv-ragged",
    ["batch", "{tmp}/p.csv", "-o", "{tmp}/b", "--models", "{models}", "--no-video"],
    (1,),
    "failed",
    setup=write("p.csv", "id,text\na,Hi there,extra,cells\n"),
    check=failed_at(2),
)
add(
    "batch-csv-bad-seed",
    ["batch", "{tmp}/p.csv", "-o", "{tmp}/b", "--models", "{models}", "--no-video"],
    (1,),
    "failed",
    setup=write("p.csv", "id,text,seed,samples\na,Hi,1.5,1\nb,Hi,-4,1\nc,Hi,1,x\n"),
    check=failed_at(2, 3, 4),
)
add(
    "batch-csv-no-text",
    ["batch", "{tmp}/p.csv", "-o", "{tmp}/b", "--models", "{models}"],
    (2,),
    "'text' column",
    setup=write("p.csv", "id,words\na,Hi\n"),
)
add("batch-empty", BATCH, (2,), "no prompts", setup=write("p.jsonl", "\n\n"))
add("batch-binary", BATCH, (2,), "not UTF-8", setup=write("p.jsonl", b"\xff\xfe\x00"))
add("batch-missing", BATCH, (2,), "not found")
add(
    "batch-suffix",
    ["batch", "{tmp}/p.doc", "-o", "{tmp}/b", "--models", "{models}"],
    (2,),
    ".txt, .jsonl or .csv",
    setup=write("p.doc", "hi"),
)
add(
    "batch-models-missing",
    ["batch", "{tmp}/p.jsonl", "-o", "{tmp}/b", "--models", "{tmp}/none"],
    (2,),
    "not found",
    setup=write("p.jsonl", J({"text": "hi"})),
)

# ---------------------------------------------------------------- misc CLI behaviour
add("debug-keeps-exit-code", ["--debug", *SYNTH, "hi", "--seed", "-1"], (2,), "--seed")
add(
    "debug-artifact-exit-3",
    ["--debug", "synth", "hi", "-o", "{tmp}/o", "--models", "{tmp}/m"],
    (3,),
    "bad.safetensors",
    setup=lambda t, m: (
        (t / "m").mkdir(),
        (t / "m" / "tts-bad.safetensors").write_bytes(b"1234567"),
        (t / "m" / "gesture-tiny.safetensors").symlink_to(m / "gesture-tiny.safetensors"),
    ),
)
add(
    "info-bad-t2b-models",
    ["info"],
    (0,),
    "bad.safetensors",
    env={"T2B_MODELS": "{tmp}/m"},
    setup=lambda t, m: ((t / "m").mkdir(), (t / "m" / "tts-bad.safetensors").write_bytes(b"\x00" * 20)),
)
add(
    "models-bad-t2b-models",
    ["models"],
    (0,),
    "bad.safetensors",
    env={"T2B_MODELS": "{tmp}/m"},
    setup=lambda t, m: ((t / "m").mkdir(), (t / "m" / "gesture-bad.safetensors").write_bytes(b"\x00" * 20)),
)
add("export-missing", ["export", "{tmp}/none.pt", "-o", "{tmp}/x.safetensors"], (3,), "none.pt")
add(
    "export-garbage",
    ["export", "{tmp}/c.pt", "-o", "{tmp}/x.safetensors"],
    (3,),
    "c.pt",
    setup=write("c.pt", "garbage"),
)
add(
    "export-wrong-suffix", ["export", "{tmp}/c.pt", "-o", "{tmp}/x.bin"], (2,), ".safetensors", setup=write("c.pt", "x")
)
add(
    "works-caps-fillers",
    [*SYNTH, "UM, I think, UH, yes.", "--name", "caps"],
    (0,),
    check=lambda t: (
        sum(k["kind"] == "filler" for k in json.loads((t / "out" / "caps.json").read_text())["tokens"]) == 2
    ),
)
add(
    "works-long-digits",
    [*SYNTH, "Call " + "5" * 40 + " now.", "--name", "digits"],
    (0,),
    check=lambda t: (t / "out" / "digits.bvh").is_file(),
)

# issue 33 classes, one module each
from . import cases_batch, cases_outputs  # noqa: E402,F401
