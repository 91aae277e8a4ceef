//! The CPU time of the calling thread, for timings on a shared machine: wall-clock time counts
//! whatever else runs on the same cores, the thread's own time on a CPU does not.

use std::time::Instant;

/// Seconds that the calling thread has run on a CPU (Linux `/proc/thread-self/schedstat`,
/// nanosecond resolution); `None` where that file is not available.
pub fn thread_cpu_seconds() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}

/// A stopwatch of both wall-clock and thread CPU time.
#[derive(Clone, Copy, Debug)]
pub struct Stopwatch {
    wall: Instant,
    cpu: Option<f64>,
}

impl Stopwatch {
    /// Starts now.
    pub fn start() -> Stopwatch {
        Stopwatch {
            wall: Instant::now(),
            cpu: thread_cpu_seconds(),
        }
    }

    /// Seconds of wall-clock time since the start.
    pub fn wall_seconds(&self) -> f64 {
        self.wall.elapsed().as_secs_f64()
    }

    /// Seconds of this thread's CPU time since the start (wall-clock time where CPU time is
    /// not available). Only meaningful on the thread that started it.
    pub fn cpu_seconds(&self) -> f64 {
        match (self.cpu, thread_cpu_seconds()) {
            (Some(a), Some(b)) => b - a,
            _ => self.wall_seconds(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_time_advances_with_work() {
        let sw = Stopwatch::start();
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
        }
        std::hint::black_box(x);
        let cpu = sw.cpu_seconds();
        assert!(cpu > 0.0 && cpu <= sw.wall_seconds() + 1e-3, "{cpu}");
    }
}
