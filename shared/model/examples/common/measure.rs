//! Measurement helpers shared by the transport benchmarks (bench_transport here, bench_bridge in
//! deploy/bridge): a sample slice, and latency / throughput of one sender and one receiver thread.

use std::sync::Barrier;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use protocol::wire::{HistorySlice, SLICE_FRAMES, SliceLayout};
use protocol::{Config, GroundTruth};

/// A slice with random content for `config`'s layout.
pub fn sample_slice(config: &Config) -> HistorySlice {
    let layout = SliceLayout::new(config);
    let a = 2 * layout.action_dim;
    HistorySlice {
        header: layout.header(),
        actions: (0..a).map(|i| (i as f32 * 0.37).sin()).collect(),
        masked_actions: (0..a).map(|i| (i as f32 * 0.11).cos()).collect(),
        losses: vec![0.25; layout.horizon],
        truth: [GroundTruth::default(); SLICE_FRAMES],
        frames: (0..layout.frames_len()).map(|i| (i * 7 % 251) as u8).collect(),
    }
}

/// p50, p99 (µs) and messages per second.
#[derive(Debug, Clone, Copy)]
pub struct Figures {
    pub p50_us: f64,
    pub p99_us: f64,
    pub per_s: f64,
}

pub fn percentiles(mut us: Vec<f64>) -> (f64, f64) {
    us.sort_by(f64::total_cmp);
    (us[us.len() / 2], us[(us.len() * 99 / 100).min(us.len() - 1)])
}

/// Run `send(i)` on this thread and the receiver that `make_receive` builds on another (ports of
/// iceoryx2 stay on the thread that made them), `n` messages after a warm-up: once with one
/// message in flight (latency), once with `window` in flight (throughput).
pub fn measure<R: FnMut(u64)>(n: usize, window: u64, mut send: impl FnMut(u64), make_receive: impl FnOnce() -> R + Send) -> Figures {
    let warm = 50u64;
    let total = warm + 2 * n as u64;
    let received = AtomicU64::new(0);
    let ready = Barrier::new(2);
    let stamps: Vec<AtomicU64> = (0..total).map(|_| AtomicU64::new(0)).collect();
    let origin = Instant::now();
    let mut latencies = Vec::with_capacity(n);
    let mut elapsed = Duration::ZERO;
    std::thread::scope(|s| {
        s.spawn(|| {
            let mut receive = make_receive();
            ready.wait();
            for i in 0..total {
                receive(i);
                stamps[i as usize].store(origin.elapsed().as_nanos() as u64, Ordering::Release);
                received.store(i + 1, Ordering::Release);
            }
        });
        ready.wait();
        let wait_until = |k: u64| {
            while received.load(Ordering::Acquire) < k {
                std::hint::spin_loop();
            }
        };
        for i in 0..warm + n as u64 {
            let start = origin.elapsed().as_nanos() as u64;
            send(i);
            wait_until(i + 1);
            if i >= warm {
                latencies.push((stamps[i as usize].load(Ordering::Acquire) - start) as f64 / 1e3);
            }
        }
        let t = Instant::now();
        for i in warm + n as u64..total {
            wait_until((i + 1).saturating_sub(window));
            send(i);
        }
        wait_until(total);
        elapsed = t.elapsed();
    });
    let (p50_us, p99_us) = percentiles(latencies);
    Figures { p50_us, p99_us, per_s: n as f64 / elapsed.as_secs_f64() }
}
