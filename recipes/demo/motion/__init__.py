"""Procedural, speech-synchronous demo motion (recipe helpers for ../make_motion.py).

Modules: skeleton (the demo humanoid), prosody (speech features, activity, beat candidates,
annotations), curves (minimum-jerk keyframe curves, smooth noise), ik (two-bone arm/leg IK to
joint rotations), generator (planning + assembling a BVH), measure (style and sync figures).
Recipe code: it imports text2behaviour; nothing imports it.
"""
