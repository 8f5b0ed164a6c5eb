//! Playrooms stepped in parallel, by threads or worker processes that live as long as the rooms.
//!
//! The rooms are split into one share per core, each stepped by a long-lived worker woken once
//! per step: with `Spread::Threads` the caller's thread steps share 0 and a thread of this process
//! each other share (its rooms built on that thread); with `Spread::Processes` every share is a
//! worker process of its own (`process.rs`), so the caller's process loads no renderer at all.
//! Starting a thread per room per step cost more than the step on a loaded two-core machine (the
//! vector env ran slower than one env).
//!
//! A step takes about 0.15 ms, the same order as waking a parked thread on a virtual machine, so
//! each side spins up to `spin` before it parks: a worker waiting for the next step (the caller
//! is in Python meanwhile), and the caller waiting for the workers' shares. On an idle two-core
//! host two rooms on threads stepped 1.25-2.6x more steps a second with a spin of 200 us than with
//! none, and in worker processes 1.1-1.7x (notes/performance.md, "The renderer and the Python
//! environments"). Threads do not survive a `fork()`: a child process builds its own rooms (as
//! Gymnasium's async vector env does).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::channel;
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use protocol::{Config, GroundTruth};
use room::playroom::{PhysicsStep, Playroom};

use crate::process::{self, Layout, ProcessShare};

/// Where the shares run.
pub enum Spread {
    Threads,
    /// Worker processes started with `python` (importing `playroom` from `package_dir`), building
    /// their rooms from `config` + `overrides`.
    Processes {
        python: String,
        package_dir: String,
        config: String,
        overrides: Vec<String>,
    },
}

#[derive(Debug)]
pub enum PoolError {
    /// A room whose step panicked; its state is unknown, so it is not stepped or read again.
    Broken(usize),
    /// A worker process died or could not start.
    Worker(String),
}

/// One step's actions (a row per room) and which rooms take one.
struct Job {
    rows: Arc<Vec<Vec<f32>>>,
    mask: Arc<Vec<bool>>,
}

/// A count one side raises and the other waits past: spinning up to a bound, then parked.
struct Signal {
    count: AtomicU64,
    lock: Mutex<()>,
    raised: Condvar,
}

impl Signal {
    fn new() -> Signal {
        Signal { count: AtomicU64::new(0), lock: Mutex::new(()), raised: Condvar::new() }
    }

    fn raise(&self) {
        // Under the lock, so a waiter between its last check and its park cannot miss it.
        let _guard = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        self.count.fetch_add(1, Ordering::Release);
        self.raised.notify_all();
    }

    /// Wait until the count passes `seen` or `stop` is set.
    fn wait_past(&self, seen: u64, spin: Duration, stop: &AtomicBool) {
        let passed = || self.count.load(Ordering::Acquire) > seen || stop.load(Ordering::Acquire);
        let start = Instant::now();
        while start.elapsed() < spin {
            if passed() {
                return;
            }
            std::hint::spin_loop();
        }
        let mut guard = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        while !passed() {
            guard = self.raised.wait(guard).unwrap_or_else(|e| e.into_inner());
        }
    }
}

/// What the caller and one worker thread share.
struct Share {
    job: Mutex<Option<Job>>,
    posted: Signal,
    results: Mutex<Vec<(usize, Option<PhysicsStep>)>>,
    finished: Signal,
    stop: AtomicBool,
}

struct Worker {
    share: Arc<Share>,
    thread: Option<JoinHandle<()>>,
}

type Room = Arc<Mutex<Playroom>>;

/// Where room i lives.
enum Place {
    /// In this process: the caller's share or a worker thread's.
    Here(Room),
    /// Slot `slot` of worker process `share`.
    Away { share: usize, slot: usize },
}

pub struct Pool {
    places: Vec<Place>,
    /// Room i is in share i % shares; share 0 is the caller's.
    shares: usize,
    workers: Vec<Worker>,
    processes: Vec<ProcessShare>,
    spin: Duration,
    /// Steps posted to the worker threads so far.
    steps: u64,
}

/// Room's step, or None if it panicked now or before (its mutex is then poisoned).
fn step_one(room: &Mutex<Playroom>, row: &[f32]) -> Option<PhysicsStep> {
    catch_unwind(AssertUnwindSafe(|| {
        let mut room = room.lock().ok()?;
        let physics = room.step_physics(row);
        room.render();
        Some(physics)
    }))
    .ok()
    .flatten()
}

fn build(config: &Config, seed: u64) -> Result<Room, PoolError> {
    let room = Playroom::new(&config.playroom, seed, None).map_err(|e| PoolError::Worker(format!("cannot build the playroom: {e}")))?;
    Ok(Arc::new(Mutex::new(room)))
}

