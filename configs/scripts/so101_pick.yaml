# The SO-101 arm picks something up on its left and puts it down on its right: IK moves the tool point in
# straight lines, the gripper opens and closes. About 9 s.
name: so101_pick
rig: ../rigs/so101_arm.yaml
rate: 50
tracks:
  - name: arm
    steps:
      - {pose: ready, duration: 1.0}
      - {joints: {gripper: 60}, duration: 0.8}
      - {ik: {tool: {position: [0.24, 0.12, 0.12]}}, duration: 1.2}
      - {ik: {tool: {offset: [0, 0, -0.06]}}, duration: 0.8, interp: ease-out}
      - {joints: {gripper: 5}, duration: 0.8}
      - {ik: {tool: {offset: [0, 0, 0.08]}}, duration: 0.7, interp: ease-in}
      - {ik: {tool: {position: [0.24, -0.12, 0.14]}}, duration: 1.5}
      - {ik: {tool: {offset: [0, 0, -0.08]}}, duration: 0.8, interp: ease-out}
      - {joints: {gripper: 60}, duration: 0.8}
      - {ik: {tool: {offset: [0, 0, 0.06]}}, duration: 0.6}
      - {pose: ready, duration: 1.0}
