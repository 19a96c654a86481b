//! moment-servo-vision: what a real camera's frames need before the method
//! sees them. [`frame`] holds the two frame types every camera shares, the
//! owned [`Frame`] and the borrowed [`FrameView`]; [`segment`] finds the target in a grey frame (threshold,
//! components, tracking, sub-pixel edges) and gives its moments;
//! [`image_moments`] integrates the moments of an 8-bit image exactly;
//! [`contour`] traces a region's sub-pixel outline as a polygon;
//! [`lens`] is the lens distortion and its inverse; [`sensor`] the model of
//! a real camera's sensor and optics; [`calib`] reads calibration files (ROS
//! camera_info, OpenCV FileStorage); [`lanes`] builds the hot loops for
//! AVX2 as well, where the CPU has it; [`statics`] shares what is static per
//! camera between the cameras of a process.

pub mod calib;
pub mod contour;
pub mod frame;
pub mod image_moments;
pub mod lanes;
pub mod lens;
pub mod segment;
pub mod sensor;
pub mod statics;

pub use frame::{Frame, FrameError, FrameView, Pixels, PixelsRef};
pub use image_moments::{Density, ImageMoments};
