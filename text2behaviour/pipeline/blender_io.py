"""The script `t2b convert` runs inside Blender (`blender -b --python blender_io.py -- ...`).

It is never imported by t2b itself (bpy exists only inside Blender); it only needs Blender's
bundled add-ons (io_anim_bvh, io_scene_gltf2, io_scene_fbx).

    convert IN.bvh OUT FORMAT      FORMAT: glb | gltf | fbx
    probe FILE FPS FRAME[,...]     print one line "T2B_PROBE {json}": frame range, fps and
                                   every bone's head in world space at the given frames (the
                                   scene runs at FPS before the import: glTF and FBX keep
                                   seconds, not frames)

Frame k of the BVH (k = 0, 1, ...) becomes Blender frame k, i.e. time k / fps in the export.

The BVH importer of Blender 3.4 (Debian bookworm) opens files with mode 'rU', which Python
3.11 rejects ("invalid mode: 'rU'"); `_shim_bvh_importer` gives that module an `open` that
drops the 'U' (universal newlines are the default in Python 3 anyway).
"""

from __future__ import annotations

import builtins
import json
import sys

PROBE = "T2B_PROBE "


def _numpy() -> None:
    """Debian's Blender 3.4 does not depend on python3-numpy, yet its glTF and FBX exporters
    import numpy: t2b passes a folder holding only its own numpy (same Python version)."""
    import os

    try:
        import numpy  # noqa: F401
    except ImportError:
        extra = os.environ.get("T2B_BLENDER_NUMPY")
        if extra:
            sys.path.append(extra)


def _shim_bvh_importer() -> None:
    from io_anim_bvh import import_bvh

    def _open(file, mode="r", *args, **kwargs):
        return builtins.open(file, mode.replace("U", ""), *args, **kwargs)

    import_bvh.open = _open  # module globals shadow builtins


def _empty_scene():
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def _import(path: str) -> None:
    import bpy

    low = path.lower()
    if low.endswith(".bvh"):
        _shim_bvh_importer()
        bpy.ops.import_anim.bvh(filepath=path, frame_start=1, update_scene_fps=True,
                                update_scene_duration=True, rotate_mode="NATIVE")
        for act in bpy.data.actions:  # the importer starts at frame 1 at the earliest: move to 0
            for fc in act.fcurves:
                for kp in fc.keyframe_points:
                    kp.co[0] -= 1
                    kp.handle_left[0] -= 1
                    kp.handle_right[0] -= 1
                fc.update()
    elif low.endswith((".glb", ".gltf")):
        bpy.ops.import_scene.gltf(filepath=path)
    elif low.endswith(".fbx"):
        bpy.ops.import_scene.fbx(filepath=path, anim_offset=0.0)
    else:
        raise SystemExit(f"t2b blender_io: cannot import {path}")


def _action_range():
    import bpy

    lo = hi = None
    for act in bpy.data.actions:
        a, b = act.frame_range
        lo = a if lo is None else min(lo, a)
        hi = b if hi is None else max(hi, b)
    return lo, hi


def convert(src: str, dst: str, fmt: str) -> None:
    import bpy

    scene = _empty_scene()
    _import(src)
    lo, hi = _action_range()
    if lo is not None:  # exactly the BVH's frames (the importer only ever extends the range)
        scene.frame_start, scene.frame_end = int(round(lo)), int(round(hi))
    if fmt in ("glb", "gltf"):
        bpy.ops.export_scene.gltf(filepath=dst, export_format="GLB" if fmt == "glb" else "GLTF_EMBEDDED",
                                  export_animations=True, export_frame_range=True, export_force_sampling=True,
                                  export_def_bones=False, export_current_frame=False)
    elif fmt == "fbx":
        bpy.ops.export_scene.fbx(filepath=dst, object_types={"ARMATURE"}, bake_anim=True, add_leaf_bones=False,
                                 bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False,
                                 bake_anim_simplify_factor=0.0)
    else:
        raise SystemExit(f"t2b blender_io: unknown format {fmt}")


def _set_fps(scene, fps: float) -> None:
    scene.render.fps = max(1, int(round(fps)))
    scene.render.fps_base = scene.render.fps / fps


def probe(path: str, fps: float, frames: list[int]) -> None:
    scene = _empty_scene()
    _set_fps(scene, fps)
    _import(path)
    lo, hi = _action_range()
    arms = [o for o in scene.objects if o.type == "ARMATURE"]
    out = {"frame_range": [lo, hi], "fps": scene.render.fps / scene.render.fps_base,
           "armatures": len(arms), "bones": {}}
    for f in frames:
        scene.frame_set(f)
        for arm in arms:
            for pb in arm.pose.bones:
                out["bones"].setdefault(pb.name, {})[str(f)] = list(arm.matrix_world @ pb.head)
    print(PROBE + json.dumps(out), flush=True)


def main(argv: list[str]) -> None:
    args = argv[argv.index("--") + 1:] if "--" in argv else []
    _numpy()
    if len(args) == 4 and args[0] == "probe":
        probe(args[1], float(args[2]), [int(x) for x in args[3].split(",")])
    elif len(args) == 4 and args[0] == "convert":
        convert(args[1], args[2], args[3])
    else:
        raise SystemExit("usage: blender -b --python blender_io.py -- convert IN OUT FMT | probe FILE FPS FRAMES")


if __name__ == "__main__":
    main(sys.argv)