impl Pool {
    /// One room per seed, split into min(rooms, cores) shares; a waiting thread spins up to
    /// `spin` before it parks.
    pub fn new(config: &Config, seeds: &[u64], spin: Duration, spread: Spread) -> Result<Pool, PoolError> {
        let n = seeds.len();
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let shares = n.clamp(1, cores);
        let mut pool = Pool { places: Vec::new(), shares, workers: Vec::new(), processes: Vec::new(), spin, steps: 0 };
        let mut places: Vec<Option<Place>> = (0..n).map(|_| None).collect();
        match spread {
            Spread::Threads => {
                let (built, arrivals) = channel::<Result<Vec<(usize, Room)>, PoolError>>();
                for k in 1..shares {
                    let share = Arc::new(Share {
                        job: Mutex::new(None),
                        posted: Signal::new(),
                        results: Mutex::new(Vec::new()),
                        finished: Signal::new(),
                        stop: AtomicBool::new(false),
                    });
                    let (theirs, built, config, seeds) = (share.clone(), built.clone(), config.clone(), seeds.to_vec());
                    let thread = std::thread::Builder::new()
                        .name(format!("playroom-share-{k}"))
                        .spawn(move || {
                            let mine: Result<Vec<(usize, Room)>, PoolError> =
                                (k..seeds.len()).step_by(shares).map(|i| build(&config, seeds[i]).map(|r| (i, r))).collect();
                            let ok = mine.as_ref().ok().cloned();
                            let _ = built.send(mine);
                            drop(built); // so a builder that panics leaves the caller's recv an error
                            if let Some(mine) = ok {
                                work(&mine, &theirs, spin);
                            }
                        })
                        .expect("a worker thread starts");
                    pool.workers.push(Worker { share, thread: Some(thread) });
                }
                drop(built);
                for _ in 1..shares {
                    // A worker that panicked while building drops its sender without a word.
                    let mine = arrivals.recv().unwrap_or_else(|_| Err(PoolError::Worker("a room's builder panicked".into())))?;
                    for (i, room) in mine {
                        places[i] = Some(Place::Here(room));
                    }
                }
            }
            Spread::Processes { python, package_dir, config: path, overrides } => {
                let dim = protocol::wire::ActionLayout::new(config.playroom.n_objects).dim();
                let frame = config.playroom.image_height as usize * config.playroom.image_width as usize * 3;
                // All started before any is waited for: they build their rooms side by side.
                for k in 0..shares {
                    let mine: Vec<u64> = (k..n).step_by(shares).map(|i| seeds[i]).collect();
                    let layout = Layout { rooms: mine.len(), dim, frame };
                    let share =
                        ProcessShare::start(&python, &package_dir, &path, &overrides, &mine, layout, spin).map_err(PoolError::Worker)?;
                    for (slot, i) in (k..n).step_by(shares).enumerate() {
                        places[i] = Some(Place::Away { share: pool.processes.len(), slot });
                    }
                    pool.processes.push(share);
                }
                for p in &mut pool.processes {
                    p.ready().map_err(PoolError::Worker)?;
                }
            }
        }
        for i in (0..n).step_by(shares) {
            if places[i].is_none() {
                places[i] = Some(Place::Here(build(config, seeds[i])?));
            }
        }
        pool.places = places.into_iter().map(|p| p.expect("every share built its rooms")).collect();
        Ok(pool)
    }

    pub fn len(&self) -> usize {
        self.places.len()
    }

