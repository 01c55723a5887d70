//! Loading and checking: what each file is told when it is wrong.

use super::*;
use tracker_core::planning::Role;

/// The default scenario with its robots' start lines replaced by `start`.
fn without_starts(extra: &str) -> String {
    let text: String = BUILT_IN[0]
        .1
        .lines()
        .filter(|line| !line.starts_with("start = "))
        .map(|line| format!("{line}\n"))
        .collect();
    format!("{extra}\n{text}")
}

#[test]
fn start_formation_places_the_robots_in_the_desired_formation() {
    let scenario =
        Team::from_toml(&without_starts("start = { formation = {} }"), "test").expect("valid");
    let word = Team::from_toml(&without_starts("start = \"formation\""), "word")
        .expect("the plain word works too");
    assert_eq!(word.robots, scenario.robots);
    let typo = Team::from_toml(&without_starts("start = \"formatoin\""), "typo")
        .expect_err("unknown start");
    assert!(typo.to_string().contains("formatoin"), "{typo}");
    // The target starts at (0.4, 0) heading +y: the midpoint is 0.2 m behind it.
    let left = scenario.robots[0].start_pose();
    let right = scenario.robots[1].start_pose();
    assert!(
        (left.x() - 0.355).abs() < 1e-12 && (left.y() + 0.2).abs() < 1e-12,
        "{left:?}"
    );
    assert!((right.x() - 0.445).abs() < 1e-12, "{right:?}");
    assert!((left.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert!(
        scenario.blind_at_start().is_empty(),
        "in formation both see it"
    );
    // Written back, the starts are explicit.
    assert_eq!(scenario.start, StartConfig::Given);
    let again = Team::from_toml(&toml::to_string(scenario.file()).expect("toml"), "again")
        .expect("reloads");
    assert_eq!(again.robots, scenario.robots);

    let turned = Team::from_toml(
        &without_starts(
            "start = { formation = { offset = { x_m = 0.0, y_m = 0.0, heading_rad = 0.6 } } }",
        ),
        "test",
    )
    .expect("valid");
    assert_eq!(
        turned.blind_at_start(),
        vec![1, 2],
        "turned 34 degrees away"
    );
}

#[test]
fn a_robot_without_a_start_is_named() {
    let error = Team::from_toml(&without_starts(""), "test").expect_err("no starts");
    assert!(
        error.to_string().contains("robot 1 has no start"),
        "{error}"
    );
}

#[test]
fn a_run_shorter_than_a_control_period_is_refused() {
    let mut scenario = Team::built_in("paper-simulation").expect("valid");
    // The paper's control period is 0.05 s: one step is the shortest run.
    assert_eq!(
        scenario.set_duration(1e-9).unwrap_err(),
        "1e-9 s: shorter than one control period (0.05 s), the run would take no step"
    );
    assert!(scenario.set_duration(0.05).is_ok());
    let text = BUILT_IN[0]
        .1
        .replacen("duration_s = 120.0", "duration_s = 0.01", 1);
    assert_ne!(
        text, BUILT_IN[0].1,
        "the paper's file gives duration_s = 120.0"
    );
    let error = Team::from_toml(&text, "short").expect_err("shorter than a period");
    assert!(
        error
            .to_string()
            .contains("duration_s = 0.01 s: shorter than one control period"),
        "{error}"
    );
}

#[test]
fn runaway_runs_and_files_are_refused() {
    let mut scenario = Team::built_in("paper-simulation").expect("valid");
    assert!(scenario.set_duration(MAX_DURATION_S).is_ok());
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e12] {
        assert!(scenario.set_duration(bad).is_err(), "{bad}");
    }
    let dir = std::env::temp_dir().join(format!("scenario-size-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let big = dir.join("big.toml");
    std::fs::write(&big, vec![b'#'; MAX_FILE_BYTES as usize + 1]).expect("write");
    let error = Team::load(&big).expect_err("too large");
    assert!(matches!(error, TeamError::TooLarge { .. }), "{error}");
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn a_scenario_beyond_the_radio_frames_positions_is_refused() {
    let far = BUILT_IN[0]
        .1
        .replace("centre = [0.0, 0.0]", "centre = [3.0, 0.0]");
    let error = Team::from_toml(&far, "far").expect_err("outside the frame");
    assert!(error.to_string().contains("radio frame"), "{error}");
    // The circle reaches x = centre + 0.4; the formation 0.22 m + 0.1 m beyond it.
    let near = BUILT_IN[0]
        .1
        .replace("centre = [0.0, 0.0]", "centre = [2.5, 0.0]");
    Team::from_toml(&near, "near").expect("3.22 m at most: inside");
    let edge = BUILT_IN[0]
        .1
        .replace("centre = [0.0, 0.0]", "centre = [2.6, 0.0]");
    assert!(Team::from_toml(&edge, "edge").is_err(), "3.32 m: outside");
}

#[test]
fn every_built_in_scenario_loads() {
    for (name, _) in BUILT_IN {
        Team::built_in(name).expect("built-in scenario is valid");
    }
}

#[test]
fn a_robot_s_own_calibration_overrides_the_team_s() {
    let base = BUILT_IN[0].1;
    let own = base.replacen(
        "[[robots]]\nid = 1",
        "[[robots]]\nid = 1\nwheel_base_m = 0.0545\ncalibration_table = [[0.0, 0.33], [64.0, -0.3]]",
        1,
    );
    assert_ne!(own, base, "the default scenario lists robot 1 first");
    let scenario = Team::from_toml(&own, "test").expect("valid");
    let first = scenario.tracker_config(0);
    assert_eq!(first.wheels.wheel_base_m, 0.0545);
    assert_eq!(
        first.camera.calibration_table,
        Some(vec![[0.0, 0.33], [64.0, -0.3]])
    );
    let second = scenario.tracker_config(1);
    assert_eq!(
        second.wheels.wheel_base_m,
        scenario.tracker.wheels.wheel_base_m
    );
    assert_eq!(second.camera.calibration_table, None);
    // A bad table names the robot it belongs to.
    let bad = base.replacen(
        "[[robots]]\nid = 1",
        "[[robots]]\nid = 1\ncalibration_table = [[10.0, 0.1], [5.0, 0.2]]",
        1,
    );
    let err = Team::from_toml(&bad, "test").unwrap_err().to_string();
    assert!(
        err.contains("robot 1") && err.contains("calibration"),
        "{err}"
    );
}

#[test]
fn unknown_keys_and_bad_values_are_named() {
    let base = BUILT_IN[0].1;
    let unknown = format!("{base}\nbogus_key = 3\n");
    let err = Team::from_toml(&unknown, "test").unwrap_err().to_string();
    assert!(err.contains("bogus_key"), "{err}");
    let negative = base.replace("max_range_m = 0.25", "max_range_m = -0.25");
    assert_ne!(negative, base, "the default scenario sets max_range_m");
    let err = Team::from_toml(&negative, "test").unwrap_err().to_string();
    assert!(err.contains("max_range_m"), "{err}");
    let wide = base.replace("separation_m = 0.09", "separation_m = 0.2");
    let err = Team::from_toml(&wide, "test").unwrap_err().to_string();
    assert!(err.contains("formation"), "{err}");
    let err = Team::built_in("nope").unwrap_err().to_string();
    assert!(err.contains("paper-simulation"), "{err}");
    // A key of another estimator kind is an error, not silently ignored.
    let mixed = base.replace(
        "kind = \"bearing_filter\"\n",
        "kind = \"bearing_filter\"\nwindow_s = 1.0\n",
    );
    assert_ne!(mixed, base, "the default scenario sets the bearing filter");
    let err = Team::from_toml(&mixed, "test").unwrap_err().to_string();
    assert!(err.contains("window_s"), "{err}");
}

/// The default scenario's text with `from` replaced by `to` (which must occur).
fn edited(from: &str, to: &str) -> String {
    let base = BUILT_IN[0].1;
    let text = base.replacen(from, to, 1);
    assert_ne!(text, base, "the default scenario has {from:?}");
    text
}

#[test]
fn the_shipped_team_file_is_the_same_kind_of_file() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/khepera-pair.toml");
    let team = Team::load(&path).expect("the shipped team file loads");
    assert_eq!(team.robots.len(), 2);
    let second = team.index_of(2).expect("robot 2 is in it");
    assert_eq!(
        team.identity(second).teammates,
        vec![(1, team.robots[0].role)]
    );
    let unknown = team.index_of(3).expect_err("no robot 3").to_string();
    assert!(
        unknown.contains("robot 3") && unknown.contains("1, 2"),
        "{unknown}"
    );
}

/// `text` without the table whose header starts at byte `at` (up to the next header).
fn without_table_at(text: &str, at: usize) -> String {
    let next = text[at + 1..]
        .find("\n[")
        .map_or(text.len(), |i| at + 1 + i);
    format!("{}{}", &text[..at], &text[next..])
}

#[test]
fn a_file_without_a_target_runs_real_robots_but_not_the_simulator() {
    let text = BUILT_IN[0].1;
    let target_at = text
        .find("[target]")
        .expect("the default scenario has a target");
    let without = without_table_at(text, target_at);
    let team = Team::from_toml(&without, "no target").expect("robots and tracker suffice");
    assert!(team.blind_at_start().is_empty(), "nothing to be blind to");
    let error = team.target_path().expect_err("no target to simulate");
    assert!(matches!(error, TeamError::NoTarget { .. }), "{error}");
    let formation = format!("start = \"formation\"\n{without}");
    let error = Team::from_toml(&formation, "no target").expect_err("nothing to stand behind");
    assert!(error.to_string().contains("[target]"), "{error}");
}

#[test]
fn a_team_of_one_is_refused() {
    let text = BUILT_IN[0].1;
    let second = text.rfind("[[robots]]").expect("two robots");
    let first = text.find("[[robots]]").expect("two robots");
    assert!(first < second);
    let one = without_table_at(text, second);
    let error = Team::from_toml(&one, "one").expect_err("triangulation needs two");
    assert!(error.to_string().contains("at least 2"), "{error}");
}

#[test]
fn link_and_world_values_are_checked_at_load() {
    for (setting, field) in [
        ("[link]\nwatchdog_s = 0.05\n", "watchdog_s"),
        ("[link]\nwatchdog_s = nan\n", "watchdog_s"),
        ("[link]\nwheels_refresh_s = 2.5\n", "wheels_refresh_s"),
        ("[link]\nwheels_refresh_s = -0.1\n", "wheels_refresh_s"),
        ("[link]\nwheels_refresh_s = nan\n", "wheels_refresh_s"),
        (
            "[link]\nacquisition_period_id = 8\n",
            "acquisition_period_id",
        ),
    ] {
        let text = format!("{}\n{setting}", BUILT_IN[0].1);
        let error = Team::from_toml(&text, "link").expect_err(setting);
        assert!(error.to_string().contains(field), "{setting}: {error}");
    }
    let text = format!("{}\n[link]\nacquisition_period_id = 7\n", BUILT_IN[0].1);
    Team::from_toml(&text, "link").expect("7 is the K213's slowest period");
    let text = format!("{}\n[link]\nwheels_refresh_s = 2.4\n", BUILT_IN[0].1);
    let team = Team::from_toml(&text, "link").expect("just inside the 2.5 s watchdog");
    assert_eq!(team.link.wheels_refresh_s, 2.4);
    let wheel = edited("[world]", "[world.wheels]\nwheel_base_m = 0.0\n\n[world]");
    let error = Team::from_toml(&wheel, "wheels").expect_err("no wheel base");
    assert!(error.to_string().contains("wheels.wheel_base_m"), "{error}");
}

#[test]
fn a_loaded_team_builds_its_trackers_without_checking_again() {
    let team = Team::built_in(DEFAULT_SCENARIO).expect("valid");
    let tracker = team.tracker(1);
    assert_eq!(tracker.id(), team.robots[1].id);
    assert_eq!(tracker.config(), team.tracker_config(1));
    // A clone shares the target's table rather than copying it.
    let clone = team.clone();
    assert!(std::ptr::eq(
        team.target_path().expect("target"),
        clone.target_path().expect("target")
    ));
}

#[test]
fn durations_are_checked_in_one_place() {
    assert_eq!(check_duration(1.5), Ok(Span::from_micros(1_500_000)));
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, MAX_DURATION_S * 1.01] {
        assert!(check_duration(bad).is_err(), "{bad}");
    }
    assert!(check_duration(MAX_DURATION_S).is_ok());
    let error = Team::from_toml(&edited("duration_s = ", "duration_s = -"), "negative")
        .expect_err("negative duration");
    assert!(error.to_string().contains("duration_s"), "{error}");
}

#[test]
fn the_emulator_team_file_is_the_default_scenario_s_world() {
    // The emulator rehearsal reads one file for the world and the trackers: it must
    // stay the default scenario's world, or the README's rehearsal stops tracking.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/emulator-pair.toml");
    let rehearsal = Team::load(&path).expect("the emulator team file loads");
    let default = Team::built_in(DEFAULT_SCENARIO).expect("valid");
    assert_eq!(rehearsal.robots, default.robots);
    assert_eq!(rehearsal.file().target, default.file().target);
    // The same world, integrated in 5 ms steps: they divide the rehearsal's 0.125 s
    // control period, so the simulator's truth falls on its cycles.
    let mut world = rehearsal.world.clone();
    assert_eq!(world.physics_step_s, 0.005);
    world.physics_step_s = default.world.physics_step_s;
    assert_eq!(world, default.world);
    assert_eq!(rehearsal.tracker.formation, default.tracker.formation);
}

/// The default scenario with its `[target]` table replaced by `target`.
fn with_target(target: &str) -> String {
    let text = BUILT_IN[0].1;
    let at = text
        .find("[target]")
        .expect("the default scenario has a target");
    let without = without_table_at(text, at);
    format!("{without}\n[target]\n{target}\n")
}

#[test]
fn a_target_that_leaves_the_radio_frame_late_in_the_run_is_refused() {
    // Inside at the start, 0.4 + 0.03 * 120 = 4.0 m up by the end: every second of
    // the run is sampled, not only its start.
    let up = "kind = \"line\"\nstart = [0.4, 0.0]\nheading_rad = 1.5708\nspeed_mps = 0.03";
    let error = Team::from_toml(&with_target(up), "up").expect_err("leaves in y");
    let said = error.to_string();
    assert!(said.contains("radio frame"), "{said}");
    // It passes 3.2767 - hypot(0.2, 0.045) - 0.1 = 2.972 m (the farthest robot's slot
    // from the target, and a margin) at 99.06 s: the sample of 100 s.
    assert!(said.contains("at 100.0 s"), "{said}");
    let mut team = Team::from_toml(
        &with_target(&up.replace("speed_mps = 0.03", "speed_mps = 0.0")),
        "still",
    )
    .expect("a still target inside the frame");
    assert!(team.set_duration(1e5).is_ok(), "still, it never leaves");
}

#[test]
fn robots_starting_outside_the_frame_or_with_no_heading_are_refused() {
    for (start, needle) in [
        (
            "x_m = 3.3, y_m = 0.0, heading_rad = 1.5708",
            "starts at (3.300, 0.000)",
        ),
        (
            "x_m = 0.0, y_m = -3.3, heading_rad = 1.5708",
            "starts at (0.000, -3.300)",
        ),
        (
            "x_m = 0.362, y_m = -0.207, heading_rad = nan",
            "robot 1 starts with heading_rad = NaN: must be a finite number",
        ),
        (
            "x_m = nan, y_m = -0.207, heading_rad = 1.5708",
            "robot 1 starts at (NaN, -0.207) m: x_m and y_m must be finite",
        ),
    ] {
        let text = BUILT_IN[0].1.replacen(
            "start = { x_m = 0.362, y_m = -0.207, heading_rad = 1.5184 }",
            &format!("start = {{ {start} }}"),
            1,
        );
        assert_ne!(
            text, BUILT_IN[0].1,
            "the default scenario starts robot 1 there"
        );
        let error = Team::from_toml(&text, "start").expect_err(start);
        assert!(error.to_string().contains(needle), "{start}: {error}");
    }
}

#[test]
fn a_formation_start_is_moved_by_its_offset_in_the_formation_s_frame() {
    // The target starts at (0.4, 0) heading +y, so forward is +y and left is -x: the
    // midpoint moves from (0.4, -0.2) by 0.02 forward and 0.01 left.
    let offset =
        "start = { formation = { offset = { x_m = 0.02, y_m = 0.01, heading_rad = 0.1 } } }";
    let text: String = BUILT_IN[0]
        .1
        .lines()
        .filter(|line| !line.starts_with("start = "))
        .map(|line| format!("{line}\n"))
        .collect();
    let team = Team::from_toml(&format!("{offset}\n{text}"), "offset").expect("valid");
    let left = team.robots[0].start_pose();
    assert!((left.x() - 0.345).abs() < 1e-12, "{left:?}");
    assert!((left.y() + 0.18).abs() < 1e-12, "{left:?}");
    assert!((left.heading - (std::f64::consts::FRAC_PI_2 + 0.1)).abs() < 1e-12);
}

#[test]
fn the_seed_and_the_true_bearing_noise_are_the_file_s() {
    let mut team = Team::built_in(DEFAULT_SCENARIO).expect("valid");
    team.set_seed(77);
    assert_eq!(team.seed, 77);
    // Uniform in +-0.02 rad: sigma 0.02 / sqrt(3).
    assert!((team.true_bearing_sigma() - 0.02 / 3f64.sqrt()).abs() < 1e-15);
    let noise = "bearing_noise = { kind = \"uniform\", half_width_rad = 0.02 }";
    let text = BUILT_IN[0].1.replace(
        noise,
        "bearing_noise = { kind = \"gaussian\", std_rad = 0.007 }",
    );
    assert_ne!(text, BUILT_IN[0].1, "the default scenario sets the noise");
    let gaussian = Team::from_toml(&text, "gaussian");
    let gaussian = gaussian.expect("a gaussian camera");
    assert!((gaussian.true_bearing_sigma() - 0.007).abs() < 1e-15);
}

#[test]
fn a_file_of_exactly_the_limit_is_read() {
    let dir = std::env::temp_dir().join(format!("team-size-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("limit.toml");
    std::fs::write(&path, vec![b'#'; MAX_FILE_BYTES as usize]).expect("write");
    let text = read_config_file(&path).expect("exactly the limit is allowed");
    assert_eq!(text.len() as u64, MAX_FILE_BYTES);
    std::fs::remove_dir_all(&dir).expect("clean up");
}

/// The default scenario, robots placed in formation, with more robots of `roles`
/// (radio ids 3, 4, ...) and `tracker` lines set (a `key = value` per line, in
/// `[tracker.formation]` or as given).
fn team_of(roles: &[&str], formation: &str) -> String {
    let mut text = without_starts("start = \"formation\"").replacen(
        "[tracker.formation]\nseparation_m = 0.09\ntarget_distance_m = 0.20",
        &format!("[tracker.formation]\n{formation}"),
        1,
    );
    for (i, role) in roles.iter().enumerate() {
        text.push_str(&format!("\n[[robots]]\nid = {}\nrole = {role}\n", i + 3));
    }
    text
}

#[test]
fn roles_are_written_plainly_and_a_bare_offset_says_how() {
    let formation = "separation_m = 0.16\ntarget_distance_m = 0.30";
    for role in ["{ offset_m = 0.0 }", "{ offset = 0.0 }"] {
        // The outer robots are 0.34 m from the target: a longer camera range.
        let text = team_of(&[role], formation).replace("max_range_m = 0.25", "max_range_m = 0.35");
        let team = Team::from_toml(&text, "three").expect("a third robot in the middle");
        assert_eq!(team.robots[2].role, Role::Offset(0.0));
        // Written back as offset_m, and read again.
        let again = Team::from_toml(&toml::to_string(team.file()).expect("toml"), "again")
            .expect("reloads");
        assert_eq!(again.robots[2].role, Role::Offset(0.0));
    }
    let bare = Team::from_toml(&team_of(&["\"offset\""], formation), "bare")
        .expect_err("an offset role needs its offset");
    assert!(
        bare.to_string().contains("role = { offset_m = 0.0 }"),
        "{bare}"
    );
    let unknown =
        Team::from_toml(&team_of(&["\"middle\""], formation), "unknown").expect_err("no such role");
    assert!(
        unknown.to_string().contains("\"middle\" is not known"),
        "{unknown}"
    );
}

#[test]
fn a_slot_with_its_own_distance_is_read_placed_and_written_back() {
    // Robot 3 straight behind the pair, 0.09 m farther back: an arc of three.
    let formation = "separation_m = 0.11\ntarget_distance_m = 0.25";
    let text = team_of(&["{ offset_m = 0.0, distance_m = 0.34 }"], formation)
        .replace("max_range_m = 0.25", "max_range_m = 0.35");
    let team = Team::from_toml(&text, "arc").expect("a third robot behind the pair");
    let role = team.robots[2].role;
    assert_eq!(
        role,
        Role::Slot {
            offset_m: 0.0,
            distance_m: 0.34
        }
    );
    let start = team.robots[2].start_pose();
    let left = team.robots[0].start_pose();
    let right = team.robots[1].start_pose();
    // Placed 0.09 m behind the pair's midpoint, on its midline.
    let midpoint = 0.5 * (left.position.coords + right.position.coords);
    let back = midpoint - start.position.coords;
    assert!((back.norm() - 0.09).abs() < 1e-9, "{back:?}");
    let again =
        Team::from_toml(&toml::to_string(team.file()).expect("toml"), "again").expect("reloads");
    assert_eq!(again.robots[2].role, role);
    // Straight behind robot 1 instead: robot 1's body hides the target from it.
    let hidden = Team::from_toml(
        &team_of(&["{ offset_m = 0.055, distance_m = 0.34 }"], formation)
            .replace("max_range_m = 0.25", "max_range_m = 0.35"),
        "hidden",
    )
    .expect_err("on robot 1's line of sight");
    let text = hidden.to_string();
    assert!(
        text.contains("robot 1 would stand") && text.contains("from robot 3's line of sight"),
        "{text}"
    );
    let ahead = Team::from_toml(
        &team_of(&["{ offset_m = 0.0, distance_m = -0.1 }"], formation),
        "ahead",
    )
    .expect_err("ahead of the target");
    assert!(
        ahead
            .to_string()
            .contains("robot 3's role has offset_m = 0.000 and distance_m = -0.100"),
        "{ahead}"
    );
}

#[test]
fn an_infeasible_team_names_its_robots_and_the_constraint() {
    // A robot in the middle of the default pair: 0.045 m from each, bodies need 0.08.
    let error = Team::from_toml(
        &team_of(
            &["{ offset_m = 0.0 }"],
            "separation_m = 0.09\ntarget_distance_m = 0.20",
        ),
        "narrow",
    )
    .expect_err("no room in the middle");
    let text = error.to_string();
    assert!(
        text.contains("robots 3 and 2 stand 0.045 m apart") && text.contains("0.080 m"),
        "{text}"
    );
    let same = Team::from_toml(
        &team_of(
            &["\"left\""],
            "separation_m = 0.09\ntarget_distance_m = 0.20",
        ),
        "same",
    )
    .expect_err("two robots in one place");
    assert!(
        same.to_string()
            .contains("robots 1 and 3 have the same place"),
        "{same}"
    );
    // Far to the left, robot 3 would see the target 33.0 deg off its axis.
    let wide = Team::from_toml(
        &team_of(
            &["{ offset_m = 0.13 }"],
            "separation_m = 0.09\ntarget_distance_m = 0.20",
        ),
        "wide",
    )
    .expect_err("out of view");
    assert!(
        wide.to_string()
            .contains("robot 3 (offset +0.130 m) would see the target 33.0 deg off"),
        "{wide}"
    );
    let nine: Vec<String> = (0..7)
        .map(|i| format!("{{ offset_m = {} }}", 0.1 * f64::from(i) + 1.0))
        .collect();
    let roles: Vec<&str> = nine.iter().map(String::as_str).collect();
    let error = Team::from_toml(
        &team_of(&roles, "separation_m = 0.09\ntarget_distance_m = 0.20"),
        "nine",
    )
    .expect_err("too many");
    assert!(
        error.to_string().contains("9 given") && error.to_string().contains("at most 8"),
        "{error}"
    );
}

#[test]
fn radio_reads_default_to_two_per_teammate_and_too_few_are_refused() {
    // A pair reads 3 a cycle, six robots 10: each teammate's frame of the cycle and
    // one more, so a queue left by a stall shrinks.
    let pair = Team::built_in("team-2").expect("team-2");
    assert_eq!(pair.link.radio_reads_per_cycle, None);
    assert_eq!(pair.radio_reads_per_cycle(), 3);
    let six = Team::built_in("team-6").expect("team-6");
    assert_eq!(six.radio_reads_per_cycle(), 10);
    assert_eq!(six.link.radio_reads(15), MAX_RADIO_PER_CYCLE);
    // Set by hand, it is the file's, and it must keep up with the teammates.
    let text = toml::to_string(six.file()).expect("toml");
    let with = |reads: usize| {
        text.replace(
            "[link]\n",
            &format!("[link]\nradio_reads_per_cycle = {reads}\n"),
        )
    };
    let five = Team::from_toml(&with(5), "five").expect("one per teammate keeps up");
    assert_eq!(five.link.radio_reads(5), 5);
    let error = Team::from_toml(&with(3), "three").expect_err("3 for 5 teammates");
    let message = error.to_string();
    assert!(
        message.contains("radio_reads_per_cycle = 3") && message.contains("5 teammates"),
        "{message}"
    );
    // Written back without the key when it was not given.
    assert!(!text.contains("radio_reads_per_cycle"), "{text}");
}

/// The default scenario with `radio` as its `[radio]` section.
fn with_radio(radio: &str) -> String {
    format!("{}\n[radio]\n{radio}\n", BUILT_IN[0].1)
}

#[test]
fn a_radio_key_is_read_used_and_never_written_back() {
    let hex = "5f3c2a9e0b7d4168a1e6c3f2d9b08e47";
    let team = Team::from_toml(&with_radio(&format!("key = \"{hex}\"")), "keyed").expect("valid");
    assert!(team.frame_auth().is_keyed());
    assert!(team.tracker(0).frames_authenticated());
    let written = toml::to_string(&team).expect("serialises");
    assert!(
        !written.contains(hex),
        "the key was written back:\n{written}"
    );
    let plain = Team::built_in("paper-simulation").expect("valid");
    assert!(!plain.frame_auth().is_keyed());
    assert!(!plain.tracker(0).frames_authenticated());
}

#[test]
fn a_key_file_is_found_beside_the_team_file_and_bad_keys_are_named() {
    let dir = std::env::temp_dir().join(format!("team-file-key-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a directory");
    let key = dir.join("team.key");
    std::fs::write(&key, "5f3c2a9e0b7d4168a1e6c3f2d9b08e47\n").expect("key");
    let path = dir.join("team.toml");
    std::fs::write(&path, with_radio("key_file = \"team.key\"")).expect("team file");
    let mode = |bits| {
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(bits)).expect("chmod");
    };
    mode(0o600);
    let team = Team::load(&path).expect("the key file is beside the team file");
    assert!(team.frame_auth().is_keyed());
    // Readable by the group or by others, or writable by them: refused, saying how.
    for bits in [0o644, 0o640, 0o604, 0o620] {
        mode(bits);
        let open = Team::load(&path).expect_err("a key others can read");
        assert!(
            open.to_string()
                .contains(&format!("chmod 600 {}", key.display()))
                && open.to_string().contains(&format!("mode {bits:03o}")),
            "{open}"
        );
    }
    mode(0o400);
    assert!(Team::load(&path).is_ok(), "read-only for its owner is fine");
    let short = Team::from_toml(&with_radio("key = \"abc\""), "short").expect_err("short key");
    assert!(
        short.to_string().contains("32 hexadecimal digits"),
        "{short}"
    );
    let both = Team::from_toml(
        &with_radio("key = \"5f3c2a9e0b7d4168a1e6c3f2d9b08e47\"\nkey_file = \"x\""),
        "both",
    )
    .expect_err("both");
    assert!(both.to_string().contains("not both"), "{both}");
    let missing = Team::from_toml(
        &with_radio("key_file = \"/nonexistent/team.key\""),
        "missing",
    )
    .expect_err("missing");
    assert!(
        missing
            .to_string()
            .contains("cannot read the radio key file"),
        "{missing}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_link_wait_and_retry_count_has_a_ceiling() {
    let team = |link: &str| {
        let text = format!("{}\n[link]\n{link}\n", without_link(BUILT_IN[0].1));
        Team::from_toml(&text, "test")
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    team("stall_wait_ms = 10000").expect("the ceiling itself is allowed");
    for (key, too_much) in [
        ("stall_wait_ms", "18446744073709551615"),
        ("stall_wait_ms", "10001"),
        ("reply_slack_ms", "5001"),
        ("min_reply_slack_ms", "18446744073709551615"),
        ("drain_quiet_ms", "1001"),
        ("boot_drain_ms", "5001"),
        ("retries", "4294967295"),
        ("retries", "11"),
    ] {
        let err = team(&format!("{key} = {too_much}")).expect_err(key);
        assert!(
            err.contains(&format!("link.{key} = {too_much}: must be at most")),
            "{key}: {err}"
        );
    }
}

/// `text` without its `[link]` table, if it has one (the next table ends it).
fn without_link(text: &str) -> String {
    let Some(start) = text.find("\n[link]\n") else {
        return text.to_string();
    };
    let rest = &text[start + 1..];
    let end = rest[1..].find("\n[").map_or(rest.len(), |i| i + 2);
    format!("{}{}", &text[..start + 1], &rest[end..])
}

#[test]
fn a_name_with_a_control_character_is_refused_as_written() {
    let shipped = BUILT_IN[0].1;
    let first = shipped
        .lines()
        .find(|line| line.starts_with("name = "))
        .expect("a name line");
    for (name, shown) in [
        (r#""a\nwarning: forged""#, r#"name = "a\nwarning: forged""#),
        (r#""tab\there""#, r#"name = "tab\there""#),
        (r#""  ""#, r#"name = "  ": must not be empty"#),
    ] {
        let text = shipped.replacen(first, &format!("name = {name}"), 1);
        let error = Team::from_toml(&text, "named").expect_err(name);
        let said = error.to_string();
        assert!(said.contains(shown), "{said}");
        assert!(!said.contains('\n'), "the message is one line: {said}");
    }
    let fine = shipped.replacen(first, "name = \"paper run, 2 robots\"", 1);
    assert!(Team::from_toml(&fine, "named").is_ok());
}
