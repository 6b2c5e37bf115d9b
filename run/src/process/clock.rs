//! Time of a process: CLOCK_MONOTONIC, absolute-deadline sleeps, CPU used.

pub use super::sys::{monotonic_ns, sleep_until};

/// CPU time (user + system) a process has used so far, s; `None` if it is gone.
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces) in parentheses.
    let rest = stat.rsplit_once(") ")?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of stat(5), i.e. 11 and 12 after the name.
    let ticks: u64 = fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?;
    let hz = super::sys::clock_ticks_per_s();
    Some(ticks as f64 / hz)
}

#[cfg(test)]
mod tests {
    #[test]
    fn cpu_seconds_of_this_process_grow_with_work() {
        // Spins until 0.1 s of CPU is counted: a host stall (not charged to the
        // process) only makes it spin longer. No more CPU than wall time × cores
        // can be counted (a wrong clock-tick rate would break that).
        let me = std::process::id();
        let before = super::cpu_seconds(me).expect("own stat");
        let t0 = std::time::Instant::now();
        let mut x = 0u64;
        let mut after = before;
        while after - before < 0.1 && t0.elapsed() < std::time::Duration::from_secs(30) {
            for _ in 0..100_000 {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
            }
            after = super::cpu_seconds(me).expect("own stat");
        }
        std::hint::black_box(x);
        let wall = t0.elapsed().as_secs_f64();
        let cores = std::thread::available_parallelism().map_or(64, |n| n.get()) as f64;
        assert!(after - before >= 0.1, "{before} → {after} in {wall:.1} s");
        assert!(
            after - before <= wall * cores + 0.02,
            "{before} → {after} in {wall:.3} s on {cores} cores"
        );
        assert_eq!(super::cpu_seconds(u32::MAX), None);
    }
}
