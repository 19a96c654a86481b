//! `moment-servo teach`: a cell taught by showing it its object. With the
//! arm held at the desired view (the object's plane parallel to the image
//! plane at the measured depth Z_d), it takes a few frames from the camera,
//! segments the object in each, traces its outline, back-projects it onto
//! the object's plane, and writes the cell's files: the outline in metres,
//! the desired features s* measured on the frames, a tilt network learnt on
//! the outline, the calibration, the frames and a manifest. Every check runs
//! before anything is written.

use std::path::PathBuf;

#[derive(clap::Args)]
#[cfg_attr(not(feature = "hardware"), allow(dead_code))]
pub struct Args {
    /// The camera: aravis://[DEVICE], v4l2:///dev/videoN, sim://HOST:PORT, or
    /// (feature `ros2`) ros2:///IMAGE/TOPIC, its CameraInfo on the topic beside it.
    #[arg(long, value_name = "URI")]
    camera: String,
    /// The camera's calibration: a ROS camera_info YAML or an OpenCV
    /// FileStorage (YAML, XML). A ros2:// camera without it reads its CameraInfo.
    #[arg(long, value_name = "FILE")]
    calib: Option<PathBuf>,
    /// Z_d: the measured depth of the object's plane at the desired view, metres.
    #[arg(long, value_name = "Z_D")]
    depth_m: f64,
    /// The directory to write (new or empty): outline.poly, desired.json,
    /// net.json, camera_info.yaml, joints.json (with --arm), frames/,
    /// overlay.png, manifest.json.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// How many frames to take and average.
    #[arg(long, default_value_t = 5)]
    frames: usize,
    /// The object: the component nearest this pixel (default: nearest the image centre).
    #[arg(long, value_name = "U,V", value_delimiter = ',')]
    pick: Option<Vec<f64>>,
    /// The arm server, udp://HOST:PORT, or (feature `ros2`) its
    /// ros2:///joint_states topic: its joints are read before and after the
    /// frames (a moving arm is refused) and kept in joints.json.
    #[arg(long, value_name = "udp://HOST:PORT", requires = "robot")]
    arm: Option<String>,
    /// With --arm: the arm's key file (64 hex digits, mode 0600). Without it, only an arm on loopback.
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
    /// With --arm: the arm, a shipped robot (puma260, ur5e, fr3) or a robot file (its joint count).
    #[arg(long, value_name = "NAME|FILE.toml")]
    robot: Option<PathBuf>,
    /// Copy this tilt network to net.json instead of learning one.
    #[arg(long, value_name = "NET.json", conflicts_with = "no_learn")]
    net: Option<PathBuf>,
    /// Write no network (and no tilt reading in desired.json).
    #[arg(long)]
    no_learn: bool,
    /// The learnt network's grid: beta and gamma over [-R, R] degrees.
    #[arg(long, value_name = "R", default_value_t = 40.0)]
    range_deg: f64,
    /// The learnt network's grid spacing, degrees.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    step_deg: f64,
    /// Epochs of Levenberg-Marquardt; default the recipe's.
    #[arg(long)]
    max_epochs: Option<usize>,
    /// Wall-clock budget of the training, seconds.
    #[arg(long, default_value_t = 600.0)]
    time_limit_s: f64,
    #[command(flatten)]
    dds: super::ros2::DdsArgs,
}

#[cfg(not(feature = "hardware"))]
pub fn run(_: Args) -> anyhow::Result<()> {
    anyhow::bail!("this build has no camera sources: build with `cargo build --release --features hardware`")
}

#[cfg(feature = "hardware")]
pub use imp::run;

#[cfg(feature = "hardware")]
mod imp {
    use super::Args;
    use anyhow::{Context, Result, bail};
    use moment_servo_arm::Frame;
    use moment_servo_arm::camera_uri::open_camera;
    use moment_servo_arm::udp_arm::{UdpArm, UdpArmConfig};
    use moment_servo_core::estimator::{NetFile, NnTilt, TiltEstimator, View};
    use moment_servo_core::moments::CentralMoments;
    use moment_servo_vision::calib::Calibration;
    use moment_servo_vision::contour;
    use moment_servo_vision::segment::{Pipeline, PipelineConfig, Region, SegmentError};
    use serde_json::json;
    use sha2::Digest;
    use std::path::Path;
    use std::time::Duration;

