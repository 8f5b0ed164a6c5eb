//! Transport benchmark: how long a history slice (cpu and paper profiles) and the weight
//! blob take from existing in the sender's memory to a readable view in the receiver's, through
//!   - iceoryx2, as the product uses it: loan a sample, fill it (`encode_into`), send; receive,
//!     check the header, read the payload in place;
//!   - a copying baseline: the same bytes serialised with bincode, through a Unix-domain socket,
//!     read and deserialised into owned vectors;
//!   - the physical floor: one `memcpy` of the payload into a preallocated buffer.
//!
//! Latency is measured one message in flight (the receiver acknowledges through an atomic before
//! the next is sent); throughput with `max_in_flight` messages in flight. Both ends run in one
//! process on two threads, so one clock stamps both. Then the time from a weight broadcast to 16
//! subscribed actors (threads, each with its own models, polling every 100 µs) having loaded it.
//!
//! cargo run --release -p playroom-model --example bench_transport -- [--json FILE]

use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;

#[path = "common/measure.rs"]
mod measure;
use measure::{Figures, measure, percentiles, sample_slice};
use model::Models;
use protocol::Config;
use protocol::transport::Transport;
use protocol::wire::{FORMAT_VERSION, HistorySlice, SliceHeader, SliceLayout};
use serde_json::{Map, Value, json};

