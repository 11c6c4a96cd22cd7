//! The pickle machine: the opcodes a PyTorch checkpoint uses, run over a stack and a memo
//! with every size bounded ([`MAX_DEPTH`], [`MAX_COPIED`]), building only the globals
//! [`allowed`] names.

use super::{Global, PickleError, StorageType, TensorRef, Value, MAX_COPIED, MAX_DEPTH};
use std::collections::HashMap;

/// Run the pickle in `data`.
pub(super) fn run(data: &[u8]) -> Result<Value, PickleError> {
    Machine { data, pos: 0, stack: Vec::new(), memo: HashMap::new(), copied: 0 }.run()
}

fn allowed(module: &str, name: &str) -> Option<Global> {
    match (module, name) {
        ("collections", "OrderedDict") => Some(Global::OrderedDict),
        ("torch._utils", "_rebuild_tensor_v2") => Some(Global::RebuildTensorV2),
        ("torch._utils", "_rebuild_parameter") => Some(Global::RebuildParameter),
        ("torch", storage) => StorageType::from_name(storage).map(Global::Storage),
        _ => None,
    }
}

enum Item {
    Mark,
    V(Value, Meta),
}

/// The nesting depth and node count of a value on the stack or in the memo, kept beside it
/// so that the limits below cost nothing to check.
#[derive(Clone, Copy, Debug, Default)]
struct Meta {
    depth: u32,
    nodes: u64,
}

struct Machine<'a> {
    data: &'a [u8],
    pos: usize,
    stack: Vec<Item>,
    memo: HashMap<u32, (Value, Meta)>,
    copied: u64,
}

