"""`t2b inspect FILE`: describe a BVH, an audio file or a release artifact."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from text2behaviour.core.errors import InputError

__all__ = ["describe_file", "format_description"]

_AUDIO = {".wav", ".flac", ".ogg", ".aiff", ".aif"}


def describe_file(path: str | os.PathLike) -> dict[str, Any]:
    """JSON-able description of a .bvh, audio or .safetensors file."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: file not found")
    suf = p.suffix.lower()
    if suf == ".bvh":
        from text2behaviour.gesture.bvh import read_bvh

        b = read_bvh(p)
        sk = b.skeleton
        joints = [
            {"name": n, "parent": sk.names[sk.parents[j]] if sk.parents[j] >= 0 else None,
             "channels": len(sk.channels[j]), "rotation_order": sk.rotation_order(j),
             "offset": [round(float(x), 6) for x in sk.offsets[j]]}
            for j, n in enumerate(sk.names) if not sk.end_site[j]
        ]
        orders = sorted({j["rotation_order"] for j in joints if j["rotation_order"]})
        return {"type": "bvh", "path": str(p), "joints": len(joints), "end_sites": int(sum(sk.end_site)),
                "channels": sk.n_channels, "rotation_orders": orders, "fps": b.fps, "frames": b.n_frames,
                "duration_s": b.duration, "root": sk.names[0], "hierarchy": joints}
    if suf in _AUDIO:
        from text2behaviour.core.audio import audio_info

        info = audio_info(p)
        return {"type": "audio", **info, "path": str(p)}
    if suf == ".safetensors":
        from text2behaviour.core.artifacts import artifact_step, read_artifact_metadata

        meta = read_artifact_metadata(p)
        d: dict[str, Any] = {"type": "artifact", "path": str(p), "kind": meta["kind"], "name": meta.get("name"),
                             "format_version": meta["format_version"], "package_version": meta["package_version"],
                             "size_mb": round(p.stat().st_size / 1e6, 3), "config": meta["config"]}
        avg = meta.get("averaged_steps")  # `t2b export --average`: shown only when it is a list of steps
        if isinstance(avg, list) and avg and all(isinstance(x, int) and not isinstance(x, bool) for x in avg):
            d["averaged_steps"] = avg
        if meta["kind"] == "gesture":  # shown as stored; a hostile file may hold any JSON type here
            d.update(fps=meta.get("fps"), style_names=_names(_field(meta, "style", "names")),
                     joints=_names(_field(meta, "representation", "joints")),
                     root=_field(meta, "representation", "root"), step=artifact_step(meta),
                     style_calibration=_names(_field(meta, "style_calibration", "names")),
                     style_temperature_factors=_field(meta, "style_calibration", "temperature") is not None,
                     style_controls=_style_controls(meta), speech_timing=_timing(meta))
        elif meta["kind"] == "tts":
            h, n = _field(meta, "griffinlim", "harmonics"), _field(meta, "griffinlim", "n_iter")
            d.update(voice=meta.get("voice") if isinstance(meta.get("voice"), str) else None,
                     griffinlim_harmonics=h if isinstance(h, bool) else False,
                     griffinlim_iterations=n if isinstance(n, int) and not isinstance(n, bool) else None,
                     refiner={k: _field(meta, "refiner", k) for k in ("channels", "blocks", "steps", "times")}
                     if isinstance(meta.get("refiner"), dict) else None)
        return d
    raise InputError(f"{p}: cannot inspect {suf or 'extension-less'} files (expected .bvh, audio or .safetensors)")


_SHOWN_Q = (0.1, 0.5, 0.9)


def _timing(meta: dict) -> dict[str, Any] | None:
    """The speech timing's control, gain, lead, sigma, center and voicing (0 when not stored: an
    artifact fitted before it) as stored (numbers only), or None."""
    t = meta.get("speech_timing")
    if not isinstance(t, dict):
        return None
    keep = {k: t.get(k) for k in ("control", "gain", "lead", "sigma", "center")}
    keep["voicing"] = t.get("voicing", 0.0)
    ok = isinstance(keep["control"], str) and all(isinstance(keep[k], (int, float)) and not isinstance(keep[k], bool)
                                                   for k in ("gain", "lead", "sigma", "center", "voicing"))
    return keep if ok else None


