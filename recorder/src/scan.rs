//! The integrity-checking scan under [`crate::Log::read`]: walks an MCAP file record
//! by record from its magic, decompresses each chunk and checks the CRCs the writer
//! stored (chunk CRC over the uncompressed records, data-section CRC in DataEnd,
//! attachment CRCs), and says precisely where a file stops being trustworthy.
//!
//! Three ways a file can be less than whole, told apart:
//! - **not MCAP** (empty, wrong magic, cut inside its header record): an error;
//! - **truncated** (a killed writer or a half-copied file): the records before the
//!   cut are read, the file is marked incomplete, the offset is kept;
//! - **corrupt** (bytes changed): an error naming the chunk's offset and time range,
//!   unless the caller asked to skip corrupt chunks; then the chunk's messages are
//!   dropped whole (never half a chunk) and the chunk is listed in
//!   [`crate::Log::corrupt`]. A record whose length field is damaged is skipped by
//!   searching for the next chunk that decodes with a matching CRC.

use crate::log::{ChannelInfo, Log, LoggedMessage};
use crate::RecorderError;
use mcap::records::{op, ChunkHeader, Record};
use std::collections::HashMap;

/// How [`crate::Log::read_with`] treats a corrupt chunk.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Drop corrupt chunks (listed in [`crate::Log::corrupt`]) instead of failing.
    pub skip_corrupt: bool,
}

/// A part of the file that failed its integrity check.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CorruptChunk {
    /// Byte offset of the record in the file.
    pub offset: u64,
    /// Log-time range the chunk's header claims (0..0 when it is not a chunk or
    /// its header is unreadable).
    pub start_time: u64,
    pub end_time: u64,
    pub reason: String,
}

impl CorruptChunk {
    /// A damaged record that is not a chunk (no time range).
    fn record(offset: usize, reason: String) -> CorruptChunk {
        CorruptChunk {
            offset: offset as u64,
            start_time: 0,
            end_time: 0,
            reason,
        }
    }
}

impl std::fmt::Display for CorruptChunk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = if self.end_time > 0 { "chunk" } else { "record" };
        write!(f, "{what} at byte {}", self.offset)?;
        if self.end_time > 0 {
            write!(f, " (log time {}–{} ns)", self.start_time, self.end_time)?;
        }
        write!(f, ": {}", self.reason)
    }
}

/// A chunk claiming more than this uncompressed is corrupt (ours hold 100 ms of a
/// run: ≈ 1 MiB at 4 agents, ≈ 20 MiB at 64).
const MAX_CHUNK_BYTES: u64 = 256 << 20;
/// Opcode + record length.
const RECORD_HEAD: usize = 9;

#[derive(Default)]
struct Schemas {
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    channels: HashMap<u16, ChannelInfo>,
}

impl Schemas {
    fn take(&mut self, record: Record<'_>, out: &mut Vec<(u16, LoggedMessage)>) {
        match record {
            Record::Schema { header, data } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(c) => {
                let (name, encoding, data) =
                    self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                self.channels.insert(
                    c.id,
                    ChannelInfo {
                        topic: c.topic,
                        schema_name: name,
                        schema_encoding: encoding,
                        schema_data: data,
                        message_encoding: c.message_encoding,
                        metadata: c.metadata,
                    },
                );
            }
            Record::Message { header, data } => out.push((
                header.channel_id,
                LoggedMessage {
                    topic: String::new(),
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: data.into_owned(),
                },
            )),
            _ => {}
        }
    }
}

/// Every record of one chunk, or why the chunk cannot be trusted. The chunk is
/// decompressed into a buffer of the size its header states (capped) and its CRC
/// checked before any record in it is parsed, so no length read from unverified
/// bytes ever sizes an allocation. Its schemas and channels are kept only when the
/// whole chunk is good.
fn read_chunk(
    header: &ChunkHeader,
    data: &[u8],
    known: &Schemas,
) -> Result<(Schemas, Vec<(u16, LoggedMessage)>), String> {
    if header.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(format!(
            "claims {} bytes uncompressed",
            header.uncompressed_size
        ));
    }
    if header.uncompressed_crc == 0 {
        return Err("no chunk CRC stored (every bess-recorder chunk has one)".into());
    }
    let size = header.uncompressed_size as usize;
    let plain = match header.compression.as_str() {
        "zstd" => zstd::bulk::decompress(data, size).map_err(|e| format!("zstd: {e}"))?,
        "" => data.to_vec(),
        other => {
            return Err(format!(
                "compression {other:?} is not one bess-recorder writes"
            ))
        }
    };
    if plain.len() != size {
        return Err(format!(
            "{} bytes uncompressed, its header says {size}",
            plain.len()
        ));
    }
    let calculated = crc32fast::hash(&plain);
    if calculated != header.uncompressed_crc {
        return Err(format!(
            "chunk CRC {calculated:08x}, stored {:08x}",
            header.uncompressed_crc
        ));
    }
    let mut local = Schemas {
        schemas: known.schemas.clone(),
        channels: HashMap::new(),
    };
    let mut messages = Vec::new();
    for record in mcap::read::LinearReader::sans_magic(&plain) {
        local.take(record.map_err(|e| e.to_string())?, &mut messages);
    }
    Ok((local, messages))
}

