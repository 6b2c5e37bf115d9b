//! The scan's tests: whole, cut, corrupt and fuzzed files.

use super::*;
use crate::testing::Sample;
use crate::{LogWriter, WriterOptions};
use proptest::prelude::*;
use std::collections::BTreeMap;

/// A small log of several chunks (pseudo-random payloads, so chunks are not
/// all alike), written once per test process.
fn sample_log() -> Vec<u8> {
    static BYTES: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BYTES.get_or_init(write_sample_log).clone()
}

fn write_sample_log() -> Vec<u8> {
    let path = std::env::temp_dir().join(format!("bess-scan-{}.mcap", std::process::id()));
    let options = WriterOptions {
        chunk_size: 2048,
        flush_every_ns: u64::MAX,
    };
    let mut w = LogWriter::create(&path, options).expect("create");
    w.metadata("run_info", BTreeMap::from([("k".into(), "v".into())]))
        .expect("meta");
    w.attach("scenario.toml", "application/toml", b"name = \"x\"", 0)
        .expect("attach");
    let ch = w.channel::<Sample>("t", &BTreeMap::new()).expect("channel");
    let mut x = 7u64;
    for k in 0..2000u64 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        w.write(
            ch,
            k as u32,
            k,
            k,
            &Sample {
                tick: k,
                value: f64::from_bits(x),
            },
        )
        .expect("write");
    }
    w.finish().expect("finish");
    let bytes = std::fs::read(&path).expect("read");
    std::fs::remove_file(&path).ok();
    bytes
}

/// Offsets of the file's chunk records.
fn chunk_offsets(bytes: &[u8]) -> Vec<usize> {
    let mut pos = mcap::MAGIC.len();
    let mut found = Vec::new();
    while let Some(len) = u64_at(bytes, pos + 1) {
        if bytes[pos] == op::CHUNK {
            found.push(pos);
        }
        pos += RECORD_HEAD + len as usize;
    }
    found
}

/// Every message read is one the writer wrote, in order (a subsequence).
fn only_original(log: &Log, original: &Log) {
    let mut it = original.messages.iter();
    for m in &log.messages {
        assert!(
            it.any(|o| o.sequence == m.sequence && o.data == m.data && o.topic == m.topic),
            "message {} was not written, or out of order",
            m.sequence
        );
    }
}

#[test]
fn a_whole_file_reads_complete_with_every_message() {
    let bytes = sample_log();
    let log = scan(&bytes, ReadOptions::default()).expect("read");
    assert!(log.complete && log.truncated_at.is_none() && log.corrupt.is_empty());
    assert_eq!(log.messages.len(), 2000);
    assert!(log.chunks > 5, "{} chunks", log.chunks);
    assert_eq!(log.metadata["run_info"]["k"], "v");
    assert!(log.attachments.contains_key("scenario.toml"));
}

#[test]
fn what_is_not_mcap_is_told_apart_from_a_cut_file() {
    let bytes = sample_log();
    let not = |b: &[u8]| match scan(b, ReadOptions::default()) {
        Err(RecorderError::NotMcap(why)) => why,
        other => panic!("{:?}", other.map(|l| l.messages.len())),
    };
    assert!(not(b"").contains("empty"));
    assert!(not(&bytes[..4]).contains("inside the MCAP magic"));
    assert!(not(b"PK\x03\x04 a zip file, not a log").contains("magic"));
    assert!(not(&bytes[..12]).contains("header"));
    // Cut after the header: a (short) log, marked incomplete.
    let cut = &bytes[..bytes.len() / 2];
    let log = scan(cut, ReadOptions::default()).expect("a cut file is readable");
    assert!(!log.complete);
    assert!(log.truncated_at.is_some());
    assert!(!log.messages.is_empty() && log.messages.len() < 2000);
    only_original(&log, &scan(&bytes, ReadOptions::default()).expect("read"));
}

#[test]
fn a_corrupt_chunk_is_refused_with_its_offset_or_dropped_whole() {
    let bytes = sample_log();
    let original = scan(&bytes, ReadOptions::default()).expect("read");
    let chunks = chunk_offsets(&bytes);
    let victim = chunks[2];
    let mut bad = bytes.clone();
    bad[victim + 200] ^= 0x55;
    match scan(&bad, ReadOptions::default()) {
        Err(RecorderError::Corrupt(c)) => {
            assert_eq!(c.offset, victim as u64);
            assert!(c.end_time >= c.start_time && c.end_time > 0, "{c}");
        }
        other => panic!("not refused: {:?}", other.map(|l| l.messages.len())),
    }
    let log = scan(&bad, ReadOptions { skip_corrupt: true }).expect("skipped");
    assert_eq!(log.corrupt.len(), 1);
    assert!(log.messages.len() < 2000);
    only_original(&log, &original);
    // A damaged record length: the scan finds the next good chunk.
    let mut bad_len = bytes.clone();
    bad_len[chunks[3] + 1..chunks[3] + 9].copy_from_slice(&u64::MAX.to_le_bytes());
    let log = scan(&bad_len, ReadOptions { skip_corrupt: true }).expect("resynced");
    assert_eq!(log.corrupt.len(), 1, "{:?}", log.corrupt);
    assert!(log.messages.len() > original.messages.len() / 2);
    only_original(&log, &original);
    assert!(scan(&bad_len, ReadOptions::default()).is_err());
}

proptest! {
    // CI runs 512 cases (the default here); `PROPTEST_CASES=20000 cargo test -p
    // bess-recorder scan` runs the long fuzz.
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(512)
    ))]

    #[test]
    fn cut_flipped_or_random_bytes_never_panic_nor_yield_an_unwritten_message(
        cut in 0.0f64..=1.0,
        flips in proptest::collection::vec((0.0f64..1.0, 1u8..=255), 0..8),
        random in proptest::collection::vec(any::<u8>(), 0..256),
        skip in any::<bool>(),
        use_random in any::<bool>(),
    ) {
        let bytes = sample_log();
        let original = scan(&bytes, ReadOptions::default()).expect("read");
        let mut b = if use_random {
            let mut r = mcap::MAGIC.to_vec();
            r.extend(&random);
            r
        } else {
            bytes[..(bytes.len() as f64 * cut) as usize].to_vec()
        };
        for (at, x) in &flips {
            if !b.is_empty() {
                let i = (*at * b.len() as f64) as usize;
                b[i] ^= x;
            }
        }
        match scan(&b, ReadOptions { skip_corrupt: skip }) {
            Ok(log) => {
                only_original(&log, &original);
                prop_assert!(skip || log.corrupt.is_empty());
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