def _style_controls(meta: dict) -> list[dict[str, Any]] | None:
    """Per style control: its physical units and training range (what `--style-units physical`
    accepts; values beyond are clamped), the physical values at quantiles 0.1 / 0.5 / 0.9, and
    the calibration map (requested quantile -> conditioning quantile u, temperature factor),
    whole and at those quantiles. None when the artifact's style tables cannot be read."""
    from text2behaviour.core.errors import T2BError
    from text2behaviour.gesture.calibration import StyleCalibration
    from text2behaviour.gesture.style import UNITS, StyleQuantiles

    try:
        quantiles = StyleQuantiles.from_dict(_field(meta, "style", "quantiles"))
        cal = meta.get("style_calibration")
        cal = StyleCalibration.from_dict(cal) if cal is not None else None
        out = []
        for i, name in enumerate(quantiles.names):
            row = quantiles.values[i]
            c: dict[str, Any] = {
                "name": name, "units": UNITS.get(name, "the training data's units"),
                "physical_range": [round(float(row.min()), 4), round(float(row.max()), 4)],
                "physical_at": {f"{q:g}": round(float(quantiles.to_physical(name, q)), 4) for q in _SHOWN_Q},
                "calibration": None}
            if cal is not None and name in cal.names:
                j = cal.names.index(name)
                c["calibration"] = {
                    "levels": [round(float(x), 4) for x in cal.levels],
                    "inputs": [round(float(x), 4) for x in cal.inputs[j]],
                    "temperature": None if cal.temperature is None
                    else [round(float(x), 4) for x in cal.temperature[j]],
                    "input_at": {f"{q:g}": round(float(cal.apply(name, q)), 4) for q in _SHOWN_Q},
                    "temperature_at": {f"{q:g}": round(float(cal.temperature_factor(name, q)), 4) for q in _SHOWN_Q}}
            out.append(c)
        return out
    except (T2BError, TypeError, ValueError, KeyError, AttributeError, IndexError):
        return None  # a damaged or hostile table: inspect still describes the rest


def _format_controls(controls: list[dict[str, Any]]) -> list[str]:
    lines = ["  style controls: the training range (what --style-units physical takes; clamped beyond it), then at",
             "  quantiles 0.1/0.5/0.9 the physical value, the calibration map's conditioning u and temperature factor:"]
    for c in controls:
        lo, hi = c["physical_range"]
        at = "/".join(f"{v:.3g}" for v in c["physical_at"].values())
        cal = c.get("calibration")
        if cal is None:
            shown = "no map (u = q)"
        else:
            shown = "u " + "/".join(f"{v:.2f}" for v in cal["input_at"].values())
            if cal["temperature"] is not None:
                shown += ", temperature x" + "/".join(f"{v:.2g}" for v in cal["temperature_at"].values())
        lines.append(f"    {c['name']:<9} {lo:.3g} .. {hi:.3g} {c['units']}; {at}; {shown}")
    return lines


def _field(meta: dict, table: str, key: str) -> Any:
    t = meta.get(table)
    return t.get(key) if isinstance(t, dict) else None


def _names(v: Any) -> list[str] | None:
    return [str(x) for x in v] if isinstance(v, list) else None


def format_description(d: dict[str, Any]) -> str:
    """Human-readable lines for describe_file's dict."""
    if d["type"] == "bvh":
        lines = [f"{d['path']}: BVH, {d['joints']} joints (+{d['end_sites']} end sites), {d['channels']} channels",
                 f"  {d['frames']} frames at {d['fps']:.4g} fps = {d['duration_s']:.3f} s",
                 f"  rotation orders: {', '.join(d['rotation_orders']) or '-'}; root {d['root']}"]
        for j in d["hierarchy"]:
            lines.append(f"    {j['name']:<24} parent {j['parent'] or '-':<20} {j['channels']} ch  "
                         f"{j['rotation_order'] or ''}")
        return "\n".join(lines)
    if d["type"] == "artifact":
        head = f"{d['path']}: {d['kind']} artifact '{d.get('name')}', {d['size_mb']} MB, package {d['package_version']}"
        extra = []
        if d["kind"] == "tts":
            on = "on" if d.get("griffinlim_harmonics") else "off"
            iters = d.get("griffinlim_iterations") or "the default"
            r = d.get("refiner")
            refiner = (f"{r['channels']} channels x {r['blocks']} blocks, {r['steps']} step"
                       + ("" if r["steps"] == 1 else "s") if r else "none")
            if r and isinstance(r.get("times"), list):
                refiner += " at flow times " + ", ".join(f"{t:g}" for t in r["times"])
            extra = [f"  voice {d.get('voice') or '-'}; griffinlim harmonics: {on}, iterations: {iters}",
                     f"  mel refiner: {refiner}"]
        if d["kind"] == "gesture":
            styles = ", ".join(d.get("style_names") or []) or "-"
            cal = ", ".join(d.get("style_calibration") or []) or "none (identity)"
            if d.get("style_temperature_factors"):
                cal += " (with temperature factors)"
            t = d.get("speech_timing")
            timing = (f"{t['control']} moved by the speech, gain {t['gain']:g}, lead {t['lead']:g} frames, "
                      f"smoothing {t['sigma']:g} frames"
                      + (f", voiced frames only (voicing {t['voicing']:g})" if t["voicing"] else "") if t else "none")
            extra = [f"  fps {d.get('fps')}, styles {styles}, root {d.get('root')}",
                     f"  style calibration map: {cal}",
                     f"  speech timing: {timing}",
                     *_format_controls(d.get("style_controls") or []),
                     f"  joints: {', '.join(d.get('joints') or [])}"]
        if d.get("averaged_steps"):
            a = d["averaged_steps"]
            extra.append(f"  weights: the mean of {len(a)} checkpoints, steps {a[0]}-{a[-1]}")
        return "\n".join([head, *extra])
    skip = {"type", "path"}
    return f"{d['path']}: audio, " + ", ".join(f"{k} {v}" for k, v in d.items() if k not in skip)
