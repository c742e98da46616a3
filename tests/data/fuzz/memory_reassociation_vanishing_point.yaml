# issue 17, tools/fuzz_scenes.py seed 0 case 863: fixtures/table11.toml, cylinder1.height 200 -> 200000 mm, its initial deleted: std::bad_alloc listing all sample pairs of a curve near its vanishing point (lp.problem reassociate)
title: 'Table 11 (seed 002): complex object in 2 simulated views'
units: mm
cameras:
  left:
    f: 320.0
    width: 200
    height: 200
    center:
    - -896.848478
    - -782.466539
    - -619.805755
    look_at:
    - 124.809002
    - 74.805876
    - 150.194245
    up:
    - -0.536336731
    - -0.112175685
    - 0.836516304
  right:
    shared_intrinsics: left
    center:
    - -106.781947
    - -1238.611664
    - -619.805755
    look_at:
    - 124.809002
    - 74.805876
    - 150.194245
    up:
    - -0.338752632
    - -0.430682166
    - 0.836516304
parts:
  table11:
    csg: (cube | cylinder1 | frustum | cylinder2) - hole
    primitives:
      cube:
        type: box
        length: 600.0
        width: 400.0
        height: 200.0
        translate:
        - 150.0
        - 150.0
        - 0.0
        rotate_deg:
        - 0.0
        - 0.0
        - 0.0
        initial:
          length: 606.0
          width: 396.0
          height: 203.0
          translate:
          - 153.0
          - 147.0
          - 2.0
          rotate_deg:
          - 1.0
          - -1.0
          - 2.0
      cylinder1:
        type: cylinder
        radius: 200.0
        height: 200000.0
        translate:
        - 0.0
        - 0.0
        - 0.0
        fixed:
        - height
      frustum:
        type: frustum
        down_radius: 200.0
        up_radius: 100.0
        height: 300.0
        translate:
        - 0.0
        - 0.0
        - 200.0
        initial:
          down_radius: 196.0
          up_radius: 103.0
          height: 306.0
          translate:
          - -2.0
          - 3.0
          - 203.0
          rotate_deg:
          - -1.0
          - 1.0
          - 0.0
      cylinder2:
        type: cylinder
        radius: 100.0
        height: 200.0
        translate:
        - 200.0
        - 200.0
        - -200.0
        initial:
          radius: 103.0
          translate:
          - 203.0
          - 197.0
          - -197.0
          rotate_deg:
          - 1.0
          - -1.0
          - 0.0
        fixed:
        - height
      hole:
        type: cylinder
        radius: 100.0
        height: 300.0
        translate:
        - 0.0
        - 0.0
        - -50.0
        initial:
          radius: 97.0
          translate:
          - 3.0
          - -3.0
          - -50.0
        fixed:
        - Z0
        - height
        - tilt_x
        - tilt_y
simulate:
  seed: 11
  sigma_px: 0.3
  spacing_px: 2.0
solver:
  method: gn
  max_iterations: 50
  xtol: 1.0e-08
report:
  scale_by_sigma0: true