#[derive(Parser)]
struct Args {
    /// Profiles whose slices are measured (repeatable).
    #[arg(long, default_values = ["configs/cpu.toml", "configs/paper.toml"])]
    config: Vec<PathBuf>,
    /// Messages timed per measurement (after 50 warm-up messages).
    #[arg(long, default_value_t = 2000)]
    messages: usize,
    /// Subscribed actors for the weight-broadcast measurement.
    #[arg(long, default_value_t = 16)]
    subscribers: usize,
    /// Also write the figures as one flat JSON object.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// The owned form the copying baseline sends: every section of a slice, bincode-encoded.
#[derive(bincode::Encode, bincode::Decode)]
struct OwnedSlice {
    header: Vec<u8>,
    actions: Vec<f32>,
    masked_actions: Vec<f32>,
    losses: Vec<f32>,
    truth: Vec<u8>,
    frames: Vec<u8>,
}

impl OwnedSlice {
    fn from(slice: &HistorySlice) -> OwnedSlice {
        OwnedSlice {
            header: bytemuck_bytes(&slice.header).to_vec(),
            actions: slice.actions.clone(),
            masked_actions: slice.masked_actions.clone(),
            losses: slice.losses.clone(),
            truth: bytemuck::cast_slice(&slice.truth).to_vec(),
            frames: slice.frames.clone(),
        }
    }
}

fn bytemuck_bytes(header: &SliceHeader) -> &[u8] {
    // SAFETY: SliceHeader is repr(C), Copy, and fully initialised (explicit padding fields).
    unsafe { std::slice::from_raw_parts((header as *const SliceHeader).cast::<u8>(), size_of::<SliceHeader>()) }
}

fn bench_config(name: &str, prefix: &str, window: u64) -> anyhow::Result<Config> {
    let mut config = Config::load(std::path::Path::new(name), &[])?;
    config.transport.service_prefix = format!("{prefix}-{}", std::process::id());
    config.transport.max_in_flight = window as usize;
    Ok(config)
}

/// iceoryx2 as the actor publishes (`Transport::publish_slice`), or — `zeroed_loan`, the path
/// before slices were written once into uninitialised loans — through a zero-initialised loan
/// that is then overwritten.
fn iceoryx_slices(config: &Config, n: usize, zeroed_loan: bool) -> anyhow::Result<Figures> {
    let layout = SliceLayout::new(config);
    let slice = sample_slice(config);
    let actor = Transport::open(config, "actor-0")?;
    let publisher = actor.history_publisher()?;
    let send = |_| {
        if zeroed_loan {
            let mut sample = publisher.loan_slice(layout.payload_len()).expect("loan");
            *sample.user_header_mut() = slice.header;
            slice.encode_into(&layout, sample.payload_mut());
            sample.send().expect("send");
        } else {
            Transport::publish_slice(&publisher, &layout, &slice).expect("publish");
        }
    };
    let make_receive = || {
        let learner = Transport::open(config, "learner").expect("learner node");
        let subscriber = learner.history_subscriber().expect("subscriber");
        move |_| loop {
            if let Some(sample) = subscriber.receive().expect("receive") {
                assert_eq!(sample.user_header().format_version, FORMAT_VERSION);
                std::hint::black_box(sample.payload()[layout.payload_len() - 1]);
                let _ = &learner;
                break;
            }
            std::hint::spin_loop();
        }
    };
    Ok(measure(n, config.transport.max_in_flight as u64, send, make_receive))
}

/// The copying baseline: `value` is serialised with bincode, written to a Unix socket, read and
/// deserialised into an owned `T` on the other side, whose `last` byte is read.
fn socket<E: bincode::Encode + ?Sized, T: bincode::Decode<()>>(
    n: usize,
    window: u64,
    value: &E,
    last: impl Fn(&T) -> u8 + Send,
) -> anyhow::Result<Figures> {
    let (mut tx, mut rx) = UnixStream::pair().context("socketpair")?;
    let bincode_config = bincode::config::standard();
    let send = move |_| {
        let bytes = bincode::encode_to_vec(value, bincode_config).expect("encode");
        tx.write_all(&(bytes.len() as u64).to_le_bytes()).expect("write");
        tx.write_all(&bytes).expect("write");
    };
    let make_receive = move || {
        let mut buffer = Vec::new();
        move |_| {
            let mut len = [0u8; 8];
            rx.read_exact(&mut len).expect("read");
            buffer.resize(u64::from_le_bytes(len) as usize, 0);
            rx.read_exact(&mut buffer).expect("read");
            let (owned, _): (T, usize) = bincode::decode_from_slice(&buffer, bincode_config).expect("decode");
            std::hint::black_box(last(&owned));
        }
    };
    Ok(measure(n, window, send, make_receive))
}

fn socket_slices(config: &Config, n: usize) -> anyhow::Result<Figures> {
    let slice = OwnedSlice::from(&sample_slice(config));
    socket(n, config.transport.max_in_flight as u64, &slice, |s: &OwnedSlice| s.frames[s.frames.len() - 1])
}

/// One memcpy of `len` bytes: p50/p99 over `n` copies, and copies per second.
fn memcpy(len: usize, n: usize) -> Figures {
    let source: Vec<u8> = (0..len).map(|i| i as u8).collect();
    let mut target = vec![0u8; len];
    let mut us = Vec::with_capacity(n);
    let t = Instant::now();
    for _ in 0..n {
        let start = Instant::now();
        target.copy_from_slice(std::hint::black_box(&source));
        std::hint::black_box(&target);
        us.push(start.elapsed().as_secs_f64() * 1e6);
    }
    let per_s = n as f64 / t.elapsed().as_secs_f64();
    let (p50_us, p99_us) = percentiles(us);
    Figures { p50_us, p99_us, per_s }
}

fn iceoryx_weights(config: &Config, blob: &[u8], n: usize) -> anyhow::Result<Figures> {
    let learner = Transport::open(config, "learner")?;
    let publisher = learner.weights_publisher(blob.len())?;
    let send = |i| {
        Transport::publish_weights(&publisher, i, 1, blob).expect("publish");
    };
    let make_receive = || {
        let actor = Transport::open(config, "actor-0").expect("actor node");
        let subscriber = actor.weights_subscriber().expect("subscriber");
        move |i| loop {
            if let Some(sample) = subscriber.receive().expect("receive")
                && sample.user_header().policy_version == i
            {
                std::hint::black_box(sample.payload()[blob.len() - 1]);
                let _ = &actor;
                break;
            }
            std::hint::spin_loop();
        }
    };
    Ok(measure(n, 1, send, make_receive))
}

fn socket_weights(blob: &[u8], n: usize) -> anyhow::Result<Figures> {
    socket(n, 1, blob, |b: &Vec<u8>| b[b.len() - 1])
}

/// Milliseconds from the start of a weight broadcast to the last of `k` actors having loaded it,
/// median over `rounds` broadcasts.
fn broadcast_to_actors(config: &Config, k: usize, rounds: u64) -> anyhow::Result<f64> {
    model::init_torch(1);
    let blob = Models::new(config, tch::Device::Cpu).weights_to_bytes();
    let learner = Transport::open(config, "learner")?;
    let publisher = learner.weights_publisher(blob.len())?;
    let loaded: Arc<Vec<AtomicU64>> = Arc::new((0..k).map(|_| AtomicU64::new(0)).collect());
    let ready = Arc::new(Barrier::new(k + 1));
    let origin = Instant::now();
    let mut ms = Vec::new();
    std::thread::scope(|s| -> anyhow::Result<()> {
        for a in 0..k {
            let (loaded, ready, config) = (loaded.clone(), ready.clone(), config.clone());
            s.spawn(move || {
                let transport = Transport::open(&config, &format!("actor-{a}")).expect("actor node");
                let subscriber = transport.weights_subscriber().expect("subscriber");
                let mut models = Models::new(&config, tch::Device::Cpu);
                ready.wait();
                let mut have = 0;
                while have < rounds {
                    let mut newest = None;
                    while let Some(sample) = subscriber.receive().expect("receive") {
                        newest = Some(sample);
                    }
                    match newest {
                        Some(sample) if sample.user_header().policy_version > have => {
                            models.load_weights(sample.payload()).expect("load");
                            have = sample.user_header().policy_version;
                            loaded[a].store(origin.elapsed().as_nanos() as u64, Ordering::Release);
                        }
                        _ => std::thread::sleep(Duration::from_micros(100)),
                    }
                }
            });
        }
        ready.wait();
        for round in 1..=rounds {
            let start = origin.elapsed().as_nanos() as u64;
            Transport::publish_weights(&publisher, round, 1, &blob)?;
            while loaded.iter().any(|t| t.load(Ordering::Acquire) <= start) {
                std::thread::sleep(Duration::from_micros(50));
            }
            let last = loaded.iter().map(|t| t.load(Ordering::Acquire)).max().unwrap();
            ms.push((last - start) as f64 / 1e6);
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    })?;
    Ok(percentiles(ms).0)
}

/// One printed row; keys `<way>_p50_us_<message>` etc., e.g. `ipc_p50_us_slice_paper`.
fn row(out: &mut Map<String, Value>, label: &str, way: &str, message: &str, f: Figures, bytes: usize) {
    println!("{label:<44} {:>9.1} {:>9.1} {:>10.0} {:>9.2}", f.p50_us, f.p99_us, f.per_s, f.per_s * bytes as f64 / 1e9);
    out.insert(format!("{way}_p50_us_{message}"), json!(f.p50_us));
    out.insert(format!("{way}_p99_us_{message}"), json!(f.p99_us));
    out.insert(format!("{way}_per_s_{message}"), json!(f.per_s));
}

fn main() -> anyhow::Result<()> {
    let result = bench(&Args::parse());
    // Every node of this bench is dropped, on success or error: leave no iceoryx2 segment behind,
    // as a stopped run does not.
    protocol::transport::remove_idle_global_segment();
    result
}

fn bench(args: &Args) -> anyhow::Result<()> {
    let mut out = Map::new();
    println!("{:<44} {:>9} {:>9} {:>10} {:>9}", "", "p50 µs", "p99 µs", "msg/s", "GB/s");
    for path in &args.config {
        let config = bench_config(&path.to_string_lossy(), "bench-transport", 2)?;
        let profile = config.profile.clone();
        let bytes = SliceLayout::new(&config).payload_len();
        println!("-- history slice, {profile} profile: {bytes} bytes");
        let ipc = iceoryx_slices(&config, args.messages, false)?;
        let zeroed = iceoryx_slices(&config, args.messages, true)?;
        let socket = socket_slices(&config, args.messages)?;
        let copy = memcpy(bytes, args.messages);
        row(&mut out, "iceoryx2 (loan, fill, send, receive, view)", "ipc", &format!("slice_{profile}"), ipc, bytes);
        row(&mut out, "iceoryx2, zeroed loan (the old path)", "ipc_zeroed", &format!("slice_{profile}"), zeroed, bytes);
        row(&mut out, "Unix socket + bincode (copying baseline)", "socket", &format!("slice_{profile}"), socket, bytes);
        row(&mut out, "one memcpy (floor)", "memcpy", &format!("slice_{profile}"), copy, bytes);
        let (speedup, vs_memcpy) = (socket.p50_us / ipc.p50_us, ipc.p50_us / copy.p50_us);
        println!("   iceoryx2 vs socket: {speedup:.1}x faster (p50); vs one memcpy: {vs_memcpy:.2}x the time");
        out.insert(format!("slice_bytes_{profile}"), json!(bytes));
        out.insert(format!("ipc_speedup_slice_{profile}"), json!(speedup));
        out.insert(format!("ipc_vs_memcpy_slice_{profile}"), json!(vs_memcpy));
        out.insert(format!("ipc_zeroed_vs_memcpy_slice_{profile}"), json!(zeroed.p50_us / copy.p50_us));
        println!("   before (zeroed loan): {:.2}x one memcpy", zeroed.p50_us / copy.p50_us);

        model::init_torch(1);
        let blob = Models::new(&config, tch::Device::Cpu).weights_to_bytes();
        println!("-- weight blob, {profile} profile: {} bytes", blob.len());
        let n = (args.messages / 4).max(100);
        let ipc = iceoryx_weights(&config, &blob, n)?;
        let socket = socket_weights(&blob, n)?;
        let copy = memcpy(blob.len(), n);
        row(&mut out, "iceoryx2", "ipc", &format!("weights_{profile}"), ipc, blob.len());
        row(&mut out, "Unix socket + bincode", "socket", &format!("weights_{profile}"), socket, blob.len());
        row(&mut out, "one memcpy", "memcpy", &format!("weights_{profile}"), copy, blob.len());
        out.insert(format!("weights_bytes_{profile}"), json!(blob.len()));
        out.insert(format!("ipc_speedup_weights_{profile}"), json!(socket.p50_us / ipc.p50_us));
        out.insert(format!("ipc_vs_memcpy_weights_{profile}"), json!(ipc.p50_us / copy.p50_us));

        let mut wide = bench_config(&path.to_string_lossy(), "bench-broadcast", 2)?;
        wide.transport.max_actors = wide.transport.max_actors.max(args.subscribers);
        let ms = broadcast_to_actors(&wide, args.subscribers, 10)?;
        println!("weights broadcast -> {} actors loaded (median of 10): {ms:.2} ms", args.subscribers);
        out.insert(format!("broadcast_{}_loaded_ms_{profile}", args.subscribers), json!(ms));
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&Value::Object(out))?).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
