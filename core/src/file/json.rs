//! A JSON reader that allocates nothing: values are spans of the input, read on demand
//! (members by key, array items in order, numbers by `core`'s correctly rounded parser).
//! Nesting deeper than [`MAX_DEPTH`] is refused, so a crafted header cannot exhaust the
//! stack or hang the scan.

/// The deepest nesting of objects and arrays accepted.
pub const MAX_DEPTH: usize = 32;

/// What is wrong with a JSON text, and where (byte offset).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct JsonError {
    pub at: usize,
    pub reason: &'static str,
}

/// One JSON value: `text[start..end]` of the document.
#[derive(Clone, Copy, Debug)]
pub struct Value<'a> {
    text: &'a [u8],
    start: usize,
    end: usize,
}

fn err<T>(at: usize, reason: &'static str) -> Result<T, JsonError> {
    Err(JsonError { at, reason })
}

fn skip_ws(t: &[u8], mut i: usize) -> usize {
    while i < t.len() && matches!(t[i], b' ' | b'\t' | b'\n' | b'\r') {
        i += 1;
    }
    i
}

/// The end of the string starting at `t[i] == '"'` (one past the closing quote).
fn string_end(t: &[u8], i: usize) -> Result<usize, JsonError> {
    let mut j = i + 1;
    while j < t.len() {
        match t[j] {
            b'"' => return Ok(j + 1),
            b'\\' => j += 2,
            c if c < 0x20 => return err(j, "a control character inside a string"),
            _ => j += 1,
        }
    }
    err(i, "a string that does not end")
}

/// The end of the value starting at `t[i]` (no leading whitespace), nesting counted
/// iteratively.
fn value_end(t: &[u8], i: usize) -> Result<usize, JsonError> {
    if i >= t.len() {
        return err(i, "a value is missing");
    }
    match t[i] {
        b'"' => string_end(t, i),
        b'{' | b'[' => {
            let mut depth = 0usize;
            let mut j = i;
            while j < t.len() {
                match t[j] {
                    b'"' => {
                        j = string_end(t, j)?;
                        continue;
                    }
                    b'{' | b'[' => {
                        depth += 1;
                        if depth > MAX_DEPTH {
                            return err(j, "nested deeper than 32 levels");
                        }
                    }
                    b'}' | b']' => {
                        depth -= 1;
                        if depth == 0 {
                            return Ok(j + 1);
                        }
                    }
                    _ => {}
                }
                j += 1;
            }
            err(i, "an object or array that does not end")
        }
        b't' if t[i..].starts_with(b"true") => Ok(i + 4),
        b'f' if t[i..].starts_with(b"false") => Ok(i + 5),
        b'n' if t[i..].starts_with(b"null") => Ok(i + 4),
        b'-' | b'0'..=b'9' => {
            let mut j = i + 1;
            while j < t.len() && matches!(t[j], b'0'..=b'9' | b'.' | b'e' | b'E' | b'+' | b'-') {
                j += 1;
            }
            Ok(j)
        }
        _ => err(i, "not a JSON value"),
    }
}

impl<'a> Value<'a> {
    /// The document's top value (whitespace around it allowed, nothing else).
    pub fn parse(text: &'a [u8]) -> Result<Value<'a>, JsonError> {
        let start = skip_ws(text, 0);
        let end = value_end(text, start)?;
        if skip_ws(text, end) != text.len() {
            return err(end, "text after the value");
        }
        Ok(Value { text, start, end })
    }

    fn bytes(&self) -> &'a [u8] {
        &self.text[self.start..self.end]
    }

    /// The byte offset of this value in the document.
    pub fn offset(&self) -> usize {
        self.start
    }

    pub fn is_object(&self) -> bool {
        self.bytes().first() == Some(&b'{')
    }

    pub fn is_array(&self) -> bool {
        self.bytes().first() == Some(&b'[')
    }

