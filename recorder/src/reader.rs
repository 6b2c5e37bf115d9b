//! Reading a log back, including one whose writer was killed (no summary, no end
//! magic): messages up to the last complete chunk, attachments and metadata.

use crate::RecorderError;
use enumset::EnumSet;
use mcap::read::{LinearReader, Options};
use mcap::records::Record;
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

/// Everything a log holds.
#[derive(Debug, Clone, Default)]
pub struct Log {
    pub messages: Vec<LoggedMessage>,
    pub attachments: BTreeMap<String, Vec<u8>>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// False if the file ends without its end magic / summary (a killed writer).
    pub complete: bool,
}

impl Log {
    pub fn read(bytes: &[u8]) -> Result<Log, RecorderError> {
        let lenient: EnumSet<Options> = Options::IgnoreEndMagic.into();
        let mut log = Log {
            complete: mcap::Summary::read(bytes).ok().flatten().is_some(),
            ..Log::default()
        };
        for record in LinearReader::new_with_options(bytes, lenient)? {
            match record {
                Ok(Record::Attachment { header, data, .. }) => {
                    log.attachments
                        .insert(header.name.clone(), data.into_owned());
                }
                Ok(Record::Metadata(m)) => {
                    log.metadata.insert(m.name.clone(), m.metadata.clone());
                }
                Ok(_) => {}
                Err(_) => break, // the chunk in progress when the writer died
            }
        }
        for m in mcap::MessageStream::new_with_options(bytes, lenient)? {
            let Ok(m) = m else { break };
            log.messages.push(LoggedMessage {
                topic: m.channel.topic.clone(),
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: m.data.into_owned(),
            });
        }
        Ok(log)
    }
}
