//! BERT-uncased WordPiece tokenisation, as the `tokenizer.json` of all-MiniLM-L6-v2 does it:
//! BertNormalizer (clean text, pad CJK ideographs, strip accents, lowercase), BertPreTokenizer
//! (split on whitespace and punctuation), greedy longest-match WordPiece with `##`
//! continuations and `[UNK]` for words that do not split or exceed 100 characters, then
//! `[CLS] … [SEP]`. No allocation: the vocabulary is the caller's `vocab.txt` text plus a
//! caller-owned index.

use super::unicode_tables::{in_ranges, FORMAT, MARKS, PUNCTUATION, STRIP_ACCENTS};
use crate::error::Error;

const MAX_WORD_CHARS: usize = 100;
/// Bytes of one word while it is split (100 chars of up to 4 bytes, plus `##`).
const WORD_BYTES: usize = 4 * MAX_WORD_CHARS + 2;

/// ASCII punctuation or Unicode category P*, as BERT's `_is_punctuation`.
pub fn is_punctuation(c: char) -> bool {
    let cp = c as u32;
    (33..=47).contains(&cp)
        || (58..=64).contains(&cp)
        || (91..=96).contains(&cp)
        || (123..=126).contains(&cp)
        || in_ranges(&PUNCTUATION, c)
}

fn is_cjk(c: char) -> bool {
    matches!(c as u32, 0x4E00..=0x9FFF | 0x3400..=0x4DBF | 0x20000..=0x2A6DF | 0x2A700..=0x2B73F | 0x2B740..=0x2B81F | 0x2B820..=0x2CEAF | 0xF900..=0xFAFF | 0x2F800..=0x2FA1F)
}

fn strip_accent(c: char) -> Option<char> {
    if in_ranges(&MARKS, c) {
        return None;
    }
    match STRIP_ACCENTS.binary_search_by_key(&(c as u32), |&(a, _)| a) {
        Ok(i) => char::from_u32(STRIP_ACCENTS[i].1),
        Err(_) => Some(c),
    }
}

/// A `vocab.txt` (one token per line, the line number is the id) with a sorted index.
pub struct Vocab<'v> {
    text: &'v str,
    /// `(byte offset << 32) | id`, sorted by the token at the offset.
    index: &'v [u64],
    pub unk: u32,
    pub cls: u32,
    pub sep: u32,
    pub pad: u32,
}

fn token_at(text: &str, offset: usize) -> &str {
    let rest = &text[offset..];
    let end = rest.find('\n').unwrap_or(rest.len());
    rest[..end].trim_end_matches('\r')
}

impl<'v> Vocab<'v> {
    /// Lines of `text`: the index buffer needs this many entries.
    pub fn size(text: &str) -> usize {
        text.lines().count()
    }

    /// Index `text` into `index` (at least [`Vocab::size`] long); fails if a special token is missing.
    pub fn new(text: &'v str, index: &'v mut [u64]) -> Result<Vocab<'v>, Error> {
        let n = Vocab::size(text);
        if n == 0 {
            return Err(Error::Vocabulary { reason: "is empty: a WordPiece vocabulary has one token a line" });
        }
        if text.len() >= u32::MAX as usize {
            return Err(Error::Vocabulary { reason: "is 4 GB or more; its offsets are 32-bit" });
        }
        if index.len() < n {
            return Err(Error::BufferLength { what: "vocabulary index", expected: n, found: index.len() });
        }
        let mut offset = 0usize;
        for (id, line) in text.split('\n').take(n).enumerate() {
            index[id] = ((offset as u64) << 32) | id as u64;
            offset += line.len() + 1;
        }
        let index = &mut index[..n];
        index.sort_unstable_by(|a, b| token_at(text, (a >> 32) as usize).cmp(token_at(text, (b >> 32) as usize)));
        let mut v = Vocab { text, index, unk: 0, cls: 0, sep: 0, pad: 0 };
        let special = |v: &Vocab, t: &str| {
            v.id(t).ok_or(Error::Context { reason: "the vocabulary lacks [UNK], [CLS], [SEP] or [PAD]" })
        };
        v.unk = special(&v, "[UNK]")?;
        v.cls = special(&v, "[CLS]")?;
        v.sep = special(&v, "[SEP]")?;
        v.pad = special(&v, "[PAD]")?;
        Ok(v)
    }

    pub fn id(&self, token: &str) -> Option<u32> {
        self.index
            .binary_search_by(|e| token_at(self.text, (e >> 32) as usize).cmp(token))
            .ok()
            .map(|i| (self.index[i] & 0xffff_ffff) as u32)
    }
}

/// What [`WordPiece::encode`] produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Encoded {
    /// Ids written, `[CLS]` and `[SEP]` included.
    pub len: usize,
    /// The text had more tokens than fit: the tail was dropped (`[SEP]` still ends the ids).
    pub truncated: bool,
}

pub struct WordPiece<'v> {
    pub vocab: Vocab<'v>,
}