fn u64_at(bytes: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(bytes.get(at..at + 8)?.try_into().ok()?))
}

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?))
}

/// The end of the MCAP string (u32 length + bytes) at `at`, if it fits in `body`.
fn string_end(body: &[u8], at: usize) -> Option<usize> {
    let end = at.checked_add(4)?.checked_add(u32_at(body, at)? as usize)?;
    (end <= body.len()).then_some(end)
}

/// A chunk record's header and compressed bytes, read by hand with every length
/// checked against the record (no length from the file sizes an allocation), and
/// the compressed data filling the record exactly.
fn chunk_of(body: &[u8]) -> Option<(ChunkHeader, &[u8])> {
    let compression_end = string_end(body, 28)?;
    let compression = std::str::from_utf8(&body[32..compression_end]).ok()?;
    let compressed_size = u64_at(body, compression_end)?;
    let data = body.get(compression_end + 8..)?;
    (data.len() as u64 == compressed_size).then(|| {
        (
            ChunkHeader {
                message_start_time: u64_at(body, 0).unwrap_or(0),
                message_end_time: u64_at(body, 8).unwrap_or(0),
                uncompressed_size: u64_at(body, 16).unwrap_or(0),
                uncompressed_crc: u32_at(body, 24).unwrap_or(0),
                compression: compression.to_string(),
                compressed_size,
            },
            data,
        )
    })
}

/// Whether `body` can be handed to `mcap::parse_record` as `opcode` without it
/// slicing past the record: its string lengths fit (an attachment also needs
/// room for its data and CRC).
fn fits(opcode: u8, body: &[u8]) -> bool {
    match opcode {
        op::ATTACHMENT => (|| {
            let name_end = string_end(body, 16)?;
            let media_end = string_end(body, name_end)?;
            let len = u64_at(body, media_end)?;
            let end = (media_end as u64)
                .checked_add(8)?
                .checked_add(len)?
                .checked_add(4)?;
            (end <= body.len() as u64).then_some(())
        })()
        .is_some(),
        op::METADATA => string_end(body, 0).is_some(),
        op::SCHEMA => string_end(body, 2)
            .and_then(|e| string_end(body, e))
            .is_some(),
        op::CHANNEL => string_end(body, 4)
            .and_then(|e| string_end(body, e))
            .is_some(),
        _ => true,
    }
}

/// Records this reader takes; anything else in a bess-recorder file is damage.
const KNOWN: [u8; 15] = [
    op::HEADER,
    op::FOOTER,
    op::SCHEMA,
    op::CHANNEL,
    op::MESSAGE,
    op::CHUNK,
    op::MESSAGE_INDEX,
    op::CHUNK_INDEX,
    op::ATTACHMENT,
    op::ATTACHMENT_INDEX,
    op::STATISTICS,
    op::METADATA,
    op::METADATA_INDEX,
    op::SUMMARY_OFFSET,
    op::DATA_END,
];

/// `mcap::parse_record` on a checked record; a panic inside it (an mcap bug on
/// bytes we did not foresee) counts as a record that does not parse.
fn parse(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    if !KNOWN.contains(&opcode) {
        return Err(format!("unknown record opcode {opcode:#04x}"));
    }
    if !fits(opcode, body) {
        return Err("a length inside the record runs past its end".into());
    }
    std::panic::catch_unwind(|| mcap::parse_record(opcode, body))
        .map_err(|_| "the record does not parse".to_string())?
        .map_err(|e| e.to_string())
}

/// The next offset after `from` where a chunk record starts that decodes whole
/// with a matching CRC (resynchronisation after a damaged record length).
fn next_good_chunk(bytes: &[u8], from: usize, known: &Schemas) -> Option<usize> {
    (from..bytes.len().saturating_sub(RECORD_HEAD)).find(|&p| {
        if bytes[p] != op::CHUNK {
            return false;
        }
        let Some(len) = u64_at(bytes, p + 1) else {
            return false;
        };
        let Some(body) = usize::try_from(len)
            .ok()
            .and_then(|len| bytes.get(p + RECORD_HEAD..(p + RECORD_HEAD).checked_add(len)?))
        else {
            return false;
        };
        chunk_of(body).is_some_and(|(header, data)| read_chunk(&header, data, known).is_ok())
    })
}

