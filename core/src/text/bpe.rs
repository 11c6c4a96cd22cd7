//! CLIP's byte-level BPE (open_clip's `SimpleTokenizer`): clean (a just-enough ftfy: curly
//! quotes uncurled, full-width forms and ligatures folded, control characters removed; HTML
//! entities unescaped; whitespace collapsed; lowercased), split by CLIP's pattern
//! (`'s|'t|'re|'ve|'m|'ll|'d|\p{L}+|\p{N}|[^\s\p{L}\p{N}]+`), bytes mapped to printable
//! characters, merges applied by rank with `</w>` ending each word, then
//! `<start_of_text> … <end_of_text>`. No allocation: the merges are the caller's text plus two
//! caller-owned indices.

use super::unicode_tables::{in_ranges, LETTERS, NUMBERS};
use crate::error::Error;
use core::cmp::Ordering;

/// The merges of CLIP's vocabulary (`bpe_simple_vocab_16e6.txt`: a header line, then this many).
pub const CLIP_MERGES: usize = 49152 - 256 - 2;
pub const START_OF_TEXT: u32 = 49406;
pub const END_OF_TEXT: u32 = 49407;
/// Bytes of one pre-token while it is merged.
const MAX_WORD: usize = 1024;

fn is_letter(c: char) -> bool {
    in_ranges(&LETTERS, c)
}

fn is_number(c: char) -> bool {
    in_ranges(&NUMBERS, c)
}

/// GPT-2's byte → printable character table: the printable Latin-1 bytes map to themselves,
/// the others to U+0100 onwards. Returns (character, vocabulary id of the character).
pub fn byte_char(b: u8) -> (char, u32) {
    let printable = |x: u32| (0x21..=0x7E).contains(&x) || (0xA1..=0xAC).contains(&x) || (0xAE..=0xFF).contains(&x);
    let b = b as u32;
    if printable(b) {
        // ids follow the printable ranges in order
        let id = if b <= 0x7E {
            b - 0x21
        } else if b <= 0xAC {
            94 + b - 0xA1
        } else {
            94 + 12 + b - 0xAE
        };
        (char::from_u32(b).unwrap_or('?'), id)
    } else {
        let n = (0..b).filter(|&x| !printable(x)).count() as u32;
        (char::from_u32(256 + n).unwrap_or('?'), 188 + n)
    }
}

fn merge_at(text: &str, offset: usize) -> &str {
    let rest = &text[offset..];
    let end = rest.find('\n').unwrap_or(rest.len());
    rest[..end].trim_end_matches('\r')
}

/// The merges with two indices: by pair (`"a b"`, for ranks) and by merged token (for ids).
pub struct Merges<'m> {
    text: &'m str,
    /// `(offset << 32) | rank`, sorted by the line `"a b"`.
    by_pair: &'m [u64],
    /// `(offset << 32) | rank`, sorted by the merged token `"ab"`, the highest rank last.
    by_token: &'m [u64],
}

fn joined_cmp(line: &str, token: &str) -> Ordering {
    line.bytes().filter(|&b| b != b' ').cmp(token.bytes())
}

