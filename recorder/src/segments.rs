//! Long runs split into segments: a new file when the current one has covered
//! `max_duration_ns` of log time or grown past `max_bytes`. Every segment is a
//! complete MCAP file on its own: it starts with the run's `run_info` (plus its
//! segment index) and attachments and declares every channel under the same ids,
//! so [`crate::Log::merge`] reads a set of segments as one run.

use crate::reader::RUN_INFO;
use crate::{ChannelInfo, LogWriter, RecorderError, Ros2Message, WriterOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// When to start a new segment (`None` for both: one file).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SegmentPolicy {
    pub max_duration_ns: Option<u64>,
    pub max_bytes: Option<u64>,
}

impl SegmentPolicy {
    pub fn segmented(&self) -> bool {
        self.max_duration_ns.is_some() || self.max_bytes.is_some()
    }
}

/// The file of segment `index`: `run.mcap` → `run-0000.mcap`, `run-0001.mcap`, …
pub fn segment_path(base: &Path, index: u32) -> PathBuf {
    let stem = base
        .file_stem()
        .map_or("run".into(), |s| s.to_string_lossy().into_owned());
    base.with_file_name(format!("{stem}-{index:04}.mcap"))
}

struct Attached {
    name: String,
    media_type: String,
    data: Vec<u8>,
    time_ns: u64,
}

/// A [`LogWriter`] that rotates files by a [`SegmentPolicy`].
pub struct SegmentedWriter {
    base: PathBuf,
    policy: SegmentPolicy,
    options: WriterOptions,
    run_info: BTreeMap<String, String>,
    attachments: Vec<Attached>,
    channels: Vec<ChannelInfo>,
    current: Option<LogWriter>,
    index: u32,
    started_ns: Option<u64>,
    /// Every file written so far, in order.
    pub files: Vec<PathBuf>,
}

impl SegmentedWriter {
    /// Starts the first file with `run_info` (and, if segmented, `segment = 0`).
    pub fn create(
        base: &Path,
        policy: SegmentPolicy,
        options: WriterOptions,
        run_info: BTreeMap<String, String>,
    ) -> Result<SegmentedWriter, RecorderError> {
        let mut w = SegmentedWriter {
            base: base.to_path_buf(),
            policy,
            options,
            run_info,
            attachments: Vec::new(),
            channels: Vec::new(),
            current: None,
            index: 0,
            started_ns: None,
            files: Vec::new(),
        };
        w.open_segment()?;
        Ok(w)
    }

    fn path_of(&self, index: u32) -> PathBuf {
        if self.policy.segmented() {
            segment_path(&self.base, index)
        } else {
            self.base.clone()
        }
    }

    fn writer(&mut self) -> Result<&mut LogWriter, RecorderError> {
        self.current
            .as_mut()
            .ok_or_else(|| RecorderError::Schema("the writer is finished".into()))
    }

