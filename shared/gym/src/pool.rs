//! Playrooms stepped in parallel by threads that live as long as the rooms do.
//!
//! Starting a thread per room per step cost more than the step on a loaded two-core machine (the
//! vector env ran slower than one env), so the rooms are split into one share per core: the
//! caller's thread steps share 0 and one long-lived worker per other share steps its own, built
//! on that worker's thread.
//!
//! A step takes about 0.15 ms, the same order as waking a parked thread on a virtual machine, so
//! each side spins up to `spin` before it parks on a condvar: a worker waiting for the next step
//! (the caller is in Python meanwhile), and the caller waiting for the workers' shares. On an idle
//! two-core host two rooms stepped 1.2-1.9x more steps a second with a spin of 200 us than with
//! none (notes/performance.md, "The Python vector env"). The threads do not survive a `fork()`: a
//! child process builds its own rooms (as Gymnasium's async vector env does with its workers).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::channel;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use room::playroom::{PhysicsStep, Playroom};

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

/// What the caller and one worker share.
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

/// A room whose step panicked; its state is unknown, so it is not stepped or read again.
#[derive(Debug)]
pub struct Broken(pub usize);

pub struct Pool {
    rooms: Vec<Room>,
    /// Room i is in share i % shares; share 0 is the caller's.
    shares: usize,
    workers: Vec<Worker>,
    spin: Duration,
    /// Steps posted so far: a worker's `finished` count reaches it when its share is done.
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

impl Pool {
    /// `n` rooms, room i built by `build(i)`, split into min(n, cores) shares: share 0 built and
    /// stepped on the caller's thread, each other share on a worker of its own. A waiting thread
    /// spins up to `spin` before it parks.
    pub fn new<F>(n: usize, spin: Duration, build: F) -> Result<Pool, String>
    where
        F: Fn(usize) -> Result<Playroom, String> + Send + Sync + 'static,
    {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let shares = n.clamp(1, cores);
        let build = Arc::new(build);
        let (built, arrivals) = channel::<Result<Vec<(usize, Room)>, String>>();
        let workers: Vec<Worker> = (1..shares)
            .map(|k| {
                let share = Arc::new(Share {
                    job: Mutex::new(None),
                    posted: Signal::new(),
                    results: Mutex::new(Vec::new()),
                    finished: Signal::new(),
                    stop: AtomicBool::new(false),
                });
                let (theirs, build, built) = (share.clone(), build.clone(), built.clone());
                let thread = std::thread::Builder::new()
                    .name(format!("playroom-share-{k}"))
                    .spawn(move || {
                        let mine: Result<Vec<(usize, Room)>, String> =
                            (k..n).step_by(shares).map(|i| build(i).map(|r| (i, Arc::new(Mutex::new(r))))).collect();
                        let ok = mine.as_ref().ok().cloned();
                        let _ = built.send(mine);
                        if let Some(mine) = ok {
                            work(&mine, &theirs, spin);
                        }
                    })
                    .expect("a worker thread starts");
                Worker { share, thread: Some(thread) }
            })
            .collect();
        drop(built);
        let mut pool = Pool { rooms: Vec::new(), shares, workers, spin, steps: 0 };
        let mut slots: Vec<Option<Room>> = (0..n).map(|_| None).collect();
        for i in (0..n).step_by(shares) {
            slots[i] = Some(Arc::new(Mutex::new(build(i)?)));
        }
        for _ in 1..shares {
            // A worker that panicked while building drops its sender without a word.
            let mine = arrivals.recv().unwrap_or_else(|_| Err("a room's builder panicked".into()))?;
            for (i, room) in mine {
                slots[i] = Some(room);
            }
        }
        pool.rooms = slots.into_iter().map(|r| r.expect("every share built its rooms")).collect();
        Ok(pool)
    }

    pub fn len(&self) -> usize {
        self.rooms.len()
    }

    /// Room `i`, for reading or resetting between steps.
    pub fn room(&self, i: usize) -> Result<MutexGuard<'_, Playroom>, Broken> {
        self.rooms[i].lock().map_err(|_| Broken(i))
    }

    /// Step every room whose `mask` entry is true with its row of `rows`; the others give None.
    /// A broken room is reported only once every share has finished this step, so no worker is
    /// still stepping a room when the caller gets control back (and may reset it).
    pub fn step(&mut self, rows: Vec<Vec<f32>>, mask: Vec<bool>) -> Result<Vec<Option<PhysicsStep>>, Broken> {
        let mut results: Vec<Option<PhysicsStep>> = (0..self.rooms.len()).map(|_| None).collect();
        let (rows, mask) = (Arc::new(rows), Arc::new(mask));
        self.steps += 1;
        for w in &self.workers {
            *w.share.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(Job { rows: rows.clone(), mask: mask.clone() });
            w.share.posted.raise();
        }
        for i in (0..self.rooms.len()).step_by(self.shares).filter(|i| mask[*i]) {
            results[i] = step_one(&self.rooms[i], &rows[i]);
        }
        let never = AtomicBool::new(false);
        for w in &self.workers {
            w.share.finished.wait_past(self.steps - 1, self.spin, &never);
            for (i, r) in w.share.results.lock().unwrap_or_else(|e| e.into_inner()).drain(..) {
                results[i] = r;
            }
        }
        match mask.iter().zip(&results).position(|(&stepped, r)| stepped && r.is_none()) {
            Some(i) => Err(Broken(i)),
            None => Ok(results),
        }
    }
}

/// A worker's loop: wait for a step's job, step its rooms, hand back their results.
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
