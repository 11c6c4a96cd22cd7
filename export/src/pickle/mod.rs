//! A "just enough" pickle reader for `torch.save` state_dicts. It executes nothing: the only
//! callables it knows are the handful a state_dict needs (`collections.OrderedDict`, torch's
//! tensor and parameter rebuild functions, the storage types), and it refuses any other
//! global by name before anything could be called.

mod machine;

use std::fmt;

/// Element types of torch storages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StorageType {
    Float,
    Half,
    BFloat16,
    Double,
    Long,
    Int,
    Short,
    Char,
    Byte,
    Bool,
}

impl StorageType {
    fn from_name(name: &str) -> Option<StorageType> {
        Some(match name {
            "FloatStorage" => StorageType::Float,
            "HalfStorage" => StorageType::Half,
            "BFloat16Storage" => StorageType::BFloat16,
            "DoubleStorage" => StorageType::Double,
            "LongStorage" => StorageType::Long,
            "IntStorage" => StorageType::Int,
            "ShortStorage" => StorageType::Short,
            "CharStorage" => StorageType::Char,
            "ByteStorage" => StorageType::Byte,
            "BoolStorage" => StorageType::Bool,
            _ => return None,
        })
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            StorageType::Double | StorageType::Long => 8,
            StorageType::Float | StorageType::Int => 4,
            StorageType::Half | StorageType::BFloat16 | StorageType::Short => 2,
            StorageType::Char | StorageType::Byte | StorageType::Bool => 1,
        }
    }

    /// The dtype name as PyTorch prints it.
    pub fn dtype(self) -> &'static str {
        match self {
            StorageType::Float => "float32",
            StorageType::Half => "float16",
            StorageType::BFloat16 => "bfloat16",
            StorageType::Double => "float64",
            StorageType::Long => "int64",
            StorageType::Int => "int32",
            StorageType::Short => "int16",
            StorageType::Char => "int8",
            StorageType::Byte => "uint8",
            StorageType::Bool => "bool",
        }
    }
}

/// A tensor as the pickle describes it: a view into a storage record of the archive.
#[derive(Clone, Debug, PartialEq)]
pub struct TensorRef {
    pub storage: StorageType,
    /// The archive record `data/{key}` holding the storage.
    pub key: String,
    /// Elements in the storage.
    pub storage_numel: usize,
    /// Offset and strides in elements.
    pub offset: usize,
    pub shape: Vec<usize>,
    pub stride: Vec<usize>,
}

/// The callables the reader accepts.
#[derive(Clone, Debug, PartialEq)]
pub enum Global {
    OrderedDict,
    RebuildTensorV2,
    RebuildParameter,
    Storage(StorageType),
}

#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    Tuple(Vec<Value>),
    List(Vec<Value>),
    Dict(Vec<(Value, Value)>),
    Global(Global),
    Storage { storage: StorageType, key: String, numel: usize },
    Tensor(TensorRef),
}

#[derive(Debug, Clone, PartialEq)]
pub enum PickleError {
    /// The data ends before STOP or inside an opcode's argument.
    Truncated {
        at: usize,
    },
    UnknownOpcode {
        opcode: u8,
        at: usize,
    },
    /// A global outside the allow-list: never imported, never called.
    Forbidden {
        global: String,
    },
    /// An opcode met a stack it cannot work on (a malformed or hostile pickle).
    Malformed {
        at: usize,
        reason: String,
    },
}

impl fmt::Display for PickleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PickleError::Truncated { at } => write!(f, "the pickle is cut short at byte {at}"),
            PickleError::UnknownOpcode { opcode, at } => write!(f, "unknown pickle opcode 0x{opcode:02x} at byte {at}"),
            PickleError::Forbidden { global } => write!(
                f,
                "the pickle asks for `{global}`, which is refused: a state_dict needs only \
                 collections.OrderedDict, torch._utils._rebuild_tensor_v2 / _rebuild_parameter and torch storage types"
            ),
            PickleError::Malformed { at, reason } => write!(f, "malformed pickle at byte {at}: {reason}"),
        }
    }
}

impl std::error::Error for PickleError {}

/// The deepest nesting of tuples, lists and dicts accepted (a state_dict needs about 5): a
/// 1 MB pickle of nested tuples once overflowed the stack when the value was dropped.
pub const MAX_DEPTH: u32 = 64;
/// The most values the memo may copy out in all (`BINGET`; a state_dict copies thousands): a
/// few hundred bytes that copy a list into itself over and over once asked for gigabytes.
pub const MAX_COPIED: u64 = 1_000_000;

