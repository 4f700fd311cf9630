"""Higher-level guiding: the math behind the script tracks ``look_at``, ``point_at``, ``reach``, ``blink``,
``saccades``, ``breathe``, ``noise`` and ``jaw_from_audio`` (see ``docs/motion.md``, "Guiding tracks").

Pure functions and small stateful filters (no bus, no clock): ``rigspec`` reads a rig's ``guiding:``
section, ``gaze`` aims a chain of DoFs at a point (weights, redistribution at limits, vergence),
``follow`` limits a DoF to its servo's speed and acceleration, ``idle`` makes the seeded idle signals,
``audio`` reads a WAV and turns it into a jaw envelope, ``playback`` plays it in sync (optional extra).
"""