impl<'a> Machine<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], PickleError> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or(PickleError::Truncated { at: self.data.len() })?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn u8(&mut self) -> Result<u8, PickleError> {
        Ok(self.take(1)?[0])
    }

    fn u16(&mut self) -> Result<u16, PickleError> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    fn u32(&mut self) -> Result<u32, PickleError> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self) -> Result<u64, PickleError> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    fn line(&mut self) -> Result<&'a str, PickleError> {
        let rest = &self.data[self.pos..];
        let n = rest.iter().position(|&b| b == b'\n').ok_or(PickleError::Truncated { at: self.data.len() })?;
        let s = std::str::from_utf8(&rest[..n]).map_err(|_| self.bad("a GLOBAL name is not UTF-8"))?;
        self.pos += n + 1;
        Ok(s)
    }

    fn bad(&self, reason: &str) -> PickleError {
        PickleError::Malformed { at: self.pos, reason: reason.to_string() }
    }

    /// A value with no children (a number, a string, an empty container).
    fn push(&mut self, v: Value) {
        self.stack.push(Item::V(v, Meta { depth: 0, nodes: 1 }));
    }

    fn push_with(&mut self, v: Value, m: Meta) {
        self.stack.push(Item::V(v, m));
    }

    /// A container made of values whose metas are `children`: one level deeper than the
    /// deepest, refused beyond [`MAX_DEPTH`].
    fn container(&self, children: impl IntoIterator<Item = Meta>) -> Result<Meta, PickleError> {
        let mut m = Meta { depth: 1, nodes: 1 };
        for c in children {
            m.depth = m.depth.max(c.depth + 1);
            m.nodes = m.nodes.saturating_add(c.nodes);
        }
        if m.depth > MAX_DEPTH {
            return Err(self.bad(&format!("containers nested deeper than {MAX_DEPTH} levels")));
        }
        Ok(m)
    }

    fn pop_m(&mut self) -> Result<(Value, Meta), PickleError> {
        match self.stack.pop() {
            Some(Item::V(v, m)) => Ok((v, m)),
            Some(Item::Mark) => Err(self.bad("a value was expected, found a MARK")),
            None => Err(self.bad("the stack is empty")),
        }
    }

    fn pop(&mut self) -> Result<Value, PickleError> {
        Ok(self.pop_m()?.0)
    }

    fn top_m(&mut self) -> Result<(&mut Value, &mut Meta), PickleError> {
        let at = self.pos;
        match self.stack.last_mut() {
            Some(Item::V(v, m)) => Ok((v, m)),
            _ => Err(PickleError::Malformed { at, reason: "a value was expected on the stack".into() }),
        }
    }

    fn top(&mut self) -> Result<&mut Value, PickleError> {
        Ok(self.top_m()?.0)
    }

    /// Everything above the topmost MARK, which is removed, and their metas' container meta.
    fn pop_mark(&mut self) -> Result<(Vec<Value>, Meta), PickleError> {
        let mut items = Vec::new();
        let mut metas = Vec::new();
        loop {
            match self.stack.pop() {
                Some(Item::Mark) => break,
                Some(Item::V(v, m)) => {
                    items.push(v);
                    metas.push(m);
                }
                None => return Err(self.bad("no MARK on the stack")),
            }
        }
        items.reverse();
        let m = self.container(metas)?;
        Ok((items, m))
    }

    /// Add `children` (their container meta `m`) into the container on top of the stack.
    fn grow_top(&mut self, m: Meta) -> Result<(), PickleError> {
        let bad = self.bad(&format!("containers nested deeper than {MAX_DEPTH} levels"));
        let (_, top) = self.top_m()?;
        top.depth = top.depth.max(m.depth);
        top.nodes = top.nodes.saturating_add(m.nodes - 1);
        if top.depth > MAX_DEPTH {
            return Err(bad);
        }
        Ok(())
    }

    fn str(&mut self, n: usize) -> Result<Value, PickleError> {
        let b = self.take(n)?;
        let s = std::str::from_utf8(b).map_err(|_| self.bad("a string is not UTF-8"))?;
        Ok(Value::Str(s.to_string()))
    }

    fn global(&mut self, module: &str, name: &str) -> Result<(), PickleError> {
        let g = allowed(module, name).ok_or_else(|| PickleError::Forbidden { global: format!("{module}.{name}") })?;
        self.push(Value::Global(g));
        Ok(())
    }

    fn set_items(&mut self, pairs: Vec<Value>, m: Meta) -> Result<(), PickleError> {
        if !pairs.len().is_multiple_of(2) {
            return Err(self.bad("SETITEMS with an odd number of values"));
        }
        self.grow_top(m)?;
        let at = self.pos;
        match self.top()? {
            Value::Dict(d) => {
                let mut it = pairs.into_iter();
                while let (Some(k), Some(v)) = (it.next(), it.next()) {
                    d.push((k, v));
                }
                Ok(())
            }
            _ => Err(PickleError::Malformed { at, reason: "SETITEM on something that is not a dict".into() }),
        }
    }

    fn reduce(&mut self, callable: Value, args: Value) -> Result<Value, PickleError> {
        let Value::Tuple(args) = args else { return Err(self.bad("REDUCE arguments are not a tuple")) };
        match callable {
            Value::Global(Global::OrderedDict) => Ok(Value::Dict(Vec::new())),
            Value::Global(Global::RebuildParameter) => {
                args.into_iter().next().ok_or_else(|| self.bad("_rebuild_parameter without data"))
            }
            Value::Global(Global::RebuildTensorV2) => self.rebuild_tensor(args),
            _ => Err(self.bad("REDUCE of something that is not an allowed callable")),
        }
    }

    fn rebuild_tensor(&self, args: Vec<Value>) -> Result<Value, PickleError> {
        // (storage, storage_offset, size, stride, requires_grad, backward_hooks[, metadata])
        let mut it = args.into_iter();
        let (Some(Value::Storage { storage, key, numel }), Some(Value::Int(offset)), Some(size), Some(stride)) =
            (it.next(), it.next(), it.next(), it.next())
        else {
            return Err(self.bad("_rebuild_tensor_v2 arguments are not (storage, offset, size, stride, …)"));
        };
        let dims = |v: Value| -> Option<Vec<usize>> {
            match v {
                Value::Tuple(t) => {
                    t.into_iter().map(|d| if let Value::Int(i) = d { usize::try_from(i).ok() } else { None }).collect()
                }
                _ => None,
            }
        };
        let shape = dims(size).ok_or_else(|| self.bad("tensor size is not a tuple of non-negative ints"))?;
        let stride = dims(stride).ok_or_else(|| self.bad("tensor stride is not a tuple of non-negative ints"))?;
        if shape.len() != stride.len() {
            return Err(self.bad("tensor size and stride differ in length"));
        }
        let offset = usize::try_from(offset).map_err(|_| self.bad("negative storage offset"))?;
        Ok(Value::Tensor(TensorRef { storage, key, storage_numel: numel, offset, shape, stride }))
    }

    fn persistent(&self, pid: Value) -> Result<Value, PickleError> {
        // ('storage', storage_type, key, location, numel)
        if let Value::Tuple(t) = pid {
            if let [Value::Str(tag), Value::Global(Global::Storage(storage)), Value::Str(key), _, Value::Int(numel)] =
                t.as_slice()
            {
                if tag == "storage" && *numel >= 0 {
                    return Ok(Value::Storage { storage: *storage, key: key.clone(), numel: *numel as usize });
                }
            }
        }
        Err(self.bad("a persistent id that is not ('storage', type, key, location, numel)"))
    }

    fn run(mut self) -> Result<Value, PickleError> {
        loop {
            let at = self.pos;
            let op = self.u8()?;
            match op {
                b'.' => return self.pop(), // STOP
                0x80 | 0x95 | b'(' | b'}' | b']' | b')' | b'N' | 0x88 | 0x89 => self.marker(op, at)?,
                b'K' | b'M' | b'J' | 0x8a | b'G' => self.number(op, at)?,
                b'X' | 0x8c | 0x8d | b'U' | b'T' | b'B' | b'C' => self.string(op, at)?,
                b'q' | b'r' | 0x94 | b'h' | b'j' => self.memo_op(op, at)?,
                b't' | 0x85..=0x87 | b's' | b'u' | b'a' | b'e' => self.container_op(op, at)?,
                b'c' | 0x93 | b'R' | b'b' | b'Q' => self.object(op, at)?,
                other => return Err(PickleError::UnknownOpcode { opcode: other, at }),
            }
        }
    }

    /// The opcodes of framing and of empty or constant values.
    fn marker(&mut self, op: u8, at: usize) -> Result<(), PickleError> {
        match op {
            0x80 => {
                self.u8()?; // PROTO n
            }
            0x95 => {
                self.u64()?; // FRAME length
            }
            b'(' => self.stack.push(Item::Mark),
            b'}' => self.push(Value::Dict(Vec::new())),
            b']' => self.push(Value::List(Vec::new())),
            b')' => self.push(Value::Tuple(Vec::new())),
            b'N' => self.push(Value::None),
            0x88 => self.push(Value::Bool(true)),
            0x89 => self.push(Value::Bool(false)),
            other => return Err(PickleError::UnknownOpcode { opcode: other, at }),
        }
        Ok(())
    }

    /// The integer and float opcodes.
    fn number(&mut self, op: u8, at: usize) -> Result<(), PickleError> {
        match op {
            b'K' => {
                let v = self.u8()? as i64;
                self.push(Value::Int(v))
            }
            b'M' => {
                let v = self.u16()? as i64;
                self.push(Value::Int(v))
            }
            b'J' => {
                let v = self.u32()? as i32 as i64;
                self.push(Value::Int(v))
            }
            0x8a => {
                // LONG1: little-endian two's complement of n bytes
                let n = self.u8()? as usize;
                let b = self.take(n)?;
                if n > 8 {
                    return Err(self.bad("an integer wider than 64 bits"));
                }
                let mut v: i64 = 0;
                for (i, &byte) in b.iter().enumerate() {
                    v |= (byte as i64) << (8 * i);
                }
                if n > 0 && n < 8 && b[n - 1] & 0x80 != 0 {
                    v -= 1i64 << (8 * n);
                }
                self.push(Value::Int(v))
            }
            b'G' => {
                let b = self.take(8)?;
                self.push(Value::Float(f64::from_be_bytes(b.try_into().expect("8 bytes"))))
            }
            other => return Err(PickleError::UnknownOpcode { opcode: other, at }),
        }
        Ok(())
    }

    /// The string and bytes opcodes.
    fn string(&mut self, op: u8, at: usize) -> Result<(), PickleError> {
        match op {
            b'X' => {
                let n = self.u32()? as usize;
                let v = self.str(n)?;
                self.push(v)
            }
            0x8c => {
                let n = self.u8()? as usize;
                let v = self.str(n)?;
                self.push(v)
            }
            0x8d => {
                let n = self.u64()? as usize;
                let v = self.str(n)?;
                self.push(v)
            }
            b'U' => {
                let n = self.u8()? as usize;
                let v = self.take(n)?.to_vec();
                self.push(Value::Bytes(v))
            }
            b'T' | b'B' => {
                let n = self.u32()? as usize;
                let v = self.take(n)?.to_vec();
                self.push(Value::Bytes(v))
            }
            b'C' => {
                let n = self.u8()? as usize;
                let v = self.take(n)?.to_vec();
                self.push(Value::Bytes(v))
            }
            other => return Err(PickleError::UnknownOpcode { opcode: other, at }),
        }
        Ok(())
    }

    /// The memo: PUT, MEMOIZE and GET.
    fn memo_op(&mut self, op: u8, at: usize) -> Result<(), PickleError> {
        match op {
            b'q' | b'r' | 0x94 => {
                let k = match op {
                    b'q' => self.u8()? as u32,
                    b'r' => self.u32()?,
                    _ => self.memo.len() as u32,
                };
                let (v, m) = self.top_m()?;
                let entry = (v.clone(), *m);
                self.memo.insert(k, entry);
            }
            b'h' | b'j' => {
                let k = if op == b'h' { self.u8()? as u32 } else { self.u32()? };
                let m = self.memo.get(&k).map(|e| e.1).ok_or_else(|| self.bad("BINGET of an unset memo entry"))?;
                self.copied = self.copied.saturating_add(m.nodes);
                if self.copied > MAX_COPIED {
                    return Err(self.bad(&format!("the memo is copied out more than {MAX_COPIED} values")));
                }
                let v = self.memo[&k].0.clone();
                self.push_with(v, m)
            }
            other => return Err(PickleError::UnknownOpcode { opcode: other, at }),
        }
        Ok(())
    }

    /// Tuples, dict items and list appends.
    fn container_op(&mut self, op: u8, at: usize) -> Result<(), PickleError> {
        match op {
            b't' => {
                let (items, m) = self.pop_mark()?;
                self.push_with(Value::Tuple(items), m)
            }
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                let mut items = Vec::with_capacity(n);
                let mut metas = Vec::with_capacity(n);
                for _ in 0..n {
                    let (v, m) = self.pop_m()?;
                    items.push(v);
                    metas.push(m);
                }
                items.reverse();
                let m = self.container(metas)?;
                self.push_with(Value::Tuple(items), m)
            }
            b's' => {
                let (v, mv) = self.pop_m()?;
                let (k, mk) = self.pop_m()?;
                let m = self.container([mk, mv])?;
                self.set_items(vec![k, v], m)?
            }
            b'u' => {
                let (items, m) = self.pop_mark()?;
                self.set_items(items, m)?
            }
            b'a' | b'e' => {
                let (items, m) = if op == b'a' {
                    let (v, mv) = self.pop_m()?;
                    (vec![v], self.container([mv])?)
                } else {
                    self.pop_mark()?
                };
                self.grow_top(m)?;
                match self.top()? {
                    Value::List(l) => l.extend(items),
                    _ => {
                        return Err(PickleError::Malformed {
                            at,
                            reason: "APPEND to something that is not a list".into(),
                        })
                    }
                }
            }
            other => return Err(PickleError::UnknownOpcode { opcode: other, at }),
        }
        Ok(())
    }

    /// Globals, calls, BUILD and persistent ids (the tensors' storages).
    fn object(&mut self, op: u8, at: usize) -> Result<(), PickleError> {
        match op {
            b'c' => {
                let module = self.line()?.to_string();
                let name = self.line()?.to_string();
                self.global(&module, &name)?
            }
            0x93 => {
                // STACK_GLOBAL
                let (Value::Str(name), Value::Str(module)) = (self.pop()?, self.pop()?) else {
                    return Err(self.bad("STACK_GLOBAL needs two strings"));
                };
                self.global(&module, &name)?
            }
            b'R' => {
                let args = self.pop()?;
                let callable = self.pop()?;
                let v = self.reduce(callable, args)?;
                self.push(v)
            }
            b'b' => {
                // BUILD: state for a dict (`_metadata` of a state_dict) or tensor; ignored
                self.pop()?;
                self.top()?;
            }
            b'Q' => {
                let pid = self.pop()?;
                let v = self.persistent(pid)?;
                self.push(v)
            }
            other => return Err(PickleError::UnknownOpcode { opcode: other, at }),
        }
        Ok(())
    }
}
