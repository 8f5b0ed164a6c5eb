//! A share of rooms in a worker process of its own, stepped through shared memory.
//!
//! Threads of one process cannot draw two GL frames at once (llvmpipe's rasteriser lock is per
//! process) and lavapipe pays a queue-thread hand-off per frame, so on two cores two rooms on
//! threads gave at most 1.6x one room; two processes drawing with GL give about 1.9x. A worker is
//! this Python module run by the same interpreter (`serve`), started with exec (so it is safe
//! from a process that has torch's threads); it exits within 50 ms of its parent.
//!
//! The parent and the worker share one file in /dev/shm, unlinked as soon as the worker has
//! mapped it: a header of counters (futex words) and one slot per room, each a command, an action,
//! and the results — the masked action, the ground truth and the frame. The parent writes the
//! commands, raises `posted`; the worker runs them, copies `posted` into `finished`. Each side
//! spins up to `spin` before it sleeps on the other's word.

use std::fs::OpenOptions;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use bytemuck::{Pod, Zeroable};
use protocol::GroundTruth;
use room::playroom::Playroom;

/// What a slot asks the worker to do.
pub const NOTHING: u32 = 0;
pub const STEP: u32 = 1;
pub const RESEED: u32 = 2;
pub const RESET: u32 = 3;

const POSTED: usize = 0;
const FINISHED: usize = 4;
const STOP: usize = 8;
/// 0 while the worker builds its rooms, 1 once it serves, 2 if it could not (the message follows).
const STATE: usize = 12;
const MESSAGE_LEN: usize = 16;
const MESSAGE: usize = 64;
const HEADER: usize = MESSAGE + 1024;

/// The fixed part of a room's slot.
#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C)]
pub struct SlotHead {
    pub command: u32,
    /// The room's step panicked, now or before.
    pub broken: u32,
    /// The step ended the scene.
    pub ended: u32,
    pub seed: [u32; 2],
    pub truth: GroundTruth,
}

/// Where a slot's parts lie: the head, then the action and the masked action (dim f32 each),
/// then the frame.
#[derive(Clone, Copy, Debug)]
pub struct Layout {
    pub rooms: usize,
    pub dim: usize,
    pub frame: usize,
}

impl Layout {
    fn slot(&self) -> usize {
        (size_of::<SlotHead>() + 8 * self.dim + self.frame).next_multiple_of(64)
    }

    fn bytes(&self) -> usize {
        HEADER + self.rooms * self.slot()
    }
}

/// The shared file, mapped.
pub struct Region {
    base: *mut u8,
    layout: Layout,
}

// SAFETY: the mapping lives as long as the Region. Writes go through `&mut self` (one side at a
// time, ordered by the posted/finished words); `view` only reads.
unsafe impl Send for Region {}
unsafe impl Sync for Region {}

impl Region {
    fn map(path: &Path, layout: Layout, create: bool) -> std::io::Result<Region> {
        let file = OpenOptions::new().read(true).write(true).create_new(create).open(path)?;
        let mapped = (|| {
            if create {
                // Reserved, not sparse: a full /dev/shm is an error here, not a SIGBUS at a write.
                // SAFETY: fallocate on an open file descriptor of ours.
                let e = unsafe { libc::posix_fallocate(file.as_raw_fd(), 0, layout.bytes() as libc::off_t) };
                if e != 0 {
                    return Err(std::io::Error::from_raw_os_error(e));
                }
            }
            // SAFETY: a shared read-write mapping of a file of exactly this size (set by its creator).
            let base = unsafe {
                libc::mmap(std::ptr::null_mut(), layout.bytes(), libc::PROT_READ | libc::PROT_WRITE, libc::MAP_SHARED, file.as_raw_fd(), 0)
            };
            if base == libc::MAP_FAILED {
                return Err(std::io::Error::last_os_error());
            }
            Ok(Region { base: base.cast(), layout })
        })();
        // Once both sides have it mapped (or on any failure) the name is not needed: unlinked by
        // whichever side gets here first, so a killed parent leaves nothing in /dev/shm.
        if !create || mapped.is_err() {
            let _ = std::fs::remove_file(path);
        }
        mapped
    }

