//! Line framing, field splitting and number parsing shared by commands and replies.
//!
//! Every line is `<letter>[,<field>]*`: no spaces, fields split at every comma, and an
//! empty field is still a field (so `B,` has one field, an empty one).

use std::fmt::{Display, Write};
use std::ops::RangeInclusive;

use crate::{MAX_CONTENT_LEN, MAX_LINE_LEN, ParseError};

/// Checks the length and bytes of a line and returns it without its terminator.
///
/// One terminator is stripped: CR LF, LF or CR. Any other CR or LF is an error, so a
/// caller that glued two lines together hears about it. The line may be at most
/// [`MAX_LINE_LEN`] bytes, and what is left at most [`MAX_CONTENT_LEN`].
pub(crate) fn content(line: &[u8]) -> Result<&str, ParseError> {
    if line.len() > MAX_LINE_LEN {
        return Err(ParseError::TooLong { len: line.len() });
    }
    let body = line
        .strip_suffix(b"\r\n")
        .or_else(|| line.strip_suffix(b"\n"))
        .or_else(|| line.strip_suffix(b"\r"))
        .unwrap_or(line);
    if body.is_empty() {
        return Err(ParseError::Empty);
    }
    // So that whatever parses can be encoded again, with a CR LF, within the limit.
    if body.len() > MAX_CONTENT_LEN {
        return Err(ParseError::TooLong { len: line.len() });
    }
    if !body.is_ascii() {
        return Err(ParseError::NotAscii);
    }
    if let Some(position) = body.iter().position(|&b| b == b'\r' || b == b'\n') {
        return Err(ParseError::EmbeddedTerminator { position });
    }
    std::str::from_utf8(body).map_err(|_| ParseError::NotAscii)
}

/// Splits ASCII text into its first byte and the rest (an empty text gives byte 0).
pub(crate) fn split_letter(text: &str) -> (u8, &str) {
    let letter = text.as_bytes().first().copied().unwrap_or(0);
    (letter, text.get(1..).unwrap_or(""))
}

/// The parts of a turret line `<T|t>,<id>[,<text>]` after its letter.
pub(crate) struct TurretLine<'a> {
    pub(crate) id: u8,
    /// Everything after the comma that follows the id; empty when there is none.
    pub(crate) text: &'a str,
    /// Byte position of `text` in the line, for error messages.
    pub(crate) offset: usize,
}

impl<'a> TurretLine<'a> {
    /// The first byte of the text: a sub-command or sub-reply letter (field 2).
    pub(crate) fn sub_letter(&self) -> Option<u8> {
        self.text.as_bytes().first().copied()
    }

    /// The fields after the sub-letter, the first being field 3.
    pub(crate) fn sub_fields(&self) -> Result<Fields<'a>, ParseError> {
        Fields::after(self.text.get(1..).unwrap_or(""), 3, self.offset + 1)
    }

    /// The error for a sub-letter this turret does not have.
    pub(crate) fn unknown(&self) -> ParseError {
        ParseError::UnknownTurretCommand {
            turret: self.id,
            text: self.text.to_string(),
        }
    }
}

/// Parses what follows a `T` or `t`: `,<id>[,<text>]`, the id being field 1.
pub(crate) fn turret(rest: &str) -> Result<TurretLine<'_>, ParseError> {
    let body = rest
        .strip_prefix(',')
        .ok_or(ParseError::ExpectedComma { position: 1 })?;
    let (id_text, text) = body.split_once(',').unwrap_or((body, ""));
    let id = ranged(id_text, 1, 0..=u8::MAX, "turret id")?;
    Ok(TurretLine {
        id,
        text,
        offset: 2 + id_text.len() + 1,
    })
}

/// The fields after a letter, with the line-wide number of the first one.
pub(crate) struct Fields<'a> {
    items: Vec<&'a str>,
    first: usize,
}

impl<'a> Fields<'a> {
    /// Splits `rest`, the text after a letter: empty (no fields), or a comma then the
    /// fields. `first` is the line-wide number of the first field and `position` the
    /// byte where the comma must be, both for error messages.
    pub(crate) fn after(rest: &'a str, first: usize, position: usize) -> Result<Self, ParseError> {
        let items = if rest.is_empty() {
            Vec::new()
        } else {
            let body = rest
                .strip_prefix(',')
                .ok_or(ParseError::ExpectedComma { position })?;
            body.split(',').collect()
        };
        Ok(Fields { items, first })
    }

