//! Property tests over the arm link's inputs, a fixed number of cases per CI
//! run (proptest's seed is fixed by `PROPTEST_RNG_SEED` when set): the decoder
//! on random and mutated valid datagrams, and the supervisor on random
//! sequences of commands, requests, ticks and e-stops. The server's own
//! handling of datagrams is fuzzed beside it (`arm_server`'s unit tests),
//! where its private state can be stepped without threads.

use moment_servo_link::ArmCounters;
use moment_servo_link::ArmStatus;
use moment_servo_link::driver::JointReading;
use moment_servo_link::key::ArmKey;
use moment_servo_link::protocol::{
    self, ChallengeMsg, CommandMsg, Envelope, HelloMsg, LinkFlags, MacKey, Message, RequestAction, RequestMsg, RequestResult, StateMsg,
};
use moment_servo_link::safety::{SafetyConfig, Supervisor};
use proptest::prelude::*;
use std::time::Duration;

/// Datagrams fed to the decoder per run: random ones and mutated valid ones.
const DECODER_CASES: u32 = 20_000;
/// Random operation sequences fed to the supervisor per run.
const SUPERVISOR_CASES: u32 = 2_000;

fn key() -> MacKey {
    MacKey::session(&ArmKey::from_bytes([3; 32]), 11, &[1; 16], &[2; 16])
}

fn valid(kind: u8, n: usize) -> (Vec<u8>, MacKey) {
    let hk = MacKey::handshake(&ArmKey::from_bytes([3; 32]));
    let message = match kind % 5 {
        0 => Message::State(StateMsg {
            sequence: 9,
            arm_time_ns: 1,
            period_us: 2000,
            status: ArmStatus { enabled: true, homed: true, ..Default::default() },
            link: LinkFlags::default(),
            request_id: 1,
            request_result: RequestResult::Ok,
            last_command_latency_us: None,
            last_command_sequence: 8,
            q_rad: vec![0.1; n],
            qd_rad_s: vec![0.2; n],
            qd_out_rad_s: vec![0.3; n],
            counters: ArmCounters::default(),
        }),
        1 => Message::Command(CommandMsg { state_sequence: 9, validity_us: 20_000, qd_rad_s: vec![0.1; n] }),
        2 => Message::Request(RequestMsg { id: 4, action: RequestAction::Enable }),
        3 => Message::Hello(HelloMsg { controller_nonce: [5; 16] }),
        _ => Message::Challenge(ChallengeMsg { controller_nonce: [5; 16], arm_nonce: [6; 16] }),
    };
    let handshake = matches!(message, Message::Hello(_) | Message::Challenge(_));
    let session = if matches!(message, Message::Hello(_)) { 0 } else { 11 };
    let k = if handshake { hk } else { key() };
    (protocol::encode(&Envelope { session, counter: 3, message }, &k).unwrap(), k)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: DECODER_CASES, ..ProptestConfig::default() })]

    /// Any bytes: `peek` and `decode` return, never panic, and random bytes
    /// never pass the MAC.
    #[test]
    fn random_datagrams_never_panic_or_pass(bytes in proptest::collection::vec(any::<u8>(), 0..700), magic in any::<bool>()) {
        let mut b = bytes;
        if magic && b.len() >= 10 {
            // Give the structure checks a chance: a real header's start.
            b[..6].copy_from_slice(b"MSRV\x02\x00");
            let len = b.len() as u16;
            b[8..10].copy_from_slice(&len.to_le_bytes());
        }
        let _ = protocol::peek(&b);
        prop_assert!(protocol::decode(&b, &key()).is_err());
    }

    /// A valid datagram of any type with bytes changed, cut or extended never
    /// decodes under its key.
    #[test]
    fn mutated_datagrams_never_pass(
        kind in 0u8..5,
        n in 1usize..=16,
        flips in proptest::collection::vec((any::<usize>(), 1u8..=255), 0..6),
        cut in proptest::option::of(any::<usize>()),
        tail in proptest::collection::vec(any::<u8>(), 0..3),
    ) {
        let (good, k) = valid(kind, n);
        prop_assert!(protocol::decode(&good, &k).is_ok());
        let mut b = good.clone();
        for (i, x) in &flips {
            let i = i % b.len();
            b[i] ^= x;
        }
        if let Some(c) = cut {
            b.truncate(c % b.len());
        }
        b.extend_from_slice(&tail);
        prop_assume!(b != good);
        prop_assert!(protocol::decode(&b, &k).is_err());
    }
}