    fn word(&self, at: usize) -> &AtomicU32 {
        // SAFETY: `at` is a 4-aligned offset inside the header of a page-aligned mapping.
        unsafe { &*self.base.add(at).cast::<AtomicU32>() }
    }

    fn slot_range(&self, i: usize) -> (usize, usize) {
        assert!(i < self.layout.rooms);
        let size = self.layout.slot();
        (HEADER + i * size, size)
    }

    /// Where slot `i`'s head, action, masked action and frame begin.
    fn offsets(&self) -> [usize; 4] {
        let dim = self.layout.dim;
        let head = size_of::<SlotHead>();
        [0, head, head + 4 * dim, head + 8 * dim]
    }

    /// Slot `i`'s head, action, masked action and frame, to write.
    pub fn parts_mut(&mut self, i: usize) -> (&mut SlotHead, &mut [f32], &mut [f32], &mut [u8]) {
        let ((start, size), [_, a, m, f]) = (self.slot_range(i), self.offsets());
        // SAFETY: inside the mapping; `&mut self` and the protocol give this side the slot alone.
        let slot = unsafe { std::slice::from_raw_parts_mut(self.base.add(start), size) };
        let (head, rest) = slot.split_at_mut(a);
        let (action, rest) = rest.split_at_mut(m - a);
        let (masked, rest) = rest.split_at_mut(f - m);
        (bytemuck::from_bytes_mut(head), bytemuck::cast_slice_mut(action), bytemuck::cast_slice_mut(masked), &mut rest[..self.layout.frame])
    }

    /// Slot `i`'s head, masked action and frame, to read.
    pub fn view(&self, i: usize) -> (&SlotHead, &[f32], &[u8]) {
        let ((start, size), [_, a, m, f]) = (self.slot_range(i), self.offsets());
        // SAFETY: inside the mapping; the other side writes the slot only between a post and its
        // finish, and this side reads it only outside that.
        let slot = unsafe { std::slice::from_raw_parts(self.base.add(start), size) };
        (bytemuck::from_bytes(&slot[..a]), bytemuck::cast_slice(&slot[m..f]), &slot[f..f + self.layout.frame])
    }

    fn message(&self) -> String {
        let len = (self.word(MESSAGE_LEN).load(Ordering::Acquire) as usize).min(HEADER - MESSAGE);
        // SAFETY: inside the header.
        let bytes = unsafe { std::slice::from_raw_parts(self.base.add(MESSAGE), len) };
        String::from_utf8_lossy(bytes).into_owned()
    }

    fn fail(&self, message: &str) {
        let bytes = &message.as_bytes()[..message.len().min(HEADER - MESSAGE)];
        // SAFETY: inside the header; the parent reads it only after STATE says so.
        unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), self.base.add(MESSAGE), bytes.len()) };
        self.word(MESSAGE_LEN).store(bytes.len() as u32, Ordering::Release);
        raise(self.word(STATE), 2);
    }
}

impl Drop for Region {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `map`, of this size.
        unsafe { libc::munmap(self.base.cast(), self.layout.bytes()) };
    }
}

fn raise(word: &AtomicU32, value: u32) {
    word.store(value, Ordering::Release);
    // SAFETY: FUTEX_WAKE on a word of a shared mapping; no memory is passed but the word.
    unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAKE, i32::MAX, 0, 0, 0) };
}

