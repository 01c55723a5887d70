//! The firmware's version numbers, as the BIOS and the turrets print them.

use crate::ParseError;

/// A version number as the BIOS prints it: groups of decimal digits separated by
/// points (`5.02`, `6`; KiKS, a simulator, reports `2.2.0`). The text is kept as sent,
/// so `5.1` and `5.10` stay apart.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Version {
    text: String,
}

/// Most digits in one group of a version, and most groups.
const VERSION_DIGITS: usize = 6;
const VERSION_GROUPS: usize = 4;

impl Version {
    /// The version `text` stands for, if it is one.
    pub fn parse(text: &str) -> Option<Version> {
        let group_ok = |part: &str| {
            (1..=VERSION_DIGITS).contains(&part.len()) && part.bytes().all(|b| b.is_ascii_digit())
        };
        let groups = text.split('.').count();
        (groups <= VERSION_GROUPS && text.split('.').all(group_ok)).then(|| Version {
            text: text.to_string(),
        })
    }

    fn group(&self, index: usize) -> Option<u32> {
        // At most VERSION_DIGITS digits: always fits.
        self.text.split('.').nth(index).and_then(|g| g.parse().ok())
    }

    /// The number before the first point.
    pub fn major(&self) -> u32 {
        self.group(0).unwrap_or(0)
    }

    /// The digits after the first point as a number (`5.02` gives 2), if there is one.
    pub fn minor(&self) -> Option<u32> {
        self.group(1)
    }

    /// The text as sent.
    pub fn as_str(&self) -> &str {
        &self.text
    }
}

impl std::fmt::Display for Version {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

impl std::str::FromStr for Version {
    type Err = ParseError;

    fn from_str(text: &str) -> Result<Self, ParseError> {
        Version::parse(text).ok_or_else(|| ParseError::BadVersion {
            field: 0,
            text: text.to_string(),
            what: "version number",
        })
    }
}