impl<'m> Merges<'m> {
    /// Index the first [`CLIP_MERGES`] merges after the header line of `text`; each index
    /// buffer needs that many entries.
    pub fn new(text: &'m str, by_pair: &'m mut [u64], by_token: &'m mut [u64]) -> Result<Merges<'m>, Error> {
        let n = CLIP_MERGES;
        if by_pair.len() < n || by_token.len() < n {
            return Err(Error::BufferLength {
                what: "merge index",
                expected: n,
                found: by_pair.len().min(by_token.len()),
            });
        }
        let mut lines = text.split('\n');
        let header = lines.next().map_or(0, |h| h.len() + 1);
        let mut offset = header;
        let mut count = 0;
        for (rank, line) in lines.take(n).enumerate() {
            by_pair[rank] = ((offset as u64) << 32) | rank as u64;
            offset += line.len() + 1;
            count += 1;
        }
        if count < n {
            return Err(Error::Context { reason: "the BPE merges file has fewer merges than CLIP's vocabulary" });
        }
        by_token[..n].copy_from_slice(&by_pair[..n]);
        let by_pair = &mut by_pair[..n];
        by_pair.sort_unstable_by(|a, b| merge_at(text, (a >> 32) as usize).cmp(merge_at(text, (b >> 32) as usize)));
        let by_token = &mut by_token[..n];
        by_token.sort_unstable_by(|a, b| {
            let (x, y) = (merge_at(text, (a >> 32) as usize), merge_at(text, (b >> 32) as usize));
            x.bytes()
                .filter(|&c| c != b' ')
                .cmp(y.bytes().filter(|&c| c != b' '))
                .then((a & 0xffff_ffff).cmp(&(b & 0xffff_ffff)))
        });
        Ok(Merges { text, by_pair, by_token })
    }

    fn rank(&self, a: &str, b: &str) -> Option<u32> {
        let probe = |e: &u64| {
            let line = merge_at(self.text, (e >> 32) as usize);
            let (x, y) = line.split_once(' ').unwrap_or((line, ""));
            x.cmp(a).then(y.cmp(b))
        };
        self.by_pair.binary_search_by(probe).ok().map(|i| (self.by_pair[i] & 0xffff_ffff) as u32)
    }

    /// The vocabulary id of a merged token: 512 + the rank of the last merge producing it.
    fn token_id(&self, token: &str) -> Option<u32> {
        let upper = self
            .by_token
            .partition_point(|e| joined_cmp(merge_at(self.text, (e >> 32) as usize), token) != Ordering::Greater);
        if upper == 0 {
            return None;
        }
        let e = self.by_token[upper - 1];
        (joined_cmp(merge_at(self.text, (e >> 32) as usize), token) == Ordering::Equal)
            .then(|| 512 + (e & 0xffff_ffff) as u32)
    }
}

/// What [`Bpe::encode`] produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BpeEncoded {
    /// Ids written, both special tokens included.
    pub len: usize,
    pub truncated: bool,
}

pub struct Bpe<'m> {
    pub merges: Merges<'m>,
}

fn ascii_lower_fold(c: char) -> char {
    match c {
        '\u{2018}' | '\u{2019}' | '\u{201A}' | '\u{201B}' | '\u{2032}' => '\'',
        '\u{201C}' | '\u{201D}' | '\u{201E}' | '\u{201F}' | '\u{2033}' => '"',
        '\u{FF01}'..='\u{FF5E}' => char::from_u32(c as u32 - 0xFF01 + 0x21).unwrap_or(c),
        '\u{3000}' => ' ',
        _ => c,
    }
}

fn ligature(c: char) -> Option<&'static str> {
    Some(match c {
        '\u{FB00}' => "ff",
        '\u{FB01}' => "fi",
        '\u{FB02}' => "fl",
        '\u{FB03}' => "ffi",
        '\u{FB04}' => "ffl",
        '\u{FB05}' | '\u{FB06}' => "st",
        _ => return None,
    })
}

/// `&name;` and `&#N;` / `&#xH;` at the start of `s`: the character and the length consumed.
fn html_entity(s: &str) -> Option<(char, usize)> {
    // a byte search: `;` is ASCII, so its index is a character boundary even when the 12
    // bytes looked at end inside a character (`& roll, café`)
    let end = s.bytes().take(12).position(|b| b == b';')?;
    let body = &s[1..end];
    let c = match body {
        "amp" => '&',
        "lt" => '<',
        "gt" => '>',
        "quot" => '"',
        "apos" => '\'',
        "nbsp" => '\u{A0}',
        _ => {
            let n = if let Some(h) = body.strip_prefix("#x").or_else(|| body.strip_prefix("#X")) {
                u32::from_str_radix(h, 16).ok()?
            } else {
                body.strip_prefix('#')?.parse().ok()?
            };
            char::from_u32(n)?
        }
    };
    Some((c, end + 1))
}

