image_width: 656
image_height: 494
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [1081.50713,    0.     ,  327.21548,
            0.     , 1080.93741,  246.80133,
            0.     ,    0.     ,    1.     ]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.120372, 0.079863, 0.001025, -0.000504, 0.000000]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1., 0., 0.,
         0., 1., 0.,
         0., 0., 1.]
projection_matrix:
  rows: 3
  cols: 4
  data: [1065.13977,    0.     ,  326.98801,    0.     ,
            0.     , 1068.24023,  246.39258,    0.     ,
            0.     ,    0.     ,    1.     ,    0.     ]