    fn open_segment(&mut self) -> Result<(), RecorderError> {
        let path = self.path_of(self.index);
        let mut w = LogWriter::create(&path, self.options)?;
        let mut info = self.run_info.clone();
        if self.policy.segmented() {
            info.insert("segment".into(), self.index.to_string());
        }
        w.metadata(RUN_INFO, info)?;
        for a in &self.attachments {
            w.attach(&a.name, &a.media_type, &a.data, a.time_ns)?;
        }
        for c in &self.channels {
            w.raw_channel(c)?;
        }
        self.current = Some(w);
        self.files.push(path);
        self.started_ns = None;
        Ok(())
    }

    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        data: &[u8],
        time_ns: u64,
    ) -> Result<(), RecorderError> {
        self.writer()?.attach(name, media_type, data, time_ns)?;
        self.attachments.push(Attached {
            name: name.into(),
            media_type: media_type.into(),
            data: data.to_vec(),
            time_ns,
        });
        Ok(())
    }

    /// Declares a channel in this and every later segment (same id in each).
    pub fn channel<T: Ros2Message>(&mut self, topic: &str) -> Result<u16, RecorderError> {
        let c = ChannelInfo::of::<T>(topic, BTreeMap::new());
        let id = self.writer()?.raw_channel(&c)?;
        self.channels.push(c);
        Ok(id)
    }

    pub fn write<T: Ros2Message>(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        msg: &T,
    ) -> Result<(), RecorderError> {
        self.started_ns.get_or_insert(log_time);
        self.writer()?
            .write(channel, sequence, log_time, publish_time, msg)
    }

    /// Pushes the chunk in progress to the file, then starts the next segment if
    /// the current one is long or big enough.
    pub fn flush(&mut self, now_ns: u64) -> Result<(), RecorderError> {
        self.writer()?.flush(now_ns)?;
        let by_time = matches!((self.policy.max_duration_ns, self.started_ns),
            (Some(d), Some(s)) if now_ns.saturating_sub(s) >= d);
        let by_size = self
            .policy
            .max_bytes
            .is_some_and(|max| self.current_bytes() >= max);
        if by_time || by_size {
            if let Some(w) = self.current.take() {
                w.finish()?;
            }
            self.index += 1;
            self.open_segment()?;
        }
        Ok(())
    }

    /// Bytes of the current segment file as of its last flush.
    pub fn current_bytes(&self) -> u64 {
        std::fs::metadata(self.path_of(self.index)).map_or(0, |m| m.len())
    }

    /// Index of the current segment.
    pub fn segment(&self) -> u32 {
        self.index
    }

    /// A metadata record in the current segment (stats and result go in the last).
    pub fn metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), RecorderError> {
        self.writer()?.metadata(name, entries)
    }

    pub fn finish(mut self) -> Result<Vec<PathBuf>, RecorderError> {
        if let Some(w) = self.current.take() {
            w.finish()?;
        }
        Ok(self.files)
    }
}

/// When the recorder starts a new file (`bess-hil run` and `bess-recorder` flags).
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct SegmentArgs {
    /// Start a new segment file after this many seconds of recording.
    #[arg(long, value_name = "SECONDS")]
    pub segment_s: Option<f64>,
    /// Start a new segment file once the current one reaches this many MB.
    #[arg(long, value_name = "MB")]
    pub segment_mb: Option<f64>,
}

impl SegmentArgs {
    pub fn policy(&self) -> SegmentPolicy {
        SegmentPolicy {
            max_duration_ns: self.segment_s.map(|s| (s.max(0.1) * 1e9) as u64),
            max_bytes: self.segment_mb.map(|mb| (mb.max(0.01) * 1e6) as u64),
        }
    }
    /// The same, as command-line flags for a child process.
    pub fn flags(&self) -> Vec<String> {
        let mut f = Vec::new();
        if let Some(s) = self.segment_s {
            f.extend(["--segment-s".to_string(), s.to_string()]);
        }
        if let Some(mb) = self.segment_mb {
            f.extend(["--segment-mb".to_string(), mb.to_string()]);
        }
        f
    }
}