/// Wait until `done()` or `gone()`, spinning up to `spin` first, then sleeping on `word` (woken by
/// `raise`, or every 50 ms to ask `gone`). Returns whether `done()`.
fn wait_on(word: &AtomicU32, spin: Duration, done: impl Fn(u32) -> bool, mut gone: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    loop {
        let now = word.load(Ordering::Acquire);
        if done(now) {
            return true;
        }
        if start.elapsed() < spin {
            // Yield, not a bare spin: with a worker on every core, the side it waits for may need
            // this very core (the caller in Python between two steps).
            std::thread::yield_now();
            continue;
        }
        if gone() {
            return false;
        }
        let nap = libc::timespec { tv_sec: 0, tv_nsec: 50_000_000 };
        // SAFETY: FUTEX_WAIT on a word of a shared mapping, with a relative timeout.
        unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAIT, now, &nap as *const libc::timespec, 0, 0) };
    }
}

/// The parent's side of one worker process.
pub struct ProcessShare {
    region: Region,
    child: Child,
    posted: u32,
    path: PathBuf,
}

impl ProcessShare {
    /// Start a worker with `python` (finding `playroom` in `package_dir`) building one room per
    /// seed from `config` with `overrides`; `ready` waits until it serves.
    pub fn start(
        python: &str,
        package_dir: &str,
        config: &str,
        overrides: &[String],
        seeds: &[u64],
        layout: Layout,
        spin: Duration,
    ) -> Result<ProcessShare, String> {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
        let name = format!("playroom-rooms-{}-{}-{nanos}", std::process::id(), NEXT.fetch_add(1, Ordering::Relaxed));
        let path = PathBuf::from("/dev/shm").join(name);
        let region = Region::map(&path, layout, true).map_err(|e| format!("cannot make {}: {e}", path.display()))?;
        // The package where the parent found it, first: not a `playroom/` folder in the cwd.
        let code = "import sys, json\nsys.path.insert(0, sys.argv[6])\nfrom playroom import _room\n\
                    _room.serve(sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), json.loads(sys.argv[4]), int(sys.argv[5]))";
        let spawned = Command::new(python)
            .args(["-c", code])
            .arg(&path)
            .arg(config)
            .arg(serde_json::to_string(overrides).expect("strings serialise"))
            .arg(serde_json::to_string(seeds).expect("numbers serialise"))
            .arg(spin.as_micros().to_string())
            .arg(package_dir)
            .spawn();
        match spawned {
            Ok(child) => Ok(ProcessShare { region, child, posted: 0, path }),
            Err(e) => {
                let _ = std::fs::remove_file(&path);
                Err(format!("cannot start a room worker ({python}): {e}"))
            }
        }
    }

    /// Wait until the worker serves its rooms, or say why it will not.
    pub fn ready(&mut self) -> Result<(), String> {
        let child = &mut self.child;
        let serving = wait_on(self.region.word(STATE), Duration::ZERO, |s| s != 0, || child.try_wait().map_or(true, |s| s.is_some()));
        let _ = std::fs::remove_file(&self.path); // the worker unlinks it once mapped; this covers one that never did
        match self.region.word(STATE).load(Ordering::Acquire) {
            1 if serving => Ok(()),
            2 => Err(self.region.message()),
            _ => Err(format!("a room worker exited before it served ({:?}; its error is on stderr above)", self.child.try_wait())),
        }
    }

    /// Slot `i`'s parts to write, between a `wait` and the next `post`.
    pub fn parts_mut(&mut self, i: usize) -> (&mut SlotHead, &mut [f32], &mut [f32], &mut [u8]) {
        self.region.parts_mut(i)
    }

    /// Slot `i`'s results, between a `wait` and the next `post`.
    pub fn view(&self, i: usize) -> (&SlotHead, &[f32], &[u8]) {
        self.region.view(i)
    }

    /// How many rooms the worker serves.
    pub fn rooms(&self) -> usize {
        self.region.layout.rooms
    }

    /// Hand the commands written into the slots to the worker.
    pub fn post(&mut self) {
        self.posted = self.posted.wrapping_add(1);
        raise(self.region.word(POSTED), self.posted);
    }

