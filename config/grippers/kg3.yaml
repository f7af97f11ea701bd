# Kinova KG-3: three under-actuated fingers (a thumb opposing an index and a pinkie),
# each with a proximal and a distal phalanx. Primitive shapes only (boxes, cylinders):
# the analytic signed distance, surface samples, coal, the URDF and PyBullet all use
# exactly this geometry. Units: m, rad, kg, N.
#
# Frames (docs/core-contracts.md). G, the palm frame: origin at the centre of the palm
# surface, +z out of the palm along the approach, +x from the thumb towards the index and
# pinkie, y = z x x. Poses are URDF style: xyz [m], rpy [rad] with R = Rz(y) Ry(p) Rx(r).
# Finger link frames L: origin on the joint axis, +x along the phalanx (base to tip),
# +y the joint axis; closing (q > 0) turns +x towards -z, so the finger pad is the -z face.
#
# Sources of the dimensions ("kinova-ros" = github.com/Kinovarobotics/kinova-ros,
# kinova_description/urdf/, figures only, nothing copied):
#  [F1] kinova_finger_set.xacro (kinova_3fingers): finger joint origins in the wrist frame
#       of link 6: thumb (0.00279, 0.03126, -0.11467), the two opposing fingers
#       (+-0.02226, -0.02707, -0.11482) m; open fingers leave the hand axis at 52.8 deg
#       ("Rz(-52.8 deg)"), the two opposing fingers' closing planes are turned by
#       +-10.58 deg ("Rx(+-10.58 deg)"). Here G sits 0.110 m from the wrist frame along the
#       approach, so the finger joints are 4.7 mm above the palm surface. The thumb's
#       2.8 mm lateral offset and its 1.2/6.1 deg axis tilts are dropped (symmetric model).
#  [F2] kinova_common.xacro (kinova_finger): proximal phalanx 0.044 m joint to joint;
#       proximal joint limits [0, 1.51] rad, distal [0, 2] rad, velocity 1 rad/s, effort 2.
#  [F3] kinova_inertial.xacro: hand_3finger mass 0.727 kg modelled as a cylinder of radius
#       0.04 m; finger_proximal / finger_distal 0.01 kg each.
#  [T]  The thesis (seed 000, §2.3.1, §3.2.1.4, §3.5): three under-actuated fingers, thumb
#       opposing index and pinkie; eigengrasps "pinch" (thumb + index) and "full close".
# Estimates (no published figure found; flagged ESTIMATE): phalanx widths and
# thicknesses, distal phalanx length (fingertip ~0.09 m from the finger joint in total),
# palm length, free-closing distal coupling, friction, grip force and payload.
name: kg3

# The restarts after a first annealing run short of K_h start a quarter of their chains from
# the thumb opposed to the index or the pinkie across the object (antipodal_seeds.py): the
# annealer alone found no force-closure grasp across the large box's 5 or 9.7 cm on seeds
# 2 and 3 at n_h = 70,000 (three runs each). The first run anneals from random states, as
# the thesis did: seeding it too lowered the seed-1 handoffs from 14 to 9 of 36 (stop 37).
antipodal_seeds: restarts

# Grid spacing [m] of the surface collision samples (per-shape override: sample_spacing).
surface_sample_spacing: 0.02

palm:
  # [F3] 0.727 kg for the whole hand, minus 0.1 kg given to the arm's link 6 (wrist ring)
  # in config/robots/jaco.yaml.
  mass: 0.627
  shapes:
    # [F3] radius 0.04 m; ESTIMATE length: from the wrist ring (0.04 m past the wrist
    # frame) to the palm surface (0.110 m past it).
    - kind: cylinder
      size: [0.040, 0.070]          # radius, length
      xyz: [0.0, 0.0, -0.035]
      rpy: [0.0, 0.0, 0.0]
      sample_spacing: 0.03

fingers:
  # Thumb: pitch -142.8 deg = -(90 + 52.8) deg, i.e. at q = 0 the phalanx points 52.8 deg
  # away from +z towards -x, and closing turns it towards +x.  [F1]
  - name: thumb
    base: {xyz: [-0.03126, 0.0, 0.0047], rpy: [0.0, -2.492330, 0.0]}
    links:
      - name: kg3_thumb_proximal
        joint: {name: kg3_thumb_proximal_joint, axis: [0, 1, 0],
                lower: 0.0, upper: 1.51, velocity: 1.0, effort: 2.0}          # [F2]
        mass: 0.01                                                            # [F3]
        shapes:
          - {kind: box, size: [0.044, 0.020, 0.012], xyz: [0.022, 0.0, 0.0]}  # [F2] length; ESTIMATE section
      - name: kg3_thumb_distal
        origin: {xyz: [0.044, 0.0, 0.0]}                                      # [F2]
        joint: {name: kg3_thumb_distal_joint, axis: [0, 1, 0],
                lower: 0.0, upper: 2.0, velocity: 1.0, effort: 2.0}           # [F2]
        mass: 0.01                                                            # [F3]
        shapes:
          - {kind: box, size: [0.040, 0.018, 0.010], xyz: [0.020, 0.0, 0.0]}  # ESTIMATE
  # Index (+y side) and pinkie (-y side): mirrored by yaw 180 deg, then turned by
  # +-10.58 deg about the approach so that their closing planes converge on the thumb. [F1]
  - name: index
    base: {xyz: [0.02707, 0.02226, 0.0047], rpy: [0.0, -2.492330, -2.956937]}
    links:
      - name: kg3_index_proximal
        joint: {name: kg3_index_proximal_joint, axis: [0, 1, 0],
                lower: 0.0, upper: 1.51, velocity: 1.0, effort: 2.0}
        mass: 0.01
        shapes:
          - {kind: box, size: [0.044, 0.020, 0.012], xyz: [0.022, 0.0, 0.0]}
      - name: kg3_index_distal
        origin: {xyz: [0.044, 0.0, 0.0]}
        joint: {name: kg3_index_distal_joint, axis: [0, 1, 0],
                lower: 0.0, upper: 2.0, velocity: 1.0, effort: 2.0}
        mass: 0.01
        shapes:
          - {kind: box, size: [0.040, 0.018, 0.010], xyz: [0.020, 0.0, 0.0]}
  - name: pinkie
    base: {xyz: [0.02707, -0.02226, 0.0047], rpy: [0.0, -2.492330, 2.956937]}
    links:
      - name: kg3_pinkie_proximal
        joint: {name: kg3_pinkie_proximal_joint, axis: [0, 1, 0],
                lower: 0.0, upper: 1.51, velocity: 1.0, effort: 2.0}
        mass: 0.01
        shapes:
          - {kind: box, size: [0.044, 0.020, 0.012], xyz: [0.022, 0.0, 0.0]}
      - name: kg3_pinkie_distal
        origin: {xyz: [0.044, 0.0, 0.0]}
        joint: {name: kg3_pinkie_distal_joint, axis: [0, 1, 0],
                lower: 0.0, upper: 2.0, velocity: 1.0, effort: 2.0}
        mass: 0.01
        shapes:
          - {kind: box, size: [0.040, 0.018, 0.010], xyz: [0.020, 0.0, 0.0]}