    /// How far a joint may move between the readings before and after the
    /// frames, rad (0.06 deg: an arm held still reads within encoder noise).
    const JOINT_TOLERANCE_RAD: f64 = 1e-3;
    /// Douglas-Peucker's tolerance on the traced outline, pixels.
    const SIMPLIFY_PX: f64 = 0.1;
    /// Moments up to this order: the network's inputs and its re-centring.
    const ORDER: usize = 5 + moment_servo_core::estimator::recentre::EXTRA_ORDERS;

    /// One frame's measured features: x_g, y_g, a (normalized) and alpha (rad).
    struct Measured {
        mu: CentralMoments,
        s: [f64; 4],
    }

    pub fn run(args: Args) -> Result<()> {
        let z_d = args.depth_m;
        if !(z_d.is_finite() && z_d > 0.0) {
            bail!("--depth-m must be the positive, measured depth of the object's plane in metres, got {z_d}");
        }
        if !(1..=1000).contains(&args.frames) {
            bail!("--frames must be between 1 and 1000, got {}", args.frames);
        }
        let pick = match args.pick.as_deref() {
            None => None,
            Some([u, v]) if u.is_finite() && v.is_finite() => Some((*u, *v)),
            Some(p) => bail!("--pick takes one pixel, U,V, got {} numbers", p.len()),
        };
        super::super::args::out_new_dir(&args.out, "--out")?;
        // A ROS 2 camera or arm: one participant for both.
        let mut ros = ros_cell(&args)?;
        let (calib, calib_shown) = match &args.calib {
            Some(p) => (Calibration::from_file(p).with_context(|| format!("--calib {}", p.display()))?, p.display().to_string()),
            None => match ros.as_mut() {
                Some(r) => r.calibration()?,
                None => bail!("--calib FILE: the camera's calibration (a ros2:// camera reads its CameraInfo instead)"),
            },
        };
        let cam = calib.intrinsics;
        let given_net = match &args.net {
            Some(p) => {
                let text = std::fs::read_to_string(p).with_context(|| format!("--net {}", p.display()))?;
                NetFile::from_json(&text, &p.display().to_string())?;
                Some(text)
            }
            None => None,
        };
        // The arm, read before the frames.
        let mut arm = match &args.arm {
            Some(uri) => Some(connect_arm(uri, &args, ros.as_mut())?),
            None => None,
        };
        let before = arm.as_mut().map(|(a, _)| a.read(0)).transpose()?;
        let mut camera = match ros.as_mut().and_then(|r| r.take_camera()) {
            Some(c) => c,
            None => open_camera(&args.camera).with_context(|| format!("opening the camera {}", args.camera))?,
        };
        let mut frames: Vec<Frame> = Vec::with_capacity(args.frames);
        for k in 0..args.frames {
            let f = camera.frame().with_context(|| format!("frame {k} of {}", args.camera))?;
            if (f.width, f.height) != (cam.width, cam.height) {
                bail!(
                    "the camera gives {} x {} frames, and the calibration {} is for {} x {}: the calibration of another camera or mode",
                    f.width,
                    f.height,
                    calib_shown,
                    cam.width,
                    cam.height
                );
            }
            frames.push(f);
        }
        drop(camera);
        let joints = match (&mut arm, &before) {
            (Some((a, robot)), Some(b)) => {
                let after = a.read(b.0)?;
                let moved = b.1.iter().zip(&after.1).map(|(x, y)| (y - x).abs()).enumerate().max_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((j, d)) = moved
                    && d > JOINT_TOLERANCE_RAD
                {
                    bail!(
                        "the arm moved while the frames were taken (joint {} by {:.3} deg, more than {:.3} deg): hold it still at the desired view",
                        j + 1,
                        d.to_degrees(),
                        JOINT_TOLERANCE_RAD.to_degrees()
                    );
                }
                Some(json!({
                    "robot": robot,
                    "before_rad": b.1,
                    "after_rad": after.1,
                    "largest_change_rad": moved.map_or(0.0, |m| m.1),
                    "tolerance_rad": JOINT_TOLERANCE_RAD,
                }))
            }
            _ => None,
        };
        // Segmentation, each frame acquired afresh at the same seed.
        let full = f64::from((1u32 << frames[0].significant_bits) - 1);
        let mut cfg = PipelineConfig::new(0.0, full);
        cfg.distortion = calib.distortion;
        let centre = ((f64::from(cam.width) - 1.0) / 2.0, (f64::from(cam.height) - 1.0) / 2.0);
        let seed = pick.unwrap_or(centre);
        let mut regions: Vec<Region> = Vec::new();
        let mut measured: Vec<Measured> = Vec::new();
        for (k, f) in frames.iter().enumerate() {
            let mut p = Pipeline::new(cfg, cam);
            p.seed(seed);
            let (m, region) = p.process(&f.view(), ORDER).map_err(|e| match e {
                SegmentError::BadFrame(e) => anyhow::anyhow!("frame {k}: {e}"),
                e => anyhow::anyhow!("frame {k}: no object to teach: {e}"),
            })?;
            if pick.is_none() {
                check_unambiguous(f, &region, centre, cfg.min_area_px).with_context(|| format!("frame {k}"))?;
            }
            let mu = CentralMoments::from_raw(&m).with_context(|| format!("frame {k}: the region's moments"))?;
            let alpha = mu.alpha().map_err(|e| anyhow::anyhow!("frame {k}: the region's orientation: {e}"))?;
            measured.push(Measured { s: [mu.xg(), mu.yg(), mu.area(), alpha], mu });
            regions.push(region);
        }
        // The frames' mean weights, over the union of their boxes.
        let (w, h) = (cam.width as usize, cam.height as usize);
        let ub = regions.iter().fold([w, h, 0, 0], |b, r| {
            let q = r.weights_box;
            [b[0].min(q[0]), b[1].min(q[1]), b[2].max(q[2]), b[3].max(q[3])]
        });
        let (bw, bh) = (ub[2] + 1 - ub[0], ub[3] + 1 - ub[1]);
        let mut mean = vec![0f32; bw * bh];
        for r in &regions {
            let [x0, y0, x1, _] = r.weights_box;
            let rw = x1 + 1 - x0;
            for (i, wt) in r.weights.iter().enumerate() {
                let (x, y) = (x0 + i % rw - ub[0], y0 + i / rw - ub[1]);
                mean[y * bw + x] += wt / regions.len() as f32;
            }
        }
        let outline_px = contour::weights_outline(&mean, ub, SIMPLIFY_PX)?;
        let border_px = contour::check_border(&outline_px, cam.width, cam.height)?;
        let outline_m = contour::back_project(&outline_px, &cam, &calib.distortion, z_d)?;
        let area_m2 = contour::signed_area(&outline_m).abs();
        let poly = poly_text(&args, &outline_m, outline_px.len(), area_m2);
        // The network: given, learnt on the outline, or none.
        let net_text = match (given_net, args.no_learn) {
            (Some(t), _) => Some(t),
            (None, true) => None,
            (None, false) => Some(learn(&args, &poly, &cam, z_d)?),
        };
        let tilt = match &net_text {
            Some(t) => Some(read_tilt(t, &measured)?),
            None => None,
        };
        let desired = desired_json(&measured, &cam, z_d, tilt, frames.len());
        // Everything is checked: the files.
        write_all(&args, &calib, &frames, &outline_px, &poly, &desired, net_text.as_deref(), joints.as_ref())?;
        eprintln!(
            "taught: {} vertices, area {:.3} cm^2 at Z_d = {z_d} m, {:.1} px from the border, over {} frames",
            outline_m.len(),
            area_m2 * 1e4,
            border_px,
            frames.len()
        );
        println!("taught cell: {}", args.out.display());
        Ok(())
    }

