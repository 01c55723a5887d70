//! What a summary says of the run's end and of its record, in its first line and in
//! summary.json: a failed run or a damaged record is never shown as a good run.

use serde::{Deserialize, Serialize};

use run_record::{RecordStatus, RunOutcome};

/// How the run ended (`"completed"`, `"stopped"`, `{"failed": "why"}` in the JSON).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Completed,
    Stopped,
    Failed(String),
}

impl From<&RunOutcome> for Outcome {
    fn from(outcome: &RunOutcome) -> Self {
        match outcome {
            RunOutcome::Completed => Outcome::Completed,
            RunOutcome::Stopped => Outcome::Stopped,
            RunOutcome::Failed { error } => Outcome::Failed(error.clone()),
        }
    }
}

/// What the record is: whole, or what is wrong with it ([`RecordStatus`]'s text).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordCheck {
    pub complete: bool,
    pub status: String,
}

impl From<&RecordStatus> for RecordCheck {
    fn from(status: &RecordStatus) -> Self {
        Self {
            complete: status.is_complete(),
            status: status.to_string(),
        }
    }
}

impl RecordCheck {
    /// The record of a run that wrote it, as the writer knows it: whole once its end
    /// was written, else why not.
    pub fn written(ended: Result<(), String>) -> Self {
        match ended {
            Ok(()) => Self {
                complete: true,
                status: "complete".into(),
            },
            Err(why) => Self {
                complete: false,
                status: format!("not whole: {why}"),
            },
        }
    }
}