    /// Each member of an object as (key, value), in order; `f` stops the walk with an error.
    pub fn members<E: From<JsonError>>(&self, mut f: impl FnMut(Str<'a>, Value<'a>) -> Result<(), E>) -> Result<(), E> {
        let t = self.text;
        if !self.is_object() {
            return Err(JsonError { at: self.start, reason: "an object is expected" }.into());
        }
        let mut i = skip_ws(t, self.start + 1);
        if t.get(i) == Some(&b'}') {
            return Ok(());
        }
        loop {
            if t.get(i) != Some(&b'"') {
                return Err(JsonError { at: i, reason: "a member name is expected" }.into());
            }
            let key_end = string_end(t, i)?;
            let key = Str { raw: &t[i + 1..key_end - 1], at: i };
            i = skip_ws(t, key_end);
            if t.get(i) != Some(&b':') {
                return Err(JsonError { at: i, reason: "':' is expected" }.into());
            }
            let vs = skip_ws(t, i + 1);
            let ve = value_end(t, vs)?;
            f(key, Value { text: t, start: vs, end: ve })?;
            i = skip_ws(t, ve);
            match t.get(i) {
                Some(b',') => i = skip_ws(t, i + 1),
                Some(b'}') => return Ok(()),
                _ => return Err(JsonError { at: i, reason: "',' or '}' is expected" }.into()),
            }
        }
    }

    /// The member `key` of an object (the last one, if repeated).
    pub fn get(&self, key: &str) -> Result<Option<Value<'a>>, JsonError> {
        let mut found = None;
        self.members(|k, v| {
            if k.is(key) {
                found = Some(v);
            }
            Ok::<(), JsonError>(())
        })?;
        Ok(found)
    }

    /// Each item of an array, in order.
    pub fn items<E: From<JsonError>>(&self, mut f: impl FnMut(Value<'a>) -> Result<(), E>) -> Result<(), E> {
        let t = self.text;
        if self.bytes().first() != Some(&b'[') {
            return Err(JsonError { at: self.start, reason: "an array is expected" }.into());
        }
        let mut i = skip_ws(t, self.start + 1);
        if t.get(i) == Some(&b']') {
            return Ok(());
        }
        loop {
            let ve = value_end(t, i)?;
            f(Value { text: t, start: i, end: ve })?;
            i = skip_ws(t, ve);
            match t.get(i) {
                Some(b',') => i = skip_ws(t, i + 1),
                Some(b']') => return Ok(()),
                _ => return Err(JsonError { at: i, reason: "',' or ']' is expected" }.into()),
            }
        }
    }

    /// A number, correctly rounded.
    pub fn f64(&self) -> Result<f64, JsonError> {
        let b = self.bytes();
        if !matches!(b.first(), Some(b'-' | b'0'..=b'9')) {
            return err(self.start, "a number is expected");
        }
        core::str::from_utf8(b)
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .ok_or(JsonError { at: self.start, reason: "not a number" })
    }

    /// A non-negative integer below 2⁵³.
    pub fn usize(&self) -> Result<usize, JsonError> {
        let v = self.f64()?;
        if (0.0..9_007_199_254_740_992.0).contains(&v) && v == (v as u64) as f64 {
            Ok(v as usize)
        } else {
            err(self.start, "a non-negative integer is expected")
        }
    }

    pub fn bool(&self) -> Result<bool, JsonError> {
        match self.bytes() {
            b"true" => Ok(true),
            b"false" => Ok(false),
            _ => err(self.start, "true or false is expected"),
        }
    }

    /// A string (escapes kept: see [`Str`]).
    pub fn str(&self) -> Result<Str<'a>, JsonError> {
        let b = self.bytes();
        if b.first() != Some(&b'"') {
            return err(self.start, "a string is expected");
        }
        Ok(Str { raw: &b[1..b.len() - 1], at: self.start })
    }
}

/// A JSON string's contents, escapes not yet resolved.
#[derive(Clone, Copy, Debug)]
pub struct Str<'a> {
    raw: &'a [u8],
    at: usize,
}