    /// Where the arm's joints are read from: the keyed link, or a ROS 2
    /// JointState topic.
    enum Joints {
        Udp(Box<UdpArm>),
        #[cfg(feature = "ros2")]
        Ros(Box<ros::Joints>),
    }

    impl Joints {
        /// A fresh reading after sequence `after`: its sequence and joints, rad.
        fn read(&mut self, after: u64) -> Result<(u64, Vec<f64>)> {
            match self {
                Joints::Udp(arm) => {
                    let s = arm.wait_state(after, Duration::from_secs(2)).context("waiting for the arm's state")?;
                    Ok((s.sequence, s.q_rad))
                }
                #[cfg(feature = "ros2")]
                Joints::Ros(j) => j.read(after),
            }
        }
    }

    /// Connects to the arm at `uri` (the joint count of `--robot`).
    fn connect_arm(uri: &str, args: &Args, ros: Option<&mut RosCell>) -> Result<(Joints, String)> {
        let robot_spec = args.robot.as_deref().context("--arm needs --robot")?;
        let (name, robot) = super::super::taught::open_robot(robot_spec)?;
        if uri.starts_with("ros2://") {
            #[cfg(feature = "ros2")]
            if let Some(r) = ros {
                return Ok((Joints::Ros(Box::new(r.joints(uri, &robot)?)), name));
            }
            let _ = ros;
            bail!("--arm {uri}: a ROS 2 arm needs the feature `ros2` (cargo build --release --features ros2)");
        }
        let addr = super::super::arm_link::parse_uri(uri, "--arm")?;
        let key = super::super::arm_link::key(args.key.as_deref())?;
        let udp = super::super::arm_link::connect(UdpArmConfig { key, ..UdpArmConfig::new(addr, robot.dof()) })?;
        Ok((Joints::Udp(Box::new(udp)), name))
    }

