//! A loopback fault-injection proxy for UDP: drops, delays, duplicates,
//! reorders and corrupts datagrams, each direction on its own, from a seeded
//! RNG, so a failing test can be rerun with the same faults.
//!
//! The controller sends to [`FaultProxy::addr`]; the proxy forwards to the
//! upstream (the arm server) from its own socket and sends the arm's replies
//! back to the last controller address it saw. The faults can be changed while
//! it runs ([`FaultProxy::set_faults`]), e.g. to turn a good link bad mid-run.
//!
//! The schedule is decided per datagram: drop with probability `drop`;
//! otherwise release after `delay` plus a uniform jitter in [0, `jitter`]; with
//! probability `reorder` add `reorder_delay` on top, so later datagrams
//! overtake it; with probability `duplicate` release a second copy after another
//! jitter; with probability `corrupt` flip one random bit of the copy sent.
//! The RNG is advanced the same number of times for every datagram, so the
//! faults of datagram k depend only on the seed and k.

use rand::Rng;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Faults of one direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkFaults {
    pub drop: f64,
    pub duplicate: f64,
    pub reorder: f64,
    pub corrupt: f64,
    pub delay: Duration,
    pub jitter: Duration,
    pub reorder_delay: Duration,
}

impl LinkFaults {
    /// A perfect link.
    pub const NONE: LinkFaults = LinkFaults {
        drop: 0.0,
        duplicate: 0.0,
        reorder: 0.0,
        corrupt: 0.0,
        delay: Duration::ZERO,
        jitter: Duration::ZERO,
        reorder_delay: Duration::ZERO,
    };

    /// Only losses, with probability `p`.
    pub fn lossy(p: f64) -> Self {
        LinkFaults { drop: p, ..Self::NONE }
    }
}

/// Faults of both directions and the seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProxyConfig {
    pub seed: u64,
    /// Controller to arm.
    pub to_arm: LinkFaults,
    /// Arm to controller.
    pub to_controller: LinkFaults,
}

impl ProxyConfig {
    /// The same faults both ways.
    pub fn symmetric(seed: u64, f: LinkFaults) -> Self {
        ProxyConfig { seed, to_arm: f, to_controller: f }
    }
}

/// What the proxy did, per direction.
#[derive(Debug, Default)]
pub struct LinkCounters {
    pub received: AtomicU64,
    pub forwarded: AtomicU64,
    pub dropped: AtomicU64,
    pub duplicated: AtomicU64,
    pub reordered: AtomicU64,
    pub corrupted: AtomicU64,
}

/// A copy of [`LinkCounters`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkCounts {
    pub received: u64,
    pub forwarded: u64,
    pub dropped: u64,
    pub duplicated: u64,
    pub reordered: u64,
    pub corrupted: u64,
}

impl LinkCounters {
    fn snapshot(&self) -> LinkCounts {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        LinkCounts {
            received: g(&self.received),
            forwarded: g(&self.forwarded),
            dropped: g(&self.dropped),
            duplicated: g(&self.duplicated),
            reordered: g(&self.reordered),
            corrupted: g(&self.corrupted),
        }
    }
}

/// The proxy's seeded generator: fates depend only on the seed.
pub type FateRng = rand::rngs::SmallRng;

/// A generator for [`fate`] from a seed.
pub fn fate_rng(seed: u64) -> FateRng {
    rand::SeedableRng::seed_from_u64(seed)
}

/// The fate of one datagram: when to send each copy, and which bit to flip.
#[derive(Debug, Clone, PartialEq)]
pub struct Fate {
    /// Release delays of the copies (empty: dropped).
    pub copies: Vec<Duration>,
    pub reordered: bool,
    /// Bit index (into the datagram) to flip in the first copy.
    pub corrupt_bit: Option<u64>,
}

/// Decides the fate of the next datagram. Always draws the same number of
/// random numbers, so fates depend only on the seed and the datagram's index.
pub fn fate(rng: &mut FateRng, f: &LinkFaults) -> Fate {
    let [u_drop, u_jit, u_reo, u_dup, u_jit2, u_cor] = [(); 6].map(|_| rng.random::<f64>());
    let bit = rng.random::<u64>();
    if u_drop < f.drop {
        return Fate { copies: vec![], reordered: false, corrupt_bit: None };
    }
    let reordered = u_reo < f.reorder;
    let first = f.delay + f.jitter.mul_f64(u_jit) + if reordered { f.reorder_delay } else { Duration::ZERO };
    let mut copies = vec![first];
    if u_dup < f.duplicate {
        copies.push(first + f.jitter.mul_f64(u_jit2));
    }
    Fate { copies, reordered, corrupt_bit: (u_cor < f.corrupt).then_some(bit) }
}