struct Out<'a> {
    ids: &'a mut [u32],
    len: usize,
    truncated: bool,
}

impl Out<'_> {
    fn push(&mut self, id: u32) {
        if self.len + 1 < self.ids.len() {
            self.ids[self.len] = id;
            self.len += 1;
        } else {
            self.truncated = true;
        }
    }
}

impl<'m> Bpe<'m> {
    pub fn new(merges: Merges<'m>) -> Bpe<'m> {
        Bpe { merges }
    }

    /// `<start_of_text>` + the tokens of `text` + `<end_of_text>` into `ids` (at most
    /// `ids.len()`, e.g. CLIP's 77; the tail is dropped and reported).
    pub fn encode(&self, text: &str, ids: &mut [u32]) -> Result<BpeEncoded, Error> {
        if ids.len() < 2 {
            return Err(Error::BufferLength { what: "token ids", expected: 2, found: ids.len() });
        }
        ids[0] = START_OF_TEXT;
        let mut out = Out { ids, len: 1, truncated: false };
        // clean into a pre-token at a time: the text is walked once, char by char
        let mut word: heapless::String<MAX_WORD> = heapless::String::new();
        let mut kind = 0u8; // 0 none, 1 letters, 2 other symbols
        let mut chars = CleanChars::new(text);
        while let Some(c) = chars.next() {
            if c.is_whitespace() {
                self.flush(&mut word, &mut out)?;
                kind = 0;
                continue;
            }
            if c == '\'' && kind != 2 {
                // contractions come first in CLIP's pattern (but not inside a run of symbols)
                let rest = chars.peek_str();
                let len = ["s", "t", "re", "ve", "m", "ll", "d"]
                    .iter()
                    .find(|s| rest.get(..s.len()).is_some_and(|p| p.eq_ignore_ascii_case(s)))
                    .map(|s| s.len());
                if let Some(n) = len {
                    self.flush(&mut word, &mut out)?;
                    let _ = word.push('\'');
                    for _ in 0..n {
                        if let Some(x) = chars.next() {
                            let _ = word.push(x);
                        }
                    }
                    self.flush(&mut word, &mut out)?;
                    kind = 0;
                    continue;
                }
            }
            let k = if is_letter(c) {
                1
            } else if is_number(c) {
                3
            } else {
                2
            };
            if k != kind || k == 3 {
                self.flush(&mut word, &mut out)?;
            }
            if word.push(c).is_err() {
                return Err(Error::Request { field: "text", reason: "a word longer than 1024 bytes" });
            }
            kind = if k == 3 { 0 } else { k };
        }
        self.flush(&mut word, &mut out)?;
        let len = out.len;
        let truncated = out.truncated;
        ids[len] = END_OF_TEXT;
        Ok(BpeEncoded { len: len + 1, truncated })
    }

    /// BPE one pre-token and emit its ids.
    fn flush(&self, word: &mut heapless::String<MAX_WORD>, out: &mut Out) -> Result<(), Error> {
        if word.is_empty() {
            return Ok(());
        }
        // the word as byte characters; symbols are byte ranges of `chars`
        let mut chars: heapless::String<{ 2 * MAX_WORD + 4 }> = heapless::String::new();
        let mut symbols: heapless::Vec<(usize, usize), MAX_WORD> = heapless::Vec::new();
        for b in word.bytes() {
            let start = chars.len();
            let _ = chars.push(byte_char(b).0);
            let _ = symbols.push((start, chars.len()));
        }
        let _ = chars.push_str("</w>");
        if let Some(last) = symbols.last_mut() {
            last.1 = chars.len();
        }
        word.clear();
        loop {
            let mut best: Option<(u32, usize)> = None;
            for i in 0..symbols.len().saturating_sub(1) {
                let (a, b) = (&chars[symbols[i].0..symbols[i].1], &chars[symbols[i + 1].0..symbols[i + 1].1]);
                if let Some(r) = self.merges.rank(a, b) {
                    if best.is_none_or(|(br, _)| r < br) {
                        best = Some((r, i));
                    }
                }
            }
            let Some((rank, _)) = best else { break };
            // merge every occurrence of that pair, left to right
            let mut i = 0;
            let mut merged: heapless::Vec<(usize, usize), MAX_WORD> = heapless::Vec::new();
            while i < symbols.len() {
                if i + 1 < symbols.len() {
                    let (a, b) = (&chars[symbols[i].0..symbols[i].1], &chars[symbols[i + 1].0..symbols[i + 1].1]);
                    if self.merges.rank(a, b) == Some(rank) {
                        let _ = merged.push((symbols[i].0, symbols[i + 1].1));
                        i += 2;
                        continue;
                    }
                }
                let _ = merged.push(symbols[i]);
                i += 1;
            }
            symbols = merged;
            if symbols.len() == 1 {
                break;
            }
        }
        for &(s, e) in &symbols {
            let tok = &chars[s..e];
            let id = self.id_of(tok).ok_or(Error::Context { reason: "a BPE symbol outside CLIP's vocabulary" })?;
            out.push(id);
        }
        Ok(())
    }

    fn id_of(&self, tok: &str) -> Option<u32> {
        let mut it = tok.chars();
        if let Some(c) = it.next() {
            let rest = it.as_str();
            if rest.is_empty() || rest == "</w>" {
                // a single byte character, with or without </w>
                for b in 0..=255u8 {
                    let (bc, id) = byte_char(b);
                    if bc == c {
                        return Some(if rest.is_empty() { id } else { id + 256 });
                    }
                }
            }
        }
        self.merges.token_id(tok)
    }
}

/// The cleaned characters of a text: HTML entities unescaped, quotes uncurled, full-width and
/// ligatures folded, control characters dropped, lowercased.
struct CleanChars<'t> {
    rest: &'t str,
    queue: heapless::Vec<char, 8>,
}

