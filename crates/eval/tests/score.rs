//! `eval::score::score_runs` against a simulated run of the same world: the
//! simulator's record split into two hardware-style run directories (one per robot,
//! on the robot clock, stamped a little after their slots, no truth) and the world's
//! truth written as `khepera-emu --truth` writes it (a record), every 0.1 s. Scored, they must
//! give the simulated run's own summary. (`tracker-app score` on the same files is
//! tested in the app's tests.)

use std::path::{Path, PathBuf};

use eval::metrics::{Summary, SummaryBuilder};
use eval::score::{Scored, map_times};
use khepera_firmware::truth::write_truth;
use run_record::dir::{CONFIG_FILE, RECORD_FILE};
use run_record::{Entry, RecordWriter, Sink as _, Truth};
use runner::sim_run::{RunOptions, run_simulation};
use team_file::Team;
use tracker_core::time::{Span, Time};

/// World time 0 on the robot clock: a slot of the 50 ms period, some three years after
/// the clock's epoch, as the emulator's is.
const WORLD0_US: i64 = 97_000_000_000_000;

/// How late after its slot a robot's loop stamps a cycle: up to 3 ms, varying.
fn stamp(robot: u8, time: Time) -> Time {
    let slot = time.as_micros() / 50_000;
    let late = (slot * 7919 + i64::from(robot) * 1000) % 3000;
    Time::from_micros(WORLD0_US + time.as_micros() + late)
}

fn robot_of(entry: &Entry) -> Option<u8> {
    match entry {
        Entry::Cycle(c) => Some(c.robot),
        Entry::Fix(f) => Some(f.robot),
        Entry::Plan(p) => Some(p.robot),
        Entry::Event(e) => Some(e.robot),
        Entry::Header(_) | Entry::Truth(_) | Entry::Forged(_) => None,
    }
}

/// Writes robot `id`'s part of `entries` as its hardware run would: header, config and
/// record in `dir`, the robot's entries on the robot clock. Returns its own summary.
fn hardware_run(team: &Team, id: u8, entries: &[Entry], dir: &Path) -> Summary {
    let header = runner::hardware::header(team, id, "/dev/pts/9");
    let config = toml::to_string_pretty(team).expect("the team serialises");
    std::fs::write(dir.join(CONFIG_FILE), config).expect("config.toml");
    let mut record = RecordWriter::create(&dir.join(RECORD_FILE)).expect("record");
    let mut summary = SummaryBuilder::new(header.expectation.clone(), header.robot_ids.clone());
    let head = Entry::Header(header);
    record.record(&head).expect("header");
    summary.record(&head).expect("header");
    for entry in entries.iter().filter(|e| robot_of(e) == Some(id)) {
        let moved = map_times(entry.clone(), |t| stamp(id, t));
        record.record(&moved).expect("entry");
        summary.record(&moved).expect("entry");
    }
    record.flush().expect("record written");
    summary.finish()
}

/// The world's truth every `step_us`, as khepera-emu writes it (a record on the robot
/// clock, `late` after the records' clock), cut inside its end as a killed emulator
/// leaves it.
fn truth_file(team: &Team, entries: &[Entry], step_us: i64, late: Span, path: &Path) {
    let samples: Vec<Truth> = entries
        .iter()
        .filter_map(|e| match e {
            Entry::Truth(t) if t.time.as_micros() % step_us == 0 => Some(t),
            _ => None,
        })
        .map(|t: &Truth| Truth {
            time: Time::from_micros(WORLD0_US + t.time.as_micros()) + late,
            ..t.clone()
        })
        .collect();
    let world_start = Time::from_micros(WORLD0_US) + late;
    let header = runner::sim_run::truth_header(team);
    write_truth(path, header, world_start, &samples).expect("truth written");
    let bytes = std::fs::read(path).expect("truth");
    std::fs::write(path, &bytes[..bytes.len() - 3]).expect("cut");
}

fn close(name: &str, scored: Option<f64>, simulated: Option<f64>, relative: f64) {
    let (Some(a), Some(b)) = (scored, simulated) else {
        panic!("{name}: scored {scored:?}, simulated {simulated:?}");
    };
    eprintln!("{name}: scored {a:.6e}, simulated {b:.6e}");
    assert!(
        (a - b).abs() <= relative * b.abs(),
        "{name}: scored {a}, simulated {b}"
    );
}