    /// Wait for the worker to finish what was posted; an error if it died.
    pub fn wait(&mut self, spin: Duration) -> Result<(), String> {
        let (posted, child) = (self.posted, &mut self.child);
        if wait_on(self.region.word(FINISHED), spin, |f| f == posted, || child.try_wait().map_or(true, |s| s.is_some())) {
            Ok(())
        } else {
            Err(format!("a room worker process exited ({:?})", self.child.try_wait().ok().flatten()))
        }
    }
}

impl Drop for ProcessShare {
    fn drop(&mut self) {
        raise(self.region.word(STOP), 1);
        raise(self.region.word(POSTED), self.posted.wrapping_add(1)); // wakes it now, not in 50 ms
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The worker's loop: build the rooms, then run every post's commands until told to stop.
pub fn serve(path: &Path, config: &protocol::Config, seeds: &[u64], spin: Duration) -> Result<(), String> {
    // Not PR_SET_PDEATHSIG: it fires when the *thread* that started the worker ends.
    // SAFETY: getppid has no preconditions.
    let parent = unsafe { libc::getppid() };
    let orphaned = || unsafe { libc::getppid() } != parent;
    let layout = Layout {
        rooms: seeds.len(),
        dim: protocol::wire::ActionLayout::new(config.playroom.n_objects).dim(),
        frame: config.playroom.image_height as usize * config.playroom.image_width as usize * 3,
    };
    let mut region = Region::map(path, layout, false).map_err(|e| format!("cannot map {}: {e}", path.display()))?;
    let mut rooms = Vec::with_capacity(seeds.len());
    for &seed in seeds {
        match Playroom::new(&config.playroom, seed, None) {
            Ok(room) => rooms.push(Some(room)),
            Err(e) => {
                region.fail(&format!("cannot build the playroom: {e}"));
                return Err(e.to_string());
            }
        }
    }
    for (i, room) in rooms.iter().enumerate() {
        write_back(&mut region, i, room.as_ref(), None);
    }
    raise(region.word(STATE), 1);
    let mut seen = 0u32;
    loop {
        let stop = region.word(STOP);
        let posted = wait_on(region.word(POSTED), spin, |p| p != seen || stop.load(Ordering::Acquire) != 0, orphaned);
        if !posted || stop.load(Ordering::Acquire) != 0 {
            return Ok(());
        }
        seen = region.word(POSTED).load(Ordering::Acquire);
        for (i, slot) in rooms.iter_mut().enumerate() {
            let (head, action, _, _) = region.parts_mut(i);
            let (command, seed) = (head.command, u64::from(head.seed[0]) | u64::from(head.seed[1]) << 32);
            if command == NOTHING {
                continue;
            }
            let action = action.to_vec();
            let outcome = slot.as_mut().and_then(|room| {
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match command {
                    STEP => {
                        let physics = room.step_physics(&action);
                        room.render();
                        Some(physics)
                    }
                    RESEED => {
                        room.reseed(seed);
                        None
                    }
                    _ => {
                        room.reset();
                        None
                    }
                }))
                .ok()
                .map(|p| p.map(|p| (p.masked_action, p.scene_over)))
            });
            match outcome {
                Some(stepped) => write_back(&mut region, i, slot.as_ref(), stepped),
                None => {
                    *slot = None; // its state is unknown after a panic
                    region.parts_mut(i).0.broken = 1;
                }
            }
        }
        raise(region.word(FINISHED), seen);
    }
}

/// Room `i`'s results into its slot: the ground truth and frame, and a step's masked action.
fn write_back(region: &mut Region, i: usize, room: Option<&Playroom>, stepped: Option<(Vec<f32>, bool)>) {
    let (head, _, masked, frame) = region.parts_mut(i);
    let Some(room) = room else {
        head.broken = 1;
        return;
    };
    head.truth = *room.ground_truth();
    frame.copy_from_slice(room.frame());
    if let Some((m, ended)) = stepped {
        masked.copy_from_slice(&m);
        head.ended = u32::from(ended);
    } else {
        masked.fill(0.0);
        head.ended = 0;
    }
}
