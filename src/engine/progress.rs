//! Progress: indicatif bars on a terminal; plain, sparse lines otherwise or with `--quiet`.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Where progress and notes go.
pub struct Reporter {
    quiet: bool,
    multi: Option<MultiProgress>,
}

impl Reporter {
    /// Bars when stderr is a terminal and `quiet` is false; plain lines otherwise; with `quiet`,
    /// only warnings.
    pub fn new(quiet: bool) -> Self {
        let tty = std::io::stderr().is_terminal();
        let multi =
            (tty && !quiet).then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr()));
        Reporter { quiet, multi }
    }

    /// A reporter that prints nothing (for tests).
    pub fn silent() -> Self {
        Reporter {
            quiet: true,
            multi: None,
        }
    }

    /// Prints a line unless quiet.
    pub fn line(&self, msg: &str) {
        if self.quiet {
            return;
        }
        match &self.multi {
            Some(m) => {
                let _ = m.println(msg);
            }
            None => eprintln!("{msg}"),
        }
    }

    /// Prints a warning, even when quiet.
    pub fn warn(&self, msg: &str) {
        match &self.multi {
            Some(m) => {
                let _ = m.println(format!("warning: {msg}"));
            }
            None => eprintln!("warning: {msg}"),
        }
    }

    /// A progress bar of `total` steps.
    pub fn bar(&self, label: &str, total: u64) -> Bar {
        let pb = self.multi.as_ref().map(|m| {
            let pb = m.add(ProgressBar::new(total));
            pb.set_style(
                ProgressStyle::with_template(
                    "{msg:32} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}",
                )
                .unwrap()
                .progress_chars("=> "),
            );
            pb.set_message(label.to_string());
            pb
        });
        Bar {
            pb,
            plain: !self.quiet && self.multi.is_none(),
            label: label.to_string(),
            total,
            done: AtomicU64::new(0),
            last: Mutex::new(Instant::now()),
        }
    }
}

/// One progress bar (thread-safe).
pub struct Bar {
    pb: Option<ProgressBar>,
    plain: bool,
    label: String,
    total: u64,
    done: AtomicU64,
    last: Mutex<Instant>,
}

impl Bar {
    /// Advances by `n`.
    pub fn inc(&self, n: u64) {
        let done = self.done.fetch_add(n, Ordering::Relaxed) + n;
        if let Some(pb) = &self.pb {
            pb.inc(n);
        } else if self.plain && self.total > 0 {
            let mut last = self.last.lock().unwrap();
            if last.elapsed().as_secs_f64() > 5.0 && done < self.total {
                eprintln!("{}: {done}/{}", self.label, self.total);
                *last = Instant::now();
            }
        }
    }

    /// Finishes and removes the bar.
    pub fn finish(&self) {
        if let Some(pb) = &self.pb {
            pb.finish_and_clear();
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.finish();
    }
}
