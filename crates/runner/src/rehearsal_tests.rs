use super::*;

fn emulator_pair() -> Team {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/emulator-pair.toml"
    );
    Team::load(std::path::Path::new(path)).expect("the shipped team file")
}

/// The README's harsh fault mix.
fn harsh() -> FaultConfig {
    FaultConfig {
        garble_probability: 0.05,
        drop_probability: 0.05,
        stall_probability: 0.02,
        partial_probability: 0.05,
        interleave_probability: 0.05,
        not_found_probability: 0.02,
        ..FaultConfig::default()
    }
}

fn rehearsed(faults: FaultConfig, seed: u64, duration_s: f64) -> RehearsalOutcome {
    rehearsed_with(faults, seed, duration_s, None)
}

fn rehearsed_with(
    faults: FaultConfig,
    seed: u64,
    duration_s: f64,
    oracle: Option<OracleKind>,
) -> RehearsalOutcome {
    let team = emulator_pair();
    rehearse(&Rehearsal {
        team: &team,
        world: &team,
        seed,
        baud: 38_400,
        duration: Span::from_secs_f64(duration_s).expect("a test duration"),
        faults,
        oracle,
        outputs: None,
    })
    .expect("rehearsed")
}

#[test]
fn a_clean_line_tracks_and_a_seed_gives_the_same_run_twice() {
    let first = rehearsed(FaultConfig::default(), 1, 10.0);
    assert_eq!(first.failures, [None, None]);
    assert_eq!(
        first.truth.len(),
        101,
        "a sample every 0.1 s from 0 to 10 s"
    );
    assert!(
        first.all_in_view_share() > 0.95,
        "{}",
        first.all_in_view_share()
    );
    let second = rehearsed(FaultConfig::default(), 1, 10.0);
    assert_eq!(first.truth, second.truth);
}

#[test]
fn the_fault_mix_without_stalls_keeps_the_target_in_both_views() {
    // The README's mix but its stalls: 84.9 % on these seeds when written; a
    // drop below 75 % is a regression of the driver or the tracker on a faulty
    // line. (With the stalls, the test below.)
    let faults = FaultConfig {
        stall_probability: 0.0,
        ..harsh()
    };
    let shares: Vec<f64> = (1..=20)
        .map(|seed| rehearsed(faults.clone(), seed, 30.0).all_in_view_share())
        .collect();
    let mean = shares.iter().sum::<f64>() / shares.len() as f64;
    assert!(mean > 0.75, "mean {mean:.3}: {shares:?}");
}

#[test]
fn the_harsh_fault_mix_keeps_the_target_in_both_views_nine_tenths_of_the_time() {
    // Issue 10's goal, by the emulated world's truth: the README's mix, a minute
    // per seed. Seeds 1 to 200 gave 92.7 % when written (91.8 % over seeds 1 to
    // 200, 1001 to 1200, ..., 7001 to 7200; 100-seed halves 89.8 to 93.4 %), 3
    // runs below half, none ended early. 200 seeds keep the mean's chance spread
    // (about 1 point) inside the margin; fewer would not.
    let shares: Vec<f64> = (1..=200)
        .map(|seed| {
            let outcome = rehearsed(harsh(), seed, 60.0);
            assert_eq!(outcome.failures, [None, None], "seed {seed}");
            outcome.all_in_view_share()
        })
        .collect();
    let mean = shares.iter().sum::<f64>() / shares.len() as f64;
    let below_half = shares.iter().filter(|&&share| share < 0.5).count();
    assert!(mean >= 0.90, "mean {mean:.3}");
    assert!(below_half <= 10, "{below_half} runs below half");
}

#[test]
fn the_target_waits_for_every_robot_s_first_wheel_command_and_the_robots_do_not() {
    // Seed 5's harsh line keeps robot 2 connecting for over two seconds: the
    // target must not walk off meanwhile, as the emulator's does not; robot 1,
    // driving already, moves as a robot does.
    let clean = rehearsed(FaultConfig::default(), 5, 2.0);
    let harsh = rehearsed(harsh(), 5, 2.0);
    let clean_start = clean.world_start.expect("both drove");
    let harsh_start = harsh.world_start.expect("both drove");
    assert!(clean_start < Duration::from_millis(300), "{clean_start:?}");
    assert!(harsh_start > Duration::from_secs(1), "{harsh_start:?}");
    let team = emulator_pair();
    let world = team.build_world(5).expect("the world");
    for (outcome, start) in [(&clean, clean_start), (&harsh, harsh_start)] {
        assert_eq!(outcome.truth.len(), 21, "0 to 2 s of the target's time");
        // The target as it was built, stamped with the robots' clock of its start.
        let first = truth_of(&world, Time::ZERO + span(start));
        assert_eq!(outcome.truth[0].time, first.time);
        assert_eq!(outcome.truth[0].target, first.target);
        assert_eq!(outcome.in_every_view.len(), outcome.truth.len());
    }
    let moved = |outcome: &RehearsalOutcome, robot: usize| {
        let now = outcome.truth[0].robots[robot];
        let built = truth_of(&world, Time::ZERO).robots[robot];
        (now[0] - built[0]).hypot(now[1] - built[1])
    };
    // The robot that connected first saw the target and crept towards it before its
    // teammate spoke.
    assert!(
        moved(&harsh, 0) > 0.005,
        "robot 1 moved {} m",
        moved(&harsh, 0)
    );
    assert!(moved(&clean, 0) < moved(&harsh, 0));
}

#[test]
fn the_oracle_s_truth_keeps_the_target_in_view_and_its_velocity_alone_does_not() {
    // The harsh mix, seeds 1 to 10, 30 s: 93.2 % with the robots' own estimates,
    // 94.8 % with the truth, 89.9 % with its position alone, 81.1 % with its
    // velocity alone (when written). The truth used to beat the own estimate by 8
    // points: replies dated by the attempt they answer and markers in turn made
    // the difference. The hook must take effect, and the truth keep the target.
    let mean = |oracle| {
        (1..=10)
            .map(|seed| rehearsed_with(harsh(), seed, 30.0, oracle).all_in_view_share())
            .sum::<f64>()
            / 10.0
    };
    let own = mean(None);
    let all = mean(Some(OracleKind::All));
    let position = mean(Some(OracleKind::Position));
    let velocity = mean(Some(OracleKind::Velocity));
    assert!(all > 0.9, "all {all}");
    assert!(
        (all - own).abs() > 1e-6,
        "the oracle changed nothing: {all}"
    );
    assert!(
        velocity < position && velocity < own,
        "velocity {velocity}, position {position}, own {own}"
    );
}

#[test]
fn a_faulty_line_is_reproducible_by_its_seed() {
    let first = rehearsed(harsh(), 3, 8.0);
    let second = rehearsed(harsh(), 3, 8.0);
    assert_eq!(first.truth, second.truth);
    let other = rehearsed(harsh(), 4, 8.0);
    assert_ne!(first.truth, other.truth, "another seed, other faults");
}