type Queue = BinaryHeap<Reverse<(Instant, u64, Vec<u8>)>>;

/// The running proxy; dropping it stops its threads.
pub struct FaultProxy {
    addr: SocketAddr,
    faults: Arc<Mutex<ProxyConfig>>,
    to_arm: Arc<LinkCounters>,
    to_controller: Arc<LinkCounters>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl FaultProxy {
    /// Starts a proxy in front of `upstream`, listening on a free loopback port.
    pub fn spawn(upstream: SocketAddr, config: ProxyConfig) -> std::io::Result<Self> {
        let down = UdpSocket::bind(SocketAddr::from(([127, 0, 0, 1], 0)))?;
        let up = UdpSocket::bind(SocketAddr::from(([127, 0, 0, 1], 0)))?;
        let addr = down.local_addr()?;
        let faults = Arc::new(Mutex::new(config));
        let stop = Arc::new(AtomicBool::new(false));
        let controller: Arc<Mutex<Option<SocketAddr>>> = Arc::new(Mutex::new(None));
        let to_arm = Arc::new(LinkCounters::default());
        let to_controller = Arc::new(LinkCounters::default());

        let c2a = Direction {
            recv: down.try_clone()?,
            send: up.try_clone()?,
            to: Target::Fixed(upstream),
            controller: controller.clone(),
            learn_controller: true,
            faults: faults.clone(),
            pick: |c| c.to_arm,
            rng: fate_rng(config.seed ^ 0xA5A5_A5A5),
            counters: to_arm.clone(),
            stop: stop.clone(),
        };
        let a2c = Direction {
            recv: up,
            send: down,
            to: Target::Controller,
            controller,
            learn_controller: false,
            faults: faults.clone(),
            pick: |c| c.to_controller,
            rng: fate_rng(config.seed ^ 0x5A5A_5A5A),
            counters: to_controller.clone(),
            stop: stop.clone(),
        };
        let mut threads = Vec::new();
        c2a.spawn("proxy-to-arm", &mut threads)?;
        a2c.spawn("proxy-to-controller", &mut threads)?;
        Ok(FaultProxy { addr, faults, to_arm, to_controller, stop, threads })
    }

    /// Where the controller should send.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Changes the faults from the next datagram on (the RNG streams go on).
    pub fn set_faults(&self, to_arm: LinkFaults, to_controller: LinkFaults) {
        if let Ok(mut f) = self.faults.lock() {
            f.to_arm = to_arm;
            f.to_controller = to_controller;
        }
    }

    /// Counts controller to arm.
    pub fn to_arm(&self) -> LinkCounts {
        self.to_arm.snapshot()
    }

    /// Counts arm to controller.
    pub fn to_controller(&self) -> LinkCounts {
        self.to_controller.snapshot()
    }
}

impl Drop for FaultProxy {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

enum Target {
    Fixed(SocketAddr),
    Controller,
}

struct Direction {
    recv: UdpSocket,
    send: UdpSocket,
    to: Target,
    controller: Arc<Mutex<Option<SocketAddr>>>,
    learn_controller: bool,
    faults: Arc<Mutex<ProxyConfig>>,
    pick: fn(&ProxyConfig) -> LinkFaults,
    rng: FateRng,
    counters: Arc<LinkCounters>,
    stop: Arc<AtomicBool>,
}

impl Direction {
    /// A receiver thread (blocking on the socket) feeds a scheduler thread that
    /// waits on a channel with a high-resolution timeout, so delays of a
    /// fraction of a millisecond are kept (socket timeouts are tick-rounded).
    fn spawn(self, name: &str, threads: &mut Vec<JoinHandle<()>>) -> std::io::Result<()> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(Vec<u8>, SocketAddr, Instant)>(4096);
        let (recv, stop) = (self.recv.try_clone()?, self.stop.clone());
        threads.push(std::thread::Builder::new().name(format!("{name}-rx")).spawn(move || {
            let mut buf = vec![0u8; 65536];
            if recv.set_read_timeout(Some(Duration::from_millis(20))).is_err() {
                return;
            }
            // Ends when the proxy is dropped (checked every 20 ms).
            while !stop.load(Ordering::Relaxed) {
                match recv.recv_from(&mut buf) {
                    Ok((n, from)) => {
                        if tx.try_send((buf[..n].to_vec(), from, Instant::now())).is_err() {
                            // Full or gone: a loss the fault model did not plan.
                        }
                    }
                    Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
                    Err(_) => {}
                }
            }
        })?);
        threads.push(std::thread::Builder::new().name(name.into()).spawn(move || self.schedule(rx))?);
        Ok(())
    }