    #[cfg(feature = "ros2")]
    use ros::RosCell;

    /// The ROS 2 participant of a ros2:// camera or arm, if either is one.
    #[cfg(feature = "ros2")]
    fn ros_cell(args: &Args) -> Result<Option<RosCell>> {
        let any = args.camera.starts_with("ros2://") || args.arm.as_deref().is_some_and(|a| a.starts_with("ros2://"));
        if !any {
            return Ok(None);
        }
        Ok(Some(RosCell::open(&args.camera, &args.dds)?))
    }

    #[cfg(not(feature = "ros2"))]
    enum RosCell {}

    #[cfg(not(feature = "ros2"))]
    impl RosCell {
        fn calibration(&mut self) -> Result<(Calibration, String)> {
            match *self {}
        }
        fn take_camera(&mut self) -> Option<Box<dyn moment_servo_arm::Camera>> {
            match *self {}
        }
    }

    #[cfg(not(feature = "ros2"))]
    fn ros_cell(args: &Args) -> Result<Option<RosCell>> {
        if args.camera.starts_with("ros2://") || args.arm.as_deref().is_some_and(|a| a.starts_with("ros2://")) {
            bail!("a ros2:// camera or arm needs the feature `ros2` (cargo build --release --features ros2)");
        }
        Ok(None)
    }

    /// A ROS 2 camera (`ros2:///IMAGE/TOPIC`: its images, and its
    /// CameraInfo on the topic beside it) and joint states
    /// (`ros2:///joint_states`, read by the joint names of the arm's model).
    #[cfg(feature = "ros2")]
    mod ros {
        use anyhow::{Context, Result, bail};
        use moment_servo_arm::Camera;
        use moment_servo_core::robot::Robot;
        use moment_servo_vision::calib::Calibration;
        use ros2_client::{Node, Subscription};
        use std::sync::Arc;
        use std::sync::atomic::AtomicBool;
        use std::time::{Duration, Instant};

        use crate::ros2::dds::{self, Network};
        use crate::ros2::msg::{CameraInfo, Image, JointState};
        use crate::ros2::node::{Counters, POLL, RosArm, RosCamera};

        /// How long the first CameraInfo, image or joint state may take.
        const FIRST: Duration = Duration::from_secs(10);

        pub struct RosCell {
            node: Node,
            net: Network,
            camera: Option<Box<dyn Camera>>,
            info: Option<(String, Subscription<CameraInfo>)>,
        }

        /// The topic of `ros2:///a/b`: `/a/b`.
        fn topic(uri: &str) -> Result<String> {
            match uri.strip_prefix("ros2://") {
                Some(t) if t.starts_with('/') && t.len() > 1 => Ok(t.to_string()),
                _ => bail!("`{uri}`: expected ros2:///TOPIC (a ROS 2 topic name after ros2://)"),
            }
        }

