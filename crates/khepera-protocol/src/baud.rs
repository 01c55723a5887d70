//! The serial rates a Khepera II offers.

/// The serial rates a Khepera II's mode switch offers (docs/protocol.md).
pub const BAUD_RATES: [u32; 5] = [9600, 19200, 38400, 57600, 115_200];

/// A serial rate asked for that a Khepera II does not offer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BaudError {
    #[error("'{0}' is not a number")]
    NotANumber(String),
    #[error("{0} is not a Khepera II rate ({rates})", rates = rates_text())]
    Unsupported(u32),
}

fn rates_text() -> String {
    BAUD_RATES.map(|rate| rate.to_string()).join(", ")
}

/// `text` as one of the rates a Khepera II offers.
pub fn parse_baud(text: &str) -> Result<u32, BaudError> {
    let baud: u32 = text
        .trim()
        .parse()
        .map_err(|_| BaudError::NotANumber(text.to_string()))?;
    if BAUD_RATES.contains(&baud) {
        Ok(baud)
    } else {
        Err(BaudError::Unsupported(baud))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_mode_switch_rates_parse() {
        for rate in BAUD_RATES {
            assert_eq!(parse_baud(&rate.to_string()), Ok(rate));
        }
        assert_eq!(parse_baud("1234"), Err(BaudError::Unsupported(1234)));
        assert_eq!(
            BaudError::Unsupported(1234).to_string(),
            "1234 is not a Khepera II rate (9600, 19200, 38400, 57600, 115200)"
        );
        assert!(matches!(parse_baud("fast"), Err(BaudError::NotANumber(_))));
    }
}
