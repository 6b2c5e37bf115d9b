//! A message's fields as data, derived from its one declaration ([`message!`]):
//! their names and types in declaration order, the ros2msg schema text the MCAP
//! log carries ([`Ros2Message::schema`]), and the byte layout the agent contract
//! publishes ([`Layout`]: offsets and sizes from the `#[repr(C)]` struct itself).
//! Nothing here knows MCAP or CDR: the recorder writes what this describes.

use serde::Serialize;

/// A primitive or nested field type of a ros2msg schema.
#[derive(Debug, Clone, Copy)]
pub enum FieldType {
    U8,
    U32,
    U64,
    F64,
    /// A fixed-size array.
    Array(&'static FieldType, usize),
    /// A nested message (its full ros2 name, its fields).
    Nested(&'static str, fn() -> Vec<Field>),
}

/// A nested message type: its ros2 name and its field list.
type NestedType = (&'static str, fn() -> Vec<Field>);

/// One logged field: name and type, in declaration (= serialisation) order.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    pub name: &'static str,
    pub ty: FieldType,
}

impl FieldType {
    pub fn ros_name(&self) -> String {
        match self {
            FieldType::U8 => "uint8".into(),
            FieldType::U32 => "uint32".into(),
            FieldType::U64 => "uint64".into(),
            FieldType::F64 => "float64".into(),
            FieldType::Array(t, n) => format!("{}[{n}]", t.ros_name()),
            FieldType::Nested(name, _) => name.to_string(),
        }
    }
}

/// A message that can be logged: its ros2 type name (`pkg/msg/Name`) and fields.
pub trait Ros2Message: Serialize {
    const TYPE_NAME: &'static str;
    fn fields() -> Vec<Field>;

    /// The ros2msg schema text, with nested types appended after `===` separators
    /// as MCAP's ros2msg profile expects.
    fn schema() -> String {
        let mut out = lines(&Self::fields());
        let mut nested: Vec<NestedType> = Vec::new();
        collect_nested(&Self::fields(), &mut nested);
        for (name, fields) in nested {
            out.push_str(&format!(
                "{}\nMSG: {name}\n{}",
                "=".repeat(80),
                lines(&fields())
            ));
        }
        out
    }
}

fn lines(fields: &[Field]) -> String {
    fields
        .iter()
        .map(|f| format!("{} {}\n", f.ty.ros_name(), f.name))
        .collect()
}

fn collect_nested(fields: &[Field], out: &mut Vec<NestedType>) {
    for f in fields {
        let mut t = f.ty;
        while let FieldType::Array(inner, _) = t {
            t = *inner;
        }
        if let FieldType::Nested(name, sub) = t {
            if !out.iter().any(|(n, _)| *n == name) {
                out.push((name, sub));
                collect_nested(&sub(), out);
            }
        }
    }
}

/// One field of a layout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FieldLayout {
    pub name: &'static str,
    /// As written in Rust: `u32`, `f64`, `[u8; 6]`, `Header`, `[AppliedRef; 16]`.
    pub ty: String,
    pub offset: usize,
    pub size: usize,
}

/// One message layout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Layout {
    /// The Rust type.
    pub rust: &'static str,
    /// The iceoryx2 type name a peer must announce (matched with size and alignment).
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    pub fields: Vec<FieldLayout>,
}

/// What can be a field of a bus message: a primitive, an array, or a nested
/// message declared with [`message!`].
pub trait FieldKind {
    /// Its type in the log's schema.
    const TY: FieldType;
    /// Its name as written in Rust.
    fn rust_name() -> String;
    /// The layouts of the messages it is made of, nested ones first, each once.
    fn layouts_into(_out: &mut Vec<Layout>) {}
}

macro_rules! primitive {
    ($($t:ty => $ty:ident),*) => {$(
        impl FieldKind for $t {
            const TY: FieldType = FieldType::$ty;
            fn rust_name() -> String {
                stringify!($t).into()
            }
        }
    )*};
}
primitive!(u8 => U8, u32 => U32, u64 => U64, f64 => F64);

impl<T: FieldKind, const N: usize> FieldKind for [T; N] {
    const TY: FieldType = FieldType::Array(&T::TY, N);
    fn rust_name() -> String {
        format!("[{}; {N}]", T::rust_name())
    }
    fn layouts_into(out: &mut Vec<Layout>) {
        T::layouts_into(out)
    }
}

/// A message laid out for shared memory: its layout, from its declaration.
pub trait Described {
    /// The iceoryx2 type name (`bess_hil::…`).
    const IPC_TYPE_NAME: &'static str;
    fn layout() -> Layout;
}

/// Declares a bus message once: the `#[repr(C)]` shared-memory struct (with its
/// iceoryx2 type name and serde), its logged fields and schema ([`Ros2Message`];
/// fields named `_…` are reserved padding, in the layout but not logged), its
/// layout ([`Described`]) and its use as a nested field ([`FieldKind`]).
///
/// ```ignore
/// message! { "bess_hil::Example", "bess_hil/msg/Example",
///     /// What it is.
///     pub struct ExampleMsg {
///         pub header: Header,
///         pub value: f64,
///     }
/// }
/// ```
#[macro_export]
macro_rules! message {
    ($ipc:literal, $ros:literal,
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $f:ident : $t:ty ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(
            Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize,
            serde::Deserialize,
        )]
        #[repr(C)]
        #[type_name($ipc)]
        pub struct $name {
            $( $(#[$fmeta])* pub $f : $t ),*
        }

        impl $crate::fields::Ros2Message for $name {
            const TYPE_NAME: &'static str = $ros;
            fn fields() -> Vec<$crate::fields::Field> {
                [$($crate::fields::Field {
                    name: stringify!($f),
                    ty: <$t as $crate::fields::FieldKind>::TY,
                }),*]
                .into_iter()
                .filter(|f| !f.name.starts_with('_'))
                .collect()
            }
        }

        impl $crate::fields::Described for $name {
            const IPC_TYPE_NAME: &'static str = $ipc;
            fn layout() -> $crate::fields::Layout {
                $crate::fields::Layout {
                    rust: stringify!($name),
                    type_name: $ipc,
                    size: std::mem::size_of::<$name>(),
                    align: std::mem::align_of::<$name>(),
                    fields: vec![$($crate::fields::FieldLayout {
                        name: stringify!($f),
                        ty: <$t as $crate::fields::FieldKind>::rust_name(),
                        offset: std::mem::offset_of!($name, $f),
                        size: std::mem::size_of::<$t>(),
                    }),*],
                }
            }
        }

        impl $crate::fields::FieldKind for $name {
            const TY: $crate::fields::FieldType = $crate::fields::FieldType::Nested(
                $ros,
                <$name as $crate::fields::Ros2Message>::fields,
            );
            fn rust_name() -> String {
                stringify!($name).into()
            }
            fn layouts_into(out: &mut Vec<$crate::fields::Layout>) {
                $(<$t as $crate::fields::FieldKind>::layouts_into(out);)*
                let me = <$name as $crate::fields::Described>::layout();
                if !out.iter().any(|l| l.type_name == me.type_name) {
                    out.push(me);
                }
            }
        }
    };
}
