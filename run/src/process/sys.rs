//! Every libc call of bess-hil, each behind a safe function: the only `unsafe` in
//! the workspace (the pure crates say `#![forbid(unsafe_code)]`). Each block keeps
//! the reason it is sound next to it.

use std::io;
use std::sync::atomic::{AtomicBool, Ordering};

/// CLOCK_MONOTONIC in ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (TIMER_ABSTIME, so a late
/// wake-up never shifts later deadlines).
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: clock_nanosleep reads the timespec we own; a null remainder is allowed
    // with TIMER_ABSTIME. EINTR just ends the sleep early; callers re-check the time.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

/// Clock ticks per second of `/proc/<pid>/stat` times.
pub fn clock_ticks_per_s() -> f64 {
    // SAFETY: sysconf has no memory effects.
    unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64
}

fn check(ok: bool) -> io::Result<()> {
    if ok {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Pins the calling thread (and so a single-threaded process) to `cpu`.
pub fn pin_to_cpu(cpu: usize) -> io::Result<()> {
    // SAFETY: a zeroed cpu_set_t is valid; CPU_SET and sched_setaffinity only touch
    // the set we own.
    check(unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    })
}

/// SCHED_FIFO at `priority` for the calling process.
pub fn set_fifo(priority: i32) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: sched_setscheduler reads the param we own.
    check(unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0)
}

/// Lowers the calling thread's CPU priority to nice `nice` (threads it starts
/// afterwards inherit it): an observer that must never take CPU from a run.
pub fn lower_priority(nice: i32) -> io::Result<()> {
    // SAFETY: setpriority takes plain values and touches no memory.
    check(unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, nice) } == 0)
}

/// Locks all current and future memory of the process.
pub fn lock_all_memory() -> io::Result<()> {
    // SAFETY: mlockall takes flags only.
    check(unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0)
}

/// The timer slack of the calling thread, ns.
pub fn set_timer_slack(ns: u64) -> io::Result<()> {
    // SAFETY: PR_SET_TIMERSLACK takes a value and touches no memory.
    check(unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong) } == 0)
}

/// Asks the kernel to SIGKILL this process when its parent dies, so a child never
/// outlives the launcher. Returns false if the parent is already gone.
pub fn die_with_parent() -> bool {
    // SAFETY: prctl(PR_SET_PDEATHSIG) takes a signal number and touches no memory.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
        libc::getppid() != 1
    }
}

pub use libc::{SIGCONT, SIGINT, SIGKILL, SIGSTOP, SIGTERM};

/// Whether this process runs as root (tests that build namespaces or fill disks).
pub fn is_root() -> bool {
    // SAFETY: geteuid takes nothing and touches no memory.
    unsafe { libc::geteuid() == 0 }
}

/// Sends `signal` to process `pid`; false if it does not exist (or is not ours).
/// Callers pass only pids of processes they started or were told about by them.
pub fn signal(pid: u32, signal: libc::c_int) -> bool {
    // SAFETY: kill() takes two integers and touches no memory.
    unsafe { libc::kill(pid as libc::pid_t, signal) == 0 }
}

/// Whether process `pid` exists (signal 0 checks without sending anything).
pub fn process_exists(pid: u32) -> bool {
    self::signal(pid, 0)
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_stop_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// From now on SIGINT and SIGTERM only set a flag: [`stop_requested`].
pub fn catch_stop_signals() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(
            libc::SIGINT,
            on_stop_signal as *const () as libc::sighandler_t,
        );
        libc::signal(
            libc::SIGTERM,
            on_stop_signal as *const () as libc::sighandler_t,
        );
    }
}

/// Whether SIGINT or SIGTERM arrived since [`catch_stop_signals`].
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Restores the default SIGPIPE action, so `bess-hil … | head` ends quietly instead
/// of panicking on a closed stdout.
pub fn default_sigpipe() {
    // SAFETY: resetting a signal disposition to its default touches no memory.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
}

/// Free bytes for an unprivileged writer on the filesystem holding `dir`.
pub fn free_bytes(dir: &std::path::Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: a zeroed statvfs is valid; statvfs fills the struct we own from a
    // NUL-terminated path.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    (unsafe { libc::statvfs(path.as_ptr(), &mut st) } == 0)
        .then(|| st.f_bavail as u64 * st.f_frsize as u64)
}
