"""Reads a BVH file with Blender's own importer and prints every joint's position per frame as
JSON: {"frame_rate_hz": R, "joints": {name: [[x, y, z], ...]}}, metres, in the file's Y-up axes.

Run by Blender's Python (the `bpy` module, or `blender --background --python`), not by the
project's; tests/test_bvh_blender.py calls it:

    python read_bvh_with_blender.py FILE.bvh UNIT_M OUT.json
"""

import json
import sys

import bpy


def main() -> None:
    path, unit_m, out = sys.argv[-3], float(sys.argv[-2]), sys.argv[-1]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    # The importer's defaults: a Y-up file (axis_up "Y", axis_forward "-Z") becomes Blender's
    # Z up, with the frames from scene frame 1 on and the file's frame rate kept.
    bpy.ops.import_anim.bvh(filepath=path, global_scale=unit_m, frame_start=1, use_fps_scale=False,
                            update_scene_fps=True, update_scene_duration=True)
    armature = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    scene = bpy.context.scene
    action = armature.animation_data.action
    first, last = (int(round(v)) for v in action.frame_range)
    joints = {bone.name: [] for bone in armature.pose.bones}
    for frame in range(first, last + 1):
        scene.frame_set(frame)
        for bone in armature.pose.bones:
            x, y, z = armature.matrix_world @ bone.head
            joints[bone.name].append([x, z, -y])  # Blender's Z up back to the file's Y up
    rate = scene.render.fps / scene.render.fps_base
    with open(out, "w") as f:
        json.dump({"frame_rate_hz": rate, "frames": last - first + 1, "joints": joints}, f)


main()
