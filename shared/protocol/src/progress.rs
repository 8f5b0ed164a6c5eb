//! Progress of long work (dataset generation, validation, probes, a run towards its updates): on a
//! terminal an indicatif bar with the time left; in a log (stderr not a terminal) one plain line
//! every [`LINE_EVERY`], so a campaign's log says how far each step got. Cheap to clone and to
//! advance from several threads.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// How often a log gets a line.
pub const LINE_EVERY: Duration = Duration::from_secs(30);

#[derive(Clone)]
pub struct Progress {
    inner: Arc<Inner>,
}

struct Inner {
    what: String,
    unit: &'static str,
    total: u64,
    done: AtomicU64,
    started: Instant,
    bar: Option<ProgressBar>,
    last_line: Mutex<Instant>,
}

impl Progress {
    /// `total` units of `what` (e.g. "datasets", 57600 "examples").
    pub fn new(what: impl Into<String>, total: u64, unit: &'static str) -> Progress {
        let what = what.into();
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(total);
            let style = format!("{{prefix}} [{{bar:32}}] {{human_pos}}/{{human_len}} {unit} · {{msg}}{{elapsed}} elapsed, {{eta}} left");
            bar.set_style(ProgressStyle::with_template(&style).expect("a valid template").progress_chars("=> "));
            bar.set_prefix(what.clone());
            bar
        });
        let inner =
            Inner { what, unit, total, done: AtomicU64::new(0), started: Instant::now(), bar, last_line: Mutex::new(Instant::now()) };
        Progress { inner: Arc::new(inner) }
    }

    /// `n` more units done.
    pub fn inc(&self, n: u64) {
        let done = self.inner.done.fetch_add(n, Ordering::Relaxed) + n;
        self.show(done);
    }

    /// `done` units done in all (for work that reports where it stands, like a run's updates). The
    /// first call sets where the work starts (a resumed run), so the time left counts from there.
    pub fn set(&self, done: u64) {
        let before = self.inner.done.swap(done, Ordering::Relaxed);
        self.show(done);
        if before == 0
            && done > 0
            && let Some(bar) = &self.inner.bar
        {
            bar.reset_eta();
        }
    }

    /// A short note shown on the bar (and in the log lines), e.g. the rate or the current item.
    pub fn note(&self, note: &str) {
        if let Some(bar) = &self.inner.bar {
            bar.set_message(if note.is_empty() { String::new() } else { format!("{note} · ") });
        }
    }

    /// Close the bar (or write the last line).
    pub fn finish(&self) {
        match &self.inner.bar {
            Some(bar) => bar.finish(),
            None => self.line(self.inner.done.load(Ordering::Relaxed)),
        }
    }

    fn show(&self, done: u64) {
        match &self.inner.bar {
            Some(bar) => bar.set_position(done),
            None => {
                let mut last = self.inner.last_line.lock().expect("progress lock");
                if last.elapsed() >= LINE_EVERY {
                    *last = Instant::now();
                    drop(last);
                    self.line(done);
                }
            }
        }
    }

    fn line(&self, done: u64) {
        let i = &self.inner;
        let left = time_left(done, i.total, i.started.elapsed()).map_or("unknown".into(), |d| format!("{:.0} s", d.as_secs_f64()));
        tracing::info!(what = %i.what, done, total = i.total, unit = i.unit, left = %left, "progress");
    }
}

/// The time left at the rate so far; None before anything is done.
pub fn time_left(done: u64, total: u64, elapsed: Duration) -> Option<Duration> {
    (done > 0).then(|| elapsed.mul_f64(total.saturating_sub(done) as f64 / done as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_time_left_follows_the_rate_so_far() {
        assert_eq!(time_left(0, 10, Duration::from_secs(5)), None);
        assert_eq!(time_left(5, 10, Duration::from_secs(5)), Some(Duration::from_secs(5)));
        assert_eq!(time_left(10, 10, Duration::from_secs(5)), Some(Duration::ZERO));
        assert_eq!(time_left(12, 10, Duration::from_secs(5)), Some(Duration::ZERO), "past the total: nothing left");
    }

    #[test]
    fn progress_counts_from_several_threads() {
        let p = Progress::new("test", 100, "items");
        std::thread::scope(|s| {
            for _ in 0..4 {
                let p = p.clone();
                s.spawn(move || (0..25).for_each(|_| p.inc(1)));
            }
        });
        assert_eq!(p.inner.done.load(Ordering::Relaxed), 100);
        p.finish();
    }
}
