//! The loop on a plant with a real clock: its time is the plant's, each
//! step's latency and deadline come from the plant and the source, and a
//! frame older than the bound is a safe stop. The clock here is a fake one
//! that the plant advances, so the test is exact and takes no wall time.

use moment_servo_core::camera::Intrinsics;
use moment_servo_core::control::Law;
use moment_servo_core::control::tahri::InvariantPair;
use moment_servo_core::moments::Moments;
use moment_servo_core::servo::plant::CommandTiming;
use moment_servo_core::servo::{FreeCamera, Method, Plant, PlantError, Servo, ServoConfig, Step, StopReason, StopRules};
use moment_servo_core::source::{ExactCamera, MomentSource, SourceError};
use moment_servo_core::target::Target;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector6};
use std::time::{Duration, Instant};

/// A free camera on a fake clock: each `apply` takes `step` of it (the
/// step's work and its wait), every `slow_every`-th one `slow` instead. The
/// command's send is dated on the host's clock, as the frames are.
struct ClockedCamera {
    cam: FreeCamera,
    now: Duration,
    step: Duration,
    slow: Duration,
    slow_every: usize,
    applied: usize,
    last: Option<CommandTiming>,
}

impl Plant for ClockedCamera {
    fn c_t_o(&self) -> Isometry3<f64> {
        self.cam.c_t_o()
    }
    fn b_t_c(&self) -> Isometry3<f64> {
        self.cam.b_t_c()
    }
    fn apply(&mut self, u: &Vector6<f64>, _dt_s: f64) -> Result<(), PlantError> {
        self.applied += 1;
        let held = if self.applied.is_multiple_of(self.slow_every) { self.slow } else { self.step };
        self.last = Some(CommandTiming { sent: Instant::now(), deadline_missed: held > self.step });
        // The camera moves at u for as long as the command is held.
        self.cam.apply(u, held.as_secs_f64())?;
        self.now += held;
        Ok(())
    }
    fn stop(&mut self) {}
    fn clock_s(&self) -> Option<f64> {
        Some(self.now.as_secs_f64())
    }
    fn last_command(&self) -> Option<CommandTiming> {
        self.last
    }
}

/// The exact camera whose frames are `age` old when the loop asks.
struct Delayed {
    inner: ExactCamera,
    age: Duration,
}

impl MomentSource for Delayed {
    fn moments(&self, target: &Target, c_t_o: &Isometry3<f64>, order: usize) -> Result<Moments, SourceError> {
        self.inner.moments(target, c_t_o, order)
    }
    fn intrinsics(&self) -> &Intrinsics {
        self.inner.intrinsics()
    }
    fn capture_time(&self) -> Option<Instant> {
        Instant::now().checked_sub(self.age)
    }
}

fn config(stop: StopRules) -> ServoConfig {
    ServoConfig {
        method: Method::TRUE_ANGLES,
        law: Law::default(),
        period_s: 0.05,
        z_d: 0.1,
        cx: 1.0,
        cy: 1.0,
        tahri_pair: InvariantPair::STAR,
        stop,
    }
}

fn start() -> Isometry3<f64> {
    let r = UnitQuaternion::from_euler_angles(0.2, -0.15, 0.4);
    Isometry3::from_parts(Translation3::new(-0.01, 0.015, 0.2), r)
}

/// Runs the loop on the clocked camera; the source's frames are `age` old.
fn run(stop: StopRules, step_ms: u64, slow_ms: u64, age_ms: u64) -> (moment_servo_core::servo::Outcome, Vec<Step>, FreeCamera) {
    let target = Target::star().unwrap();
    let cd_t_o = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.1), UnitQuaternion::identity());
    let src = Delayed { inner: ExactCamera { cam: Intrinsics::default() }, age: Duration::from_millis(age_ms) };
    let servo = Servo::new(config(stop), &target, &src, None, &cd_t_o).unwrap();
    let mut plant = ClockedCamera {
        cam: FreeCamera { b_t_c: Isometry3::identity(), b_t_o: start() },
        now: Duration::ZERO,
        step: Duration::from_millis(step_ms),
        slow: Duration::from_millis(slow_ms),
        slow_every: 5,
        applied: 0,
        last: None,
    };
    let mut steps = Vec::new();
    let out = servo.run(&mut plant, |s| {
        steps.push(s.clone());
    });
    (out, steps, plant.cam)
}

