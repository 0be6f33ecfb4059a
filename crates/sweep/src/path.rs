//! Dotted paths into a scenario's TOML: `delays.master_to_slave.amplitude_s`,
//! `robot."phantom-1.5a".l1_m` (quote a key that holds a dot), `master.input.amplitude_nm.1` (a
//! number indexes an array, from 0). A path must name a field that exists in the base file, and a
//! new value must have the type of the old one (an integer may stand for a float, and an integral
//! float for an integer).

use std::fmt;

use toml::{Table, Value};

/// Why a dotted path cannot be parsed ([`FieldPath::parse`]) or a value cannot be set through it
/// ([`FieldPath::set`]). The `Display` text is the reason alone, without the path or the value
/// (the caller names those).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PathError {
    /// A quote in the middle of a key (`a"b"`): a quote may only open a key and close it.
    #[error("a quote may only surround a whole key")]
    QuoteInsideKey,
    /// An empty key between two dots or before a dot at the start (`a..b`, `.a`).
    #[error("an empty key (two dots, or a dot at an end)")]
    EmptyKey,
    /// A character after the closing quote of a quoted key, before the next dot (`"a"b`).
    #[error("text after a quoted key ({found:?})")]
    TextAfterQuotedKey {
        /// The first character after the closing quote.
        found: char,
    },
    /// A quoted key that is never closed (`"open`).
    #[error("an unterminated quote")]
    UnterminatedQuote,
    /// The path is the empty string.
    #[error("an empty path")]
    EmptyPath,
    /// The path ends with a dot (`a.`).
    #[error("a dot at the end")]
    TrailingDot,
    /// The base scenario has no field at `prefix`, the path up to and including the first
    /// segment that does not exist.
    #[error("the base scenario has no field `{prefix}`{}", if *.nested { " (the path must exist in the base file)" } else { "" })]
    NoField {
        /// The path up to the missing segment, dotted (`gains.k9`).
        prefix: String,
        /// True when the missing segment is not the first one (a table of the base file lacks
        /// the key), false when the base file has no such top-level key.
        nested: bool,
    },
    /// A segment that indexes an array is not a number.
    #[error("`{array}` is an array: index it with a number, not `{segment}`")]
    NotAnIndex {
        /// The path of the array, dotted.
        array: String,
        /// The segment given as its index.
        segment: String,
    },
    /// An array index beyond the array's end.
    #[error("index {index} is out of range: `{array}` has {len} entries")]
    IndexOutOfRange {
        /// The path of the array, dotted.
        array: String,
        /// The index given (from 0).
        index: usize,
        /// The number of entries the array has.
        len: usize,
    },
    /// The path goes on below a value that is neither a table nor an array.
    #[error("`{prefix}` is a {kind}, not a table")]
    NotATable {
        /// The path of the value, dotted.
        prefix: String,
        /// Its TOML type (`string`, `integer`, `float`, ...).
        kind: &'static str,
    },
    /// A float with a fractional part (or too large to be exact) for an integer field.
    #[error("expects an integer, got {value}")]
    NotAnInteger {
        /// The float given.
        value: f64,
    },
    /// The new value's type is not the base value's (and does not convert exactly).
    #[error("expects {expected} like the base file's {base}, got {got}")]
    TypeMismatch {
        /// The base value's type, with its article (`a string`, `an integer`, ...).
        expected: &'static str,
        /// The base value as TOML, shortened to 40 characters.
        base: String,
        /// The new value's type, with its article.
        got: &'static str,
    },
}

/// A parsed dotted path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldPath {
    text: String,
    segments: Vec<String>,
}

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

