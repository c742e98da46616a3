# issue 17, tools/fuzz_scenes.py seed 0 case 8985: fixtures/cube.toml, the right camera 2740 km away: numpy "invalid value in add" (inf - inf) in the normal equations before the not-converged warning
title: Cube 1000 mm in 2 simulated views
units: mm
cameras:
  left:
    f: 320.0
    width: 200
    height: 200
    center:
    - -2131.415175
    - -1788.469687
    - 1797.438064
    look_at:
    - 0.0
    - 0.0
    - 500.0
    up:
    - 0.146347374
    - 0.460664295
    - 0.875426098
  right:
    shared_intrinsics: left
    center:
    - -483.152596
    - -2740094.531
    - 1797.438064
    look_at:
    - 0.0
    - 0.0
    - 500.0
    up:
    - -0.184000709
    - 0.446959602
    - 0.875426098
parts:
  block:
    csg: cube
    primitives:
      cube:
        type: box
        length: 1000.0
        width: 1000.0
        height: 1000.0
        translate:
        - 0.0
        - 0.0
        - 0.0
        initial:
          length: 1020.0
          width: 985.0
          height: 1015.0
          translate:
          - 12.0
          - -9.0
          - 8.0
          rotate_deg:
          - 1.0
          - -1.5
          - 2.0
simulate:
  seed: 4
  sigma_px: 0.3
  spacing_px: 2.0