/// Reads `bytes` as an MCAP file (see the module doc).
pub fn scan(bytes: &[u8], options: ReadOptions) -> Result<Log, RecorderError> {
    check_magic(bytes)?;
    let mut scan = Scan {
        bytes,
        options,
        log: Log {
            bytes: bytes.len() as u64,
            ..Log::default()
        },
        known: Schemas::default(),
        messages: Vec::new(),
    };
    scan.walk_records(after_header(bytes)?)?;
    scan.list_declared_channels();
    scan.name_messages()
}

fn not_mcap<T>(why: &str) -> Result<T, RecorderError> {
    Err(RecorderError::NotMcap(why.into()))
}

/// The file is not empty and starts with the MCAP magic.
fn check_magic(bytes: &[u8]) -> Result<(), RecorderError> {
    if bytes.is_empty() {
        return not_mcap("the file is empty");
    }
    if !bytes.starts_with(mcap::MAGIC) {
        return not_mcap(
            if bytes.len() < mcap::MAGIC.len() && mcap::MAGIC.starts_with(bytes) {
                "it ends inside the MCAP magic"
            } else {
                "it does not start with the MCAP magic bytes"
            },
        );
    }
    Ok(())
}

/// The body of the record at `pos`, if its length field fits in the file.
fn record_body(bytes: &[u8], pos: usize) -> Option<&[u8]> {
    u64_at(bytes, pos + 1)
        .and_then(|l| usize::try_from(l).ok())
        .and_then(|l| bytes.get(pos + RECORD_HEAD..(pos + RECORD_HEAD).checked_add(l)?))
}

/// The offset after the header record that must follow the magic (the magic's
/// end if the file ends there: the walk then marks it truncated).
fn after_header(bytes: &[u8]) -> Result<usize, RecorderError> {
    let pos = mcap::MAGIC.len();
    if pos >= bytes.len() {
        return Ok(pos);
    }
    let Some(body) = record_body(bytes, pos) else {
        return not_mcap("it ends inside its header record");
    };
    let opcode = bytes[pos];
    if opcode != op::HEADER || !matches!(parse(opcode, body), Ok(Record::Header(_))) {
        return not_mcap("its first record is not an MCAP header");
    }
    Ok(pos + RECORD_HEAD + body.len())
}

/// Whether the walk goes on after a record.
enum Walk {
    Next,
    DataEnd,
}

/// The state of one scan: the log read so far, the schemas and channels declared
/// so far, and the messages by channel id (topics resolved at the end).
struct Scan<'a> {
    bytes: &'a [u8],
    options: ReadOptions,
    log: Log,
    known: Schemas,
    messages: Vec<(u16, LoggedMessage)>,
}

