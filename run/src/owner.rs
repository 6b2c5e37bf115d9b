//! Who owns a run id or an output directory: an exclusive `flock` on a small file
//! that names its holder. The kernel drops the lock when its holder ends, also on
//! SIGKILL or an OOM kill, so a lock that is held has a live owner and a lock file
//! whose lock can be taken belongs to nobody: what it guards may be reclaimed.
//!
//! The file goes with its lock: the owner removes it while still holding the lock
//! ([`OwnerLock`]'s drop), and a taker checks after locking that the file it locked
//! is still the one at the path (else it locked a removed file and tries again).

use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Write};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Who holds a lock, as its file says.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Holder {
    pub pid: u32,
    /// When it took the lock, seconds since the Unix epoch.
    pub started_unix_s: u64,
    /// What it is: `bess-hil run`, `bess-hil host b`, `bess-hil clean`.
    pub what: String,
    pub run_id: String,
    /// The scenario it plays (a name or a file).
    pub scenario: String,
    /// Its output directory, if it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub out: Option<String>,
}

impl Holder {
    /// This process, taking a lock now.
    pub fn me(what: &str, run_id: &str, scenario: &str, out: Option<&Path>) -> Holder {
        Holder {
            pid: std::process::id(),
            started_unix_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            what: what.into(),
            run_id: run_id.into(),
            scenario: scenario.into(),
            out: out.map(|p| p.display().to_string()),
        }
    }

    /// "pid 123 (bess-hil run, started 2026-12-23 23:50:02 UTC, scenario default)".
    pub fn describe(&self) -> String {
        format!(
            "pid {} ({}, started {}, scenario {})",
            self.pid,
            self.what,
            utc(self.started_unix_s),
            self.scenario
        )
    }
}

/// `YYYY-MM-DD HH:MM:SS UTC` of a Unix time (days to a civil date: Howard Hinnant's
/// algorithm, proleptic Gregorian).
pub fn utc(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let secs = unix_s % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} UTC",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    )
}

/// Why a lock could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// A live process holds it (its file's account of itself, if readable).
    #[error("held by {}", .0.as_ref().map_or("another process".to_string(), Holder::describe))]
    Held(Option<Holder>),
    #[error("lock file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// An exclusive lock on `path`, held until dropped; the drop removes the file.
#[derive(Debug)]
pub struct OwnerLock {
    path: PathBuf,
    file: File,
}

impl OwnerLock {
    /// Takes the lock at `path` (creating the file) and writes `holder` into it.
    pub fn take(path: &Path, holder: &Holder) -> Result<OwnerLock, LockError> {
        let io = |source| LockError::Io {
            path: path.to_path_buf(),
            source,
        };
        // A prober ([`probe`]) holds a free lock for a moment: a holder whose
        // process is gone is such a prober's, or one about to end; ask again.
        for attempt in 0..20 {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(path)
                .map_err(io)?;
            match file.try_lock() {
                Ok(()) => {}
                Err(TryLockError::WouldBlock) => {
                    let holder = read_holder(&mut file);
                    let gone = holder
                        .as_ref()
                        .is_some_and(|h| !crate::process::sys::process_exists(h.pid));
                    if gone && attempt < 19 {
                        std::thread::sleep(Duration::from_millis(10));
                        continue;
                    }
                    return Err(LockError::Held(holder));
                }
                Err(TryLockError::Error(e)) => return Err(io(e)),
            }
            // Locked: but is it still the file at `path`, or one its owner removed?
            let same = match (file.metadata(), std::fs::metadata(path)) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if !same {
                continue;
            }
            let text = serde_json::to_string(holder).unwrap_or_default();
            file.set_len(0).map_err(io)?;
            file.write_all(text.as_bytes()).map_err(io)?;
            return Ok(OwnerLock {
                path: path.to_path_buf(),
                file,
            });
        }
        Err(io(std::io::Error::other(
            "its file was replaced under us 20 times in a row",
        )))
    }

    /// Takes the lock at `path` only if it is free and its file already exists
    /// (a reclaimer's: it never creates an owner file of its own).
    pub fn take_existing(path: &Path, holder: &Holder) -> Option<OwnerLock> {
        path.exists().then(|| Self::take(path, holder).ok())?
    }
}

impl Drop for OwnerLock {
    fn drop(&mut self) {
        // Removed while it is still locked: a taker that opened it meanwhile sees
        // that its file is no longer the one at the path.
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

/// Who holds the lock at `path` right now: `Some(holder)` if a live process does
/// (`holder` its file's account, if readable), `None` if nobody does or there is
/// no file.
pub fn probe(path: &Path) -> Option<Option<Holder>> {
    let mut file = File::open(path).ok()?;
    match file.try_lock_shared() {
        Ok(()) => {
            let _ = file.unlock();
            None
        }
        Err(TryLockError::WouldBlock) => Some(read_holder(&mut file)),
        Err(TryLockError::Error(_)) => None,
    }
}

fn read_holder(file: &mut File) -> Option<Holder> {
    let mut text = String::new();
    file.read_to_string(&mut text).ok()?;
    serde_json::from_str(&text).ok()
}

/// Takes the owner lock of run `run_id` for this process (`what`: `bess-hil run`,
/// `bess-hil host b`), creating `/tmp/iceoryx2` if needed.
pub fn own_run_id(
    run_id: &str,
    what: &str,
    scenario: &str,
    out: Option<&std::path::Path>,
) -> std::result::Result<crate::owner::OwnerLock, crate::owner::LockError> {
    std::fs::create_dir_all(bess_bus::namespace::ICEORYX2_ROOT).map_err(|source| {
        crate::owner::LockError::Io {
            path: bess_bus::namespace::ICEORYX2_ROOT.into(),
            source,
        }
    })?;
    let me = crate::owner::Holder::me(what, &bess_bus::sanitize_run_id(run_id), scenario, out);
    crate::owner::OwnerLock::take(&bess_bus::owner_file(run_id), &me)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("bess-owner-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("scratch dir");
        d
    }

    #[test]
    fn a_held_lock_refuses_a_second_taker_and_names_its_holder() {
        let d = scratch("held");
        let path = d.join("lock");
        let me = Holder::me("bess-hil run", "x", "default", None);
        let first = OwnerLock::take(&path, &me).expect("first take");
        match OwnerLock::take(&path, &me) {
            Err(LockError::Held(Some(h))) => assert_eq!(h, me),
            other => panic!("second take: {other:?}"),
        }
        assert_eq!(probe(&path), Some(Some(me.clone())));
        drop(first);
        assert!(!path.exists(), "the owner removes its file");
        assert_eq!(probe(&path), None);
        let again = OwnerLock::take(&path, &me).expect("free again");
        drop(again);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_free_lock_file_left_behind_is_taken() {
        let d = scratch("free");
        let path = d.join("lock");
        std::fs::write(&path, "not json").expect("write");
        assert_eq!(probe(&path), None, "nobody holds a file that is only there");
        let me = Holder::me("bess-hil clean", "x", "-", None);
        let taken = OwnerLock::take_existing(&path, &me).expect("free: taken");
        assert!(OwnerLock::take_existing(&d.join("none"), &me).is_none());
        drop(taken);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn utc_dates() {
        assert_eq!(utc(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(utc(951_782_400), "2000-02-29 00:00:00 UTC");
        assert_eq!(utc(1_798_070_400 + 3_723), "2026-12-24 01:02:03 UTC");
    }
}
