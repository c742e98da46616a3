title: Plane ∩ cylinder (R 800, A' -0.5, B' -0.5, D' 1000) in 2 simulated views
units: mm
cameras:
  left:
    f: 320.0
    width: 200
    height: 200
    center:
    - 2376.63756
    - 1994.277873
    - 3386.094803
    look_at:
    - 0.0
    - 0.042174
    - 782.804984
    up:
    - -0.309259946
    - -0.597364175
    - 0.739942112
  right:
    shared_intrinsics: left
    center:
    - 538.739997
    - 3055.388526
    - 3386.094803
    look_at:
    - 0.0
    - 0.042174
    - 782.804984
    up:
    - 0.147071427
    - -0.656395968
    - 0.739942112
parts:
  cut_cylinder:
    csg: c - cut
    primitives:
      c:
        type: cylinder
        radius: 800.0
        height: 2000.0
        translate:
        - 0.0
        - 0.0
        - 0.0
        initial:
          radius: 815.0
          translate:
          - 9.0
          - -7.0
          - 6.0
          rotate_deg:
          - 1.0
          - -1.0
          - 0.0
        fixed:
        - height
      cut:
        type: box
        length: 4000.0
        width: 4000.0
        height: 2000.0
        translate:
        - 0.0
        - 0.0
        - 1000.0
        rotate_deg:
        - -26.5651
        - -24.0948
        - 0.0
        initial:
          translate:
          - 0.0
          - 0.0
          - 1012.0
          rotate_deg:
          - -26.5651
          - -25.3
          - 0.0
        fixed:
        - X0
        - Y0
        - rot_z
        - length
        - width
        - height
simulate:
  seed: 8
  sigma_px: 5.0e-324
  spacing_px: 2.0
