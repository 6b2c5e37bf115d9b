//! A bus message as bytes: CDR both ways ([`encode`] as the recorder and the
//! bridge write, [`decode`] as every offline tool and the far side of a bridge
//! read), and the sender of an encoded sample without decoding it. The field lists
//! the log's schemas carry come from each message's declaration
//! ([`crate::message!`]); [`fields_of`] finds them by schema name.

pub use crate::channel::fields_of;
use anyhow::{anyhow, Result};

/// CDR (little endian, encapsulation header included) of a message, as logged.
pub fn encode<T: serde::Serialize>(msg: &T) -> Result<Vec<u8>> {
    cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite).map_err(|e| anyhow!("encoding: {e}"))
}

/// A logged message of `channel` decoded as `T`.
pub fn decode<T: serde::de::DeserializeOwned>(data: &[u8], channel: &str) -> Result<T> {
    cdr::deserialize::<T>(data).map_err(|e| anyhow!("decoding a {channel} message: {e}"))
}

/// The sender id of an encoded payload without decoding it: every payload starts
/// with the [`crate::Header`], whose first field is the sender, after the 4-byte
/// CDR encapsulation header.
pub fn sender_of(data: &[u8]) -> Option<u32> {
    Some(u32::from_le_bytes(data.get(4..8)?.try_into().ok()?))
}