/// Run the pickle in `data` and return the object it builds.
pub fn load(data: &[u8]) -> Result<Value, PickleError> {
    machine::run(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn malformed(data: &[u8]) -> String {
        match load(data) {
            Err(PickleError::Malformed { reason, .. }) => reason,
            other => panic!("expected a malformed-pickle error, got {other:?}"),
        }
    }

    /// A 1 MB pickle of nested tuples once overflowed the stack (dropping the value recursed);
    /// nested dicts and lists likewise: refused at 64 levels, at once.
    #[test]
    fn deep_nesting_is_refused_not_overflowed() {
        let mut tuples = b"\x80\x02)".to_vec();
        tuples.extend(std::iter::repeat_n(0x85u8, 1_000_000));
        tuples.push(b'.');
        assert_eq!(malformed(&tuples), "containers nested deeper than 64 levels");
        let mut dicts = b"\x80\x02".to_vec();
        for _ in 0..100 {
            dicts.extend_from_slice(b"}K\x01");
        }
        dicts.push(b'}');
        dicts.extend(std::iter::repeat_n(b's', 100));
        dicts.push(b'.');
        assert_eq!(malformed(&dicts), "containers nested deeper than 64 levels");
        let mut lists = b"\x80\x02".to_vec();
        lists.extend(std::iter::repeat_n(b']', 100));
        lists.extend(std::iter::repeat_n(b'a', 99));
        lists.push(b'.');
        assert_eq!(malformed(&lists), "containers nested deeper than 64 levels");
        // 64 levels are fine
        let mut ok = b"\x80\x02)".to_vec();
        ok.extend(std::iter::repeat_n(0x85u8, 63));
        ok.push(b'.');
        assert!(load(&ok).is_ok());
    }

    /// A few hundred bytes that double a memo entry each round (a tuple of two copies of
    /// itself) once asked for gigabytes: refused past a million copied values.
    #[test]
    fn memo_copy_bombs_are_refused() {
        let mut bomb = b"\x80\x02]q\x00".to_vec();
        for _ in 0..40 {
            // BINGET 0 twice, TUPLE2, BINPUT 0: memo 0 becomes (m, m)
            bomb.extend_from_slice(b"h\x00h\x00\x86q\x00");
        }
        bomb.push(b'.');
        assert!(bomb.len() < 400);
        let started = std::time::Instant::now();
        assert_eq!(malformed(&bomb), "the memo is copied out more than 1000000 values");
        assert!(started.elapsed().as_secs_f64() < 10.0, "{:?}", started.elapsed());
    }

    // pickle.dumps({'a': 1, 'b': [2.5, 'x'], 'c': (-3, 70000)}, protocol=2)
    const PLAIN: &[u8] = b"\x80\x02}q\x00(X\x01\x00\x00\x00aq\x01K\x01X\x01\x00\x00\x00bq\x02]q\x03(G@\x04\x00\x00\x00\x00\x00\x00X\x01\x00\x00\x00xq\x04eX\x01\x00\x00\x00cq\x05J\xfd\xff\xff\xffJp\x11\x01\x00\x86q\x06u.";

    #[test]
    fn reads_plain_data() {
        let v = load(PLAIN).unwrap();
        let Value::Dict(d) = v else { panic!("{v:?}") };
        assert_eq!(d[0], (Value::Str("a".into()), Value::Int(1)));
        assert_eq!(d[1].1, Value::List(vec![Value::Float(2.5), Value::Str("x".into())]));
        assert_eq!(d[2].1, Value::Tuple(vec![Value::Int(-3), Value::Int(70000)]));
    }

    #[test]
    fn refuses_globals_by_name_before_calling_anything() {
        // pickle.dumps of an object whose __reduce__ is (os.system, ('touch /tmp/x',))
        let evil = b"\x80\x02cposix\nsystem\nq\x00X\x0c\x00\x00\x00touch /tmp/xq\x01\x85q\x02Rq\x03.";
        let e = load(evil).unwrap_err();
        assert!(matches!(&e, PickleError::Forbidden { global } if global == "posix.system"), "{e}");
    }

    #[test]
    fn cut_short_and_unknown_opcodes_are_errors() {
        for cut in [0, 1, 5, PLAIN.len() / 2, PLAIN.len() - 1] {
            assert!(matches!(load(&PLAIN[..cut]), Err(PickleError::Truncated { .. })), "cut at {cut}");
        }
        assert_eq!(load(b"\x80\x02\xff."), Err(PickleError::UnknownOpcode { opcode: 0xff, at: 2 }));
        assert!(matches!(load(b"\x80\x02s."), Err(PickleError::Malformed { .. })));
    }
}