impl<'a> Str<'a> {
    /// The unescaped bytes, one at a time (`\uXXXX` as UTF-8; an unpaired surrogate as U+FFFD).
    pub fn chars(&self) -> impl Iterator<Item = Result<char, JsonError>> + 'a {
        let (raw, at) = (self.raw, self.at);
        let mut i = 0;
        core::iter::from_fn(move || {
            if i >= raw.len() {
                return None;
            }
            if raw[i] != b'\\' {
                // one UTF-8 character
                let len = match raw[i] {
                    0x00..=0x7f => 1,
                    0xc0..=0xdf => 2,
                    0xe0..=0xef => 3,
                    _ => 4,
                };
                let s = raw.get(i..i + len).and_then(|b| core::str::from_utf8(b).ok());
                i += len;
                return Some(s.and_then(|s| s.chars().next()).ok_or(JsonError { at, reason: "not UTF-8" }));
            }
            let e = raw.get(i + 1).copied();
            i += 2;
            Some(match e {
                Some(b'"') => Ok('"'),
                Some(b'\\') => Ok('\\'),
                Some(b'/') => Ok('/'),
                Some(b'b') => Ok('\u{8}'),
                Some(b'f') => Ok('\u{c}'),
                Some(b'n') => Ok('\n'),
                Some(b'r') => Ok('\r'),
                Some(b't') => Ok('\t'),
                Some(b'u') => {
                    let hex = |s: &[u8]| core::str::from_utf8(s).ok().and_then(|h| u32::from_str_radix(h, 16).ok());
                    let Some(hi) = raw.get(i..i + 4).and_then(hex) else {
                        return Some(err(at, "a bad \\u escape"));
                    };
                    i += 4;
                    let code = if (0xd800..0xdc00).contains(&hi) && raw.get(i..i + 2) == Some(b"\\u") {
                        match raw.get(i + 2..i + 6).and_then(hex) {
                            Some(lo) if (0xdc00..0xe000).contains(&lo) => {
                                i += 6;
                                0x10000 + ((hi - 0xd800) << 10) + (lo - 0xdc00)
                            }
                            _ => 0xfffd,
                        }
                    } else {
                        hi
                    };
                    Ok(char::from_u32(code).unwrap_or('\u{fffd}'))
                }
                _ => err(at, "a bad escape"),
            })
        })
    }

    /// Whether the unescaped string is `s`.
    pub fn is(&self, s: &str) -> bool {
        if !self.raw.contains(&b'\\') {
            return self.raw == s.as_bytes();
        }
        let mut want = s.chars();
        for c in self.chars() {
            match (c, want.next()) {
                (Ok(a), Some(b)) if a == b => {}
                _ => return false,
            }
        }
        want.next().is_none()
    }

    /// The unescaped string written into `buf`; its length in bytes.
    pub fn unescape_into(&self, buf: &mut [u8]) -> Result<usize, JsonError> {
        let mut n = 0;
        for c in self.chars() {
            let c = c?;
            let len = c.len_utf8();
            if n + len > buf.len() {
                return err(self.at, "the string is longer than its buffer");
            }
            c.encode_utf8(&mut buf[n..n + len]);
            n += len;
        }
        Ok(n)
    }

    /// Where the string starts in its document.
    pub fn offset(&self) -> usize {
        self.at
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn members_items_numbers_and_escapes() {
        let doc = br#" {"a": 1e-05, "b": [1, 2, 3], "c": {"d": "x\"y\u00e9\ud83d\ude00"}, "e": true} "#;
        let v = Value::parse(doc).unwrap();
        assert_eq!(v.get("a").unwrap().unwrap().f64().unwrap(), 1e-05);
        let mut items = [0usize; 3];
        let mut n = 0;
        v.get("b")
            .unwrap()
            .unwrap()
            .items(|x| {
                items[n] = x.usize()?;
                n += 1;
                Ok::<(), JsonError>(())
            })
            .unwrap();
        assert_eq!(items, [1, 2, 3]);
        let s = v.get("c").unwrap().unwrap().get("d").unwrap().unwrap().str().unwrap();
        assert!(s.is("x\"yé😀"));
        let mut buf = [0u8; 16];
        let len = s.unescape_into(&mut buf).unwrap();
        assert_eq!(&buf[..len], "x\"yé😀".as_bytes());
        assert!(v.get("e").unwrap().unwrap().bool().unwrap());
        assert!(v.get("zz").unwrap().is_none());
    }

    #[test]
    fn malformed_and_deep_documents_are_refused() {
        for bad in [&b"{"[..], b"{\"a\" 1}", b"[1, 2", b"\"abc", b"{\"a\": 1} x", b"nul", b"{\"a\": [1,]}"] {
            let r = Value::parse(bad).and_then(|v| {
                if v.is_object() {
                    v.members(|_, x| if x.is_array() { x.items(|_| Ok::<(), JsonError>(())) } else { Ok(()) })
                } else {
                    v.items(|_| Ok::<(), JsonError>(()))
                }
            });
            assert!(r.is_err(), "{:?}", core::str::from_utf8(bad));
        }
        let mut deep = [b'['; 40];
        deep[39] = b']';
        assert_eq!(Value::parse(&deep).unwrap_err().reason, "nested deeper than 32 levels");
    }
}
