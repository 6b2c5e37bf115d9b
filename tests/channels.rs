//! Every channel name outside the bus crate is checked against it: the Foxglove
//! layout and the Python decoder name only channels that exist (the recorder's
//! own channels are checked on a real log in tests/runtime.rs).

use bess_bus::Channel;
use std::path::Path;

/// Every `bess/…` topic written in `text`, cut at the first character that cannot
/// be part of a topic (`.field`, `{filter}`, quotes).
fn topics_in(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("bess/") {
        let tail = &rest[i..];
        let end = tail
            .find(|c: char| {
                !(c.is_ascii_alphanumeric() || c == '/' || c == '_' || c == '{' || c == '}')
            })
            .unwrap_or(tail.len());
        let mut topic = tail[..end].to_string();
        // A filter or a format placeholder: `{i}` in Python, `{header.sender==1}` cut above.
        if let Some(b) = topic.find('{') {
            let placeholder = topic[b..].starts_with("{i}");
            topic.truncate(b);
            if placeholder {
                topic.push('1');
            }
        }
        // A family prefix such as `bess/edge/` stands for its channels.
        if topic.ends_with('/') {
            topic.push('1');
        }
        out.push(topic);
        rest = &tail[end.max(1)..];
    }
    out
}

fn check(file: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    let text = std::fs::read_to_string(&path).expect("the file");
    let topics = topics_in(&text);
    assert!(!topics.is_empty(), "{file} names no channel at all");
    for t in topics {
        let c = Channel::parse(&t);
        assert!(
            c.is_some_and(|c| c.is_logged()),
            "{file} names {t:?}, which is no logged channel"
        );
    }
}

#[test]
fn the_foxglove_layout_names_only_channels_that_exist() {
    check("recorder/foxglove-layout.json");
}

#[test]
fn the_python_decoder_names_only_channels_that_exist() {
    check("tests/decode_mcap.py");
}

#[test]
fn a_renamed_channel_would_be_caught() {
    assert!(Channel::parse("bess/setpoints").is_none());
    assert_eq!(
        topics_in("x \"bess/measurement/{i}\" y"),
        vec!["bess/measurement/1"]
    );
    assert_eq!(
        topics_in("\"bess/setpoint{header.sender==1}.power\""),
        vec!["bess/setpoint"]
    );
    assert_eq!(topics_in("startswith(\"bess/edge/\")"), vec!["bess/edge/1"]);
}
