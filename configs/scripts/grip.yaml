# The gripper turns its wrist, opens and closes its jaws twice. The script names only the left jaw (the
# URDF's mimic leader): the right jaw's servo gets -1 x left jaw (gripper.urdf), within its own limits and
# slew limit. About 5.3 s.
name: grip
rig: ../rigs/gripper.yaml
rate: 50
steps:
  - {pose: rest, duration: 0.4}
  - {joints: {wrist: 45, jaw_left: 40}, duration: 1.0, interp: ease-in-out}
  - {joints: {jaw_left: 5}, duration: 0.8, interp: ease-in-out}
  - {joints: {wrist: -30, jaw_left: 45}, duration: 1.4, interp: ease-in-out}
  - {joints: {jaw_left: 0}, duration: 0.9, interp: ease-in-out}
  - {pose: rest, duration: 0.8}