impl FieldPath {
    /// Parse `a.b."c.d".0`; the reason on error.
    pub fn parse(text: &str) -> Result<FieldPath, PathError> {
        let mut segments = Vec::new();
        let mut cur = String::new();
        let mut quoted = false;
        let mut was_quoted = false;
        for c in text.chars() {
            match c {
                '"' if quoted => quoted = false,
                '"' if cur.is_empty() && !was_quoted => {
                    quoted = true;
                    was_quoted = true;
                }
                '"' => return Err(PathError::QuoteInsideKey),
                '.' if !quoted => {
                    if cur.is_empty() && !was_quoted {
                        return Err(PathError::EmptyKey);
                    }
                    segments.push(std::mem::take(&mut cur));
                    was_quoted = false;
                }
                c if was_quoted && !quoted => {
                    return Err(PathError::TextAfterQuotedKey { found: c });
                }
                c => cur.push(c),
            }
        }
        if quoted {
            return Err(PathError::UnterminatedQuote);
        }
        if cur.is_empty() && !was_quoted {
            return Err(if segments.is_empty() { PathError::EmptyPath } else { PathError::TrailingDot });
        }
        segments.push(cur);
        Ok(FieldPath { text: text.to_string(), segments })
    }

    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// The value the path names in `root`, if any.
    pub fn get<'a>(&self, root: &'a Table) -> Option<&'a Value> {
        let (first, rest) = self.segments.split_first()?;
        let mut v = root.get(first)?;
        for seg in rest {
            v = match v {
                Value::Table(t) => t.get(seg)?,
                Value::Array(a) => a.get(seg.parse::<usize>().ok()?)?,
                _ => return None,
            };
        }
        Some(v)
    }

    /// Replace the value the path names in `root` by `value` (converted to the old value's type
    /// where that is exact). The reason on error: the path does not exist, or the type differs.
    pub fn set(&self, root: &mut Table, value: &Value) -> Result<(), PathError> {
        let slot = self.slot(root)?;
        *slot = coerce(slot, value)?;
        Ok(())
    }

    fn slot<'a>(&self, root: &'a mut Table) -> Result<&'a mut Value, PathError> {
        let (first, rest) = self.segments.split_first().ok_or(PathError::EmptyPath)?;
        let missing = |at: usize| PathError::NoField { prefix: self.segments[..=at].join("."), nested: at > 0 };
        let mut v = root.get_mut(first).ok_or_else(|| missing(0))?;
        for (i, seg) in rest.iter().enumerate() {
            let at = i + 1;
            v = match v {
                Value::Table(t) => t.get_mut(seg).ok_or_else(|| missing(at))?,
                Value::Array(a) => {
                    let len = a.len();
                    let idx: usize = seg.parse().map_err(|_| PathError::NotAnIndex {
                        array: self.segments[..at].join("."),
                        segment: seg.clone(),
                    })?;
                    a.get_mut(idx).ok_or_else(|| PathError::IndexOutOfRange {
                        array: self.segments[..at].join("."),
                        index: idx,
                        len,
                    })?
                }
                other => {
                    return Err(PathError::NotATable { prefix: self.segments[..at].join("."), kind: other.type_str() })
                }
            };
        }
        Ok(v)
    }
}

/// `new` in the type of `old`, or why not.
fn coerce(old: &Value, new: &Value) -> Result<Value, PathError> {
    let mismatch = || PathError::TypeMismatch { expected: article(old), base: short(old), got: article(new) };
    match (old, new) {
        (Value::Float(_), Value::Float(_)) => Ok(new.clone()),
        (Value::Float(_), Value::Integer(i)) => Ok(Value::Float(*i as f64)),
        (Value::Integer(_), Value::Integer(_)) => Ok(new.clone()),
        (Value::Integer(_), Value::Float(f)) if f.fract() == 0.0 && f.abs() < 9.0e15 => Ok(Value::Integer(*f as i64)),
        (Value::Integer(_), Value::Float(f)) => Err(PathError::NotAnInteger { value: *f }),
        (Value::String(_), Value::String(_))
        | (Value::Boolean(_), Value::Boolean(_))
        | (Value::Datetime(_), Value::Datetime(_))
        | (Value::Table(_), Value::Table(_)) => Ok(new.clone()),
        (Value::Array(a), Value::Array(b)) => {
            // Keep the element types of the old array where its elements agree (so `[1, 2]`
            // stands for `[1.0, 2.0]`).
            match a.first() {
                Some(first) if a.iter().all(|x| x.type_str() == first.type_str()) => {
                    b.iter().map(|x| coerce(first, x)).collect::<Result<Vec<_>, _>>().map(Value::Array)
                }
                _ => Ok(new.clone()),
            }
        }
        _ => Err(mismatch()),
    }
}

