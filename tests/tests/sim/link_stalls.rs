//! A serial link that stalls, seen from the loop: after a cycle, with some chance,
//! the loop waits a second for a reply, takes no picture, sends nothing, and the
//! wheels hold the command it last gave (`[world.faults.link]`, the emulator's
//! `--stall` in the simulator). The emulator's harsh fault mix costs about one cycle
//! in three this way.
//!
//! The tracker sizes its commands for the longest gap it has lately seen between its
//! own cycles (`tracker::HoldEstimate`). Before it did, a turn meant for 0.125 s
//! stood for a second, the robots spun past the target, and on one seed in three the
//! pair lost it within two seconds of the start and never found it again. On a long
//! hold it also rounds the wheel command to stand on its own (the turn first) rather
//! than dithering it over cycles: a dithered command is up to a unit off, and one unit
//! of wheel difference held for a second turns the target out of a 5 degree margin.
//!
//! The seeds were not used to tune anything (seeds 1 to 6 were).

use eval::metrics::Summary;
use integration_tests::{Recording, run, run_seeds};
use team_file::{Team, TeamFile};

const SEEDS: [u64; 8] = [101, 102, 103, 104, 105, 106, 107, 108];
const DURATION_S: f64 = 60.0;

/// The emulator rehearsal's world and tracker, with stalls after `stall_probability`
/// of the cycles.
fn stalling(stall_probability: f64) -> TeamFile {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/emulator-pair.toml");
    let mut file = Team::load(&path)
        .expect("config/emulator-pair.toml")
        .file()
        .clone();
    file.world.faults.link.stall_probability = stall_probability;
    file.world.faults.link.stall_s = 1.0;
    file
}

fn truth_share(summary: &Summary) -> f64 {
    summary
        .truth_all_in_view_share
        .expect("a simulated run has the truth and the cameras' view")
}

#[test]
fn link_stalls_keep_the_target_in_both_views() {
    // 0.3 is what the emulator's harsh mix costs: about 2.3 cycles/s of 8.
    let runs = run_seeds(&stalling(0.3), &SEEDS, DURATION_S);
    let shares: Vec<f64> = runs.iter().map(|(_, s)| truth_share(s)).collect();
    println!("stalls after 30 % of the cycles, in both views by the truth: {shares:.3?}");
    // Before the commands were sized for the hold, 1 seed of these 8 passed 50 %;
    // sized, 7 passed 72 %; held commands rounded to stand, 7 passed 95.8 %. The seed
    // that still fails (102) loses the target in its first 2 s, before the filter
    // knows the target's speed.
    let holding = shares.iter().filter(|&&s| s >= 0.9).count();
    assert!(
        holding >= 7,
        "{holding} of 8 seeds at 90 % or more: {shares:.3?}"
    );
    // A milder link: a mean of 0.841 over these seeds before the sizing, 0.892 after
    // it, 0.976 with held commands rounded to stand.
    let runs = run_seeds(&stalling(0.12), &SEEDS, DURATION_S);
    let shares: Vec<f64> = runs.iter().map(|(_, s)| truth_share(s)).collect();
    let mean = shares.iter().sum::<f64>() / shares.len() as f64;
    println!("stalls after 12 % of the cycles: {shares:.3?}; mean {mean:.3}");
    assert!(mean >= 0.95, "mean {mean:.3}: {shares:.3?}");
}

#[test]
fn stalls_inside_the_cycle_keep_the_target_in_both_views() {
    // On the emulator a reply stalls wherever it falls: often after the cycle's
    // readings and before its frame and wheel command, which then leave a second
    // late while the wheels hold the old command. A stall after a quarter of the
    // cycles, every one inside (seeds 201 to 206, not tuned on):
    // - before the frames were kept 2.5 s (they were dropped at 1 s and the filter
    //   took bearings 1.2 s late) and a held turn was bounded to keep a seen target in
    //   view through two holds: 7.5 to 91.7 %, mean 71.6 %;
    // - with the bound alone: 7.5 to 100 %, mean 71.7 %;
    // - with both: 90.4 to 100 %, mean 97.5 %.
    let mut file = stalling(0.25);
    file.world.faults.link.stall_inside_share = 1.0;
    let runs = run_seeds(&file, &[201, 202, 203, 204, 205, 206], DURATION_S);
    let shares: Vec<f64> = runs.iter().map(|(_, s)| truth_share(s)).collect();
    let mean = shares.iter().sum::<f64>() / shares.len() as f64;
    println!("stalls inside 25 % of the cycles: {shares:.3?}; mean {mean:.3}");
    assert!(mean >= 0.95, "mean {mean:.3}: {shares:.3?}");
    assert!(
        shares.iter().all(|&s| s >= 0.85),
        "a seed below 85 %: {shares:.3?}"
    );
}

/// Robot `id`'s cycles over the run's ticks.
fn cycle_share(recording: &Recording, id: u8) -> f64 {
    let cycles = recording.cycles().filter(|c| c.robot == id).count();
    cycles as f64 / recording.truths().count() as f64
}

#[test]
fn link_stalls_cost_cycles_and_a_clean_link_costs_none() {
    // About 1 / (1 + 0.12 * 8) of the slots run: a stall is eight 0.125 s slots.
    let (recording, stalled) = run(&stalling(0.12), SEEDS[0], DURATION_S);
    for id in [1, 2] {
        let share = cycle_share(&recording, id);
        assert!((0.4..0.65).contains(&share), "robot {id} ran {share:.3}");
    }
    // The cameras' share counts a slot without a cycle as unseen; the truth's does not.
    assert!(stalled.all_in_view_share < 0.7 * truth_share(&stalled));
    let (recording, clean) = run(&stalling(0.0), SEEDS[0], DURATION_S);
    assert_eq!(cycle_share(&recording, 1), 1.0);
    assert!(clean.tracks, "the clean link tracks");
    assert!(truth_share(&clean) >= 0.99, "{}", truth_share(&clean));
    assert!((clean.all_in_view_share - truth_share(&clean)).abs() < 0.02);
}