    /// Checks that there are exactly `expected` fields.
    pub(crate) fn count(&self, expected: usize, what: &'static str) -> Result<(), ParseError> {
        if self.items.len() == expected {
            Ok(())
        } else {
            Err(ParseError::FieldCount {
                expected,
                found: self.items.len(),
                what,
            })
        }
    }

    /// Exactly `N` fields, each any `i32`.
    pub(crate) fn ints<const N: usize>(&self, what: &'static str) -> Result<[i32; N], ParseError> {
        self.count(N, what)?;
        self.array(0, i32::MIN..=i32::MAX, what)
    }

    /// Exactly one field, in `range`.
    pub(crate) fn one<T>(
        &self,
        range: RangeInclusive<T>,
        what: &'static str,
    ) -> Result<T, ParseError>
    where
        T: TryFrom<i32> + PartialOrd + Copy,
    {
        self.count(1, what)?;
        self.get(0, range, what)
    }

    /// Field `index` (counted from the first field after the letter), in `range`.
    pub(crate) fn get<T>(
        &self,
        index: usize,
        range: RangeInclusive<T>,
        what: &'static str,
    ) -> Result<T, ParseError>
    where
        T: TryFrom<i32> + PartialOrd + Copy,
    {
        let field = self.first + index;
        // `count` was checked by the caller; a missing field still must not panic.
        let text = self.items.get(index).copied().unwrap_or("");
        ranged(text, field, range, what)
    }

    /// Field `index` as a decimal version number (`5.02`).
    pub(crate) fn version(
        &self,
        index: usize,
        what: &'static str,
    ) -> Result<crate::version::Version, ParseError> {
        let text = self.items.get(index).copied().unwrap_or("");
        crate::version::Version::parse(text).ok_or_else(|| ParseError::BadVersion {
            field: self.first + index,
            text: text.to_string(),
            what,
        })
    }

    /// `N` consecutive fields from `start`, each in `range`.
    pub(crate) fn array<T, const N: usize>(
        &self,
        start: usize,
        range: RangeInclusive<T>,
        what: &'static str,
    ) -> Result<[T; N], ParseError>
    where
        T: TryFrom<i32> + PartialOrd + Copy + Default,
    {
        let mut out = [T::default(); N];
        for (k, slot) in out.iter_mut().enumerate() {
            *slot = self.get(start + k, range.clone(), what)?;
        }
        Ok(out)
    }
}

/// Parses a signed decimal integer: optional `-` or `+`, then one or more digits.
pub(crate) fn int(text: &str, field: usize) -> Result<i32, ParseError> {
    let digits = text.strip_prefix(['-', '+']).unwrap_or(text);
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return Err(ParseError::BadNumber {
            field,
            text: text.to_string(),
        });
    }
    text.parse().map_err(|_| ParseError::Overflow {
        field,
        text: text.to_string(),
    })
}

/// Parses an integer and checks it lies in `range` (which also fixes its type).
pub(crate) fn ranged<T>(
    text: &str,
    field: usize,
    range: RangeInclusive<T>,
    what: &'static str,
) -> Result<T, ParseError>
where
    T: TryFrom<i32> + PartialOrd + Copy,
{
    let value = int(text, field)?;
    let out_of_range = ParseError::OutOfRange {
        field,
        value: i64::from(value),
        what,
    };
    match T::try_from(value) {
        Ok(v) if range.contains(&v) => Ok(v),
        _ => Err(out_of_range),
    }
}

/// Builds a line field by field: `Writer::new(b'D').field(4).field(-5)` is `D,4,-5`.
#[derive(Debug, Clone)]
pub(crate) struct Writer {
    text: String,
}

impl Writer {
    /// Starts a line with its letter.
    pub(crate) fn new(letter: u8) -> Self {
        Writer {
            text: char::from(letter).to_string(),
        }
    }

    /// Appends a comma and `value`.
    pub(crate) fn field(mut self, value: impl Display) -> Self {
        // Writing to a String cannot fail.
        let _ = write!(self.text, ",{value}");
        self
    }

    /// Appends a comma and `value` for each value.
    pub(crate) fn fields<I>(self, values: I) -> Self
    where
        I: IntoIterator,
        I::Item: Display,
    {
        values.into_iter().fold(self, Writer::field)
    }

    /// The line with `terminator` appended.
    pub(crate) fn finish(self, terminator: &[u8]) -> Vec<u8> {
        let mut bytes = self.text.into_bytes();
        bytes.extend_from_slice(terminator);
        bytes
    }
}
