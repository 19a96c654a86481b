//! The arm protocol's pure costs: encode and decode of version-2 messages
//! (each sealed and checked with HMAC-SHA256), and the MAC alone beside a
//! CRC-32 of the same bytes, the check an unauthenticated link would carry:
//! the baseline of the ratio.
//!
//! `cargo bench -p moment-servo-link --bench protocol`

use criterion::{Criterion, criterion_group, criterion_main};
use moment_servo_link::key::ArmKey;
use moment_servo_link::protocol::{self, CommandMsg, Envelope, LinkFlags, MacKey, Message, RequestResult, StateMsg};
use moment_servo_link::{ArmCounters, ArmStatus};
use std::hint::black_box;

fn state(seq: u64) -> StateMsg {
    StateMsg {
        sequence: seq,
        arm_time_ns: seq * 2_000_000,
        period_us: 2000,
        status: ArmStatus { enabled: true, homed: true, connected: true, ..Default::default() },
        link: LinkFlags::default(),
        request_id: 1,
        request_result: RequestResult::Ok,
        last_command_latency_us: Some(80),
        last_command_sequence: seq.saturating_sub(1),
        q_rad: vec![0.1; 6],
        qd_rad_s: vec![0.2; 6],
        qd_out_rad_s: vec![0.2; 6],
        counters: ArmCounters::default(),
    }
}

fn protocol_bench(c: &mut Criterion) {
    let s = state(7);
    let cmd = CommandMsg { state_sequence: 7, validity_us: 20_000, qd_rad_s: vec![0.3; 6] };
    let key = MacKey::session(&ArmKey::from_bytes([0x42; 32]), 9, &[1; 16], &[2; 16]);
    let env = |message| Envelope { session: 9, counter: 3, message };
    let (s_env, c_env) = (env(Message::State(s)), env(Message::Command(cmd)));
    let mut buf = Vec::with_capacity(protocol::MAX_MESSAGE_LEN);
    let s_bytes = protocol::encode(&s_env, &key).expect("encode");
    let c_bytes = protocol::encode(&c_env, &key).expect("encode");
    let mut g = c.benchmark_group("protocol");
    g.bench_function("encode_state_6", |b| b.iter(|| protocol::encode_into(black_box(&s_env), &key, &mut buf)));
    g.bench_function("decode_state_6", |b| b.iter(|| protocol::decode(black_box(&s_bytes), &key)));
    g.bench_function("encode_command_6", |b| b.iter(|| protocol::encode_into(black_box(&c_env), &key, &mut buf)));
    g.bench_function("decode_command_6", |b| b.iter(|| protocol::decode(black_box(&c_bytes), &key)));
    // The MAC alone, against the CRC-32 that an unauthenticated link would carry.
    g.bench_function("mac_state_6", |b| b.iter(|| key.tag(black_box(&s_bytes[..s_bytes.len() - protocol::MAC_LEN]))));
    g.bench_function("crc32_state_6", |b| b.iter(|| crc32fast::hash(black_box(&s_bytes[..s_bytes.len() - protocol::MAC_LEN]))));
    g.finish();
}

criterion_group!(benches, protocol_bench);
criterion_main!(benches);
