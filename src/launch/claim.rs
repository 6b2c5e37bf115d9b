//! A run owns its id and its output directory for as long as it runs: an owner
//! lock on each ([`bess_run::owner`], dies with its holder). A second launcher
//! with the same id, or on the same directory, is refused before it creates
//! anything, naming the run that holds it. Before it claims, a launcher reclaims
//! what dead runs left ([`bess_run::reclaim`]).
//!
//! Output directories: without `--out` each run writes `out/<run id>/` and
//! `out/latest` points at the newest, so running the same command twice never
//! overwrites a log. A directory named with `--out` is the user's choice: a run
//! there is refused if an earlier run's report or log is in it, unless `--force`
//! (then that run's files are replaced). A silent rename of a folder the user
//! named would leave their script reading the old run.

use anyhow::{anyhow, Context, Result};
use bess_run::owner::{Holder, LockError, OwnerLock};
use bess_run::{exit, fail, run_dir};
use std::path::{Path, PathBuf};

/// What a launcher asks to own.
pub struct Request<'a> {
    /// `bess-hil run`, `bess-hil conformance`, …
    pub what: &'a str,
    /// The scenario's name (for a generated run id) and what to show for it.
    pub scenario_name: &'a str,
    pub scenario: &'a str,
    pub run_id: Option<String>,
    /// `None`: `out/<run id>/`.
    pub out: Option<PathBuf>,
    /// Replace an earlier run's files in `out`.
    pub force: bool,
}

/// A run's id and directory, owned until dropped.
#[derive(Debug)]
pub struct Claim {
    pub run_id: String,
    pub out: PathBuf,
    /// Dead runs' files removed before this claim.
    pub reclaimed: Vec<bess_run::reclaim::Leftover>,
    /// Held for as long as the claim lives; their drop removes the lock files.
    _id_lock: OwnerLock,
    _out_lock: OwnerLock,
}

impl Claim {
    pub fn take(r: Request) -> Result<Claim> {
        let reclaimed = bess_run::reclaim::reclaim(false, r.what);
        let given = r.run_id.is_some();
        let base = match &r.run_id {
            Some(id) => {
                let clean = bess_bus::sanitize_run_id(id);
                if clean.is_empty() {
                    return Err(fail(
                        exit::ERROR,
                        format!(
                            "--run-id {id:?}: a run id needs letters or digits (A-Z, a-z, 0-9)"
                        ),
                    ));
                }
                clean
            }
            None => {
                let name: String = r
                    .scenario_name
                    .chars()
                    .filter(char::is_ascii_alphanumeric)
                    .take(12)
                    .collect();
                format!("{name}{}", std::process::id())
            }
        };
        // A generated id whose default folder already holds a run (a pid seen
        // before) gets a suffix; a given one is what the user asked for.
        for n in 0..100 {
            let run_id = if n == 0 {
                base.clone()
            } else {
                bess_bus::sanitize_run_id(&format!("{base}r{n}"))
            };
            let out = r
                .out
                .clone()
                .unwrap_or_else(|| Path::new(run_dir::DEFAULT_PARENT).join(&run_id));
            if !given && r.out.is_none() && !run_dir::run_files(&out).is_empty() {
                continue;
            }
            return Self::own(&r, run_id, out, reclaimed);
        }
        Err(anyhow!("no free run id after {base}r99"))
    }

