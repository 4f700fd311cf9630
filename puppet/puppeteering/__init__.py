"""Puppeteering inputs: leader-follower (waldo) control, BVH motion capture retargeting, live OSC input.

Modules: ``bvh`` (parse/write BVH, its forward kinematics), ``mapping`` (follow and mocap map YAML),
``retarget`` (by joint angles or IK, resample, limit), ``rotations`` (batched rotation helpers),
``clipgen`` (the procedural demo clip), ``follow`` (leader -> follower loop, latency and tracking
error), ``osc`` (OSC messages -> rig targets), ``script_out`` (a retargeted clip as a motion script).
See docs/puppeteering.md.
"""
