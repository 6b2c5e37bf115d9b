//! What every benchmark shares: the flags, the scenario and temporary-directory
//! paths, `bess-hil` runs and baselines with their JSON reports, and ratios.

use crate::HIL;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The recorder binary, built next to bess-hil (`cargo build --release` builds both).
pub fn recorder_bin() -> PathBuf {
    Path::new(HIL).with_file_name("bess-recorder")
}

/// The command-line flags (see the crate doc).
pub struct Opts {
    pub quick: bool,
    pub only: Vec<u32>,
    pub out: PathBuf,
    pub fifo: Option<i32>,
}

pub fn parse() -> Opts {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1).cloned())
    };
    Opts {
        quick: args.iter().any(|a| a == "--quick"),
        only: value("--only")
            .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
            .unwrap_or_default(),
        out: value("--out").map(PathBuf::from).unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-hil.json")
        }),
        fifo: value("--fifo").and_then(|s| s.parse().ok()),
    }
}

pub fn scenario(name: &str) -> String {
    format!(
        "{}/config/scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    )
}

pub fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("bess-bench-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

pub fn hil(args: &[&str]) -> Value {
    let o = Command::new(HIL).args(args).output().expect("bess-hil");
    if !o.status.success() {
        panic!(
            "bess-hil {}: {}{}",
            args.join(" "),
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    }
    Value::Null
}

pub fn read(path: &Path) -> Value {
    let s = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&s).expect("json")
}

pub fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// A `bess-hil run` with its report.
pub fn run(name: &str, extra: &[&str], tag: &str) -> Value {
    let dir = tmp(tag);
    let mut args = vec![
        "run",
        name,
        "--run-id",
        tag,
        "--out",
        dir.to_str().unwrap_or(""),
    ];
    args.extend_from_slice(extra);
    let o = Command::new(HIL)
        .args(&args)
        .output()
        .expect("bess-hil run");
    let report = dir.join("report.json");
    if !report.exists() {
        panic!("{name}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let r = read(&report);
    std::fs::remove_dir_all(&dir).ok();
    r
}

pub fn sleep_baseline(
    rate: f64,
    seconds: f64,
    cpu: Option<usize>,
    fifo: Option<i32>,
    tag: &str,
) -> Value {
    let dir = tmp(tag);
    let out = dir.join("b.json");
    let rate = rate.to_string();
    let secs = seconds.to_string();
    let mut args = vec!["baseline", "sleep", "--rate-hz", &rate, "--seconds", &secs];
    let (c, p);
    if let Some(cpu) = cpu {
        c = cpu.to_string();
        args.extend(["--cpu", &c]);
    }
    if let Some(fifo) = fifo {
        p = fifo.to_string();
        args.extend(["--fifo", &p]);
    }
    args.extend(["--json", out.to_str().unwrap_or("")]);
    hil(&args);
    let v = read(&out);
    std::fs::remove_dir_all(&dir).ok();
    v
}

pub fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        a / b
    } else {
        f64::NAN
    }
}
