# raptor's built-in object class library (format: objects.yaml, see raptor.objects).
#
# Sizes are approximate, in metres, in each class's object frame (origin at the centre of the
# bounding box of the points). NOCS-style classes (bottle, bowl, camera, can, laptop, mug) have y up
# like the NOCS-REAL275 / 6-PACK models (x to the object's right, z toward its front); person and
# car also have y up; the quadrotor has z up (body frame: x forward, z up).
#
# noise: all values are standard deviations (not variances):
#   meas_std       box [cx, cy, w, h, angle] in px, px, px, px, rad. Generic values for a good
#                  front-end; the reference's R (variances, tuned for its own front-end) differs.
#   accel_std      continuous white-noise acceleration, m/s^2/sqrt(Hz)
#   ang_accel_std  continuous white-noise angular acceleration, rad/s^2/sqrt(Hz)
#   init_*_std     initial state std-devs: position m, velocity m/s, rotation rad, rate rad/s
#   shape_angle_gain  extra angle variance of near-square boxes (dimensionless, 0 = off; 1 for
#                  round outlines), see raptor.objects.FilterNoise
# aspect_ratio: accepted w/h of a detection's axis-aligned box (the reference's bounds where it
# has them: person, quadrotor, bowl, mug, laptop, bottle).
# Every field can be overridden per sequence in objects.yaml with `base: <class>`.

