"""Import rules of docs/ARCHITECTURE.md, read from the source with ast."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "text2behaviour"
COMPONENTS = ("tts", "vocoder", "gesture")
MODEL_FILES = ("model.py", "layers.py", "flows.py", "configs.py")
STDLIB = set(sys.stdlib_module_names)


def _modname(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[str, int, bool]]:
    """(absolute module imported, line, at module top level) for every import in `path`."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    mod = _modname(path)
    pkg_parts = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
    top_level = {id(n) for n in tree.body}
    # imports inside `if TYPE_CHECKING:` or try/except at top level count as top level
    for n in tree.body:
        if isinstance(n, (ast.If, ast.Try)):
            top_level |= {id(x) for x in ast.walk(n)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                out.append((a.name, node.lineno, id(node) in top_level))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg_parts[: len(pkg_parts) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.append((name, node.lineno, id(node) in top_level))
            if node.module is None or node.level:
                for a in node.names:  # `from . import layers`
                    out.append((f"{name}.{a.name}", node.lineno, id(node) in top_level))
    return out


def _files(sub: str = "") -> list[Path]:
    return sorted((PKG / sub).rglob("*.py")) if sub else sorted(PKG.rglob("*.py"))


def _project(name: str) -> bool:
    return name == "text2behaviour" or name.startswith("text2behaviour.")


def test_core_imports_only_third_party():
    bad = [
        f"{p.relative_to(ROOT)}:{line} imports {name}"
        for p in _files("core")
        for name, line, _ in _imports(p)
        if _project(name) and not name.startswith("text2behaviour.core")
    ]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("comp", COMPONENTS)
def test_components_import_only_core(comp):
    bad = []
    for p in _files(comp):
        for name, line, _ in _imports(p):
            if _project(name) and not (
                name.startswith(f"text2behaviour.{comp}") or name.startswith("text2behaviour.core")
            ):
                bad.append(f"{p.relative_to(ROOT)}:{line} imports {name}")
            if name.split(".")[0] == "recipes":
                bad.append(f"{p.relative_to(ROOT)}:{line} imports recipes")
    assert not bad, "\n".join(bad)


def test_evaluation_imports_components_and_only_pipeline_or_cli_import_it():
    allowed = ("text2behaviour.evaluation", "text2behaviour.core", "text2behaviour.gesture",
               "text2behaviour.tts", "text2behaviour.vocoder")
    bad = [
        f"{p.relative_to(ROOT)}:{line} imports {name}"
        for p in _files("evaluation")
        for name, line, _ in _imports(p)
        if _project(name) and not name.startswith(allowed)
    ]
    for p in _files():
        if p.parts[len(PKG.parts)] in ("evaluation", "pipeline", "cli"):
            continue
        bad += [f"{p.relative_to(ROOT)}:{line} imports {name}" for name, line, _ in _imports(p)
                if name.startswith("text2behaviour.evaluation")]
    assert not bad, "\n".join(bad)


def test_model_files_import_only_torch_and_their_layers():
    bad = []
    for p in _files():
        if p.name not in MODEL_FILES:
            continue
        own = _modname(p).rsplit(".", 1)[0]
        allowed_own = {f"{own}.{Path(f).stem}" for f in MODEL_FILES}
        for name, line, _ in _imports(p):
            root = name.split(".")[0]
            if root in ("torch", "__future__") or (root in STDLIB and root not in ("subprocess", "pickle")):
                continue
            if name in allowed_own or name == own:
                continue
            bad.append(f"{p.relative_to(ROOT)}:{line} imports {name}")
    assert not bad, "\n".join(bad)


def test_nothing_imports_cli_or_recipes():
    bad = []
    for p in _files():
        for name, line, _ in _imports(p):
            in_cli = p.parts[len(PKG.parts)] == "cli"
            if (name == "text2behaviour.cli" or name.startswith("text2behaviour.cli.")) and not in_cli:
                bad.append(f"{p.relative_to(ROOT)}:{line} imports the CLI")
            if name.split(".")[0] == "recipes":
                bad.append(f"{p.relative_to(ROOT)}:{line} imports recipes")
    assert not bad, "\n".join(bad)


def test_phonemizer_only_in_phonemize_module_and_lazily():
    allowed = PKG / "tts" / "text" / "phonemize.py"
    bad = []
    for p in _files():
        for name, line, top in _imports(p):
            if name.split(".")[0] != "phonemizer":
                continue
            if p != allowed:
                bad.append(f"{p.relative_to(ROOT)}:{line} imports phonemizer")
            elif top:
                bad.append(f"{p.relative_to(ROOT)}:{line} imports phonemizer at import time")
    assert not bad, "\n".join(bad)


def test_no_thread_settings_or_model_loads_at_import_time():
    forbidden = {"set_num_threads", "set_num_interop_threads", "manual_seed", "load_artifact", "EspeakBackend"}
    bad = []
    for p in _files():
        tree = ast.parse(p.read_text(encoding="utf-8"))
        for stmt in tree.body:
            if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                continue
            for node in ast.walk(stmt):
                if isinstance(node, ast.Call):
                    f = node.func
                    fname = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                    if fname in forbidden:
                        bad.append(f"{p.relative_to(ROOT)}:{node.lineno} calls {fname} at import time")
    assert not bad, "\n".join(bad)


def test_importing_everything_loads_no_phonemizer_and_cli_no_torch():
    mods = [_modname(p) for p in _files()]
    code = (
        "import importlib, sys\n"
        "import text2behaviour.cli\n"
        "assert 'torch' not in sys.modules, 'the CLI imports torch at import time'\n"
        f"for m in {mods!r}:\n"
        "    importlib.import_module(m)\n"
        "assert 'phonemizer' not in sys.modules, 'phonemizer imported at import time'\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]


def test_serve_imports_pipeline_and_core_and_nothing_but_the_cli_imports_serve():
    allowed = ("text2behaviour.serve", "text2behaviour.pipeline", "text2behaviour.core")
    bad = [
        f"{p.relative_to(ROOT)}:{line} imports {name}"
        for p in _files("serve")
        for name, line, _ in _imports(p)
        if _project(name) and name != "text2behaviour" and not name.startswith(allowed)
    ]
    for p in _files():
        if p.parts[len(PKG.parts)] in ("serve", "cli", "cli.py"):
            continue
        bad += [f"{p.relative_to(ROOT)}:{line} imports {name}" for name, line, _ in _imports(p)
                if name.startswith("text2behaviour.serve")]
    assert not bad, "\n".join(bad)


NUMPY_RUNTIME = ("core/numpy_nn.py", "core/spectral_numpy.py", "tts/runtime.py", "tts/configs.py", "tts/refiner.py",
                 "tts/chunks.py", "tts/join.py", "tts/visemes.py", "gesture/runtime.py", "gesture/configs.py")


def test_numpy_inference_modules_never_import_torch():
    """The default inference path (docs/ARCHITECTURE.md, "Engines") runs without torch."""
    bad = [f"{rel}:{line} imports {name}" for rel in NUMPY_RUNTIME
           for name, line, _ in _imports(PKG / rel) if name.split(".")[0] == "torch"]
    assert not bad, "\n".join(bad)
