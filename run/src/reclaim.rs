//! What dead runs left behind, and taking it back. A process killed with SIGKILL
//! (an OOM kill, `kill -9`, a closed terminal) cannot remove its iceoryx2 files,
//! and generated run ids never repeat, so nothing else would: they would stay in
//! RAM (`/dev/shm`) until a reboot. Every launcher start, `bess-hil host` and
//! `bess-hil clean` call [`reclaim`].
//!
//! A namespace `bess_<id>_` is dead when nobody holds its owner lock
//! ([`crate::owner`]: the lock dies with its holder) and iceoryx2 sees no live node
//! in it (each node's own liveness token). A namespace without an owner file (a
//! `replay play`, a baseline, a tool) must also have been untouched for
//! [`QUIET`], so that one being set up right now is not taken for dead. A live
//! run is never touched: its launcher holds its lock.

use crate::owner::{probe, Holder, OwnerLock};
use bess_bus::namespace::{owner_file, remove_namespace_files, ICEORYX2_ROOT, PREFIX};
use std::collections::BTreeMap;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// How long an ownerless namespace must have been untouched to count as dead.
pub const QUIET: Duration = Duration::from_secs(10);

/// The files of one dead run.
#[derive(Debug, Clone, PartialEq)]
pub struct Leftover {
    pub run_id: String,
    pub files: Vec<PathBuf>,
    pub bytes: u64,
}

/// Every `bess_` namespace on disk (`/dev/shm`, `/tmp/iceoryx2` and its
/// `services`/`nodes` folders), by run id, with its files.
pub fn namespaces_on_disk() -> BTreeMap<String, Vec<PathBuf>> {
    let mut found: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    let run_id_of = |name: &str| {
        let rest = name.strip_prefix(PREFIX)?;
        let (id, _) = rest.split_once('_')?;
        (!id.is_empty()).then(|| id.to_string())
    };
    let entries = |dir: &Path| -> Vec<std::fs::DirEntry> {
        std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .flatten()
            .collect()
    };
    let root = Path::new(ICEORYX2_ROOT);
    for dir in [
        PathBuf::from("/dev/shm"),
        root.to_path_buf(),
        root.join("services"),
    ] {
        for e in entries(&dir) {
            if let Some(id) = run_id_of(&e.file_name().to_string_lossy()) {
                found.entry(id).or_default().push(e.path());
            }
        }
    }
    // A node's folder is named by its node id and holds prefixed files.
    for node in entries(&root.join("nodes")) {
        let ids: Vec<Option<String>> = entries(&node.path())
            .iter()
            .map(|e| run_id_of(&e.file_name().to_string_lossy()))
            .collect();
        if let Some(Some(id)) = ids.first() {
            if ids.iter().all(|x| x.as_ref() == Some(id)) {
                found.entry(id.clone()).or_default().push(node.path());
            }
        }
    }
    found
}

fn size_and_age(path: &Path) -> (u64, Duration) {
    let mut bytes = 0;
    let mut youngest = Duration::MAX;
    let mut visit = |p: &Path| {
        if let Ok(m) = std::fs::symlink_metadata(p) {
            // What it holds in RAM or on disk (shared-memory files are sparse).
            bytes += if m.is_file() { m.blocks() * 512 } else { 0 };
            let age = m
                .modified()
                .ok()
                .and_then(|t| SystemTime::now().duration_since(t).ok())
                .unwrap_or(Duration::ZERO);
            youngest = youngest.min(age);
        }
    };
    visit(path);
    if path.is_dir() {
        for e in std::fs::read_dir(path).into_iter().flatten().flatten() {
            visit(&e.path());
        }
    }
    (bytes, youngest)
}

/// Why a namespace on disk is not dead, or `None` if it is.
fn alive(run_id: &str, files: &[PathBuf]) -> Option<String> {
    let owner = owner_file(run_id);
    if let Some(holder) = probe(&owner) {
        return Some(holder.map_or("its owner lock is held".into(), |h| {
            format!("owned by {}", h.describe())
        }));
    }
    if !owner.exists() {
        let youngest = files
            .iter()
            .map(|f| size_and_age(f).1)
            .min()
            .unwrap_or(Duration::MAX);
        if youngest < QUIET {
            return Some(format!(
                "no owner file, and touched {:.1} s ago (under {} s: it may be starting)",
                youngest.as_secs_f64(),
                QUIET.as_secs()
            ));
        }
    }
    match bess_bus::Namespace::new(run_id, 1, 1.0) {
        Ok(ns) if ns.has_live_nodes() => Some("an iceoryx2 node of it is alive".into()),
        Ok(_) => None,
        Err(e) => Some(format!("not a run id of ours ({e:#})")),
    }
}

/// What dead runs left, by run id; with `dry_run` nothing is removed. `who` says
/// what this process is (`bess-hil run`, `bess-hil clean`) in the owner lock it
/// holds on a dead run while it removes its files, so that no run with that id
/// starts meanwhile. Returns what was (or would be) removed.
pub fn reclaim(dry_run: bool, who: &str) -> Vec<Leftover> {
    let mut taken = Vec::new();
    for (run_id, files) in namespaces_on_disk() {
        if alive(&run_id, &files).is_some() {
            continue;
        }
        let bytes = files.iter().map(|f| size_and_age(f).0).sum();
        let leftover = Leftover {
            run_id: run_id.clone(),
            files,
            bytes,
        };
        if dry_run {
            taken.push(leftover);
            continue;
        }
        let owner = owner_file(&run_id);
        let me = Holder::me(who, &run_id, "-", None);
        // Owned while its files go: taken if a dead owner left its file, made if none.
        let lock = if owner.exists() {
            OwnerLock::take_existing(&owner, &me)
        } else {
            OwnerLock::take(&owner, &me).ok()
        };
        let Some(lock) = lock else { continue };
        // Checked again under the lock (no run with this id can start now; a tool
        // that takes no lock may have).
        if bess_bus::Namespace::new(&run_id, 1, 1.0).is_ok_and(|ns| ns.has_live_nodes()) {
            continue;
        }
        remove_namespace_files(&run_id);
        drop(lock);
        taken.push(leftover);
    }
    taken
}

/// Every namespace on disk that is not dead, with why (for `bess-hil clean`).
pub fn live_namespaces() -> Vec<(String, String)> {
    namespaces_on_disk()
        .into_iter()
        .filter_map(|(id, files)| alive(&id, &files).map(|why| (id, why)))
        .collect()
}