classes:
  # A 0.27 x 0.27 x 0.13 m quadrotor (the paper's drone). Treated as symmetric about its z (up)
  # axis, so its points are a cylinder (diameter 0.27 m, height 0.13 m) rather than the 8 box
  # corners: yaw is nearly unobservable from an angled box of a near-square drone, the reference
  # implementation treats yaw as symmetric, and the drone evaluation is yaw-symmetric.
  quadrotor:
    size: [0.27, 0.27, 0.13]
    symmetry: z
    up: z
    # quadrotor dynamics: it accelerates where it leans (docs/FILTER.md); accel_std covers only
    # what that model leaves out (2.0 with constant_velocity).
    dynamics: quadrotor
    noise:
      meas_std: [1.5, 1.5, 2.0, 2.0, 0.03]
      accel_std: 0.3
      ang_accel_std: 0.2
      init_pos_std: 0.3
      # a drone may already be flying when it is first seen (or seen again): 1 m/s, 0.3 rad/s
      init_vel_std: 1.0
      init_rot_std: 0.3
      init_angvel_std: 0.3
    aspect_ratio: [1.0, 5.0]

  # Tabletop (NOCS) classes are static in the world. With camera poses (ego) the filter tracks
  # the pose in the world, and the process noise is the object's own motion: a small random walk,
  # 0.03 mm/sqrt(s) in position and 0.3 mrad/sqrt(s) in rotation (a random walk larger than the
  # error makes the filter under-confident: docs/FILTER.md). Without camera poses the back-end
  # adds the camera's motion noise (BackendConfig.camera_*).
  bottle:
    size: [0.08, 0.22, 0.08]
    symmetry: y
    up: y
    dynamics: static
    # round outlines: near-square boxes have an ill-defined angle (shape_angle_gain, see
    # docs/FILTER.md); meas_std's angle is the simulator's 1.5 deg
    noise: &round_noise
      meas_std: [1.5, 1.5, 2.0, 2.0, 0.0262]
      accel_std: 0.00003
      ang_accel_std: 0.0003
      init_pos_std: 0.03
      init_vel_std: 0.01
      init_rot_std: 0.1
      init_angvel_std: 0.05
      shape_angle_gain: 1.0
    aspect_ratio: [0.1, 1.0]

  # A bowl: three rings of 16 points (rim 0.16 m wide at the top, belly 0.136 m at mid-height,
  # foot 0.07 m at the bottom), 0.07 m high.
  bowl:
    vertices:
      - [0.0800, 0.0350, 0.0000]
      - [0.0739, 0.0350, 0.0306]
      - [0.0566, 0.0350, 0.0566]
      - [0.0306, 0.0350, 0.0739]
      - [0.0000, 0.0350, 0.0800]
      - [-0.0306, 0.0350, 0.0739]
      - [-0.0566, 0.0350, 0.0566]
      - [-0.0739, 0.0350, 0.0306]
      - [-0.0800, 0.0350, 0.0000]
      - [-0.0739, 0.0350, -0.0306]
      - [-0.0566, 0.0350, -0.0566]
      - [-0.0306, 0.0350, -0.0739]
      - [0.0000, 0.0350, -0.0800]
      - [0.0306, 0.0350, -0.0739]
      - [0.0566, 0.0350, -0.0566]
      - [0.0739, 0.0350, -0.0306]
      - [0.0680, 0.0000, 0.0000]
      - [0.0628, 0.0000, 0.0260]
      - [0.0481, 0.0000, 0.0481]
      - [0.0260, 0.0000, 0.0628]
      - [0.0000, 0.0000, 0.0680]
      - [-0.0260, 0.0000, 0.0628]
      - [-0.0481, 0.0000, 0.0481]
      - [-0.0628, 0.0000, 0.0260]
      - [-0.0680, 0.0000, 0.0000]
      - [-0.0628, 0.0000, -0.0260]
      - [-0.0481, 0.0000, -0.0481]
      - [-0.0260, 0.0000, -0.0628]
      - [0.0000, 0.0000, -0.0680]
      - [0.0260, 0.0000, -0.0628]
      - [0.0481, 0.0000, -0.0481]
      - [0.0628, 0.0000, -0.0260]
      - [0.0350, -0.0350, 0.0000]
      - [0.0323, -0.0350, 0.0134]
      - [0.0247, -0.0350, 0.0247]
      - [0.0134, -0.0350, 0.0323]
      - [0.0000, -0.0350, 0.0350]
      - [-0.0134, -0.0350, 0.0323]
      - [-0.0247, -0.0350, 0.0247]
      - [-0.0323, -0.0350, 0.0134]
      - [-0.0350, -0.0350, 0.0000]
      - [-0.0323, -0.0350, -0.0134]
      - [-0.0247, -0.0350, -0.0247]
      - [-0.0134, -0.0350, -0.0323]
      - [0.0000, -0.0350, -0.0350]
      - [0.0134, -0.0350, -0.0323]
      - [0.0247, -0.0350, -0.0247]
      - [0.0323, -0.0350, -0.0134]
    symmetry: y
    up: y
    dynamics: static
    # The angle of the rectangle around a bowl says almost nothing about its pose: the outline
    # (rim, belly and foot) is so nearly round that rectangles 5-45 deg apart enclose it within
    # 0.01-0.9 % of the minimum area, so which one is smallest flips with tiny changes of the
    # view. A 1.5 deg angle std would make the filter over-confident in a wrong tilt
    # (docs/FILTER.md); 0.5 rad keeps the angle out of the fit.
    noise:
      meas_std: [1.5, 1.5, 2.0, 2.0, 0.5]
      accel_std: 0.00003
      ang_accel_std: 0.0003
      init_pos_std: 0.03
      init_vel_std: 0.01
      init_rot_std: 0.1
      init_angvel_std: 0.05
      shape_angle_gain: 1.0
    aspect_ratio: [0.5, 2.0]

  camera:
    size: [0.11, 0.08, 0.12]
    symmetry: none
    up: y
    dynamics: static
    noise: &tabletop_noise
      meas_std: [1.5, 1.5, 2.0, 2.0, 0.0262]
      accel_std: 0.00003
      ang_accel_std: 0.0003
      init_pos_std: 0.03
      init_vel_std: 0.01
      init_rot_std: 0.1
      init_angvel_std: 0.05
      shape_angle_gain: 0.0
    aspect_ratio: [0.4, 2.5]

  can:
    size: [0.07, 0.12, 0.07]
    symmetry: y
    up: y
    dynamics: static
    noise: *round_noise
    aspect_ratio: [0.2, 1.5]

  # An open laptop, 12 vertices in an L shape: the 8 corners of the base slab (0.32 wide, 0.22
  # deep, 0.02 thick) and the 4 corners of the top edge of the lid (0.21 long, 8 mm thick), open
  # at 105 degrees about the hinge at the back of the base. z points to the front (keyboard side).
  laptop:
    vertices:
      - [-0.1600, -0.1114, -0.0790]
      - [0.1600, -0.1114, -0.0790]
      - [-0.1600, -0.1114, 0.1410]
      - [0.1600, -0.1114, 0.1410]
      - [-0.1600, -0.0914, -0.0790]
      - [0.1600, -0.0914, -0.0790]
      - [-0.1600, -0.0914, 0.1410]
      - [0.1600, -0.0914, 0.1410]
      - [-0.1600, 0.1114, -0.1333]
      - [0.1600, 0.1114, -0.1333]
      - [-0.1600, 0.1094, -0.1410]
      - [0.1600, 0.1094, -0.1410]
    symmetry: none
    up: y
    dynamics: static
    noise: *tabletop_noise
    aspect_ratio: [0.3, 3.0]

  # A mug (not symmetric, as in 6-PACK): rim and bottom rings of 16 points (body 0.09 m wide,
  # 0.10 m high) and 6 handle vertices on +x, 0.03 m out from the body.
  mug:
    vertices:
      - [0.0300, 0.0500, 0.0000]
      - [0.0266, 0.0500, 0.0172]
      - [0.0168, 0.0500, 0.0318]
      - [0.0022, 0.0500, 0.0416]
      - [-0.0150, 0.0500, 0.0450]
      - [-0.0322, 0.0500, 0.0416]
      - [-0.0468, 0.0500, 0.0318]
      - [-0.0566, 0.0500, 0.0172]
      - [-0.0600, 0.0500, 0.0000]
      - [-0.0566, 0.0500, -0.0172]
      - [-0.0468, 0.0500, -0.0318]
      - [-0.0322, 0.0500, -0.0416]
      - [-0.0150, 0.0500, -0.0450]
      - [0.0022, 0.0500, -0.0416]
      - [0.0168, 0.0500, -0.0318]
      - [0.0266, 0.0500, -0.0172]
      - [0.0300, -0.0500, 0.0000]
      - [0.0266, -0.0500, 0.0172]
      - [0.0168, -0.0500, 0.0318]
      - [0.0022, -0.0500, 0.0416]
      - [-0.0150, -0.0500, 0.0450]
      - [-0.0322, -0.0500, 0.0416]
      - [-0.0468, -0.0500, 0.0318]
      - [-0.0566, -0.0500, 0.0172]
      - [-0.0600, -0.0500, 0.0000]
      - [-0.0566, -0.0500, -0.0172]
      - [-0.0468, -0.0500, -0.0318]
      - [-0.0322, -0.0500, -0.0416]
      - [-0.0150, -0.0500, -0.0450]
      - [0.0022, -0.0500, -0.0416]
      - [0.0168, -0.0500, -0.0318]
      - [0.0266, -0.0500, -0.0172]
      - [0.0600, 0.0320, -0.0080]
      - [0.0600, 0.0320, 0.0080]
      - [0.0600, 0.0000, -0.0080]
      - [0.0600, 0.0000, 0.0080]
      - [0.0600, -0.0320, -0.0080]
      - [0.0600, -0.0320, 0.0080]
    symmetry: none
    up: y
    dynamics: static
    noise: *round_noise
    aspect_ratio: [0.2, 1.3]

  # A standing adult: 0.5 m shoulder width (x), 1.75 m tall (y), 0.3 m deep (z, to the front).
  person:
    size: [0.5, 1.75, 0.3]
    symmetry: none
    up: y
    dynamics: constant_velocity
    noise:
      meas_std: [3.0, 3.0, 5.0, 5.0, 0.05]
      accel_std: 1.0
      ang_accel_std: 1.0
      init_pos_std: 0.5
      init_vel_std: 0.3
      init_rot_std: 0.3
      init_angvel_std: 0.3
    aspect_ratio: [0.1, 0.4]

  # A passenger car: 1.8 m wide (x), 1.5 m high (y), 4.5 m long (z, to the front).
  car:
    size: [1.8, 1.5, 4.5]
    symmetry: none
    up: y
    dynamics: constant_velocity
    noise:
      meas_std: [3.0, 3.0, 5.0, 5.0, 0.05]
      accel_std: 3.0
      ang_accel_std: 0.5
      init_pos_std: 1.0
      init_vel_std: 1.0
      init_rot_std: 0.3
      init_angvel_std: 0.1
    aspect_ratio: [0.3, 4.0]
