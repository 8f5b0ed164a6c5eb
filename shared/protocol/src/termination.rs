//! Termination requests (SIGINT, SIGTERM), remembered until the process ends.
//!
//! iceoryx2 records signals in one slot that holds the *last* signal the process received, and
//! reading it clears it. Any later signal it also captures overwrites a termination request
//! before it is read — SIGCONT above all, which GNU `timeout` and job-control shells send right
//! after a group's SIGINT. With 16 actors on two cores, the launcher's SIGTERM often arrives before
//! that SIGCONT, so actors (and once the learner) saw only SIGCONT, trained on and were killed
//! after the shutdown grace (4 of 11 group interrupts, measured). Here a termination request is a
//! flag that nothing clears. The handlers chain to the ones they replace (signal-hook keeps the
//! previous action), so iceoryx2 still sees every signal. (iceoryx2's set-up also catches SIGTSTP,
//! so Ctrl-Z does not suspend these processes; that was so before.)

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, LazyLock, Mutex};

use iceoryx2_bb_posix::signal::{NonFatalFetchableSignal, SignalHandler};

static REQUESTED: LazyLock<Arc<AtomicBool>> = LazyLock::new(|| Arc::new(AtomicBool::new(false)));
static INSTALLED: Mutex<bool> = Mutex::new(false);

/// Install the SIGINT and SIGTERM handlers; later calls do nothing. Every process calls it
/// through [`crate::transport::Transport::open`], a process without a transport (the campaign)
/// directly.
pub fn install() -> std::io::Result<()> {
    let mut installed = INSTALLED.lock().unwrap_or_else(|e| e.into_inner());
    if *installed {
        return Ok(());
    }
    // iceoryx2 installs its own handlers once, the first time anything of it touches signals, and
    // would replace these if that came later (e.g. when a publisher zeroes its shared memory): make
    // it happen now. Before any handler is installed a signal ends the process, so nothing is lost.
    let _ = SignalHandler::last_signal();
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&REQUESTED))?;
    }
    // One that landed between iceoryx2's set-up and ours is in its slot, unless another followed.
    if matches!(SignalHandler::last_signal(), Some(NonFatalFetchableSignal::Interrupt | NonFatalFetchableSignal::Terminate)) {
        REQUESTED.store(true, Ordering::Relaxed);
    }
    *installed = true;
    Ok(())
}

/// True once SIGINT or SIGTERM has been received since [`install`].
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}