    fn own(
        r: &Request,
        run_id: String,
        out: PathBuf,
        reclaimed: Vec<bess_run::reclaim::Leftover>,
    ) -> Result<Claim> {
        let id_lock = own_run_id(&run_id, r.what, r.scenario, Some(&out))?;
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let me = Holder::me(r.what, &run_id, r.scenario, Some(&out));
        let out_lock = OwnerLock::take(&out.join(run_dir::OWNER), &me).map_err(|e| match e {
            LockError::Held(h) => fail(
                exit::ERROR,
                format!(
                    "{} is in use by run {}: {}; choose another --out (or none: each run gets out/RUN_ID)",
                    out.display(),
                    h.as_ref().map_or("?", |h| h.run_id.as_str()),
                    h.as_ref().map_or("another process".into(), Holder::describe)
                ),
            ),
            e => anyhow!(e).context(format!("locking {}", out.display())),
        })?;
        let earlier = run_dir::run_files(&out);
        if !earlier.is_empty() && !r.force {
            let files: Vec<String> = earlier.iter().map(|p| describe_file(p)).collect();
            return Err(fail(
                exit::ERROR,
                format!(
                    "{} holds an earlier run ({}); --force replaces it, or choose another --out (or none: each run gets out/RUN_ID)",
                    out.display(),
                    files.join(", ")
                ),
            ));
        }
        if r.out.is_none() {
            point_latest(&out);
        }
        Ok(Claim {
            run_id,
            out,
            reclaimed,
            _id_lock: id_lock,
            _out_lock: out_lock,
        })
    }

    /// One line on what was reclaimed before this claim, if anything.
    pub fn reclaimed_note(&self) -> Option<String> {
        reclaimed_note(&self.reclaimed)
    }
}

/// Takes run `run_id`'s owner lock on this host for this process (`what`:
/// `bess-hil run`, `bess-hil host b`); a live holder is refused by name (exit 2).
pub fn own_run_id(
    run_id: &str,
    what: &str,
    scenario: &str,
    out: Option<&Path>,
) -> Result<OwnerLock> {
    bess_run::own_run_id(run_id, what, scenario, out).map_err(|e| match e {
        LockError::Held(h) => fail(
            exit::ERROR,
            format!(
                "run id {run_id} is in use by {}; choose another --run-id (or none: one is made up)",
                h.as_ref().map_or("another process".into(), Holder::describe)
            ),
        ),
        e => anyhow!(e).context(format!("taking run id {run_id}")),
    })
}

/// One line on what dead runs left and was reclaimed, if anything.
pub fn reclaimed_note(taken: &[bess_run::reclaim::Leftover]) -> Option<String> {
    if taken.is_empty() {
        return None;
    }
    let files: usize = taken.iter().map(|l| l.files.len()).sum();
    let bytes: u64 = taken.iter().map(|l| l.bytes).sum();
    let ids: Vec<&str> = taken.iter().map(|l| l.run_id.as_str()).collect();
    Some(format!(
        "reclaimed {files} files ({:.1} MB) that dead runs left: {}",
        bytes as f64 / 1e6,
        ids.join(", ")
    ))
}

/// "run.mcap: 74.8 MB, 2026-12-23 23:50:02 UTC".
fn describe_file(p: &Path) -> String {
    let name = p
        .file_name()
        .map_or(String::new(), |n| n.to_string_lossy().into_owned());
    match std::fs::metadata(p) {
        Ok(m) => {
            let when = m
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or("?".into(), |d| bess_run::owner::utc(d.as_secs()));
            let size = if m.len() < 1_000_000 {
                format!("{:.1} kB", m.len() as f64 / 1e3)
            } else {
                format!("{:.1} MB", m.len() as f64 / 1e6)
            };
            format!("{name}: {size}, {when}")
        }
        Err(_) => name,
    }
}

/// `out/latest` → `<run id>` (replaced atomically; a real folder of that name
/// is left alone).
fn point_latest(out: &Path) {
    let (Some(parent), Some(name)) = (out.parent(), out.file_name()) else {
        return;
    };
    let latest = parent.join(run_dir::LATEST);
    let is_link = std::fs::symlink_metadata(&latest).map_or(true, |m| m.file_type().is_symlink());
    if !is_link {
        return;
    }
    let tmp = parent.join(format!(".{}-{}", run_dir::LATEST, std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    if std::os::unix::fs::symlink(name, &tmp).is_ok() && std::fs::rename(&tmp, &latest).is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
}
