//! Playrooms stepped in parallel by threads that live as long as the rooms do.
//!
//! Starting a thread per room per step cost more than the step on a loaded two-core machine (the
//! vector env ran slower than one env), so the rooms are split into one share per core: the
//! caller's thread steps share 0 and one long-lived worker per other share steps its own, woken by
//! a channel message per step. The threads do not survive a `fork()`: a child process builds its
//! own rooms (as Gymnasium's async vector env does with its workers).

use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;

use room::playroom::{PhysicsStep, Playroom};

/// One step's actions (a row per room) and which rooms take one.
struct Job {
    rows: Arc<Vec<Vec<f32>>>,
    mask: Arc<Vec<bool>>,
    done: Sender<(usize, Option<PhysicsStep>)>,
}

struct Worker {
    jobs: Option<Sender<Job>>,
    thread: Option<JoinHandle<()>>,
}

/// A room whose step panicked; its state is unknown, so it is not stepped or read again.
#[derive(Debug)]
pub struct Broken(pub usize);

pub struct Pool {
    rooms: Vec<Arc<Mutex<Playroom>>>,
    shares: usize,
    workers: Vec<Worker>,
}

fn step_one(room: &Mutex<Playroom>, row: &[f32]) -> Option<PhysicsStep> {
    let mut room = room.lock().ok()?;
    let physics = room.step_physics(row);
    room.render();
    Some(physics)
}

impl Pool {
    /// `rooms` split into min(rooms, cores) shares.
    pub fn new(rooms: Vec<Playroom>) -> Pool {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let shares = rooms.len().clamp(1, cores);
        let rooms: Vec<_> = rooms.into_iter().map(|r| Arc::new(Mutex::new(r))).collect();
        let workers = (1..shares)
            .map(|share| {
                let mine: Vec<(usize, Arc<Mutex<Playroom>>)> =
                    rooms.iter().enumerate().filter(|(i, _)| i % shares == share).map(|(i, r)| (i, r.clone())).collect();
                let (jobs, inbox) = channel::<Job>();
                let thread = std::thread::Builder::new()
                    .name(format!("playroom-share-{share}"))
                    .spawn(move || work(mine, inbox))
                    .expect("a worker thread starts");
                Worker { jobs: Some(jobs), thread: Some(thread) }
            })
            .collect();
        Pool { rooms, shares, workers }
    }

    pub fn len(&self) -> usize {
        self.rooms.len()
    }

    /// Room `i`, for reading or resetting between steps.
    pub fn room(&self, i: usize) -> Result<MutexGuard<'_, Playroom>, Broken> {
        self.rooms[i].lock().map_err(|_| Broken(i))
    }

    /// Step every room whose `mask` entry is true with its row of `rows`; the others give None.
    pub fn step(&self, rows: Vec<Vec<f32>>, mask: Vec<bool>) -> Result<Vec<Option<PhysicsStep>>, Broken> {
        let (rows, mask) = (Arc::new(rows), Arc::new(mask));
        let (done, finished) = channel();
        for worker in &self.workers {
            let job = Job { rows: rows.clone(), mask: mask.clone(), done: done.clone() };
            worker.jobs.as_ref().expect("open until dropped").send(job).map_err(|_| self.first_broken())?;
        }
        drop(done);
        let mut results: Vec<Option<PhysicsStep>> = (0..self.rooms.len()).map(|_| None).collect();
        // A broken room is reported only once every share has finished this step, so no worker is
        // still stepping a room when the caller gets control back (and may reset it).
        let mut broken = None;
        for i in (0..self.rooms.len()).step_by(self.shares) {
            if mask[i] {
                match step_one(&self.rooms[i], &rows[i]) {
                    Some(r) => results[i] = Some(r),
                    None => {
                        broken.get_or_insert(Broken(i));
                    }
                }
            }
        }
        let stepped_elsewhere = (0..self.rooms.len()).filter(|i| i % self.shares != 0 && mask[*i]).count();
        for _ in 0..stepped_elsewhere {
            match finished.recv() {
                Ok((i, Some(r))) => results[i] = Some(r),
                Ok((i, None)) => {
                    broken.get_or_insert(Broken(i));
                }
                // Every sender is gone, so every worker is done with this job: one panicked.
                Err(_) => {
                    broken.get_or_insert_with(|| self.first_broken());
                    break;
                }
            }
        }
        match broken {
            Some(b) => Err(b),
            None => Ok(results),
        }
    }

    fn first_broken(&self) -> Broken {
        Broken(self.rooms.iter().position(|r| r.is_poisoned()).unwrap_or(0))
    }
}

fn work(mine: Vec<(usize, Arc<Mutex<Playroom>>)>, inbox: Receiver<Job>) {
    for job in inbox {
        for (i, room) in &mine {
            if job.mask[*i] {
                let r = step_one(room, &job.rows[*i]);
                if job.done.send((*i, r)).is_err() {
                    break;
                }
            }
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        for w in &mut self.workers {
            w.jobs.take(); // closes its inbox: the worker's loop ends
        }
        for w in &mut self.workers {
            if let Some(t) = w.thread.take() {
                let _ = t.join();
            }
        }
    }
}
