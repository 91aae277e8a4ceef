//! One process at a time in a store.
//!
//! The lock is an OS file lock (`flock`) on `<store>/lock`, so it is released when the process
//! dies, however it dies: a killed run never leaves a stale lock behind.

use std::fs::{File, TryLockError};
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, bail};

/// Held while the store is in use; released on drop or process exit.
pub struct StoreLock {
    _file: File,
}

/// What to do when another process holds the lock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WhenBusy {
    /// Wait for it, after saying so.
    Wait,
    /// Stop with an error.
    Fail,
}

/// Takes the store lock. `say` is called once if we have to wait.
pub fn lock(store_root: &Path, when_busy: WhenBusy, say: impl Fn(&str)) -> Result<StoreLock> {
    let p = store_root.join("lock");
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(&p)
        .with_context(|| format!("opening the store lock {}", p.display()))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            let holder = std::fs::read_to_string(&p).unwrap_or_default();
            let holder = holder.trim();
            let who = if holder.is_empty() {
                String::new()
            } else {
                format!(" (pid {holder})")
            };
            if when_busy == WhenBusy::Fail {
                bail!(
                    "another jawkit process{who} is using the store {}; wait for it to finish",
                    store_root.display()
                );
            }
            say(&format!(
                "another jawkit process{who} is using the store {}; waiting for it to finish…",
                store_root.display()
            ));
            f.lock().context("waiting for the store lock")?;
        }
        Err(TryLockError::Error(e)) => return Err(e).context("locking the store"),
    }
    f.set_len(0)?;
    write!(f, "{}", std::process::id())?;
    Ok(StoreLock { _file: f })
}
