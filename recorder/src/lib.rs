//! bess-hil recorder library: everything that turns samples into an MCAP file that
//! standard tools open, with no I/O beyond the file itself.
//!
//! Data flow: a message type describes itself as a ros2msg schema
//! ([`Ros2Message`]: fields in declaration order, generated from one field list);
//! [`encode`] writes it as CDR (little endian, with the 4-byte encapsulation
//! header that Foxglove and the Python decoders need); [`LogWriter`] puts schemas,
//! channels, messages, metadata and attachments into a zstd-chunked MCAP file and
//! flushes it at least every 100 ms so a SIGKILL loses only the chunk in progress;
//! [`SegmentedWriter`] rotates files for long runs. [`Log`] reads a file back
//! (a killed one too) with every CRC checked, tells a truncated file from a
//! corrupt one (`scan`), rewrites it with a full index, and merges segments. The
//! `bess-recorder` process (`recorder/process`) wires this to iceoryx2.

#![forbid(unsafe_code)]

pub mod bus_log;
mod log;
mod reader;
mod scan;
mod schema;
mod segments;
mod writer;

pub use bus_log::messages;
pub use reader::{ChannelInfo, Log, LoggedMessage, RECOVERED, RUN_INFO};
pub use scan::{CorruptChunk, ReadOptions};
pub use schema::{decode_with_schema, encode, Field, FieldType, Ros2Message, Value};
pub use segments::{
    segment_path, SegmentArgs, SegmentPolicy, SegmentedWriter, LOG_BYTES_PER_AGENT_TICK,
};
pub use writer::{LogWriter, WriterOptions};

use thiserror::Error;

#[derive(Debug, Error)]
pub enum RecorderError {
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("CDR: {0}")]
    Cdr(#[from] cdr::Error),
    #[error("I/O on {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("schema: {0}")]
    Schema(String),
    #[error("not an MCAP file ({0})")]
    NotMcap(String),
    #[error("corrupt {0}")]
    Corrupt(CorruptChunk),
    #[error("{path}: {error}")]
    InFile {
        path: String,
        error: Box<RecorderError>,
    },
}

/// A two-field message type for this crate's tests.
#[cfg(test)]
mod testing {
    use crate::{Field, FieldType, Ros2Message};

    #[derive(serde::Serialize)]
    pub struct Sample {
        pub tick: u64,
        pub value: f64,
    }

    impl Ros2Message for Sample {
        const TYPE_NAME: &'static str = "test/msg/Sample";
        fn fields() -> Vec<Field> {
            vec![
                Field {
                    name: "tick",
                    ty: FieldType::U64,
                },
                Field {
                    name: "value",
                    ty: FieldType::F64,
                },
            ]
        }
    }
}
