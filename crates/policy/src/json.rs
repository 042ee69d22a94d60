//! A small JSON reader, enough for a safetensors header (objects, arrays, strings, integers).
//!
//! A safetensors file starts with a JSON object mapping tensor names to
//! `{"dtype": "F32", "shape": [..], "data_offsets": [begin, end]}` plus an optional
//! `"__metadata__"` object of string values. This parser accepts all of JSON (so a header written by
//! any safetensors writer parses), keeps non-negative integers exactly as `u64` and every other
//! number only as "some number", and bounds nesting depth so hostile input cannot exhaust the stack.

use alloc::string::String;
use alloc::vec::Vec;

/// A parsed JSON value.
#[derive(Debug, Clone, PartialEq)]
pub enum Json {
    Null,
    Bool(bool),
    /// A number: `Some(n)` for a non-negative integer that fits `u64`, `None` for any other number.
    Num(Option<u64>),
    Str(String),
    Arr(Vec<Json>),
    /// Members in file order (duplicate keys are refused while parsing).
    Obj(Vec<(String, Json)>),
}

impl Json {
    /// The member `key` of an object.
    pub fn get(&self, key: &str) -> Option<&Json> {
        match self {
            Json::Obj(members) => members.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Json::Str(s) => Some(s),
            _ => None,
        }
    }
    pub fn as_u64(&self) -> Option<u64> {
        match self {
            Json::Num(n) => *n,
            _ => None,
        }
    }
    pub fn as_array(&self) -> Option<&[Json]> {
        match self {
            Json::Arr(a) => Some(a),
            _ => None,
        }
    }
}

/// Where and why parsing stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JsonError {
    /// Byte offset into the JSON text.
    pub offset: usize,
    pub reason: &'static str,
}

/// Deepest nesting accepted (a safetensors header needs 3).
const MAX_DEPTH: usize = 32;

