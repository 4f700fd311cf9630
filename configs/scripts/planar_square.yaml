# The 3-link planar seed rig traces a square with its tip (IK, straight edges, linear in time).
name: planar_square
rig: ../rigs/seed_planar.yaml
rate: 50
tracks:
  - name: tip
    steps:
      - {pose: seed, duration: 1.0}
      - {ik: {tip: {position: [8, 3, 0]}}, duration: 1.0}
      - {ik: {tip: {offset: [2, 0, 0]}}, duration: 1.0, interp: linear}
      - {ik: {tip: {offset: [0, 2, 0]}}, duration: 1.0, interp: linear}
      - {ik: {tip: {offset: [-2, 0, 0]}}, duration: 1.0, interp: linear}
      - {ik: {tip: {offset: [0, -2, 0]}}, duration: 1.0, interp: linear}
      - {pose: rest, duration: 1.5}
