//! Latency of the arm protocol: pure encode/decode, and the command round trip
//! on loopback through the real controller client.
//!
//! `loopback/state_to_command` plays the arm: it sends a state to a `UdpArm` and
//! waits for the command tagged with that state's sequence, so one iteration is
//! exactly the round trip the arm sees each cycle (encode, send, the client's
//! I/O thread waking, decoding, answering, encoding, send, receipt, decode).

use criterion::{Criterion, criterion_group, criterion_main};
use moment_servo_arm::protocol::{self, CommandMsg, Message, RequestResult, StateMsg};
use moment_servo_arm::udp_arm::{UdpArm, UdpArmConfig};
use moment_servo_arm::{Arm, ArmCounters, ArmStatus};
use std::hint::black_box;
use std::net::UdpSocket;
use std::time::Duration;

fn state(seq: u64) -> StateMsg {
    StateMsg {
        sequence: seq,
        arm_time_ns: seq * 2_000_000,
        period_us: 2000,
        status: ArmStatus { enabled: true, homed: true, connected: true, ..Default::default() },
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
    let mut buf = Vec::with_capacity(protocol::MAX_MESSAGE_LEN);
    let s_bytes = protocol::encode(&Message::State(s.clone())).expect("encode");
    let c_bytes = protocol::encode(&Message::Command(cmd.clone())).expect("encode");
    let mut g = c.benchmark_group("protocol");
    g.bench_function("encode_state_6", |b| b.iter(|| protocol::encode_state_into(black_box(&s), &mut buf)));
    g.bench_function("decode_state_6", |b| b.iter(|| protocol::decode(black_box(&s_bytes))));
    g.bench_function("encode_command_6", |b| b.iter(|| protocol::encode_command_into(black_box(&cmd), &mut buf)));
    g.bench_function("decode_command_6", |b| b.iter(|| protocol::decode(black_box(&c_bytes))));
    g.finish();
}

fn loopback_bench(c: &mut Criterion) {
    let arm_sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    arm_sock.set_read_timeout(Some(Duration::from_secs(2))).expect("timeout");
    let arm_addr = arm_sock.local_addr().expect("addr");
    // Answer the client's connect request with an acknowledging state.
    let responder = {
        let sock = arm_sock.try_clone().expect("clone");
        std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            let (n, from) = sock.recv_from(&mut buf).expect("connect request");
            let Ok(Message::Request(r)) = protocol::decode(&buf[..n]) else { panic!("expected a request") };
            let mut s = state(1);
            s.request_id = r.id;
            sock.send_to(&protocol::encode(&Message::State(s)).expect("encode"), from).expect("send");
            from
        })
    };
    let mut arm = UdpArm::connect(UdpArmConfig::new(arm_addr, 6)).expect("connect");
    let client = responder.join().expect("responder");
    arm.command_joint_velocity(&[0.1; 6], Duration::from_secs(3600)).expect("setpoint");
    let mut seq = 1u64;
    let mut out = Vec::with_capacity(protocol::MAX_MESSAGE_LEN);
    let mut buf = [0u8; 2048];
    let mut s = state(1);
    let mut g = c.benchmark_group("loopback");
    g.bench_function("state_to_command", |b| {
        b.iter(|| {
            seq += 1;
            s.sequence = seq;
            protocol::encode_state_into(&s, &mut out).expect("encode");
            arm_sock.send_to(&out, client).expect("send");
            loop {
                let (n, _) = arm_sock.recv_from(&mut buf).expect("command");
                if let Ok(Message::Command(c)) = protocol::decode(&buf[..n])
                    && c.state_sequence == seq
                {
                    break;
                }
            }
        })
    });
    g.finish();
    let stats = arm.link_stats();
    eprintln!(
        "client turnaround (state receipt to command send): p50 {} us, p99 {} us over {} states",
        stats.turnaround.p50_us, stats.turnaround.p99_us, stats.turnaround.samples
    );
}

criterion_group!(benches, protocol_bench, loopback_bench);
criterion_main!(benches);
