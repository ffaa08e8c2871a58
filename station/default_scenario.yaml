# The default simulated cell (`hardprobe scenario --sim` prints it). Every key is optional; a key
# left out keeps the default of hardprobe/station/scenario.py. Drake's idiom: the camera is
# Drake's CameraConfig, poses are Transforms with the rotation in degrees (!Rpy), joint angles in
# radians. Override any key on the command line: --scenario-text '{depth_noise: {seed: 3}}'.
driver: sim
plant_config:
  time_step: 0.004
  contact_model: hydroelastic_with_fallback
  discrete_contact_approximation: lagged
object:
  name: raw_steak
  # X_WO: the object's model frame on the table (its footprint's centre).
  pose:
    translation: [0.0, 0.0, 0.0]
    rotation: !Rpy { deg: [0.0, 0.0, 0.0] }
arm:
  # X_WB: the UR5e's base, 40 cm behind the table centre, facing it.
  X_WB:
    translation: [-0.40, 0.0, 0.0]
    rotation: !Rpy { deg: [0.0, 0.0, 180.0] }
camera:
  # Drake's CameraConfig. X_PB: the camera (+z forward, +x right, +y down) at (0.5, 0, 0.45) m,
  # opposite the arm, pitched 40.7 deg down onto (0, 0, 0.02) m.
  width: 640
  height: 480
  focal: !FovDegrees { y: 45.0 }
  z_near: 0.15
  z_far: 2.0
  clipping_near: 0.075
  clipping_far: 3.0
  X_PB:
    translation: [0.50, 0.0, 0.45]
    rotation: !Rpy { deg: [-130.695531, 0.0, 90.0] }
  renderer_name: vtk
  rgb: false
  depth: true
# Kinect-class depth error (docs/design.md §5); enabled: false renders ideal depth.
depth_noise: {enabled: true, seed: 0}
load_cell:
  noise_enabled: true
  seed: 0