fn article(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a datetime",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 40 {
        format!("{}...", &s[..s.char_indices().nth(37).map_or(s.len(), |(i, _)| i)])
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> Table {
        toml::from_str(
            r#"
            controller = "paper"
            substeps = 4
            [delays.master_to_slave]
            amplitude_s = 0.6
            [robot."phantom-1.5a"]
            l1_m = 0.215
            [master.input]
            amplitude_nm = [0.22, 0.2, 0.6]
            "#,
        )
        .unwrap()
    }

    #[test]
    fn parses_quoted_and_plain_keys() {
        let p = FieldPath::parse(r#"robot."phantom-1.5a".l1_m"#).unwrap();
        assert_eq!(p.segments, ["robot", "phantom-1.5a", "l1_m"]);
        let cases = [
            ("", PathError::EmptyPath),
            ("a..b", PathError::EmptyKey),
            (".a", PathError::EmptyKey),
            ("a.", PathError::TrailingDot),
            ("a\"b\"", PathError::QuoteInsideKey),
            ("\"a\"b", PathError::TextAfterQuotedKey { found: 'b' }),
            ("\"open", PathError::UnterminatedQuote),
        ];
        for (bad, want) in cases {
            assert_eq!(FieldPath::parse(bad), Err(want), "{bad:?}");
        }
        assert_eq!(FieldPath::parse("\"a\"b").unwrap_err().to_string(), "text after a quoted key ('b')");
    }

    #[test]
    fn sets_existing_fields_with_type_conversion() {
        let mut t = base();
        FieldPath::parse("delays.master_to_slave.amplitude_s").unwrap().set(&mut t, &Value::Integer(1)).unwrap();
        assert_eq!(t["delays"]["master_to_slave"]["amplitude_s"], Value::Float(1.0));
        FieldPath::parse("substeps").unwrap().set(&mut t, &Value::Float(8.0)).unwrap();
        assert_eq!(t["substeps"], Value::Integer(8));
        FieldPath::parse(r#"robot."phantom-1.5a".l1_m"#).unwrap().set(&mut t, &Value::Float(0.3)).unwrap();
        assert_eq!(t["robot"]["phantom-1.5a"]["l1_m"], Value::Float(0.3));
        FieldPath::parse("master.input.amplitude_nm.1").unwrap().set(&mut t, &Value::Float(0.5)).unwrap();
        assert_eq!(t["master"]["input"]["amplitude_nm"][1], Value::Float(0.5));
        let p = FieldPath::parse("master.input.amplitude_nm").unwrap();
        p.set(&mut t, &Value::Array(vec![Value::Integer(1), Value::Integer(2), Value::Integer(3)])).unwrap();
        assert_eq!(t["master"]["input"]["amplitude_nm"][2], Value::Float(3.0));
    }

    #[test]
    fn refuses_missing_paths_and_wrong_types() {
        let mut t = base();
        let err = |p: &str, v: Value, t: &mut Table| FieldPath::parse(p).unwrap().set(t, &v).unwrap_err();
        let e = err("delays.master_to_slave.amplitude", Value::Float(1.0), &mut t);
        assert!(
            matches!(&e, PathError::NoField { prefix, nested: true } if prefix == "delays.master_to_slave.amplitude"),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "the base scenario has no field `delays.master_to_slave.amplitude` (the path must exist in the base file)"
        );
        let e = err("slave.payload.mass_kg", Value::Float(1.0), &mut t);
        assert!(matches!(&e, PathError::NoField { prefix, nested: false } if prefix == "slave"), "{e:?}");
        assert_eq!(e.to_string(), "the base scenario has no field `slave`");
        let e = err("controller", Value::Float(1.0), &mut t);
        assert_eq!(e, PathError::TypeMismatch { expected: "a string", base: "\"paper\"".into(), got: "a float" });
        assert_eq!(e.to_string(), "expects a string like the base file's \"paper\", got a float");
        let e = err("substeps", Value::Float(2.5), &mut t);
        assert_eq!(e, PathError::NotAnInteger { value: 2.5 });
        assert_eq!(e.to_string(), "expects an integer, got 2.5");
        let e = err("master.input.amplitude_nm.3", Value::Float(1.0), &mut t);
        assert_eq!(e, PathError::IndexOutOfRange { array: "master.input.amplitude_nm".into(), index: 3, len: 3 });
        assert_eq!(e.to_string(), "index 3 is out of range: `master.input.amplitude_nm` has 3 entries");
        let e = err("master.input.amplitude_nm.x", Value::Float(1.0), &mut t);
        assert!(matches!(&e, PathError::NotAnIndex { segment, .. } if segment == "x"), "{e:?}");
        assert_eq!(e.to_string(), "`master.input.amplitude_nm` is an array: index it with a number, not `x`");
        let e = err("controller.x", Value::Float(1.0), &mut t);
        assert_eq!(e, PathError::NotATable { prefix: "controller".into(), kind: "string" });
        assert_eq!(e.to_string(), "`controller` is a string, not a table");
        let e = err("master.input.amplitude_nm", Value::Array(vec![Value::String("a".into())]), &mut t);
        assert!(matches!(e, PathError::TypeMismatch { expected: "a float", got: "a string", .. }), "{e:?}");
    }
}