        impl RosCell {
            /// The participant, on `dds`'s domain and interfaces; the camera's
            /// subscriptions where `camera` is a ros2:// URI.
            pub fn open(camera: &str, dds_args: &crate::cli::ros2::DdsArgs) -> Result<Self> {
                let net = Network { domain_id: dds_args.domain_id, only: dds_args.interfaces.clone() };
                let mut node = dds::node("moment_servo_teach", &net)?;
                let (cam, info) = if camera.starts_with("ros2://") {
                    let images = topic(camera)?;
                    let info_topic = match images.rfind('/') {
                        Some(0) | None => "/camera_info".to_string(),
                        Some(k) => format!("{}/camera_info", &images[..k]),
                    };
                    let sub = dds::subscription::<Image>(&mut node, &images, dds::sensor_data())?;
                    let info = dds::subscription::<CameraInfo>(&mut node, &info_topic, dds::reliable())?;
                    let c = RosCamera::new(sub, FIRST, Arc::new(AtomicBool::new(false)), Arc::new(Counters::default()));
                    (Some(Box::new(c) as Box<dyn Camera>), Some((info_topic, info)))
                } else {
                    (None, None)
                };
                Ok(Self { node, net, camera: cam, info })
            }

            /// The ros2:// camera, once.
            pub fn take_camera(&mut self) -> Option<Box<dyn Camera>> {
                self.camera.take()
            }

            /// The camera's calibration from its CameraInfo (the first that comes).
            pub fn calibration(&mut self) -> Result<(Calibration, String)> {
                let Some((name, sub)) = &self.info else {
                    bail!("--calib FILE: the camera's calibration (a ros2:// camera reads its CameraInfo instead)");
                };
                let start = Instant::now();
                while start.elapsed() < FIRST {
                    if let Some((ci, _)) = sub.take().map_err(|e| anyhow::anyhow!("reading {name}: {e:?}"))? {
                        let (intrinsics, distortion) = crate::cli::ros2::intrinsics_of(&ci).with_context(|| name.clone())?;
                        return Ok((Calibration { intrinsics, distortion }, name.clone()));
                    }
                    std::thread::sleep(POLL);
                }
                bail!(
                    "no CameraInfo on {name} within {} s (domain {}): give --calib FILE, or start the camera driver",
                    FIRST.as_secs(),
                    self.net.domain_id
                )
            }

            /// The joint states of `uri` for `robot`'s joints.
            pub fn joints(&mut self, uri: &str, robot: &Robot) -> Result<Joints> {
                let t = topic(uri)?;
                let sub = dds::subscription::<JointState>(&mut self.node, &t, dds::reliable())?;
                Ok(Joints { topic: t, sub, names: robot.joint_names().iter().map(|n| n.to_string()).collect(), sequence: 0 })
            }
        }

        /// A JointState topic as joint readings.
        pub struct Joints {
            topic: String,
            sub: Subscription<JointState>,
            names: Vec<String>,
            sequence: u64,
        }

        impl Joints {
            /// The newest JointState that came after reading `after` (its
            /// sequence counts the messages taken), in the model's joint order.
            pub fn read(&mut self, after: u64) -> Result<(u64, Vec<f64>)> {
                let start = Instant::now();
                let mut newest = None;
                while start.elapsed() < FIRST {
                    while let Some((js, _)) = self.sub.take().map_err(|e| anyhow::anyhow!("reading {}: {e:?}", self.topic))? {
                        self.sequence += 1;
                        newest = Some(js);
                    }
                    if let Some(js) = newest.take()
                        && self.sequence > after
                    {
                        let (q, _) = RosArm::reorder(&self.names, &js).map_err(|e| anyhow::anyhow!("{}: {e}", self.topic))?;
                        return Ok((self.sequence, q));
                    }
                    std::thread::sleep(POLL);
                }
                bail!("no joint state on {} within {} s", self.topic, FIRST.as_secs())
            }
        }
    }

    /// Refuses a frame in which another candidate lies nearly as far from
    /// the image centre as the chosen one (within 10 % of its distance, or
    /// 5 px): the object is then for `--pick` to name.
    fn check_unambiguous(f: &Frame, region: &Region, centre: (f64, f64), min_px: usize) -> Result<()> {
        if region.components < 2 {
            return Ok(());
        }
        let full = f64::from((1u32 << f.significant_bits) - 1);
        let (w, h) = (f.width as usize, f.height as usize);
        let mask: Vec<bool> =
            (0..w * h).map(|i| f.intensity((i % w) as u32, (i / w) as u32).is_some_and(|x| x * full > region.threshold)).collect();
        let mut d: Vec<(f64, (f64, f64))> = contour::components(&mask, w, min_px)
            .into_iter()
            .filter(|c| !c.touches_border)
            .map(|c| ((c.centroid_px.0 - centre.0).hypot(c.centroid_px.1 - centre.1), c.centroid_px))
            .collect();
        d.sort_by(|a, b| a.0.total_cmp(&b.0));
        if let [a, b, ..] = d[..]
            && b.0 - a.0 < (0.1 * b.0).max(5.0)
        {
            bail!(
                "two candidate objects lie nearly as far from the image centre, at ({:.0}, {:.0}) px and ({:.0}, {:.0}) px ({:.0} and {:.0} px away): name one with --pick U,V",
                a.1.0,
                a.1.1,
                b.1.0,
                b.1.1,
                a.0,
                b.0
            );
        }
        Ok(())
    }

