//! The key expressions a team's frames travel on, and the rules for team names and
//! robot ids. Compiled without the `zenoh` feature so the rules build and test fast.

use crate::error::ZenohRadioError;

/// The first chunk of every key this crate publishes or subscribes to.
pub const KEY_PREFIX: &str = "khepera-tracker";

/// Longest team name accepted: long enough for any sensible name, short enough that a
/// typo'd paste of something else is refused.
pub const MAX_TEAM_LEN: usize = 64;

/// Robot ids: the frame's first byte carries the sender in four bits, 0 is no robot.
pub const ROBOT_IDS: std::ops::RangeInclusive<u8> = 1..=15;

/// Checks that `team` is one plain key-expression chunk: ASCII letters, digits, `-`,
/// `_` and `.`, 1 to [`MAX_TEAM_LEN`] characters.
pub fn check_team(team: &str) -> Result<(), ZenohRadioError> {
    let bad = |reason: String| ZenohRadioError::BadTeam {
        team: team.to_owned(),
        reason,
    };
    if team.is_empty() {
        return Err(bad(
            "it is empty, and an empty chunk is not a valid key expression".into(),
        ));
    }
    let len = team.chars().count();
    if len > MAX_TEAM_LEN {
        return Err(bad(format!(
            "it is {len} characters long, at most {MAX_TEAM_LEN} are allowed"
        )));
    }
    if let Some((at, c)) = team
        .chars()
        .enumerate()
        .find(|(_, c)| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
    {
        let why = match c {
            '/' => {
                "it separates key chunks, so the team would span more than one chunk and \
                    overlap other teams' key space"
            }
            '*' => "it is a wildcard, so the team would match other teams' frames",
            '$' => "it starts zenoh's `$*` wildcard, so the team would match other teams' frames",
            '?' | '#' => "zenoh reserves it (selector parameters and fragments)",
            _ => "only ASCII letters, digits, '-', '_' and '.' are allowed",
        };
        return Err(bad(format!(
            "character {c:?} at position {at} is not allowed: {why}"
        )));
    }
    Ok(())
}

/// Checks that `id` is a robot id the frames can carry (1..=15).
pub fn check_robot_id(id: u8) -> Result<(), ZenohRadioError> {
    if ROBOT_IDS.contains(&id) {
        Ok(())
    } else {
        Err(ZenohRadioError::BadRobotId(id))
    }
}

/// The key robot `id` of `team` publishes its frames on:
/// `khepera-tracker/<team>/robot/<id>/frame`.
pub fn key_expression(team: &str, id: u8) -> Result<String, ZenohRadioError> {
    check_team(team)?;
    check_robot_id(id)?;
    Ok(format!("{KEY_PREFIX}/{team}/robot/{id}/frame"))
}

/// The key every member of `team` subscribes to: `khepera-tracker/<team>/robot/*/frame`.
pub fn subscription_key(team: &str) -> Result<String, ZenohRadioError> {
    check_team(team)?;
    Ok(format!("{KEY_PREFIX}/{team}/robot/*/frame"))
}

/// The sender's id from a key of `team`'s frames, None for any other key (another
/// team, another shape, an id that is not a decimal in 1..=15).
pub fn parse_sender(team: &str, key: &str) -> Option<u8> {
    let rest = key
        .strip_prefix(KEY_PREFIX)?
        .strip_prefix('/')?
        .strip_prefix(team)?
        .strip_prefix("/robot/")?;
    let id = rest.strip_suffix("/frame")?;
    // Only the canonical spelling `key_expression` produces: "3", not "03" or "+3".
    if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) || id.starts_with('0') {
        return None;
    }
    let id: u8 = id.parse().ok()?;
    ROBOT_IDS.contains(&id).then_some(id)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn team_error(team: &str) -> String {
        match key_expression(team, 1) {
            Err(e @ ZenohRadioError::BadTeam { .. }) => e.to_string(),
            other => panic!("team {team:?}: expected a bad team, got {other:?}"),
        }
    }

    #[test]
    fn key_expressions_have_the_documented_shape() {
        assert_eq!(
            key_expression("lab-2.a_b", 7).expect("valid"),
            "khepera-tracker/lab-2.a_b/robot/7/frame"
        );
        assert_eq!(
            subscription_key("red").expect("valid"),
            "khepera-tracker/red/robot/*/frame"
        );
        assert!(key_expression(&"x".repeat(MAX_TEAM_LEN), 15).is_ok());
    }

    #[test]
    fn team_names_that_would_escape_their_chunk_are_refused_with_the_reason() {
        let slash = team_error("red/blue");
        assert!(
            slash.contains("'/'") && slash.contains("more than one chunk"),
            "{slash}"
        );
        let star = team_error("red*");
        assert!(star.contains("'*'") && star.contains("wildcard"), "{star}");
        let dollar = team_error("$*");
        assert!(
            dollar.contains("'$'") && dollar.contains("wildcard"),
            "{dollar}"
        );
        for reserved in ["a?b", "a#b"] {
            let message = team_error(reserved);
            assert!(message.contains("reserves"), "{message}");
        }
        let space = team_error("red team");
        assert!(
            space.contains("' '") && space.contains("position 3"),
            "{space}"
        );
        let accent = team_error("équipe");
        assert!(accent.contains("'é'"), "{accent}");
        assert!(team_error("").contains("empty"));
        let long = team_error(&"x".repeat(MAX_TEAM_LEN + 1));
        assert!(long.contains("65 characters"), "{long}");
    }

    #[test]
    fn robot_ids_outside_1_to_15_are_refused() {
        for bad in [0u8, 16, 255] {
            assert!(
                matches!(key_expression("red", bad), Err(ZenohRadioError::BadRobotId(id)) if id == bad),
                "{bad}"
            );
        }
        assert!(key_expression("red", 1).is_ok());
    }

    #[test]
    fn senders_parse_only_from_the_team_s_canonical_keys() {
        for id in ROBOT_IDS {
            let key = key_expression("red", id).expect("valid");
            assert_eq!(parse_sender("red", &key), Some(id));
        }
        for key in [
            "khepera-tracker/red/robot/0/frame",
            "khepera-tracker/red/robot/16/frame",
            "khepera-tracker/red/robot/03/frame",
            "khepera-tracker/red/robot/+3/frame",
            "khepera-tracker/red/robot/x/frame",
            "khepera-tracker/red/robot//frame",
            "khepera-tracker/red/robot/3/frames",
            "khepera-tracker/red/robot/3",
            "khepera-tracker/reddish/robot/3/frame",
            "khepera-tracker/other/robot/3/frame",
            "other/red/robot/3/frame",
        ] {
            assert_eq!(parse_sender("red", key), None, "{key}");
        }
    }
}
