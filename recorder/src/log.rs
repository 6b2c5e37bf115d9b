//! A log as read back: its messages, channels, attachments and metadata, and
//! what reading it found (`crate::reader` reads it; `crate::scan` walks the bytes).

use crate::{CorruptChunk, Ros2Message};
use std::collections::BTreeMap;

/// One recorded message.
#[derive(Debug, Clone)]
pub struct LoggedMessage {
    pub topic: String,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// A channel and its schema, as written or read back.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    pub topic: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema_data: Vec<u8>,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

impl ChannelInfo {
    /// A ros2msg schema + CDR channel for message type `T`.
    pub fn of<T: Ros2Message>(topic: &str, metadata: BTreeMap<String, String>) -> ChannelInfo {
        ChannelInfo {
            topic: topic.into(),
            schema_name: T::TYPE_NAME.into(),
            schema_encoding: "ros2msg".into(),
            schema_data: T::schema().into_bytes(),
            message_encoding: "cdr".into(),
            metadata,
        }
    }
}

/// Everything a log holds.
#[derive(Debug, Clone, Default)]
pub struct Log {
    pub messages: Vec<LoggedMessage>,
    /// Channels by topic.
    pub channels: BTreeMap<String, ChannelInfo>,
    pub attachments: BTreeMap<String, Vec<u8>>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// False if the file ends without its end magic / summary (a killed writer).
    pub complete: bool,
    /// Where a file that ends early stops being readable (byte offset).
    pub truncated_at: Option<u64>,
    /// Chunks dropped because they failed their integrity check (only when read
    /// with `skip_corrupt`).
    pub corrupt: Vec<CorruptChunk>,
    /// Size of the file(s) read and the chunks that passed their checks.
    pub bytes: u64,
    pub chunks: u64,
}
