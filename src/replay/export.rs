//! `replay export --csv DIR`: one CSV per channel. Columns: the MCAP stamps
//! (`log_time_ns`, `publish_time_ns`, `sequence`), then every schema field
//! flattened (`header.tick`, `h_tilde_rate[1]`, `applied[3].from`). Floats are
//! written in their shortest exact form, so parsing a cell gives back the very
//! bits that were recorded.

use anyhow::{anyhow, Context, Result};
use bess_bus::schema::fields_of;
use bess_recorder::{decode_with_schema, Field, FieldType, Log, Value};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The CSV file name of a channel: `bess/measurement/3` → `bess_measurement_3.csv`.
pub fn csv_name(topic: &str) -> String {
    format!("{}.csv", topic.replace('/', "_"))
}

/// Flattens a decoded record into (column, cell) pairs.
pub fn flatten(v: &Value, prefix: &str, out: &mut Vec<(String, String)>) {
    match v {
        Value::Record(fields) => {
            for (name, v) in fields {
                let p = if prefix.is_empty() {
                    name.clone()
                } else {
                    format!("{prefix}.{name}")
                };
                flatten(v, &p, out);
            }
        }
        Value::List(items) => {
            for (i, v) in items.iter().enumerate() {
                flatten(v, &format!("{prefix}[{i}]"), out);
            }
        }
        Value::Int(i) => out.push((prefix.into(), i.to_string())),
        Value::Float(x) => out.push((prefix.into(), format!("{x:?}"))),
    }
}

type CsvFile = (PathBuf, std::io::BufWriter<std::fs::File>, u64);

/// Creates a channel's CSV file with its header row.
fn open_csv(dir: &Path, topic: &str, fields: &[Field]) -> Result<CsvFile> {
    let path = dir.join(csv_name(topic));
    let file =
        std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    let mut header: Vec<String> = ["log_time_ns", "publish_time_ns", "sequence"]
        .map(String::from)
        .to_vec();
    columns(fields, "", &mut header);
    writeln!(w, "{}", header.join(","))?;
    Ok((path, w, 0))
}

/// The flattened column names of a schema, as [`flatten`] names a decoded value.
pub fn columns(fields: &[Field], prefix: &str, out: &mut Vec<String>) {
    fn one(ty: &FieldType, name: String, out: &mut Vec<String>) {
        match ty {
            FieldType::Nested(_, sub) => columns(&sub(), &name, out),
            FieldType::Array(item, n) => {
                for i in 0..*n {
                    one(item, format!("{name}[{i}]"), out);
                }
            }
            _ => out.push(name),
        }
    }
    for f in fields {
        let name = if prefix.is_empty() {
            f.name.to_string()
        } else {
            format!("{prefix}.{}", f.name)
        };
        one(&f.ty, name, out);
    }
}

/// Writes one CSV per channel into `dir` (a channel without messages gets its
/// header row); returns the files with their row counts.
pub fn export(log: &Log, dir: &Path) -> Result<Vec<(PathBuf, u64)>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut writers: BTreeMap<&str, CsvFile> = BTreeMap::new();
    let mut fields = BTreeMap::new();
    for (topic, c) in &log.channels {
        let f = fields_of(&c.schema_name)
            .ok_or_else(|| anyhow!("channel {topic}: unknown message type {:?}", c.schema_name))?;
        fields.insert(topic.as_str(), f);
    }
    let mut row = Vec::new();
    for m in &log.messages {
        let f = fields
            .get(m.topic.as_str())
            .ok_or_else(|| anyhow!("message on {} without a channel", m.topic))?;
        let value = decode_with_schema(&m.data, f)
            .with_context(|| format!("decoding a {} message", m.topic))?;
        row.clear();
        flatten(&value, "", &mut row);
        if !writers.contains_key(m.topic.as_str()) {
            writers.insert(&m.topic, open_csv(dir, &m.topic, f)?);
        }
        let (path, w, rows) = writers
            .get_mut(m.topic.as_str())
            .ok_or_else(|| anyhow!("no writer for {}", m.topic))?;
        write!(w, "{},{},{}", m.log_time, m.publish_time, m.sequence)?;
        for (_, cell) in &row {
            write!(w, ",{cell}")?;
        }
        writeln!(w).with_context(|| format!("writing {}", path.display()))?;
        *rows += 1;
    }
    for (topic, f) in &fields {
        if !writers.contains_key(topic) {
            writers.insert(topic, open_csv(dir, topic, f)?);
        }
    }
    let mut out = Vec::new();
    for (_, (path, mut w, rows)) in writers {
        w.flush()
            .with_context(|| format!("writing {}", path.display()))?;
        out.push((path, rows));
    }
    Ok(out)
}