# Virtual contact points (thesis §3.2.1, Ciocarlie et al.): one at the middle of each
# pad, on the pad face (-z of the link frame), normal out of the pad.
virtual_contacts:
  - {name: thumb_proximal_pad,  link: kg3_thumb_proximal,  position: [0.026, 0.0, -0.006], normal: [0, 0, -1]}
  - {name: thumb_distal_pad,    link: kg3_thumb_distal,    position: [0.022, 0.0, -0.005], normal: [0, 0, -1]}
  - {name: index_proximal_pad,  link: kg3_index_proximal,  position: [0.026, 0.0, -0.006], normal: [0, 0, -1]}
  - {name: index_distal_pad,    link: kg3_index_distal,    position: [0.022, 0.0, -0.005], normal: [0, 0, -1]}
  - {name: pinkie_proximal_pad, link: kg3_pinkie_proximal, position: [0.026, 0.0, -0.006], normal: [0, 0, -1]}
  - {name: pinkie_distal_pad,   link: kg3_pinkie_distal,   position: [0.022, 0.0, -0.005], normal: [0, 0, -1]}

# Opposing-surfaces heuristic (thesis eq. 3.5, Fig. 3.5): thumb/index and thumb/pinkie.
opposition_pairs:
  - [thumb_proximal_pad, index_proximal_pad]
  - [thumb_distal_pad, index_distal_pad]
  - [thumb_proximal_pad, pinkie_proximal_pad]
  - [thumb_distal_pad, pinkie_distal_pad]

# Eigengrasps (thesis §3.5): q = clip(q_open + a @ E, lower, upper), a in [0, 1]^2.
# Joint deltas [rad]; joints not listed do not move. Distal = free_coupling x proximal,
# i.e. the postures the under-actuated fingers reach when closing in free space.
q_open:
  kg3_thumb_proximal_joint: 0.0
  kg3_thumb_distal_joint: 0.0
  kg3_index_proximal_joint: 0.0
  kg3_index_distal_joint: 0.0
  kg3_pinkie_proximal_joint: 0.0
  kg3_pinkie_distal_joint: 0.0
eigengrasps:
  pinch:        # thumb and index close until their distal pads nearly meet
    kg3_thumb_proximal_joint: 0.95
    kg3_thumb_distal_joint: 0.475
    kg3_index_proximal_joint: 0.95
    kg3_index_distal_joint: 0.475
  full_close:   # all three fingers close
    kg3_thumb_proximal_joint: 0.95
    kg3_thumb_distal_joint: 0.475
    kg3_index_proximal_joint: 0.95
    kg3_index_distal_joint: 0.475
    kg3_pinkie_proximal_joint: 0.95
    kg3_pinkie_distal_joint: 0.475

# Under-actuated closing (thesis §2.3.1 Fig. 2.6, §5.4.1): one motor and tendon per finger.
# While nothing is touched the distal joint turns free_coupling rad per rad of the proximal
# one (ESTIMATE 0.5, the spring keeps the tip nearly straight); once the proximal phalanx is
# stopped by a contact the distal joint goes on closing until it is stopped or at its limit.
underactuation:
  step: 0.01      # rad of motor (proximal) travel per simulated closing step
  fingers:
    - {proximal: kg3_thumb_proximal_joint,  distal: kg3_thumb_distal_joint,  free_coupling: 0.5}
    - {proximal: kg3_index_proximal_joint,  distal: kg3_index_distal_joint,  free_coupling: 0.5}
    - {proximal: kg3_pinkie_proximal_joint, distal: kg3_pinkie_distal_joint, free_coupling: 0.5}

physical:
  # ESTIMATE: rubber finger pads on cardboard / plastic; matches gws.GwsParams.mu = 0.5.
  friction: 0.5
  # UNVERIFIED: no published Kinova figure for the KG-3 grip force or payload was found in
  # the searchable sources (Kinova / kinova-ros docs, issues, code, web pages). 40 N total
  # (13.3 N per finger in the simulation) and 1.5 kg remain ESTIMATE placeholders, to be
  # checked against the Kinova KG-3 datasheet.
  grip_force: 40.0
  payload: 1.5