impl<'t> CleanChars<'t> {
    fn new(text: &'t str) -> Self {
        CleanChars { rest: text, queue: heapless::Vec::new() }
    }

    /// What follows, uncleaned (enough for the contraction check, which is ASCII).
    fn peek_str(&self) -> &'t str {
        self.rest
    }

    fn next(&mut self) -> Option<char> {
        loop {
            if !self.queue.is_empty() {
                return Some(self.queue.remove(0));
            }
            let c = self.rest.chars().next()?;
            let mut c_len = c.len_utf8();
            let mut c = c;
            if c == '&' {
                if let Some((e, n)) = html_entity(self.rest) {
                    c = e;
                    c_len = n;
                }
            }
            self.rest = &self.rest[c_len..];
            if (c.is_control() && !matches!(c, '\t' | '\n' | '\r')) || c == '\u{FEFF}' {
                continue;
            }
            if let Some(l) = ligature(c) {
                for x in l.chars() {
                    let _ = self.queue.push(x);
                }
                continue;
            }
            for l in ascii_lower_fold(c).to_lowercase() {
                let _ = self.queue.push(l);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entities_next_to_non_ascii_text_do_not_split_a_character() {
        // an ordinary prompt once panicked here: the 12-byte window ended inside `é`
        assert_eq!(html_entity("& roll, café style"), None);
        assert_eq!(html_entity("&é;"), None);
        assert_eq!(html_entity("&amp; more"), Some(('&', 5)));
        assert_eq!(html_entity("&#xe9;"), Some(('é', 6)));
        assert_eq!(html_entity("&#233;x"), Some(('é', 6)));
    }

    #[test]
    fn byte_table_is_gpt2s() {
        // bytes_to_unicode(): '!' is first (id 0), 'a' is 64, byte 0 maps to U+0100 (id 188)
        assert_eq!(byte_char(b'!'), ('!', 0));
        assert_eq!(byte_char(b'a'), ('a', 64));
        assert_eq!(byte_char(0), ('\u{100}', 188));
        assert_eq!(byte_char(b' '), ('\u{120}', 188 + 32));
        assert_eq!(byte_char(0xFF), ('\u{FF}', 187));
    }
}
