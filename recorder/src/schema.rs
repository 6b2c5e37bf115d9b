//! CDR encoding of what the log's ros2msg schemas describe (the schemas and
//! field lists are the bus's, `bess_bus::fields`), and a small schema-driven CDR
//! decoder used to test schema text against the Rust types field
//! by field (CDR carries no names: a swapped field would swap values silently).

use crate::RecorderError;
use serde::Serialize;

pub use bess_bus::fields::{Field, FieldType, Ros2Message};

/// CDR (little endian, encapsulation header included) of a message.
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, RecorderError> {
    Ok(cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite)?)
}

/// [`encode`] appended to `buf` (the recorder reuses one buffer).
pub fn encode_into<T: Serialize>(buf: &mut Vec<u8>, msg: &T) -> Result<(), RecorderError> {
    Ok(cdr::serialize_into::<_, _, _, cdr::CdrLe>(
        buf,
        msg,
        cdr::Infinite,
    )?)
}

/// A decoded value, for tests and offline tools.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Int(u64),
    Float(f64),
    List(Vec<Value>),
    Record(Vec<(String, Value)>),
}

struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn take(&mut self, size: usize) -> Result<&[u8], RecorderError> {
        // CDR aligns primitives to their size, relative to the end of the header.
        let rel = self.pos - 4;
        self.pos += (size - rel % size) % size;
        let end = self.pos + size;
        let bytes = self
            .buf
            .get(self.pos..end)
            .ok_or_else(|| RecorderError::Schema("message too short".into()))?;
        self.pos = end;
        Ok(bytes)
    }
    fn value(&mut self, ty: &FieldType) -> Result<Value, RecorderError> {
        let mut word = [0u8; 8];
        Ok(match ty {
            FieldType::U8 => Value::Int(self.take(1)?[0] as u64),
            FieldType::U32 => {
                word[..4].copy_from_slice(self.take(4)?);
                Value::Int(u64::from_le_bytes(word))
            }
            FieldType::U64 => {
                word.copy_from_slice(self.take(8)?);
                Value::Int(u64::from_le_bytes(word))
            }
            FieldType::F64 => {
                word.copy_from_slice(self.take(8)?);
                Value::Float(f64::from_le_bytes(word))
            }
            FieldType::Array(t, n) => {
                Value::List((0..*n).map(|_| self.value(t)).collect::<Result<_, _>>()?)
            }
            FieldType::Nested(_, sub) => self.record(&sub())?,
        })
    }
    fn record(&mut self, fields: &[Field]) -> Result<Value, RecorderError> {
        let mut out = Vec::with_capacity(fields.len());
        for f in fields {
            out.push((f.name.to_string(), self.value(&f.ty)?));
        }
        Ok(Value::Record(out))
    }
}

/// Decodes CDR bytes by the field list (what a schema-driven reader does), and checks
/// that nothing is left over.
pub fn decode_with_schema(bytes: &[u8], fields: &[Field]) -> Result<Value, RecorderError> {
    if bytes.len() < 4 || bytes[1] != 1 {
        return Err(RecorderError::Schema(
            "missing CDR little-endian encapsulation header".into(),
        ));
    }
    let mut r = Reader { buf: bytes, pos: 4 };
    let v = r.record(fields)?;
    // Trailing bytes beyond alignment padding mean the schema has fewer fields.
    if bytes.len() - r.pos >= 8 {
        return Err(RecorderError::Schema(format!(
            "{} bytes left after the last field",
            bytes.len() - r.pos
        )));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Inner {
        a: u32,
        b: f64,
    }
    #[derive(Serialize)]
    struct Outer {
        x: u8,
        inner: Inner,
        v: [f64; 2],
        n: u64,
    }
    fn inner_fields() -> Vec<Field> {
        vec![
            Field {
                name: "a",
                ty: FieldType::U32,
            },
            Field {
                name: "b",
                ty: FieldType::F64,
            },
        ]
    }
    impl Ros2Message for Outer {
        const TYPE_NAME: &'static str = "test/msg/Outer";
        fn fields() -> Vec<Field> {
            vec![
                Field {
                    name: "x",
                    ty: FieldType::U8,
                },
                Field {
                    name: "inner",
                    ty: FieldType::Nested("test/Inner", inner_fields),
                },
                Field {
                    name: "v",
                    ty: FieldType::Array(&FieldType::F64, 2),
                },
                Field {
                    name: "n",
                    ty: FieldType::U64,
                },
            ]
        }
    }

    #[test]
    fn schema_text_lists_fields_and_nested_types() {
        let s = Outer::schema();
        assert!(
            s.starts_with("uint8 x\ntest/Inner inner\nfloat64[2] v\nuint64 n\n"),
            "{s}"
        );
        assert!(
            s.contains("\nMSG: test/Inner\nuint32 a\nfloat64 b\n"),
            "{s}"
        );
    }

    #[test]
    fn cdr_round_trips_through_the_schema_with_alignment() {
        let m = Outer {
            x: 7,
            inner: Inner { a: 9, b: 1.5 },
            v: [2.5, -3.0],
            n: 42,
        };
        let bytes = encode(&m).expect("encode");
        assert_eq!(&bytes[..4], &[0, 1, 0, 0], "CDR_LE encapsulation header");
        let v = decode_with_schema(&bytes, &Outer::fields()).expect("decode");
        let Value::Record(f) = v else {
            panic!("record")
        };
        assert_eq!(f[0].1, Value::Int(7));
        assert_eq!(
            f[1].1,
            Value::Record(vec![
                ("a".into(), Value::Int(9)),
                ("b".into(), Value::Float(1.5))
            ])
        );
        assert_eq!(
            f[2].1,
            Value::List(vec![Value::Float(2.5), Value::Float(-3.0)])
        );
        assert_eq!(f[3].1, Value::Int(42));
    }

    #[test]
    fn a_schema_with_swapped_fields_decodes_wrong_values() {
        let m = Outer {
            x: 7,
            inner: Inner { a: 9, b: 1.5 },
            v: [2.5, -3.0],
            n: 42,
        };
        let bytes = encode(&m).expect("encode");
        let mut swapped = Outer::fields();
        swapped.swap(2, 3); // n before v: same sizes, so only the values betray it
        let Value::Record(f) = decode_with_schema(&bytes, &swapped).expect("decodes") else {
            panic!()
        };
        assert_ne!(f[2].1, Value::Int(42));
    }
}
