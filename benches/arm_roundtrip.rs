//! Latency of the arm link: the command round trip on loopback through the
//! real controller client (the pure encode/decode and MAC costs are the arm
//! crate's own bench, `cargo bench -p moment-servo-arm --bench protocol`).
//!
//! `loopback/state_to_command` plays the arm: it sends a state to a `UdpArm` and
//! waits for the command tagged with that state's sequence, so one iteration is
//! exactly the round trip the arm sees each cycle (encode, send, the client's
//! I/O thread waking, decoding, answering, encoding, send, receipt, decode).

use criterion::{Criterion, criterion_group, criterion_main};
use moment_servo_arm::udp_arm::{UdpArm, UdpArmConfig};
use moment_servo_arm::{Arm, ArmCounters, ArmStatus};
use moment_servo_link::key::ArmKey;
use moment_servo_link::protocol::{self, ChallengeMsg, Envelope, LinkFlags, MacKey, Message, RequestResult, SessionLink, StateMsg};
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

criterion_group!(benches, loopback_bench);
criterion_main!(benches);