/// One step of a supervisor's life.
#[derive(Debug, Clone)]
enum Op {
    /// Cycles run (the state's send time and a kinematic arm's motion).
    Tick {
        cycles: u32,
        estop: bool,
    },
    /// A command for the state `back` cycles ago (may be ahead: `back` < 0),
    /// arriving `delay_us` after it.
    Command {
        back: i64,
        validity_us: u32,
        qd: Vec<f64>,
        delay_us: u64,
    },
    Enable,
    Disable,
    Reset,
}

fn op() -> impl Strategy<Value = Op> {
    let qd = proptest::collection::vec(prop_oneof![8 => -2.5f64..2.5, 1 => Just(f64::NAN), 1 => Just(f64::INFINITY)], 5..=7);
    prop_oneof![
        6 => (1u32..4, proptest::bool::weighted(0.02)).prop_map(|(cycles, estop)| Op::Tick { cycles, estop }),
        8 => (-2i64..8, 0u32..200_000, qd, 0u64..30_000).prop_map(|(back, validity_us, qd, delay_us)| Op::Command { back, validity_us, qd, delay_us }),
        1 => Just(Op::Enable),
        1 => Just(Op::Disable),
        1 => Just(Op::Reset),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: SUPERVISOR_CASES, ..ProptestConfig::default() })]

    /// Whatever it is fed, the supervisor's output stays within every joint's
    /// velocity limit and changes by at most the stop deceleration per cycle;
    /// it follows only finite, in-limit commands for states it sent, only
    /// while enabled and unfaulted; and it never panics.
    #[test]
    fn the_supervisor_holds_its_limits_whatever_it_is_fed(ops in proptest::collection::vec(op(), 1..120)) {
        let p = Duration::from_millis(2);
        let cfg = SafetyConfig::puma260(p);
        let mut sup = Supervisor::new(cfg.clone()).unwrap();
        let dt = p.as_secs_f64();
        let mut now = Duration::ZERO;
        let mut seq = 0u64;
        let mut q = vec![0.0; 6];
        let mut out = vec![0.0; 6];
        for op in ops {
            match op {
                Op::Tick { cycles, estop } => {
                    for _ in 0..cycles {
                        now += p;
                        let reading = JointReading { q_rad: q.clone(), qd_rad_s: out.clone(), homed: true, estop };
                        let next = sup.tick(now, &reading).to_vec();
                        for (j, l) in cfg.joints.iter().enumerate() {
                            prop_assert!(next[j].is_finite());
                            prop_assert!(next[j].abs() <= l.max_velocity_rad_s + 1e-12, "joint {j}: {}", next[j]);
                            prop_assert!((next[j] - out[j]).abs() <= l.stop_decel_rad_s2 * dt + 1e-12, "joint {j} jumped");
                            q[j] += next[j] * dt;
                        }
                        out = next;
                        seq += 1;
                        sup.record_sent(seq, now);
                    }
                }
                Op::Command { back, validity_us, qd, delay_us } => {
                    let state_sequence = (seq as i64 - back).max(0) as u64;
                    let ready = sup.status(true).ready();
                    let cmd = CommandMsg { state_sequence, validity_us, qd_rad_s: qd.clone() };
                    let accepted = sup.on_command(&cmd, now + Duration::from_micros(delay_us)).is_ok();
                    if accepted {
                        prop_assert!(ready, "followed while not ready");
                        prop_assert!(state_sequence >= 1 && state_sequence <= seq, "followed a state never sent");
                        prop_assert!(qd.len() == 6 && qd.iter().zip(&cfg.joints).all(|(v, l)| v.is_finite() && v.abs() <= l.max_velocity_rad_s));
                    }
                }
                Op::Enable => {
                    let _ = sup.enable();
                }
                Op::Disable => {
                    let _ = sup.disable();
                }
                Op::Reset => {
                    let _ = sup.reset();
                }
            }
        }
    }
}
