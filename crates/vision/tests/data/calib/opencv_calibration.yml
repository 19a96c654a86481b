%YAML:1.0
---
calibration_time: "Tue 12 Mar 2030 10:41:07 AM UTC"
nr_of_frames: 25
image_width: 656
image_height: 494
board_width: 9
board_height: 6
square_size: 2.5000000372529030e-02
fix_aspect_ratio: 1.
# flags: +fix_aspectRatio +fix_principal_point +zero_tangent_dist
flags: 14
fisheye_model: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.0815071300000000e+03, 0., 3.2721548000000002e+02, 0.,
       1.0809374100000000e+03, 2.4680133000000001e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -1.2037200000000000e-01, 7.9863000000000001e-02,
       1.0250000000000000e-03, -5.0400000000000002e-04, 0. ]
avg_reprojection_error: 2.1275663375854492e-01
