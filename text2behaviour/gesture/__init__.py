"""gesture: speech-driven, style-controllable body motion (MoGlow) and our own motion stack.

Modules: rotations (Euler/quaternion/exp-map/matrix), skeleton (hierarchy + forward
kinematics), bvh (reader/writer), representation (BVH <-> features), augment (mirror,
resampling), style (hand-based style features + quantiles), control (speech features at
motion frame times), flows + model (MoGlow), data (`t2b prepare gesture`), train (GestureTask,
export), inference (GestureModel), describe (`t2b inspect`), synthetic (test data).
Nothing is imported here: import the submodule you need.
"""
