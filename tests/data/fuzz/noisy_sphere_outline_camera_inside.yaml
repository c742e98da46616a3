# issue 17, tools/fuzz_scenes.py seed 0 case 4520: fixtures/sphere.toml, the initial radius 800 -> 6388 mm (both cameras inside the start sphere): numpy "invalid value in sqrt" before the one-line error
title: Sphere R 800 (outline only) in 2 simulated views
units: mm
cameras:
  left:
    f: 320.0
    width: 200
    height: 200
    center:
    - -2054.925908
    - -1724.387712
    - 1250.950055
    look_at:
    - 0.119342
    - 0.0
    - 0.0
    up:
    - 0.146347374
    - 0.460664295
    - 0.875426098
  right:
    shared_intrinsics: left
    center:
    - -465.721597
    - -2641.915248
    - 1250.950055
    look_at:
    - 0.119342
    - 0.0
    - 0.0
    up:
    - -0.184000709
    - 0.446959602
    - 0.875426098
parts:
  ball:
    csg: s
    primitives:
      s:
        type: sphere
        radius: 800.0
        initial:
          radius: 6388.0
          translate:
          - 15.0
          - -10.0
          - 12.0
simulate:
  seed: 6
  sigma_px: 0.3
  spacing_px: 2.0