struct Sink<'a, 'v> {
    vocab: &'a Vocab<'v>,
    out: &'a mut [u32],
    len: usize,
    truncated: bool,
    word: heapless::String<WORD_BYTES>,
    chars: usize,
}

impl Sink<'_, '_> {
    fn push_id(&mut self, id: u32) {
        // keep the last slot for [SEP]
        if self.len + 1 < self.out.len() {
            self.out[self.len] = id;
            self.len += 1;
        } else {
            self.truncated = true;
        }
    }

    fn char(&mut self, c: char) {
        self.chars += 1;
        let _ = self.word.push(c); // beyond capacity the word is over 100 chars: [UNK] anyway
    }

    fn end_word(&mut self) {
        if self.chars == 0 {
            return;
        }
        if self.chars > MAX_WORD_CHARS {
            self.push_id(self.vocab.unk);
        } else {
            self.split_word();
        }
        self.word.clear();
        self.chars = 0;
    }

    /// Greedy longest-match-first; the whole word is `[UNK]` if any part fails.
    fn split_word(&mut self) {
        let word = self.word.clone();
        let mut ids: heapless::Vec<u32, MAX_WORD_CHARS> = heapless::Vec::new();
        let mut start = 0;
        let mut piece: heapless::String<WORD_BYTES> = heapless::String::new();
        while start < word.len() {
            let mut end = word.len();
            let mut found = None;
            while end > start {
                if word.is_char_boundary(end) {
                    piece.clear();
                    if start > 0 {
                        let _ = piece.push_str("##");
                    }
                    let _ = piece.push_str(&word[start..end]);
                    if let Some(id) = self.vocab.id(&piece) {
                        found = Some(id);
                        break;
                    }
                }
                end -= 1;
            }
            match found {
                Some(id) => {
                    let _ = ids.push(id);
                    start = end;
                }
                None => {
                    self.push_id(self.vocab.unk);
                    return;
                }
            }
        }
        for id in ids {
            self.push_id(id);
        }
    }
}

impl<'v> WordPiece<'v> {
    pub fn new(vocab: Vocab<'v>) -> WordPiece<'v> {
        WordPiece { vocab }
    }

    /// `[CLS]` + the tokens of `text` + `[SEP]` into `out`; at most `out.len()` ids (the
    /// encoder's limit), the rest dropped and reported in [`Encoded::truncated`].
    pub fn encode(&self, text: &str, out: &mut [u32]) -> Result<Encoded, Error> {
        if out.len() < 2 {
            return Err(Error::BufferLength { what: "token ids", expected: 2, found: out.len() });
        }
        out[0] = self.vocab.cls;
        let mut sink =
            Sink { vocab: &self.vocab, out, len: 1, truncated: false, word: heapless::String::new(), chars: 0 };
        for c in text.chars() {
            // clean text: drop NUL, U+FFFD, control and format characters; whitespace is a break
            if c == '\0'
                || c == '\u{FFFD}'
                || ((c.is_control() || in_ranges(&FORMAT, c)) && !matches!(c, '\t' | '\n' | '\r'))
            {
                continue;
            }
            if c.is_whitespace() {
                sink.end_word();
                continue;
            }
            if is_cjk(c) {
                sink.end_word();
                sink.char(c);
                sink.end_word();
                continue;
            }
            // strip accents, then lowercase (lowercasing may give several characters)
            let Some(base) = strip_accent(c) else { continue };
            for l in base.to_lowercase() {
                if is_punctuation(l) {
                    sink.end_word();
                    sink.char(l);
                    sink.end_word();
                } else {
                    sink.char(l);
                }
            }
        }
        sink.end_word();
        let len = sink.len;
        let truncated = sink.truncated;
        out[len] = self.vocab.sep;
        Ok(Encoded { len: len + 1, truncated })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VOCAB: &str = "[PAD]\n[UNK]\n[CLS]\n[SEP]\nwalk\n##ing\nhapp\n##ily\n,\n!\ncafe\na\n";

    /// An empty vocabulary was "vocabulary index has 0 values, expected 0".
    #[test]
    fn an_empty_vocabulary_is_named_as_such() {
        let mut index = [0u64; 4];
        let e = Vocab::new("", &mut index).err().unwrap();
        assert_eq!(e, Error::Vocabulary { reason: "is empty: a WordPiece vocabulary has one token a line" });
    }

    #[test]
    fn splits_words_into_pieces() {
        let mut index = [0u64; 12];
        let wp = WordPiece::new(Vocab::new(VOCAB, &mut index).unwrap());
        let mut ids = [0u32; 16];
        let e = wp.encode("Walking, HAPPILY! Café xyz", &mut ids).unwrap();
        // [CLS] walk ##ing , happ ##ily ! cafe [UNK] [SEP]
        assert_eq!(&ids[..e.len], &[2, 4, 5, 8, 6, 7, 9, 10, 1, 3]);
        assert!(!e.truncated);
        let mut short = [0u32; 4];
        let e = wp.encode("walking happily", &mut short).unwrap();
        assert_eq!((&short[..], e.truncated), (&[2, 4, 5, 3][..], true));
    }
}