    /// Step every room whose `mask` entry is true with its row of `rows`; the others give None.
    /// A broken room is reported only once every share has finished this step, so no worker is
    /// still stepping a room when the caller gets control back (and may reset it).
    pub fn step(&mut self, rows: Vec<Vec<f32>>, mask: Vec<bool>) -> Result<Vec<Option<PhysicsStep>>, PoolError> {
        let mut results: Vec<Option<PhysicsStep>> = (0..self.places.len()).map(|_| None).collect();
        let (rows, mask) = (Arc::new(rows), Arc::new(mask));
        if !self.workers.is_empty() {
            self.steps += 1;
            for w in &self.workers {
                *w.share.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(Job { rows: rows.clone(), mask: mask.clone() });
                w.share.posted.raise();
            }
        }
        for (i, place) in self.places.iter().enumerate() {
            if let Place::Away { share, slot } = place {
                let (head, action, _, _) = self.processes[*share].parts_mut(*slot);
                head.command = if mask[i] { process::STEP } else { process::NOTHING };
                action.copy_from_slice(&rows[i]);
            }
        }
        for p in &mut self.processes {
            p.post();
        }
        for i in (0..self.places.len()).step_by(self.shares).filter(|i| mask[*i]) {
            if let Place::Here(room) = &self.places[i] {
                results[i] = step_one(room, &rows[i]);
            }
        }
        let never = AtomicBool::new(false);
        for w in &self.workers {
            w.share.finished.wait_past(self.steps - 1, self.spin, &never);
            for (i, r) in w.share.results.lock().unwrap_or_else(|e| e.into_inner()).drain(..) {
                results[i] = r;
            }
        }
        // Every worker is waited for even after one died, so none is still writing its slots
        // when the caller gets control back.
        let mut dead = None;
        for p in &mut self.processes {
            if let Err(why) = p.wait(self.spin) {
                dead.get_or_insert(why);
            }
        }
        if let Some(why) = dead {
            return Err(PoolError::Worker(why));
        }
        for (i, place) in self.places.iter().enumerate() {
            if let (Place::Away { share, slot }, true) = (place, mask[i]) {
                let (head, masked, _) = self.processes[*share].view(*slot);
                if head.broken == 0 {
                    results[i] = Some(PhysicsStep { masked_action: masked.to_vec(), scene_over: head.ended != 0 });
                }
            }
        }
        match mask.iter().zip(&results).position(|(&stepped, r)| stepped && r.is_none()) {
            Some(i) => Err(PoolError::Broken(i)),
            None => Ok(results),
        }
    }

    /// Room `i` starts a new scene: the first drawn from `seed`, or its next one.
    pub fn reset(&mut self, i: usize, seed: Option<u64>) -> Result<(), PoolError> {
        match self.places[i] {
            Place::Here(ref room) => {
                let mut room = room.lock().map_err(|_| PoolError::Broken(i))?;
                match seed {
                    Some(seed) => room.reseed(seed),
                    None => room.reset(),
                }
            }
            Place::Away { share, slot } => {
                let p = &mut self.processes[share];
                for k in 0..p.rooms() {
                    p.parts_mut(k).0.command = process::NOTHING;
                }
                let head = p.parts_mut(slot).0;
                head.command = if seed.is_some() { process::RESEED } else { process::RESET };
                let seed = seed.unwrap_or(0);
                head.seed = [seed as u32, (seed >> 32) as u32];
                p.post();
                p.wait(self.spin).map_err(PoolError::Worker)?;
                if p.view(slot).0.broken != 0 {
                    return Err(PoolError::Broken(i));
                }
            }
        }
        Ok(())
    }

    /// Room `i`'s ground truth of its current frame.
    pub fn truth(&self, i: usize) -> Result<GroundTruth, PoolError> {
        match self.places[i] {
            Place::Here(ref room) => Ok(*room.lock().map_err(|_| PoolError::Broken(i))?.ground_truth()),
            Place::Away { share, slot } => {
                let head = self.processes[share].view(slot).0;
                if head.broken != 0 { Err(PoolError::Broken(i)) } else { Ok(head.truth) }
            }
        }
    }

    /// Room `i`'s current frame into `out` (height x width x 3 bytes).
    pub fn frame_into(&self, i: usize, out: &mut [u8]) -> Result<(), PoolError> {
        match self.places[i] {
            Place::Here(ref room) => out.copy_from_slice(room.lock().map_err(|_| PoolError::Broken(i))?.frame()),
            Place::Away { share, slot } => {
                let (head, _, frame) = self.processes[share].view(slot);
                if head.broken != 0 {
                    return Err(PoolError::Broken(i));
                }
                out.copy_from_slice(frame)
            }
        }
        Ok(())
    }
}

/// A worker thread's loop: wait for a step's job, step its rooms, hand back their results.
fn work(mine: &[(usize, Room)], share: &Share, spin: Duration) {
    let mut seen = 0;
    loop {
        share.posted.wait_past(seen, spin, &share.stop);
        if share.stop.load(Ordering::Acquire) {
            return;
        }
        seen += 1;
        // Every post carries a job; were one missing, its rooms would read as broken, not hang.
        let job = share.job.lock().unwrap_or_else(|e| e.into_inner()).take();
        let results = match job {
            Some(job) => mine.iter().filter(|(i, _)| job.mask[*i]).map(|(i, room)| (*i, step_one(room, &job.rows[*i]))).collect(),
            None => Vec::new(),
        };
        *share.results.lock().unwrap_or_else(|e| e.into_inner()) = results;
        share.finished.raise();
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        for w in &self.workers {
            w.share.stop.store(true, Ordering::Release);
            w.share.posted.raise();
        }
        for w in &mut self.workers {
            if let Some(t) = w.thread.take() {
                let _ = t.join();
            }
        }
    }
}
