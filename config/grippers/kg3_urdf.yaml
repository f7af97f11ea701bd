# The Kinova KG-3 again, as a URDF-backed description (handoff_core.gripper_urdf): the
# geometry, joints and masses come from kg3.urdf, the virtual contacts are generated from
# the pad links' boxes. kg3.urdf is written from kg3.yaml (the sources of every figure are
# there) by
#   python -c "from handoff_core.robot_description import build_gripper_urdf as b; \
#     open('config/grippers/kg3.urdf', 'w').write(b('config/grippers/kg3.yaml'))"
# tests/core/test_gripper_urdf.py checks that both descriptions give the same contacts.
# Units: m, rad, kg, N.
name: kg3_urdf
urdf: grippers/kg3.urdf

# kg3.urdf's palm link frame already is the palm frame G.
palm: {link: kg3_palm, X_LG: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}}

finger_joints:
  - kg3_thumb_proximal_joint
  - kg3_thumb_distal_joint
  - kg3_index_proximal_joint
  - kg3_index_distal_joint
  - kg3_pinkie_proximal_joint
  - kg3_pinkie_distal_joint

surface_sample_spacing: 0.02
link_sample_spacing: {kg3_palm: 0.03}   # as kg3.yaml's palm cylinder

# One virtual contact per phalanx, on the face that looks at the other fingers (the pad,
# -z of the link). `along`: where along the phalanx, from its joint (0) to its tip (1):
# kg3.yaml puts the proximal pads 26 mm along the 44 mm phalanx and the distal ones 22 mm
# along the 40 mm one.
pads:
  - {link: kg3_thumb_proximal, along: 0.5909}
  - {link: kg3_thumb_distal, along: 0.55}
  - {link: kg3_index_proximal, along: 0.5909}
  - {link: kg3_index_distal, along: 0.55}
  - {link: kg3_pinkie_proximal, along: 0.5909}
  - {link: kg3_pinkie_distal, along: 0.55}

# Thumb against index and pinkie, phalanx against phalanx (thesis eq. 3.5, Fig. 3.5).
opposition_pairs:
  - [kg3_thumb_proximal, kg3_index_proximal]
  - [kg3_thumb_distal, kg3_index_distal]
  - [kg3_thumb_proximal, kg3_pinkie_proximal]
  - [kg3_thumb_distal, kg3_pinkie_distal]

q_open:
  kg3_thumb_proximal_joint: 0.0
  kg3_thumb_distal_joint: 0.0
  kg3_index_proximal_joint: 0.0
  kg3_index_distal_joint: 0.0
  kg3_pinkie_proximal_joint: 0.0
  kg3_pinkie_distal_joint: 0.0
eigengrasps:
  pinch:
    kg3_thumb_proximal_joint: 0.95
    kg3_thumb_distal_joint: 0.475
    kg3_index_proximal_joint: 0.95
    kg3_index_distal_joint: 0.475
  full_close:
    kg3_thumb_proximal_joint: 0.95
    kg3_thumb_distal_joint: 0.475
    kg3_index_proximal_joint: 0.95
    kg3_index_distal_joint: 0.475
    kg3_pinkie_proximal_joint: 0.95
    kg3_pinkie_distal_joint: 0.475

closing:
  kind: underactuated
  antipodal_seeds: restarts   # as config/grippers/kg3.yaml
  step: 0.01
  fingers:
    - {proximal: kg3_thumb_proximal_joint,  distal: kg3_thumb_distal_joint,  free_coupling: 0.5}
    - {proximal: kg3_index_proximal_joint,  distal: kg3_index_distal_joint,  free_coupling: 0.5}
    - {proximal: kg3_pinkie_proximal_joint, distal: kg3_pinkie_distal_joint, free_coupling: 0.5}

physical: {friction: 0.5, grip_force: 40.0, payload: 1.5}
