<?xml version="1.0"?>
<opencv_storage>
<calibration_time>"Tue 12 Mar 2030 10:41:07 AM UTC"</calibration_time>
<nr_of_frames>25</nr_of_frames>
<image_width>656</image_width>
<image_height>494</image_height>
<board_width>9</board_width>
<board_height>6</board_height>
<square_size>2.5000000372529030e-02</square_size>
<fix_aspect_ratio>1.</fix_aspect_ratio>
<!-- flags: +fix_aspectRatio +fix_principal_point +zero_tangent_dist -->
<flags>14</flags>
<fisheye_model>0</fisheye_model>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1.0815071300000000e+03 0. 3.2721548000000002e+02 0.
    1.0809374100000000e+03 2.4680133000000001e+02 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>5</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    -1.2037200000000000e-01 7.9863000000000001e-02
    1.0250000000000000e-03 -5.0400000000000002e-04 0.</data></distortion_coefficients>
<avg_reprojection_error>2.1275663375854492e-01</avg_reprojection_error>
</opencv_storage>