    fn poly_text(args: &Args, outline_m: &[[f64; 2]], n: usize, area_m2: f64) -> String {
        let mut s = format!(
            "# The object's outline in metres, in its plane at the desired view (x along the image's u, y along its v),\n\
             # taught by `moment-servo teach` {}: camera {}, calibration {}, Z_d = {} m, {} frames.\n\
             # The contour at 1/2 of the frames' mean region weights, undistorted, back-projected at Z_d,\n\
             # simplified within {} px: {} vertices, area {:.6e} m^2.\n",
            env!("CARGO_PKG_VERSION"),
            args.camera,
            args.calib.as_ref().map_or_else(|| "its CameraInfo".to_string(), |p| p.display().to_string()),
            args.depth_m,
            args.frames,
            SIMPLIFY_PX,
            n,
            area_m2
        );
        for p in outline_m {
            s.push_str(&format!("{:.9} {:.9}\n", p[0], p[1]));
        }
        s
    }

    /// The workbench's learn pipeline on the taught outline: the recipe,
    /// the grid, the verdict, the training and the evaluation, as `learn`.
    fn learn(args: &Args, poly: &str, cam: &moment_servo_core::camera::Intrinsics, z_d: f64) -> Result<String> {
        use moment_servo_workbench::learn::{Level, Options, Outline, Plan, verdict};
        let opts = Options {
            camera: *cam,
            depth_m: z_d,
            depth_range_m: (z_d.min(0.1), z_d.max(0.6)),
            range_deg: args.range_deg,
            step_deg: args.step_deg,
            max_epochs: args.max_epochs,
            time_limit_s: args.time_limit_s,
            ..Options::default()
        };
        let outline = Outline::parse(poly, "outline.poly", "outline")?;
        let plan = Plan::new(outline, &opts)?;
        eprintln!("learn: recipe inputs {}, {} epochs", plan.recipe.inputs_text(), plan.recipe.max_epochs);
        let t0 = std::time::Instant::now();
        let grid = plan.grid(&|| {})?;
        let (_, verdict) = plan.check_grid(&grid)?;
        if verdict.level == Level::Refuse {
            bail!("the taught outline: {verdict} (teach with --no-learn, or learn it with `moment-servo learn --force`)");
        }
        let file = plan.train(&grid, &verdict, &|_, _| {})?;
        let e = plan.evaluate(&file, &|| {})?;
        if let Some((Level::Refuse, why)) = verdict::of_errors(e.stats.rms_beta_deg, e.stats.rms_gamma_deg) {
            bail!("the taught outline: no network written: {why}");
        }
        eprintln!(
            "learn: {} epochs in {:.1} s; half-step grid RMS {:.3} / {:.3} deg, largest {:.3} / {:.3} deg (beta / gamma)",
            file.training.report.epochs,
            t0.elapsed().as_secs_f64(),
            e.stats.rms_beta_deg,
            e.stats.rms_gamma_deg,
            e.stats.max_beta_deg,
            e.stats.max_gamma_deg
        );
        Ok(file.to_json())
    }

    /// The network's (beta, gamma) on each taught frame, degrees.
    fn read_tilt(net: &str, measured: &[Measured]) -> Result<Vec<[f64; 2]>> {
        let est = NnTilt::new(NetFile::from_json(net, "net.json")?)?;
        measured
            .iter()
            .enumerate()
            .map(|(k, m)| {
                let t = est.estimate(&View { mu: &m.mu, c_t_o: None }).with_context(|| format!("frame {k}: the network's reading"))?;
                Ok([t.beta.to_degrees(), t.gamma.to_degrees()])
            })
            .collect()
    }