    fn schedule(mut self, rx: std::sync::mpsc::Receiver<(Vec<u8>, SocketAddr, Instant)>) {
        let mut queue: Queue = BinaryHeap::new();
        let mut order = 0u64;
        while !self.stop.load(Ordering::Relaxed) {
            let now = Instant::now();
            while let Some(Reverse((at, _, _))) = queue.peek() {
                if *at > now {
                    break;
                }
                if let Some(Reverse((_, _, bytes))) = queue.pop() {
                    self.forward(&bytes);
                }
            }
            let wait = queue
                .peek()
                .map(|Reverse((at, _, _))| at.saturating_duration_since(now))
                .unwrap_or(Duration::from_millis(20))
                .min(Duration::from_millis(20));
            let (bytes, from, arrived) = match rx.recv_timeout(wait) {
                Ok(x) => x,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
            };
            if self.learn_controller
                && let Ok(mut c) = self.controller.lock()
            {
                *c = Some(from);
            }
            self.counters.received.fetch_add(1, Ordering::Relaxed);
            let f = self.faults.lock().map(|c| (self.pick)(&c)).unwrap_or(LinkFaults::NONE);
            let fate = fate(&mut self.rng, &f);
            if fate.copies.is_empty() {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            if fate.reordered {
                self.counters.reordered.fetch_add(1, Ordering::Relaxed);
            }
            if fate.copies.len() > 1 {
                self.counters.duplicated.fetch_add(1, Ordering::Relaxed);
            }
            for (k, d) in fate.copies.iter().enumerate() {
                let mut b = bytes.clone();
                if k == 0
                    && !b.is_empty()
                    && let Some(bit) = fate.corrupt_bit
                {
                    let i = (bit / 8) as usize % b.len();
                    b[i] ^= 1 << (bit % 8);
                    self.counters.corrupted.fetch_add(1, Ordering::Relaxed);
                }
                order += 1;
                queue.push(Reverse((arrived + *d, order, b)));
            }
        }
    }

    fn forward(&self, bytes: &[u8]) {
        let to = match self.to {
            Target::Fixed(a) => Some(a),
            Target::Controller => self.controller.lock().ok().and_then(|c| *c),
        };
        if let Some(to) = to
            && self.send.send_to(bytes, to).is_ok()
        {
            self.counters.forwarded.fetch_add(1, Ordering::Relaxed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fates_follow_the_probabilities_and_the_seed() {
        let f = LinkFaults {
            drop: 0.2,
            duplicate: 0.1,
            reorder: 0.05,
            corrupt: 0.01,
            delay: Duration::from_millis(1),
            jitter: Duration::from_millis(1),
            reorder_delay: Duration::from_millis(5),
        };
        let mut rng = fate_rng(7);
        let fates: Vec<Fate> = (0..20_000).map(|_| fate(&mut rng, &f)).collect();
        let frac = |p: &dyn Fn(&Fate) -> bool| fates.iter().filter(|x| p(x)).count() as f64 / fates.len() as f64;
        assert!((frac(&|x| x.copies.is_empty()) - 0.2).abs() < 0.01);
        assert!((frac(&|x| x.copies.len() == 2) - 0.08).abs() < 0.01);
        assert!((frac(&|x| x.reordered) - 0.04).abs() < 0.01);
        assert!(fates.iter().flat_map(|x| &x.copies).all(|d| *d >= Duration::from_millis(1) && *d <= Duration::from_millis(8)));
        let mut again = fate_rng(7);
        assert!(fates.iter().take(100).all(|x| *x == fate(&mut again, &f)));
    }

    #[test]
    fn proxy_forwards_both_ways_and_drops_all_at_p_one() {
        let server = UdpSocket::bind("127.0.0.1:0").unwrap();
        server.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
        let proxy = FaultProxy::spawn(server.local_addr().unwrap(), ProxyConfig::symmetric(1, LinkFaults::NONE)).unwrap();
        let client = UdpSocket::bind("127.0.0.1:0").unwrap();
        client.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
        let mut buf = [0u8; 64];
        client.send_to(b"ping", proxy.addr()).unwrap();
        let (n, from) = server.recv_from(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"ping");
        server.send_to(b"pong", from).unwrap();
        let (n, _) = client.recv_from(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"pong");
        proxy.set_faults(LinkFaults::lossy(1.0), LinkFaults::NONE);
        for _ in 0..10 {
            client.send_to(b"lost", proxy.addr()).unwrap();
        }
        server.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
        assert!(server.recv_from(&mut buf).is_err());
        let deadline = Instant::now() + Duration::from_secs(1);
        while proxy.to_arm().dropped < 10 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(proxy.to_arm().dropped, 10);
        assert_eq!(proxy.to_arm().forwarded, 1);
        assert_eq!(proxy.to_controller().forwarded, 1);
    }
}
