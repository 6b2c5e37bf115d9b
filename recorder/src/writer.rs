//! A crash-safe MCAP writer: zstd chunks of ≈ 1 MiB compressed on the writer's own
//! thread (no compression threads competing with the real-time loop), message
//! indexes and summary kept (Foxglove's indexed reader needs them), and a flush at
//! least every `flush_every_ns`, so a SIGKILL loses at most the chunk in progress.

use crate::{ChannelInfo, RecorderError, Ros2Message};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

#[derive(Debug, Clone, Copy)]
pub struct WriterOptions {
    pub chunk_size: u64,
    pub flush_every_ns: u64,
}

impl WriterOptions {
    /// Chunks end only at the caller's [`LogWriter::flush`] (no size limit, no
    /// flush inside a write): the recorder flushes between drain passes, so a file
    /// cut at any chunk boundary is a prefix of whole passes.
    pub fn per_pass() -> WriterOptions {
        WriterOptions {
            chunk_size: u64::MAX,
            flush_every_ns: u64::MAX,
        }
    }
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            chunk_size: 1 << 20,
            flush_every_ns: 100_000_000,
        }
    }
}

pub struct LogWriter {
    writer: Writer<BufWriter<File>>,
    options: WriterOptions,
    last_flush_ns: u64,
    /// Reused for every message's CDR bytes (no allocation per message).
    buf: Vec<u8>,
}

impl LogWriter {
    pub fn create(path: &Path, options: WriterOptions) -> Result<LogWriter, RecorderError> {
        let file = File::create(path).map_err(|source| RecorderError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let writer = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size))
            .profile("ros2")
            .library(concat!("bess-recorder ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))?;
        Ok(LogWriter {
            writer,
            options,
            last_flush_ns: 0,
            buf: Vec::with_capacity(1024),
        })
    }

    /// Adds a ros2msg schema and a CDR channel on `topic` for message type `T`.
    pub fn channel<T: Ros2Message>(
        &mut self,
        topic: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16, RecorderError> {
        self.raw_channel(&ChannelInfo::of::<T>(topic, metadata.clone()))
    }

    /// Adds a channel as described (a schema and channel read back from a log).
    pub fn raw_channel(&mut self, c: &ChannelInfo) -> Result<u16, RecorderError> {
        let schema = self
            .writer
            .add_schema(&c.schema_name, &c.schema_encoding, &c.schema_data)?;
        Ok(self
            .writer
            .add_channel(schema, &c.topic, &c.message_encoding, &c.metadata)?)
    }

    /// Writes one message; `log_time` = receive time, `publish_time` = the sender's
    /// stamp, `sequence` = the sender's sequence number (all ns / counts).
    pub fn write<T: Ros2Message>(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        msg: &T,
    ) -> Result<(), RecorderError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        let encoded = crate::schema::encode_into(&mut buf, msg);
        let written =
            encoded.and_then(|()| self.write_raw(channel, sequence, log_time, publish_time, &buf));
        self.buf = buf;
        written
    }

    /// Writes one already-encoded message (see [`LogWriter::write`]).
    pub fn write_raw(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), RecorderError> {
        let header = MessageHeader {
            channel_id: channel,
            sequence,
            log_time,
            publish_time,
        };
        self.writer.write_to_known_channel(&header, data)?;
        if log_time.saturating_sub(self.last_flush_ns) >= self.options.flush_every_ns {
            self.flush(log_time)?;
        }
        Ok(())
    }

    /// Ends the current chunk and pushes it to the file.
    pub fn flush(&mut self, now_ns: u64) -> Result<(), RecorderError> {
        self.writer.flush()?;
        self.last_flush_ns = now_ns;
        Ok(())
    }

    pub fn metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), RecorderError> {
        Ok(self.writer.write_metadata(&Metadata {
            name: name.into(),
            metadata: entries,
        })?)
    }

    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        data: &[u8],
        time_ns: u64,
    ) -> Result<(), RecorderError> {
        let a = Attachment {
            log_time: time_ns,
            create_time: time_ns,
            name: name.into(),
            media_type: media_type.into(),
            data: data.into(),
        };
        Ok(self.writer.attach(&a)?)
    }

    /// Writes the summary, indexes and end magic.
    pub fn finish(mut self) -> Result<(), RecorderError> {
        self.writer.finish()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Sample;
    use crate::{decode_with_schema, Value};

    #[test]
    fn written_file_reads_back_with_schema_metadata_and_attachment() {
        let path = std::env::temp_dir().join(format!("bess-rec-{}.mcap", std::process::id()));
        let mut w = LogWriter::create(&path, WriterOptions::default()).expect("create");
        w.metadata(
            "run_info",
            BTreeMap::from([("seed".to_string(), "7".to_string())]),
        )
        .expect("meta");
        w.attach("scenario.toml", "application/toml", b"name = \"x\"", 1)
            .expect("attach");
        let ch = w
            .channel::<Sample>("bess/test", &BTreeMap::new())
            .expect("channel");
        for k in 0..1000u64 {
            w.write(
                ch,
                k as u32,
                1_000 + k,
                500 + k,
                &Sample {
                    tick: k,
                    value: k as f64 * 0.5,
                },
            )
            .expect("write");
        }
        w.finish().expect("finish");
        let bytes = std::fs::read(&path).expect("read");
        let mut n = 0u64;
        for m in mcap::MessageStream::new(&bytes).expect("stream") {
            let m = m.expect("message");
            assert_eq!(m.channel.topic, "bess/test");
            let schema = m.channel.schema.as_ref().expect("schema");
            assert_eq!(schema.encoding, "ros2msg");
            assert_eq!(
                std::str::from_utf8(&schema.data).ok(),
                Some("uint64 tick\nfloat64 value\n")
            );
            assert_eq!(
                (m.sequence as u64, m.log_time, m.publish_time),
                (n, 1_000 + n, 500 + n)
            );
            let Value::Record(f) = decode_with_schema(&m.data, &Sample::fields()).expect("decode")
            else {
                panic!()
            };
            assert_eq!(f[1].1, Value::Float(n as f64 * 0.5));
            n += 1;
        }
        assert_eq!(n, 1000);
        let summary = mcap::Summary::read(&bytes)
            .expect("summary")
            .expect("has a summary");
        assert_eq!(summary.stats.map(|s| s.message_count), Some(1000));
        assert_eq!(summary.attachment_indexes.len(), 1);
        assert_eq!(summary.metadata_indexes.len(), 1);
        std::fs::remove_file(&path).ok();
    }
}