    /// Mean and standard deviation.
    fn stats(v: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
        let n = v.clone().count().max(1) as f64;
        let mean = v.clone().sum::<f64>() / n;
        (mean, (v.map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt())
    }

    fn desired_json(
        measured: &[Measured],
        cam: &moment_servo_core::camera::Intrinsics,
        z_d: f64,
        tilt: Option<Vec<[f64; 2]>>,
        n: usize,
    ) -> serde_json::Value {
        let s = |k: usize| stats(measured.iter().map(move |m| m.s[k]));
        let ((xg, sxg), (yg, syg), (a, sa), (al, sal)) = (s(0), s(1), s(2), s(3));
        let mut v = json!({
            "frames": n,
            "depth_m": z_d,
            "x_g": xg, "y_g": yg, "a": a, "alpha": al,
            "x_g_px": xg * cam.px, "y_g_px": yg * cam.py, "a_px2": a * cam.px * cam.py, "alpha_deg": al.to_degrees(),
            "spread": {
                "x_g": sxg, "y_g": syg, "a": sa, "alpha": sal,
                "x_g_px": sxg * cam.px, "y_g_px": syg * cam.py, "a_px2": sa * cam.px * cam.py, "alpha_deg": sal.to_degrees(),
            },
            "per_frame": measured.iter().map(|m| json!({"x_g": m.s[0], "y_g": m.s[1], "a": m.s[2], "alpha": m.s[3]})).collect::<Vec<_>>(),
        });
        if let Some(t) = tilt {
            let (b, sb) = stats(t.iter().map(|x| x[0]));
            let (g, sg) = stats(t.iter().map(|x| x[1]));
            v["beta_deg"] = json!(b);
            v["gamma_deg"] = json!(g);
            v["spread"]["beta_deg"] = json!(sb);
            v["spread"]["gamma_deg"] = json!(sg);
        }
        v
    }

    /// The first frame in colour with the outline drawn over it in red and
    /// its vertices in yellow.
    fn overlay(f: &Frame, outline_px: &[[f64; 2]]) -> image::RgbImage {
        let gray = moment_servo_vision::segment::segmented_image(f, None).image;
        let mut img = image::RgbImage::from_fn(gray.width(), gray.height(), |x, y| {
            let g = gray.get_pixel(x, y)[0];
            image::Rgb([g, g, g])
        });
        let mut put = |x: f64, y: f64, c: [u8; 3]| {
            let (u, v) = (x.round(), y.round());
            if u >= 0.0 && v >= 0.0 && u < f64::from(img.width()) && v < f64::from(img.height()) {
                img.put_pixel(u as u32, v as u32, image::Rgb(c));
            }
        };
        let n = outline_px.len();
        for i in 0..n {
            let (a, b) = (outline_px[i], outline_px[(i + 1) % n]);
            let steps = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()) * 2.0).ceil().max(1.0) as usize;
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                put(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), [255, 40, 40]);
            }
        }
        for p in outline_px {
            put(p[0], p[1], [255, 230, 0]);
        }
        img
    }

    #[allow(clippy::too_many_arguments)]
    fn write_all(
        args: &Args,
        calib: &Calibration,
        frames: &[Frame],
        outline_px: &[[f64; 2]],
        poly: &str,
        desired: &serde_json::Value,
        net: Option<&str>,
        joints: Option<&serde_json::Value>,
    ) -> Result<()> {
        let out = &args.out;
        std::fs::create_dir_all(out.join("frames")).with_context(|| format!("cannot create {}", out.display()))?;
        let mut files: Vec<(String, &str)> = Vec::new();
        let write = |rel: &str, bytes: &[u8]| -> Result<()> {
            let p = out.join(rel);
            std::fs::write(&p, bytes).with_context(|| format!("cannot write {}", p.display()))
        };
        write("outline.poly", poly.as_bytes())?;
        files.push(("outline.poly".into(), "the object's outline in metres (a polygon file, as `learn --target` reads it)"));
        write("desired.json", (serde_json::to_string_pretty(desired)? + "\n").as_bytes())?;
        files.push((
            "desired.json".into(),
            "s* measured on the frames: x_g, y_g, a, alpha (and the network's beta, gamma), with their spread",
        ));
        if let Some(n) = net {
            write("net.json", n.as_bytes())?;
            let what = if args.net.is_some() { "the tilt network given (--net)" } else { "the tilt network learnt on the outline" };
            files.push(("net.json".into(), what));
        }
        let name = args.camera.split("://").next().unwrap_or("camera");
        write("camera_info.yaml", calib.to_camera_info_yaml(name).as_bytes())?;
        files.push(("camera_info.yaml".into(), "the calibration used, as a ROS camera_info"));
        if let Some(j) = joints {
            write("joints.json", (serde_json::to_string_pretty(j)? + "\n").as_bytes())?;
            files.push(("joints.json".into(), "the arm's joints before and after the frames, rad"));
        }
        for (k, f) in frames.iter().enumerate() {
            let rel = format!("frames/frame_{k}.png");
            let img = moment_servo_vision::segment::segmented_image(f, None).image;
            img.save(out.join(&rel)).with_context(|| format!("cannot write {}", out.join(&rel).display()))?;
            files.push((rel, "a frame the features were measured on (8 bits)"));
        }
        overlay(&frames[0], outline_px)
            .save(out.join("overlay.png"))
            .with_context(|| format!("cannot write {}/overlay.png", out.display()))?;
        files.push(("overlay.png".into(), "the outline over the first frame"));
        let mut listed = Vec::new();
        for (rel, what) in &files {
            let bytes = std::fs::read(out.join(rel)).with_context(|| format!("cannot read back {}", out.join(rel).display()))?;
            let digest = sha2::Sha256::digest(&bytes);
            let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
            listed.push(json!({"file": rel, "what": what, "bytes": bytes.len(), "sha256": hex}));
        }
        let manifest = json!({
            "moment_servo_version": env!("CARGO_PKG_VERSION"),
            "command": std::env::args().collect::<Vec<_>>(),
            "arguments": {
                "camera": args.camera,
                "calib": args.calib.as_ref().map_or_else(|| format!("{} (CameraInfo)", args.camera), |p| p.display().to_string()),
                "depth_m": args.depth_m,
                "frames": args.frames,
                "pick": args.pick,
                "arm": args.arm,
                "robot": args.robot.as_ref().map(|p| p.display().to_string()),
                "net": args.net.as_ref().map(|p| p.display().to_string()),
                "no_learn": args.no_learn,
                "range_deg": args.range_deg,
                "step_deg": args.step_deg,
                "max_epochs": args.max_epochs,
                "time_limit_s": args.time_limit_s,
            },
            "files": listed,
        });
        let p: &Path = &out.join("manifest.json");
        std::fs::write(p, serde_json::to_string_pretty(&manifest)? + "\n").with_context(|| format!("cannot write {}", p.display()))?;
        Ok(())
    }

    #[cfg(test)]
    mod tests {
        use super::*;
        use moment_servo_arm::Pixels;
        use moment_servo_core::camera::Intrinsics;

        /// A 200 x 120 frame, dark, with bright 14 x 14 squares centred at `blobs`.
        fn frame(blobs: &[(usize, usize)]) -> Frame {
            let (w, h) = (200usize, 120usize);
            let mut px = vec![20u8; w * h];
            for &(cx, cy) in blobs {
                for y in cy - 7..cy + 7 {
                    for x in cx - 7..cx + 7 {
                        px[y * w + x] = 230;
                    }
                }
            }
            Frame::new(w as u32, h as u32, Pixels::Mono8(px), 8, std::time::Instant::now(), 0).unwrap()
        }

        fn check(blobs: &[(usize, usize)]) -> Result<()> {
            let cam = Intrinsics { width: 200, height: 120, px: 300.0, py: 300.0, u0: 99.5, v0: 59.5 };
            let f = frame(blobs);
            let cfg = PipelineConfig::new(0.0, 255.0);
            let centre = (99.5, 59.5);
            let mut p = Pipeline::new(cfg, cam);
            p.seed(centre);
            let (_, region) = p.process(&f.view(), 2).map_err(|e| anyhow::anyhow!("{e}"))?;
            check_unambiguous(&f, &region, centre, cfg.min_area_px)
        }

        /// Two objects as far from the centre, either side of it, are for
        /// --pick to name; one nearer than the other is taken.
        #[test]
        fn two_equal_candidates_are_refused_and_a_nearer_one_is_taken() {
            let e = check(&[(60, 60), (140, 60)]).unwrap_err().to_string();
            assert!(e.contains("two candidate objects") && e.contains("--pick"), "{e}");
            check(&[(90, 60), (160, 60)]).unwrap();
            check(&[(100, 60)]).unwrap();
        }
    }
}