#[test]
fn hardware_runs_scored_against_their_truth_give_the_simulated_summary() {
    let team = Team::built_in("paper-simulation").expect("scenario");
    let mut entries: Vec<Entry> = Vec::new();
    let options = RunOptions {
        seed: 5,
        duration_s: 30.0,
    };
    run_simulation(&team, options, &mut entries).expect("runs");
    let Some(Entry::Header(header)) = entries.first() else {
        panic!("a record starts with its header");
    };
    let simulated = Summary::of_entries(&header.expectation, &header.robot_ids, &entries[1..]);
    let dir = tempfile::tempdir().expect("tempdir");
    let dirs: Vec<PathBuf> = header
        .robot_ids
        .iter()
        .map(|id| dir.path().join(format!("robot{id}-run")))
        .collect();
    for (id, run_dir) in header.robot_ids.iter().zip(&dirs) {
        std::fs::create_dir(run_dir).expect("run dir");
        let own = hardware_run(&team, *id, &entries, run_dir);
        // A hardware run's own summary counts the fixes it made.
        let made = entries
            .iter()
            .filter(|e| matches!(e, Entry::Fix(f) if f.robot == *id))
            .count();
        assert_eq!(own.fixes, made, "robot {id}");
        assert_eq!((own.truth_ticks, own.scored_fixes), (0, 0));
    }
    // At the cycles' own 50 ms, the truth is the simulator's own: the errors agree to
    // the last digit printed, the bound to its sixth.
    let every_tick = dir.path().join("every-tick.bin");
    truth_file(&team, &entries, 50_000, Span::ZERO, &every_tick);
    let exact = eval::score::score_runs(&dirs, &every_tick).expect("scored");
    assert!(exact.stats.truth_cut_short, "the truth's end was cut");
    agree(&exact, &simulated, 1e-5, 1e-9, 0.0);
    // At the emulator's 0.1 s, half the ticks' truth is interpolated between rows. The
    // positions agree as closely, but the headings wiggle from cycle to cycle (the
    // wheels answer each noisy bearing), which rows 0.1 s apart cannot carry: the
    // bearing errors come out some 5 % lower, and the converged spell may start a tick
    // apart.
    let truth = dir.path().join("truth.bin");
    truth_file(&team, &entries, 100_000, Span::ZERO, &truth);
    let scored = eval::score::score_runs(&dirs, &truth).expect("scored");
    agree(&scored, &simulated, 1e-3, 0.1, 1.0);

    // The agreement is no accident: the same truth half a second off the records'
    // clock scores the fixes against where the target was not.
    let late = dir.path().join("late.bin");
    truth_file(&team, &entries, 100_000, Span::from_millis(500), &late);
    let off = eval::score::score_runs(&dirs, &late).expect("scored");
    let rmse = off.summary.snapshot_rmse_m.expect("scored");
    assert!(
        rmse > 1.5 * simulated.snapshot_rmse_m.expect("scored"),
        "{rmse} against a truth 0.5 s late"
    );
}

/// Checks a score against the simulated run's summary: counts exactly, errors within
/// `relative`, bearing errors within `bearing_relative`.
/// `ticks_apart`: how many 50 ms ticks the convergence time may differ by (a truth
/// interpolated between rows can move the start of the converged spell by one).
fn agree(
    scored: &Scored,
    simulated: &Summary,
    relative: f64,
    bearing_relative: f64,
    ticks_apart: f64,
) {
    let s = &scored.summary;
    eprintln!("scored: {s:?}\nsimulated: {simulated:?}");
    assert!(
        scored
            .stats
            .unscored
            .iter()
            .all(|u| u.before + u.after == 0),
        "every cycle is within the truth: {:?}",
        scored.stats
    );
    assert_eq!(s.ticks, simulated.ticks);
    assert_eq!(s.truth_ticks, simulated.ticks);
    assert_eq!(s.fixes, simulated.fixes);
    assert_eq!(s.scored_fixes, simulated.scored_fixes);
    assert!(s.scored_fixes > s.ticks, "both robots' fixes are scored");
    assert_eq!(s.all_in_view_share, simulated.all_in_view_share);
    assert_eq!(s.robots, simulated.robots);
    assert_eq!(s.events_to_converge, simulated.events_to_converge);
    let (Some(at), Some(expected)) = (s.converged_at_s, simulated.converged_at_s) else {
        panic!(
            "converged at: scored {:?}, simulated {:?}",
            s.converged_at_s, simulated.converged_at_s
        );
    };
    assert!(
        (at - expected).abs() <= 0.05 * ticks_apart + 1e-9,
        "converged at (s): scored {at}, simulated {expected}"
    );
    close(
        "duration (s)",
        Some(s.duration_s),
        Some(simulated.duration_s),
        1e-9,
    );
    close(
        "snapshot RMSE (m)",
        s.snapshot_rmse_m,
        simulated.snapshot_rmse_m,
        relative,
    );
    close(
        "bound (m)",
        s.snapshot_bound_m,
        simulated.snapshot_bound_m,
        relative,
    );
    close(
        "estimate RMSE (m)",
        s.estimate_rmse_m,
        simulated.estimate_rmse_m,
        relative,
    );
    let (Some(f), Some(g)) = (
        &s.formation_after_convergence,
        &simulated.formation_after_convergence,
    ) else {
        panic!("both converge: {s:?}");
    };
    // Fractions of a millimetre: the file's rounding to micrometres shows more, and a
    // converged spell that starts a tick apart counts one tick more or less of its
    // largest errors.
    let mm = 10.0 * relative * (1.0 + 2.0 * ticks_apart);
    close(
        "separation RMS (m)",
        Some(f.separation_rms_m),
        Some(g.separation_rms_m),
        mm,
    );
    close(
        "distance RMS (m)",
        Some(f.distance_rms_m),
        Some(g.distance_rms_m),
        mm,
    );
    close(
        "bearing RMS (rad)",
        Some(f.bearing_rms_rad),
        Some(g.bearing_rms_rad),
        bearing_relative,
    );
}