/// The loop's time is the plant's clock: slow steps (every fifth held 150
/// ms, not 50) are logged with their real duration and as deadline misses,
/// and the run converges in the same time and along the same path as one
/// whose steps all keep the period, since the twist is a velocity the plant
/// integrates over the time it really applies.
#[test]
fn a_plant_with_a_clock_stamps_every_step_with_it() {
    let (steady, s_steps, s_cam) = run(StopRules::default(), 50, 50, 0);
    let (slow, steps, cam) = run(StopRules::default(), 50, 150, 0);
    assert_eq!((steady.reason, slow.reason), (StopReason::Converged, StopReason::Converged), "{} / {}", steady.detail, slow.detail);
    assert!(s_steps.iter().skip(1).all(|s| (s.step_s - 0.05).abs() < 1e-9 && !s.deadline_missed));
    // Step k + 1 starts when command k ends: every fifth command was held 150 ms.
    for (k, s) in steps.iter().enumerate().skip(1) {
        let want = if k % 5 == 0 { 0.15 } else { 0.05 };
        assert!((s.step_s - want).abs() < 1e-9, "step {k}: {} s", s.step_s);
        assert!((s.t_s - steps[k - 1].t_s - want).abs() < 1e-9);
    }
    assert_eq!(steps.iter().filter(|s| s.deadline_missed).count(), (steps.len() - 1) / 5);
    assert!((slow.t_s - steps.last().unwrap().t_s).abs() < 1e-12);
    // Converged in the same time, within the settle rule's 3 steps (slow
    // ones, 150 ms each), in fewer steps.
    eprintln!("steady: {} steps, {} s; slow: {} steps, {} s", steady.steps, steady.t_s, slow.steps, slow.t_s);
    assert!((slow.t_s - steady.t_s).abs() <= 3.0 * 0.15 + 1e-9, "{} s against {} s", slow.t_s, steady.t_s);
    assert!(slow.steps < steady.steps);
    // The same final pose, and the same path within 2 %.
    let path = |v: &[Step]| v.windows(2).map(|w| (w[1].b_t_c.translation.vector - w[0].b_t_c.translation.vector).norm()).sum::<f64>();
    let (p_steady, p_slow) = (path(&s_steps), path(&steps));
    eprintln!("path {p_slow} m against {p_steady} m");
    assert!((p_slow / p_steady - 1.0).abs() < 0.02, "path {p_slow} m against {p_steady} m");
    assert!((cam.b_t_c.translation.vector - s_cam.b_t_c.translation.vector).norm() < 1e-4);
    // Fresh frames: the latency is the loop's own compute.
    assert!(steps.iter().all(|s| s.latency_s >= 0.0 && s.latency_s.is_finite()));
}

/// A frame older than `max_latency_s` when the command would leave is a safe
/// stop, `latency_bound`, at the first step: no command is sent, and the
/// step is logged with the frame's age.
#[test]
fn a_frame_older_than_the_bound_is_a_safe_stop_before_any_command() {
    let stop = StopRules { max_latency_s: Some(0.1), ..StopRules::default() };
    let (out, steps, cam) = run(stop, 50, 50, 150);
    assert_eq!(out.reason, StopReason::LatencyBound, "{}", out.detail);
    assert_eq!(out.reason.name(), "latency_bound");
    assert!(out.detail.contains("bound of 100.0 ms"), "{}", out.detail);
    assert_eq!((out.steps, steps.len()), (0, 1));
    assert!(steps[0].latency_s > 0.1);
    assert_eq!(cam.b_t_c, Isometry3::identity(), "the camera moved");
    // Under the bound the same run converges.
    let (ok, steps, _) = run(StopRules { max_latency_s: Some(10.0), ..StopRules::default() }, 50, 50, 150);
    assert_eq!(ok.reason, StopReason::Converged, "{}", ok.detail);
    assert!(steps.iter().all(|s| s.latency_s >= 0.15), "every frame is 150 ms old when its command leaves");
}
