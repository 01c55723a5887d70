//! A radio attacker on the team's channel (`hal_sim::attack`) against the default
//! scenario: with a team key no forged, replayed or foreign frame is accepted and the
//! pair tracks as without the attacker; without one, the guards keep the genuine
//! teammate in (no lockout) though forgeries get in.

use eval::metrics::{RobotSummary, Summary};
use hal_sim::attack::{Attack, AttackKind};
use integration_tests::{default_scenario, run};
use team_file::TeamFile;

const TEAM_KEY: &str = "5f3c2a9e0b7d4168a1e6c3f2d9b08e47";
const OTHER_KEY: &str = "00112233445566778899aabbccddeeff";
const SEED: u64 = 3;

fn attack(kind: AttackKind) -> Attack {
    Attack {
        start_s: 2.0,
        phantom_offset_m: [0.06, 0.0],
        ..Attack::new(kind, 2)
    }
}

fn scenario(key: Option<&str>, attack: Option<Attack>) -> TeamFile {
    let mut file = default_scenario();
    file.radio.key = key.map(str::to_string);
    file.world.faults.radio.attack = attack;
    file
}

fn robot(summary: &Summary, id: u8) -> &RobotSummary {
    summary
        .robots
        .iter()
        .find(|r| r.id == id)
        .expect("the robot is in the summary")
}

/// Tracks, every step in both views, and robot 1 got the attacker's frames.
fn assert_tracked_under_attack(summary: &Summary, what: &str) -> usize {
    assert!(summary.tracks, "{what}: lost the target");
    assert!(
        summary.all_in_view_share >= 0.99,
        "{what}: in view {:.3}",
        summary.all_in_view_share
    );
    let victim = robot(summary, 1);
    assert!(
        victim.forged_frames > 100,
        "{what}: the attacker sent nothing"
    );
    victim.forged_accepted
}

/// Every frame the attacker sent failed the MAC check, but the last, which may still
/// be on its way (the radio's 20 ms) when the run ends.
fn assert_all_failed_the_mac(victim: &RobotSummary, what: &str) {
    let in_flight = victim.forged_frames - victim.unauthenticated_frames;
    assert!(
        in_flight <= 1,
        "{what}: {} sent, {} failed the MAC",
        victim.forged_frames,
        victim.unauthenticated_frames
    );
}

#[test]
fn with_a_team_key_nothing_forged_replayed_or_foreign_is_accepted() {
    let baseline = run(&scenario(Some(TEAM_KEY), None), SEED, 30.0).1;
    let sealed_by = |key: &str, team: &str, kind| Attack {
        key: Some(key.into()),
        team: Some(team.into()),
        ..attack(kind)
    };
    let cases = [
        ("unsealed forgeries", attack(AttackKind::Forge), 30.0),
        (
            "forgeries under a wrong key",
            sealed_by(OTHER_KEY, "paper-simulation", AttackKind::Forge),
            30.0,
        ),
        (
            "forgeries stamped ahead",
            sealed_by(OTHER_KEY, "paper-simulation", AttackKind::Ahead),
            30.0,
        ),
        (
            "the team's key under another team's name",
            sealed_by(TEAM_KEY, "another-team", AttackKind::Forge),
            30.0,
        ),
        (
            "replays half a second late",
            attack(AttackKind::Replay),
            30.0,
        ),
        (
            "another team on the channel",
            Attack {
                phantom_offset_m: [0.5, 0.0],
                ..sealed_by(OTHER_KEY, "another-team", AttackKind::ForeignTeam)
            },
            30.0,
        ),
    ];
    for (what, attack, duration_s) in cases {
        let replay = attack.kind == AttackKind::Replay;
        let summary = run(&scenario(Some(TEAM_KEY), Some(attack)), SEED, duration_s).1;
        assert_eq!(
            assert_tracked_under_attack(&summary, what),
            0,
            "{what}: forged frames accepted"
        );
        let victim = robot(&summary, 1);
        if !replay {
            // Each failed the MAC, and was counted as such.
            assert_all_failed_the_mac(victim, what);
        }
        // The genuine teammate is still heard, every frame of it.
        assert_eq!(
            victim.accepted_frames,
            robot(&baseline, 1).accepted_frames,
            "{what}: genuine frames lost"
        );
        assert_eq!(
            summary.snapshot_rmse_m, baseline.snapshot_rmse_m,
            "{what}: the fixes changed"
        );
    }
}

