//! How a process asks the Linux scheduler for its share: a nice increment and, on kernels with
//! EEVDF custom slices (6.12 and later), a longer time slice for the calling thread.
//!
//! Why: 16 actors and a learner share two cores. With the default slice (0.75 ms × (1 + log2
//! cores) = 1.5 ms here) an actor's 4–5 ms step was cut about twice, and each actor resumed with
//! caches another process had filled: in-system steps cost 1.5x their time alone. Both knobs only
//! lower a process's claim or lengthen its turns, so neither needs a privilege.

use std::io;

/// `struct sched_attr` of sched_setattr(2), version 0 (48 bytes), which every kernel since 3.14 accepts.
#[repr(C)]
struct SchedAttr {
    size: u32,
    sched_policy: u32,
    sched_flags: u64,
    sched_nice: i32,
    sched_priority: u32,
    /// For SCHED_OTHER on 6.12+: the custom slice in nanoseconds (the kernel clamps it to 0.1–100 ms).
    sched_runtime: u64,
    sched_deadline: u64,
    sched_period: u64,
}

/// Raise this process's nice value by `increment` (capped at 19); 0 leaves it alone.
pub fn lower_priority(increment: i32) -> io::Result<()> {
    if increment == 0 {
        return Ok(());
    }
    // SAFETY: getpriority/setpriority(2) on this process only; no memory-safety preconditions.
    let current = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
    let target = (current + increment).min(19);
    if unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, target) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// Ask for `ms`-millisecond time slices for the calling thread, keeping its policy (SCHED_OTHER,
/// BATCH or IDLE) and nice value; 0 leaves the kernel's default. Older kernels accept the call and
/// ignore the slice.
pub fn set_slice_ms(ms: u32) -> io::Result<()> {
    if ms == 0 {
        return Ok(());
    }
    let mut attr = get_attr()?;
    attr.size = std::mem::size_of::<SchedAttr>() as u32;
    attr.sched_flags = 0;
    attr.sched_runtime = u64::from(ms) * 1_000_000;
    // SAFETY: a valid, fully initialised sched_attr whose size field says its layout; pid 0 is
    // the calling thread.
    let r = unsafe { libc::syscall(libc::SYS_sched_setattr, 0, &attr as *const SchedAttr, 0) };
    if r != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

fn get_attr() -> io::Result<SchedAttr> {
    let mut attr = SchedAttr {
        size: 0,
        sched_policy: 0,
        sched_flags: 0,
        sched_nice: 0,
        sched_priority: 0,
        sched_runtime: 0,
        sched_deadline: 0,
        sched_period: 0,
    };
    let size = std::mem::size_of::<SchedAttr>() as u32;
    // SAFETY: the out-pointer is valid for `size` bytes.
    let r = unsafe { libc::syscall(libc::SYS_sched_getattr, 0, &mut attr as *mut SchedAttr, size, 0) };
    if r != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(attr)
}

/// CPU seconds the scheduler has given the calling thread (`CLOCK_THREAD_CPUTIME_ID`). Among 16
/// actors and a learner on two cores the wall clock mostly measures who else ran; the stage timers
/// of the actor's step and the learner's update read this one.
pub fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid out-pointer; this clock exists on every Linux since 2.6.12.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + 1e-9 * ts.tv_nsec as f64
}

/// The calling thread's time slice in milliseconds as the kernel holds it (sched_getattr), for tests.
pub fn slice_ms() -> io::Result<f64> {
    Ok(get_attr()?.sched_runtime as f64 / 1e6)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Custom slices for SCHED_OTHER arrived in Linux 6.12; before it the call succeeds and the
    /// kernel keeps its own slice.
    fn kernel_has_custom_slices() -> bool {
        let release = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
        let mut parts = release.trim().split(['.', '-']).map(|p| p.parse::<u32>().unwrap_or(0));
        (parts.next().unwrap_or(0), parts.next().unwrap_or(0)) >= (6, 12)
    }

    #[test]
    fn a_thread_gets_the_slice_it_asks_for_and_keeps_its_nice_value() {
        // In a thread of its own, so the test harness's other tests keep the default.
        std::thread::spawn(|| {
            let nice = get_attr().unwrap().sched_nice;
            set_slice_ms(20).unwrap();
            if kernel_has_custom_slices() {
                assert_eq!(slice_ms().unwrap(), 20.0);
            }
            assert_eq!(get_attr().unwrap().sched_nice, nice);
        })
        .join()
        .unwrap();
    }
}
