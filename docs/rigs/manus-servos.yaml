# A Manus servo file in the layout of Manus's `servos.yaml` (the five joint motors of a published
# Manus table, in joint order). Replace it with your arm's own file; keep only the joint motors
# here (the gripper's entry, which Manus lists last, is not a joint).
motors:
  - {id: 17, min: 164, max: 3920, center: 2264, factor: 0.0009380807}
  - {id: 18, min: 540, max: 3920, center: 880, factor: 0.0009349769}
  - {id: 19, min: 184, max: 3906, center: 2836, factor: 0.0009304994}
  - {id: 20, min: 16, max: 3732, center: 1836, factor: 0.0008597145}
  - {id: 21, min: 16, max: 4076, center: 2196, factor: 0.0008597145}
