//! Reading a log back, including one whose writer was killed (no summary, no end
//! magic): messages up to the last complete chunk, channels, attachments and
//! metadata, every CRC checked (`crate::scan`). A killed log can be rewritten with a full index ([`Log::write_to`]),
//! and a run's segments read as one log ([`Log::merge`]).

pub use crate::log::{ChannelInfo, Log, LoggedMessage};
use crate::{LogWriter, ReadOptions, RecorderError, WriterOptions};
use std::collections::BTreeMap;
use std::path::Path;

pub use bess_run::run_dir::log_keys::RUN_INFO;

pub use bess_run::run_dir::log_keys::RECOVERED;

impl Log {
    /// Reads a file, failing on a corrupt chunk (see [`Log::read_with`]).
    pub fn read(bytes: &[u8]) -> Result<Log, RecorderError> {
        Log::read_with(bytes, ReadOptions::default())
    }

    /// Reads a file with every CRC checked: a file that ends early is read up to
    /// its last complete record (`complete == false`, `truncated_at` set); a
    /// corrupt chunk is an error, or with `skip_corrupt` is dropped whole and
    /// listed in `corrupt`.
    pub fn read_with(bytes: &[u8], options: ReadOptions) -> Result<Log, RecorderError> {
        crate::scan::scan(bytes, options)
    }

    /// Reads a file (see [`Log::read_with`]); errors name the file.
    pub fn read_file_with(path: &Path, options: ReadOptions) -> Result<Log, RecorderError> {
        let in_file = |error: RecorderError| RecorderError::InFile {
            path: path.display().to_string(),
            error: Box::new(error),
        };
        let bytes = std::fs::read(path).map_err(|source| RecorderError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Log::read_with(&bytes, options).map_err(in_file)
    }

    /// Reads a file, failing on a corrupt chunk.
    pub fn read_file(path: &Path) -> Result<Log, RecorderError> {
        Log::read_file_with(path, ReadOptions::default())
    }

    /// Whether the log ends before its run did: its writer did not finish it,
    /// it is cut, a chunk was dropped as corrupt, or it was recovered from a
    /// file that was one of these.
    pub fn ended_early(&self) -> bool {
        !self.complete
            || self.truncated_at.is_some()
            || !self.corrupt.is_empty()
            || self.metadata.contains_key(RECOVERED)
    }

    /// Marks a log about to be rewritten from a file that ended early (as
    /// `recover` does), so the rewritten file still says so.
    pub fn mark_recovered(&mut self, from: &str) {
        if !self.ended_early() {
            return;
        }
        let mut m = BTreeMap::new();
        m.insert("from".to_string(), from.to_string());
        m.insert("complete".to_string(), self.complete.to_string());
        if let Some(at) = self.truncated_at {
            m.insert("truncated_at".to_string(), at.to_string());
        }
        m.insert(
            "corrupt_dropped".to_string(),
            self.corrupt.len().to_string(),
        );
        self.metadata.entry(RECOVERED.to_string()).or_insert(m);
    }

    /// A value of the `run_info` record.
    pub fn run_info(&self, key: &str) -> Option<&str> {
        self.metadata
            .get(RUN_INFO)
            .and_then(|m| m.get(key))
            .map(String::as_str)
    }

    /// Writes the log as a complete MCAP file (summary, message indexes, end magic):
    /// `run_info` and attachments first, then every message in order, then the
    /// other metadata records. This is what `recover` does with a killed file.
    pub fn write_to(&self, path: &Path) -> Result<(), RecorderError> {
        let mut w = LogWriter::create(path, WriterOptions::default())?;
        if let Some(info) = self.metadata.get(RUN_INFO) {
            w.metadata(RUN_INFO, info.clone())?;
        }
        for (name, data) in &self.attachments {
            let media = if name.ends_with(".toml") {
                "application/toml"
            } else {
                "application/octet-stream"
            };
            w.attach(
                name,
                media,
                data,
                self.messages.first().map_or(0, |m| m.log_time),
            )?;
        }
        let mut ids = BTreeMap::new();
        for (topic, c) in &self.channels {
            ids.insert(topic.as_str(), w.raw_channel(c)?);
        }
        for m in &self.messages {
            let id = *ids.get(m.topic.as_str()).ok_or_else(|| {
                RecorderError::Schema(format!("message on {} without a channel", m.topic))
            })?;
            w.write_raw(id, m.sequence, m.log_time, m.publish_time, &m.data)?;
        }
        for (name, entries) in &self.metadata {
            if name != RUN_INFO {
                w.metadata(name, entries.clone())?;
            }
        }
        w.finish()
    }

    /// One run from its segments, in any order: they must share the run id; they
    /// are ordered by their `run_info` segment index, and must not leave a gap.
    /// Messages are concatenated, later metadata records replace earlier ones
    /// (the last segment holds the run's stats and result), and the merged log is
    /// complete only if every segment is.
    pub fn merge(mut segments: Vec<Log>) -> Result<Log, RecorderError> {
        if segments.len() == 1 {
            return Ok(segments.remove(0));
        }
        let index = |l: &Log| -> Result<u32, RecorderError> {
            l.run_info("segment")
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| RecorderError::Schema("a segment without run_info.segment".into()))
        };
        let mut keyed = segments
            .into_iter()
            .map(|l| Ok((index(&l)?, l)))
            .collect::<Result<Vec<_>, RecorderError>>()?;
        keyed.sort_by_key(|(i, _)| *i);
        let run_id = keyed
            .first()
            .and_then(|(_, l)| l.run_info("run_id").map(str::to_string));
        let mut out = Log {
            complete: true,
            ..Log::default()
        };
        for (expected, (i, l)) in keyed.into_iter().enumerate() {
            if i as usize != expected {
                return Err(RecorderError::Schema(format!(
                    "segment {expected} of the run is missing (found segment {i} next)"
                )));
            }
            if l.run_info("run_id").map(str::to_string) != run_id {
                return Err(RecorderError::Schema(format!(
                    "segment {i} belongs to run {:?}, not {:?}",
                    l.run_info("run_id"),
                    run_id
                )));
            }
            out.complete &= l.complete;
            out.truncated_at = out.truncated_at.or(l.truncated_at);
            out.corrupt.extend(l.corrupt);
            out.bytes += l.bytes;
            out.chunks += l.chunks;
            out.messages.extend(l.messages);
            out.channels.extend(l.channels);
            out.attachments.extend(l.attachments);
            for (name, entries) in l.metadata {
                if name != RUN_INFO || !out.metadata.contains_key(RUN_INFO) {
                    out.metadata.insert(name, entries);
                }
            }
        }
        Ok(out)
    }
}
