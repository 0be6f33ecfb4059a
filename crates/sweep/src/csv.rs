//! The little CSV that `results.csv` needs: RFC 4180 quoting where a field needs it, numbers in
//! ryu's shortest round-trip form (the same digits as `teleop sim`'s `summary.json`).

use std::borrow::Cow;

/// A field as written: quoted (with doubled quotes) when it holds a comma, a quote or a line
/// break, as is otherwise.
pub(crate) fn escape(field: &str) -> Cow<'_, str> {
    if field.contains([',', '"', '\n', '\r']) {
        Cow::Owned(format!("\"{}\"", field.replace('"', "\"\"")))
    } else {
        Cow::Borrowed(field)
    }
}

/// A number: shortest round-trip decimal for finite values, `NaN`, `inf`, `-inf` otherwise.
pub(crate) fn number(x: f64) -> String {
    if x.is_finite() {
        ryu::Buffer::new().format_finite(x).to_string()
    } else if x.is_nan() {
        "NaN".into()
    } else if x > 0.0 {
        "inf".into()
    } else {
        "-inf".into()
    }
}

/// Why a line cannot be split into fields ([`split`]). Each variant names the field concerned by
/// its index (from 0); the `Display` text does not (the caller names the line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub(crate) enum CsvError {
    /// A quoted field's closing quote is followed by something other than a comma or the end
    /// of the line.
    #[error("text after a closing quote")]
    TextAfterClosingQuote {
        /// The index of the field.
        field: usize,
        /// The character after the closing quote.
        found: char,
    },
    /// A quote inside a field that did not start with one.
    #[error("a quote inside an unquoted field")]
    QuoteInUnquotedField {
        /// The index of the field.
        field: usize,
    },
    /// The line ends inside a quoted field.
    #[error("an unterminated quoted field")]
    UnterminatedQuotedField {
        /// The index of the field.
        field: usize,
    },
}

/// Split one line (without its line break) into fields.
pub(crate) fn split(line: &str) -> Result<Vec<String>, CsvError> {
    let mut out = Vec::new();
    let mut field = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    let mut at_start = true;
    while let Some(c) = chars.next() {
        if quoted {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    chars.next();
                    field.push('"');
                } else {
                    quoted = false;
                    if let Some(&found) = chars.peek().filter(|&&c| c != ',') {
                        return Err(CsvError::TextAfterClosingQuote { field: out.len(), found });
                    }
                }
            } else {
                field.push(c);
            }
            continue;
        }
        match c {
            ',' => {
                out.push(std::mem::take(&mut field));
                at_start = true;
                continue;
            }
            '"' if at_start => quoted = true,
            '"' => return Err(CsvError::QuoteInUnquotedField { field: out.len() }),
            _ => field.push(c),
        }
        at_start = false;
    }
    if quoted {
        return Err(CsvError::UnterminatedQuotedField { field: out.len() });
    }
    out.push(field);
    Ok(out)
}

/// A line from fields.
pub(crate) fn join<'a>(fields: impl IntoIterator<Item = &'a str>) -> String {
    let mut s = String::new();
    for (i, f) in fields.into_iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str(&escape(f));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_round_trips() {
        let fields = ["a", "b,c", "say \"hi\"", "", "x"];
        let line = join(fields);
        assert_eq!(line, "a,\"b,c\",\"say \"\"hi\"\"\",,x");
        assert_eq!(split(&line).unwrap(), fields);
        assert_eq!(split("\"open"), Err(CsvError::UnterminatedQuotedField { field: 0 }));
        assert_eq!(split("a,b\"c"), Err(CsvError::QuoteInUnquotedField { field: 1 }));
        let e = split("a,\"b\"c").unwrap_err();
        assert_eq!(e, CsvError::TextAfterClosingQuote { field: 1, found: 'c' });
        assert_eq!(e.to_string(), "text after a closing quote");
        assert_eq!(split("a\"b").unwrap_err().to_string(), "a quote inside an unquoted field");
        assert_eq!(split("x,\"open").unwrap_err().to_string(), "an unterminated quoted field");
    }

    #[test]
    fn numbers_are_shortest_round_trip() {
        for x in [0.1, 1.0 / 3.0, 1e-300, 12345.678, -0.0] {
            assert_eq!(number(x).parse::<f64>().unwrap().to_bits(), x.to_bits());
        }
        assert_eq!(number(f64::NAN), "NaN");
        assert_eq!(number(f64::NEG_INFINITY), "-inf");
    }
}