/// Log bytes per agent and tick, compressed: lockstep Case 1 wrote 74.9 MB for
/// 90 000 ticks of 4 agents (208 B) when this was set, rounded up; sizes the
/// free-space check before a recorded run.
pub const LOG_BYTES_PER_AGENT_TICK: u64 = 220;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Field, FieldType, Log};
    use serde::Serialize;

    #[derive(Serialize)]
    struct Tick {
        tick: u64,
    }
    impl Ros2Message for Tick {
        const TYPE_NAME: &'static str = "test/msg/Tick";
        fn fields() -> Vec<Field> {
            vec![Field {
                name: "tick",
                ty: FieldType::U64,
            }]
        }
    }

    #[test]
    fn segments_by_duration_merge_back_into_one_run() {
        let dir = std::env::temp_dir().join(format!("bess-seg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let base = dir.join("run.mcap");
        let policy = SegmentPolicy {
            max_duration_ns: Some(1_000),
            max_bytes: None,
        };
        let info = BTreeMap::from([("run_id".to_string(), "r1".to_string())]);
        let mut w =
            SegmentedWriter::create(&base, policy, WriterOptions::default(), info).expect("create");
        w.attach("scenario.toml", "application/toml", b"x", 0)
            .expect("attach");
        let ch = w.channel::<Tick>("t").expect("channel");
        for k in 0..3500u64 {
            w.write(ch, k as u32, k, k, &Tick { tick: k })
                .expect("write");
            if k % 100 == 99 {
                w.flush(k).expect("flush");
            }
        }
        w.metadata("run_result", BTreeMap::new()).expect("meta");
        let files = w.finish().expect("finish");
        assert_eq!(files.len(), 4, "{files:?}");
        assert_eq!(files[1], dir.join("run-0001.mcap"));
        // Every segment stands alone: complete, with run_info and the attachment.
        let mut logs: Vec<Log> = files
            .iter()
            .map(|f| Log::read_file(f).expect("read"))
            .collect();
        for (i, l) in logs.iter().enumerate() {
            assert!(l.complete);
            assert_eq!(l.run_info("segment"), Some(i.to_string().as_str()));
            assert!(l.attachments.contains_key("scenario.toml"));
        }
        logs.reverse(); // order comes from run_info, not from the argument order
        let run = Log::merge(logs).expect("merge");
        let ticks: Vec<u32> = run.messages.iter().map(|m| m.sequence).collect();
        assert_eq!(ticks, (0..3500).collect::<Vec<u32>>());
        assert!(run.metadata.contains_key("run_result"));

        // A missing segment and a foreign segment are refused.
        let mut partial: Vec<Log> = [0, 2]
            .iter()
            .map(|&i| Log::read_file(&files[i]).expect("read"))
            .collect();
        assert!(Log::merge(partial.clone()).is_err());
        partial[1] = Log::read_file(&files[1]).expect("read");
        partial[1]
            .metadata
            .get_mut(RUN_INFO)
            .expect("info")
            .insert("run_id".into(), "other".into());
        let err = Log::merge(partial).expect_err("foreign segment");
        assert!(err.to_string().contains("other"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn segments_by_size_start_once_a_file_reaches_the_limit() {
        let dir = std::env::temp_dir().join(format!("bess-segsize-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let policy = SegmentPolicy {
            max_duration_ns: None,
            max_bytes: Some(20_000),
        };
        let options = WriterOptions {
            chunk_size: 4096,
            ..WriterOptions::default()
        };
        let mut w =
            SegmentedWriter::create(&dir.join("run.mcap"), policy, options, BTreeMap::new())
                .expect("create");
        let ch = w.channel::<Tick>("t").expect("channel");
        // Pseudo-random payloads, so zstd cannot shrink them to nothing.
        let mut x = 1u64;
        for k in 0..20_000u64 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            w.write(ch, k as u32, k, k, &Tick { tick: x })
                .expect("write");
            if k % 500 == 499 {
                w.flush(k).expect("flush");
            }
        }
        let files = w.finish().expect("finish");
        assert!(files.len() >= 3, "{files:?}");
        for f in &files[..files.len() - 1] {
            let len = std::fs::metadata(f).map_or(0, |m| m.len());
            // Rotated at the first flush at or past the limit: one flush's worth over.
            assert!(
                (20_000..60_000).contains(&len),
                "{}: {len} bytes",
                f.display()
            );
        }
        let logs = files
            .iter()
            .map(|f| Log::read_file(f).expect("read"))
            .collect();
        assert_eq!(Log::merge(logs).expect("merge").messages.len(), 20_000);
        std::fs::remove_dir_all(&dir).ok();
    }
}
