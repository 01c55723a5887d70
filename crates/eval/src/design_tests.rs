use super::*;

fn options(robots: usize) -> DesignOptions {
    DesignOptions::khepera(robots)
}

#[test]
fn the_scenario_written_loads_with_the_designed_formation() {
    let base = Team::built_in("paper-simulation").expect("built in");
    let problem = problem_of(&base, &options(3));
    let problem = DesignProblem {
        max_range_m: problem.least_range_m().expect("valid").expect("fits"),
        ..problem
    };
    let design = problem.best().expect("fits");
    let text = scenario_text(&base, &problem, &design, "design-3").expect("written");
    let team = Team::from_toml(&text, "design-3").expect("loads");
    assert_eq!(team.robots.len(), 3);
    assert_eq!(team.name, "design-3");
    let formation = &team.tracker.formation;
    assert!((formation.target_distance_m - design.distance_m).abs() < 1e-12);
    let offsets: Vec<f64> = team
        .robots
        .iter()
        .map(|r| r.role.lateral_offset_m(formation))
        .collect();
    for (got, want) in offsets.iter().zip(&design.offsets_m) {
        assert!(
            (got - want).abs() < 1e-12,
            "{offsets:?} {:?}",
            design.offsets_m
        );
    }
    assert_eq!(team.world.camera.max_range_m, problem.max_range_m);
}

#[test]
fn an_arc_is_written_as_slots_with_their_distances_and_loads() {
    let base = Team::built_in("team-3").expect("built in");
    let options = DesignOptions {
        max_range_m: Some(0.40),
        ..options(3)
    };
    let (design, text) = designed_scenario(&base, &options, "arc-3").expect("designed");
    assert_eq!(design.shape, Shape::Arc, "{design:?}");
    let problem = problem_of(&base, &options);
    assert_eq!(problem.turn_radius_m, Some(0.8), "the scenario's circle");
    let abreast = problem.best().expect("three side by side fit 0.40 m");
    assert!(design.bound_m < 0.9 * abreast.bound_m, "{design:?}");
    let team = Team::from_toml(&text, "arc-3").expect("loads");
    let formation = team.tracker.formation;
    assert!((formation.target_distance_m - design.distance_m).abs() < 1e-6);
    for ((robot, &offset), &distance) in team
        .robots
        .iter()
        .zip(&design.offsets_m)
        .zip(&design.distances_m)
    {
        let Role::Slot {
            offset_m,
            distance_m,
        } = robot.role
        else {
            panic!("robot {} is not a slot: {:?}", robot.id, robot.role);
        };
        assert!((offset_m - offset).abs() <= 5e-7 && (distance_m - distance).abs() <= 5e-7);
    }
    // Every robot's bearing plus the written margin stays inside the view.
    for robot in &team.robots {
        let bearing = formation.desired_bearing(robot.role.slot(&formation)).abs();
        assert!(bearing + team.tracker.view_margin_rad < 0.5 * problem.field_of_view_rad);
    }
}

#[test]
fn run_writes_the_scenario_and_the_report() {
    let base = Team::built_in("paper-simulation").expect("built in");
    let dir = tempfile::tempdir().expect("temp dir");
    let report = run(&base, &options(2), "pair", dir.path()).expect("designed");
    assert_eq!(report.files.len(), 2);
    let series = bound_by_margin(&report.problem);
    assert!(
        series.len() >= 2 && series.iter().all(|(_, points)| !points.is_empty()),
        "{series:?}"
    );
    for name in ["pair.toml", "design.md"] {
        let path = dir.path().join(name);
        let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        assert!(size > 100, "{name}: {size} bytes");
    }
    let team = Team::load(&dir.path().join("pair.toml")).expect("loads");
    assert_eq!(
        team.tracker.formation.target_distance_m,
        report.design.distance_m
    );
    assert!(
        report.text.contains("| 8 |"),
        "the team-size table reaches 8"
    );
}

#[test]
fn run_tells_of_each_search_as_it_starts_and_ends() {
    let base = Team::built_in("paper-simulation").expect("built in");
    let dir = tempfile::tempdir().expect("temp dir");
    // Line abreast only: the quick searches.
    let abreast = DesignOptions {
        shapes: Shapes::Abreast,
        ..options(2)
    };
    let events = std::cell::RefCell::new(Vec::new());
    run_with_progress(&base, &abreast, "pair", dir.path(), &|search| {
        events.borrow_mut().push(search);
    })
    .expect("designed");
    let events = events.into_inner();
    assert_eq!(events.len() as u64, 2 * searches(&abreast), "{events:?}");
    for pair in events.chunks(2) {
        assert!(
            matches!(pair, [Search::Started(_), Search::Done]),
            "{pair:?}"
        );
    }
    assert_eq!(events[0], Search::Started("the chosen design"));
    assert_eq!(searches(&abreast), 1 + 7 + 7);
    // The arcs add a search for each team size.
    assert_eq!(searches(&options(2)), 1 + 7 + 7 + 7);
}

#[test]
fn a_team_the_camera_cannot_hold_names_the_range_it_needs() {
    let base = Team::built_in("paper-simulation").expect("built in");
    let problem = problem_of(&base, &options(3));
    let error = problem.best().expect_err("25 cm is short");
    assert!(error.to_string().contains("would have to reach"), "{error}");
    let Err(DesignAppError::NeedsRange {
        abreast_m, arc_m, ..
    }) = best_design(&problem, Shapes::Best)
    else {
        panic!("three robots do not fit the K213");
    };
    // An arc needs less range than line abreast, and fits where it says.
    let arc_m = arc_m.expect("an arc fits at line abreast's range");
    assert!(arc_m < abreast_m, "{arc_m} {abreast_m}");
    let at = DesignProblem {
        max_range_m: arc_m,
        ..problem
    };
    assert!(at.best_arc().is_ok());
    assert!(
        (DesignProblem {
            max_range_m: arc_m - 0.003,
            ..problem
        })
        .best_arc()
        .is_err()
    );
}