#[test]
fn a_frame_replayed_one_stamp_wrap_later_does_not_verify() {
    let replay = Attack {
        start_s: 0.0,
        delay_s: 65.536,
        ..attack(AttackKind::Replay)
    };
    let summary = run(&scenario(Some(TEAM_KEY), Some(replay)), SEED, 75.0).1;
    assert_eq!(assert_tracked_under_attack(&summary, "wrapped replays"), 0);
    let victim = robot(&summary, 1);
    // Stamped like a frame of now, it fails the MAC over the sender's full time.
    assert_all_failed_the_mac(victim, "wrapped replays");
}

#[test]
fn with_a_key_the_paper_scenario_tracks_as_before() {
    let plain = run(&scenario(None, None), SEED, 60.0).1;
    let keyed = run(&scenario(Some(TEAM_KEY), None), SEED, 60.0).1;
    assert_eq!(keyed.all_in_view_share, plain.all_in_view_share);
    assert_eq!(keyed.snapshot_rmse_m, plain.snapshot_rmse_m);
    assert_eq!(keyed.estimate_rmse_m, plain.estimate_rmse_m);
    assert!(plain.robots.iter().all(|r| r.radio_unauthenticated));
    assert!(keyed.robots.iter().all(|r| !r.radio_unauthenticated));
}

#[test]
fn without_a_key_forgeries_get_in_but_do_not_lock_the_teammate_out() {
    let baseline = run(&scenario(None, None), SEED, 30.0).1;
    let genuine_accepted = robot(&baseline, 1).accepted_frames;
    // Where the robot truly is, seeing a phantom 6 cm off: the filter's gate refuses
    // most of it and the pair tracks.
    let summary = run(&scenario(None, Some(attack(AttackKind::Forge))), SEED, 30.0).1;
    let accepted = assert_tracked_under_attack(&summary, "forgeries without a key");
    assert!(accepted > 100, "the attack did not happen ({accepted})");
    let victim = robot(&summary, 1);
    assert_eq!(victim.accepted_frames - accepted, genuine_accepted);
    assert!(victim.refused_bearings > accepted / 2);

    // Stamped 0.9 s ahead and 0.88 m off: by its stamp within reach of the robot's
    // last frame, by the receiver's clock not (a frame stamped ahead buys no reach);
    // and were it accepted as the reference, every genuine frame after it would look
    // too fast a jump. Refused, and the genuine frames all still get in.
    let ahead = Attack {
        pose_offset_m: [0.88, 0.0],
        ..attack(AttackKind::Ahead)
    };
    let summary = run(&scenario(None, Some(ahead)), SEED, 30.0).1;
    let accepted = assert_tracked_under_attack(&summary, "forgeries stamped ahead");
    assert_eq!(accepted, 0);
    let victim = robot(&summary, 1);
    // All refused, but one that may still be on its way when the run ends.
    assert!(
        victim.forged_frames - victim.rejected_frames <= 1,
        "{victim:?}"
    );
    assert_eq!(victim.accepted_frames, genuine_accepted);
}

#[test]
fn with_a_key_a_flood_of_forgeries_at_100_hz_does_not_starve_the_team() {
    // Five forgeries every 50 ms cycle, a pair's radio budget of three usable
    // frames: the forgeries fail the MAC when read and do not use it up, so every
    // genuine frame is still taken the cycle it arrives, and the run is the same.
    let baseline = run(&scenario(Some(TEAM_KEY), None), SEED, 30.0).1;
    let flood = Attack {
        rate_hz: 100.0,
        ..attack(AttackKind::Forge)
    };
    let summary = run(&scenario(Some(TEAM_KEY), Some(flood)), SEED, 30.0).1;
    assert_eq!(assert_tracked_under_attack(&summary, "a flood"), 0);
    let victim = robot(&summary, 1);
    // Every one failed the MAC, but the two the radio's 20 ms still carry at the end.
    assert!(
        victim.forged_frames - victim.unauthenticated_frames <= 2,
        "{victim:?}"
    );
    assert!(victim.forged_frames > 2700, "{victim:?}");
    assert_eq!(
        victim.accepted_frames,
        robot(&baseline, 1).accepted_frames,
        "genuine frames lost"
    );
    assert_eq!(
        victim.frame_age_median_s,
        robot(&baseline, 1).frame_age_median_s
    );
    assert_eq!(summary.estimate_rmse_m, baseline.estimate_rmse_m);
    // The summary says a flood was seen, at the attacker's rate.
    assert!(
        (95..=100).contains(&victim.refused_peak_per_s),
        "{victim:?}"
    );
    assert_eq!(robot(&baseline, 1).refused_peak_per_s, 0);
}