/// Parses one JSON value; only whitespace may follow it.
pub fn parse(text: &[u8]) -> Result<Json, JsonError> {
    let mut p = Parser { s: text, i: 0 };
    let v = p.value(0)?;
    p.ws();
    if p.i != p.s.len() {
        return Err(p.err("trailing characters after the JSON value"));
    }
    Ok(v)
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn err(&self, reason: &'static str) -> JsonError {
        JsonError { offset: self.i, reason }
    }
    fn ws(&mut self) {
        while let Some(&c) = self.s.get(self.i) {
            if matches!(c, b' ' | b'\t' | b'\n' | b'\r') {
                self.i += 1;
            } else {
                break;
            }
        }
    }
    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }
    fn expect(&mut self, c: u8, reason: &'static str) -> Result<(), JsonError> {
        if self.peek() == Some(c) {
            self.i += 1;
            Ok(())
        } else {
            Err(self.err(reason))
        }
    }
    fn literal(&mut self, word: &[u8], v: Json) -> Result<Json, JsonError> {
        if self.s.get(self.i..self.i + word.len()) == Some(word) {
            self.i += word.len();
            Ok(v)
        } else {
            Err(self.err("invalid literal"))
        }
    }

    fn value(&mut self, depth: usize) -> Result<Json, JsonError> {
        if depth > MAX_DEPTH {
            return Err(self.err("nesting too deep"));
        }
        self.ws();
        match self.peek() {
            None => Err(self.err("unexpected end of JSON")),
            Some(b'{') => self.object(depth),
            Some(b'[') => self.array(depth),
            Some(b'"') => Ok(Json::Str(self.string()?)),
            Some(b't') => self.literal(b"true", Json::Bool(true)),
            Some(b'f') => self.literal(b"false", Json::Bool(false)),
            Some(b'n') => self.literal(b"null", Json::Null),
            Some(c) if c == b'-' || c.is_ascii_digit() => self.number(),
            Some(_) => Err(self.err("unexpected character")),
        }
    }

    fn object(&mut self, depth: usize) -> Result<Json, JsonError> {
        self.i += 1; // '{'
        let mut members: Vec<(String, Json)> = Vec::new();
        self.ws();
        if self.peek() == Some(b'}') {
            self.i += 1;
            return Ok(Json::Obj(members));
        }
        loop {
            self.ws();
            if self.peek() != Some(b'"') {
                return Err(self.err("expected a string key"));
            }
            let key_at = self.i;
            let key = self.string()?;
            if members.iter().any(|(k, _)| *k == key) {
                return Err(JsonError { offset: key_at, reason: "duplicate key" });
            }
            self.ws();
            self.expect(b':', "expected ':' after a key")?;
            let v = self.value(depth + 1)?;
            members.push((key, v));
            self.ws();
            match self.peek() {
                Some(b',') => self.i += 1,
                Some(b'}') => {
                    self.i += 1;
                    return Ok(Json::Obj(members));
                }
                _ => return Err(self.err("expected ',' or '}' in an object")),
            }
        }
    }

    fn array(&mut self, depth: usize) -> Result<Json, JsonError> {
        self.i += 1; // '['
        let mut items = Vec::new();
        self.ws();
        if self.peek() == Some(b']') {
            self.i += 1;
            return Ok(Json::Arr(items));
        }
        loop {
            items.push(self.value(depth + 1)?);
            self.ws();
            match self.peek() {
                Some(b',') => self.i += 1,
                Some(b']') => {
                    self.i += 1;
                    return Ok(Json::Arr(items));
                }
                _ => return Err(self.err("expected ',' or ']' in an array")),
            }
        }
    }

    fn hex4(&mut self) -> Result<u32, JsonError> {
        let digits = self.s.get(self.i..self.i + 4).ok_or_else(|| self.err("truncated \\u escape"))?;
        let mut v = 0u32;
        for &d in digits {
            let x = (d as char).to_digit(16).ok_or_else(|| self.err("bad hex digit in \\u escape"))?;
            v = v * 16 + x;
        }
        self.i += 4;
        Ok(v)
    }

    fn string(&mut self) -> Result<String, JsonError> {
        self.i += 1; // opening quote
        let mut out: Vec<u8> = Vec::new();
        loop {
            let c = self.peek().ok_or_else(|| self.err("unterminated string"))?;
            self.i += 1;
            match c {
                b'"' => break,
                b'\\' => {
                    let e = self.peek().ok_or_else(|| self.err("unterminated escape"))?;
                    self.i += 1;
                    let ch = match e {
                        b'"' => '"',
                        b'\\' => '\\',
                        b'/' => '/',
                        b'b' => '\u{8}',
                        b'f' => '\u{c}',
                        b'n' => '\n',
                        b'r' => '\r',
                        b't' => '\t',
                        b'u' => {
                            let hi = self.hex4()?;
                            let code = if (0xD800..0xDC00).contains(&hi) {
                                if self.s.get(self.i..self.i + 2) != Some(b"\\u") {
                                    return Err(self.err("unpaired surrogate in \\u escape"));
                                }
                                self.i += 2;
                                let lo = self.hex4()?;
                                if !(0xDC00..0xE000).contains(&lo) {
                                    return Err(self.err("unpaired surrogate in \\u escape"));
                                }
                                0x10000 + ((hi - 0xD800) << 10) + (lo - 0xDC00)
                            } else {
                                hi
                            };
                            char::from_u32(code).ok_or_else(|| self.err("invalid \\u escape"))?
                        }
                        _ => return Err(self.err("invalid escape")),
                    };
                    let mut buf = [0u8; 4];
                    out.extend_from_slice(ch.encode_utf8(&mut buf).as_bytes());
                }
                0x00..=0x1f => return Err(self.err("control character in a string")),
                _ => out.push(c),
            }
        }
        String::from_utf8(out).map_err(|_| self.err("string is not valid UTF-8"))
    }

    fn number(&mut self) -> Result<Json, JsonError> {
        let start = self.i;
        let negative = self.peek() == Some(b'-');
        if negative {
            self.i += 1;
        }
        let int_start = self.i;
        while self.peek().is_some_and(|c| c.is_ascii_digit()) {
            self.i += 1;
        }
        let int_digits = &self.s[int_start..self.i];
        if int_digits.is_empty() || (int_digits.len() > 1 && int_digits[0] == b'0') {
            return Err(JsonError { offset: start, reason: "invalid number" });
        }
        let mut plain = !negative;
        if self.peek() == Some(b'.') {
            plain = false;
            self.i += 1;
            let f = self.i;
            while self.peek().is_some_and(|c| c.is_ascii_digit()) {
                self.i += 1;
            }
            if self.i == f {
                return Err(JsonError { offset: start, reason: "invalid number" });
            }
        }
        if matches!(self.peek(), Some(b'e' | b'E')) {
            plain = false;
            self.i += 1;
            if matches!(self.peek(), Some(b'+' | b'-')) {
                self.i += 1;
            }
            let e = self.i;
            while self.peek().is_some_and(|c| c.is_ascii_digit()) {
                self.i += 1;
            }
            if self.i == e {
                return Err(JsonError { offset: start, reason: "invalid number" });
            }
        }
        if !plain {
            return Ok(Json::Num(None));
        }
        let mut v: u64 = 0;
        for &d in int_digits {
            match v.checked_mul(10).and_then(|v| v.checked_add(u64::from(d - b'0'))) {
                Some(n) => v = n,
                None => return Ok(Json::Num(None)),
            }
        }
        Ok(Json::Num(Some(v)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    #[test]
    fn parses_a_safetensors_style_header() {
        let text = br#" {"__metadata__":{"k":"v \u00e9 \ud83d\ude00 \"q\""},
            "w":{"dtype":"F32","shape":[2,3],"data_offsets":[0,24]}, "x": [true, false, null, -1.5e3, 0]}  "#;
        let j = parse(text).unwrap();
        assert_eq!(j.get("__metadata__").and_then(|m| m.get("k")).and_then(Json::as_str), Some("v é 😀 \"q\""));
        let w = j.get("w").unwrap();
        assert_eq!(w.get("dtype").and_then(Json::as_str), Some("F32"));
        let shape: Vec<u64> = w.get("shape").unwrap().as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
        assert_eq!(shape, vec![2, 3]);
        assert_eq!(
            j.get("x").unwrap(),
            &Json::Arr(vec![Json::Bool(true), Json::Bool(false), Json::Null, Json::Num(None), Json::Num(Some(0))])
        );
        assert_eq!(parse(b"18446744073709551615").unwrap(), Json::Num(Some(u64::MAX)));
        assert_eq!(parse(b"18446744073709551616").unwrap(), Json::Num(None));
    }

    #[test]
    fn rejects_malformed_input_with_an_offset() {
        for (text, reason) in [
            (&b"{\"a\":1,}"[..], "expected a string key"),
            (b"{\"a\":1 \"b\":2}", "expected ',' or '}' in an object"),
            (b"[1,2", "expected ',' or ']' in an array"),
            (b"\"abc", "unterminated string"),
            (b"{\"a\":1,\"a\":2}", "duplicate key"),
            (b"01", "invalid number"),
            (b"1.", "invalid number"),
            (b"tru", "invalid literal"),
            (b"\"\\x\"", "invalid escape"),
            (b"\"\\ud800\"", "unpaired surrogate in \\u escape"),
            (b"{} x", "trailing characters after the JSON value"),
            (b"", "unexpected end of JSON"),
        ] {
            let e = parse(text).unwrap_err();
            assert_eq!(e.reason, reason, "{:?}", core::str::from_utf8(text));
        }
        let deep = "[".repeat(100);
        assert_eq!(parse(deep.as_bytes()).unwrap_err().reason, "nesting too deep");
        // Offsets point at the problem.
        assert_eq!(parse(b"[1, x]").unwrap_err().offset, 4);
    }
}
