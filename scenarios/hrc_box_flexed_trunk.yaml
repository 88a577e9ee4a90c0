# Whole body: the 3 kg box of the default scenario held by a 1.74 m subject bent over it, the
# trunk flexed 50 deg at the lumbar joint (REBA trunk flexion 25 deg, pelvis to neck)
# and side-bent 8 deg, the knees flexed 35 deg. optimization.trunk makes the trunk joints
# variables of the posture optimisation with the arms (ergotasks.posture.trunk): the optimum
# straightens the back as well as moving the arms, report.json gives the full REBA score
# before and after (trunk section), CURI's targets follow the new shoulders, and the
# simulated human keeps the optimised torso fixed during the carry. Needs no extra file: the
# body is built from the height (ergotasks.human.trunk.BodyGeometry.from_height).
name: hrc_box_flexed_trunk
description: >-
  Human-robot 3 kg box, 1.74 m subject bent over it (trunk flexed and side-bent, knees
  flexed); the trunk is optimised with the arms.
subject:
  height: 1.74
  mass: 70
  body_deg:                   # whole-body joints (ergotasks.human.trunk.JOINT_NAMES) [deg]
    trunk_flexion: 50
    trunk_lateral_bending: 8
    left_knee_flexion: 35
    right_knee_flexion: 35
object:
  shape: box
  size: [0.6, 0.4, 0.3]
  mass: 3.0
  human_grasps:               # as the default scenario: just outside the side faces
    left: [-0.22, 0.25, -0.05]
    right: [-0.22, -0.25, -0.05]
optimization:
  trunk: true
robot:
  base: auto
reference:
  type: minjerk
  duration: 3.0
simulation:
  duration: 6.0
