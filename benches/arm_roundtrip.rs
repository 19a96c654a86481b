//! Latency of the arm protocol: pure encode/decode (each datagram sealed and
//! checked with HMAC-SHA256, beside a CRC-32 of the same bytes as the
//! baseline of an unauthenticated link), and the command round trip on
//! loopback through the real controller client.
//!
//! `loopback/state_to_command` plays the arm: it sends a state to a `UdpArm` and
//! waits for the command tagged with that state's sequence, so one iteration is
//! exactly the round trip the arm sees each cycle (encode, send, the client's
//! I/O thread waking, decoding, answering, encoding, send, receipt, decode).

use criterion::{Criterion, criterion_group, criterion_main};
use moment_servo_arm::key::ArmKey;
use moment_servo_arm::protocol::{
    self, ChallengeMsg, CommandMsg, Envelope, LinkFlags, MacKey, Message, RequestResult, SessionLink, StateMsg,
};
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

const KEY: ArmKey = ArmKey::from_bytes([0x42; 32]);

fn protocol_bench(c: &mut Criterion) {
    let s = state(7);
    let cmd = CommandMsg { state_sequence: 7, validity_us: 20_000, qd_rad_s: vec![0.3; 6] };
    let key = MacKey::session(&KEY, 9, &[1; 16], &[2; 16]);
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

/// Plays the arm's side of the handshake on a raw socket: answers the hello
/// with a challenge and the connect with an acknowledging state.
fn accept_controller(sock: &UdpSocket) -> (std::net::SocketAddr, SessionLink) {
    let hk = MacKey::handshake(&KEY);
    let mut buf = [0u8; 2048];
    let (n, from) = sock.recv_from(&mut buf).expect("hello");
    let Ok(Envelope { message: Message::Hello(h), .. }) = protocol::decode(&buf[..n], &hk) else { panic!("expected a hello") };
    let (session, arm_nonce) = (5, [7u8; 16]);
    // Counter 0: the session's states count from 1.
    let challenge =
        Envelope { session, counter: 0, message: Message::Challenge(ChallengeMsg { controller_nonce: h.controller_nonce, arm_nonce }) };
    sock.send_to(&protocol::encode(&challenge, &hk).expect("encode"), from).expect("send");
    let mut link = SessionLink::new(session, MacKey::session(&KEY, session, &arm_nonce, &h.controller_nonce), 0);
    loop {
        let (n, _) = sock.recv_from(&mut buf).expect("connect request");
        if let Ok(Message::Request(r)) = link.open(&buf[..n]) {
            let mut s = state(1);
            s.request_id = r.id;
            sock.send_to(&link.seal(Message::State(s)).expect("encode"), from).expect("send");
            return (from, link);
        }
    }
}

fn loopback_bench(c: &mut Criterion) {
    let arm_sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    arm_sock.set_read_timeout(Some(Duration::from_secs(2))).expect("timeout");
    let arm_addr = arm_sock.local_addr().expect("addr");
    let responder = {
        let sock = arm_sock.try_clone().expect("clone");
        std::thread::spawn(move || accept_controller(&sock))
    };
    let mut arm = UdpArm::connect(UdpArmConfig { key: KEY, ..UdpArmConfig::new(arm_addr, 6) }).expect("connect");
    let (client, mut link) = responder.join().expect("responder");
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
            link.seal_into(Message::State(s.clone()), &mut out).expect("encode");
            arm_sock.send_to(&out, client).expect("send");
            loop {
                let (n, _) = arm_sock.recv_from(&mut buf).expect("command");
                if let Ok(Message::Command(c)) = link.open(&buf[..n])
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