impl Scan<'_> {
    /// A damaged part: listed when skipping corrupt chunks, else the error.
    fn corrupt(&mut self, c: CorruptChunk) -> Result<(), RecorderError> {
        if self.options.skip_corrupt {
            self.log.corrupt.push(c);
            Ok(())
        } else {
            Err(RecorderError::Corrupt(c))
        }
    }

    /// Walks the records from `pos` (after the header) to the data end, or to
    /// where the file is cut.
    fn walk_records(&mut self, mut pos: usize) -> Result<(), RecorderError> {
        let bytes = self.bytes;
        loop {
            if pos >= bytes.len() {
                self.log.truncated_at = Some(pos as u64);
                return Ok(());
            }
            let Some(body) = record_body(bytes, pos) else {
                match self.skip_impossible_length(pos)? {
                    Some(next) => {
                        pos = next;
                        continue;
                    }
                    None => {
                        self.log.truncated_at = Some(pos as u64);
                        return Ok(());
                    }
                }
            };
            let walk = if bytes[pos] == op::CHUNK {
                self.chunk(pos, body)?;
                Walk::Next
            } else {
                self.record(pos, body)?
            };
            match walk {
                Walk::Next => pos += RECORD_HEAD + body.len(),
                Walk::DataEnd => return Ok(()),
            }
        }
    }

    /// A record at `pos` whose length runs past the file: the file is cut here, or
    /// the length is damaged; only a later good chunk tells. The offset to go on
    /// from (`None`: the file is cut).
    fn skip_impossible_length(&mut self, pos: usize) -> Result<Option<usize>, RecorderError> {
        let Some(next) = next_good_chunk(self.bytes, pos + 1, &self.known) else {
            return Ok(None);
        };
        self.corrupt(CorruptChunk::record(
            pos,
            format!(
                "a record (opcode {:#04x}) with an impossible length; {} bytes skipped to the next good chunk",
                self.bytes[pos],
                next - pos
            ),
        ))?;
        Ok(Some(next))
    }

    /// A chunk record: its schemas, channels and messages if it passes its
    /// integrity check, else it is corrupt.
    fn chunk(&mut self, pos: usize, body: &[u8]) -> Result<(), RecorderError> {
        let Some((header, data)) = chunk_of(body) else {
            return self.corrupt(CorruptChunk::record(
                pos,
                "a chunk whose header does not fit its record".into(),
            ));
        };
        match read_chunk(&header, data, &self.known) {
            Ok((chunk, mut found)) => {
                self.known.schemas = chunk.schemas;
                self.known.channels.extend(chunk.channels);
                self.messages.append(&mut found);
                self.log.chunks += 1;
                Ok(())
            }
            Err(reason) => self.corrupt(CorruptChunk {
                offset: pos as u64,
                start_time: header.message_start_time,
                end_time: header.message_end_time,
                reason: format!("chunk fails its integrity check: {reason}"),
            }),
        }
    }

    /// A record outside the chunks (after the header).
    fn record(&mut self, pos: usize, body: &[u8]) -> Result<Walk, RecorderError> {
        let opcode = self.bytes[pos];
        match parse(opcode, body) {
            Ok(Record::Attachment { header, data, .. }) => {
                self.log.attachments.insert(header.name, data.into_owned());
            }
            Ok(Record::Metadata(m)) => {
                self.log.metadata.insert(m.name, m.metadata);
            }
            Ok(Record::DataEnd(end)) => {
                self.data_end(pos, body, end.data_section_crc)?;
                return Ok(Walk::DataEnd);
            }
            Ok(other @ (Record::Schema { .. } | Record::Channel(_) | Record::Message { .. })) => {
                self.known.take(other, &mut self.messages);
            }
            Ok(_) => {}
            Err(e) => self.corrupt(CorruptChunk::record(
                pos,
                format!("record (opcode {opcode:#04x}) does not parse: {e}"),
            ))?,
        }
        Ok(Walk::Next)
    }

    /// The DataEnd record at `pos`: checks the data-section CRC it stores and
    /// whether the summary and the end magic follow (the file is complete).
    fn data_end(&mut self, pos: usize, body: &[u8], stored_crc: u32) -> Result<(), RecorderError> {
        let bytes = self.bytes;
        let calculated = crc32fast::hash(&bytes[..pos]);
        if stored_crc != 0 && stored_crc != calculated {
            // A bad chunk already explains it; otherwise a record outside the
            // chunks (metadata, schema, index) changed.
            if self.log.corrupt.is_empty() {
                self.corrupt(CorruptChunk::record(
                    pos,
                    "the data-section CRC does not match: a record outside the chunks is corrupt"
                        .into(),
                ))?;
            }
        }
        self.log.complete = bytes.len() >= pos + RECORD_HEAD + body.len() + mcap::MAGIC.len()
            && bytes.ends_with(mcap::MAGIC);
        Ok(())
    }

    /// Every declared channel, also one whose messages were all lost.
    fn list_declared_channels(&mut self) {
        for c in self.known.channels.values() {
            self.log
                .channels
                .entry(c.topic.clone())
                .or_insert_with(|| c.clone());
        }
    }

    /// Names each message's topic by its channel; messages on a channel never
    /// declared are corrupt (once per channel) and dropped.
    fn name_messages(mut self) -> Result<Log, RecorderError> {
        let mut undeclared: Vec<u16> = Vec::new();
        for (id, mut m) in std::mem::take(&mut self.messages) {
            let Some(c) = self.known.channels.get(&id) else {
                if !undeclared.contains(&id) {
                    undeclared.push(id);
                    self.corrupt(CorruptChunk {
                        offset: 0,
                        start_time: m.log_time,
                        end_time: m.log_time,
                        reason: format!(
                            "messages on channel {id}, which is never declared (its chunk was lost)"
                        ),
                    })?;
                }
                continue;
            };
            if !self.log.channels.contains_key(&c.topic) {
                self.log.channels.insert(c.topic.clone(), c.clone());
            }
            m.topic.clone_from(&c.topic);
            self.log.messages.push(m);
        }
        Ok(self.log)
    }
}

#[cfg(test)]
mod tests;
