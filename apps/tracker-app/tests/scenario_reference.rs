#[test]
fn dump() {
    use hal_sim::scenario::Scenario;
    let base = hal_sim::scenario::BUILT_IN[0].1;
    let cases = [
        (
            "estimator bogus",
            base.replace("window_s = 1.0", "window_s = 1.0\nbogus = 3"),
        ),
        (
            "formation offset bogus",
            format!(
                "start = {{ formation = {{ offset = {{ x_m = 0.0, y_m = 0.0, heading_rad = 0.0 }}, bogus = 1 }} }}\n{base}"
            ),
        ),
        ("nan start", base.replace("x_m = 0.362", "x_m = nan")),
        (
            "nan heading",
            base.replace("heading_rad = 1.5184", "heading_rad = nan"),
        ),
        (
            "bad bearing noise",
            base.replace("half_width_rad = 0.02 }", "half_width_rad = 0.02, x = 1 }"),
        ),
        (
            "target bogus",
            base.replace(
                "counter_clockwise = true",
                "counter_clockwise = true\nbogus = 1",
            ),
        ),
        (
            "min_heading nan",
            base.replace(
                "distance_gain = 0.5",
                "distance_gain = 0.5\nmin_heading_speed_mps = nan",
            ),
        ),
        (
            "world wheels zero",
            format!("{base}\n[world.wheels]\nwheel_base_m = 0.0\npulses_per_mm = -1.0\n"),
        ),
        (
            "blob_fraction nan",
            format!("{base}\n[tracker.bearing]\nblob_fraction = nan\n"),
        ),
        (
            "offset role",
            base.replace("role = \"left\"", "role = { offset = 0.045 }"),
        ),
        ("estimator kind only", base.replace("window_s = 1.0", "")),
        (
            "seed big",
            base.replace("seed = 1", "seed = 18446744073709551615"),
        ),
        (
            "formation start",
            base.replace("seed = 1", "seed = 1\nstart = { formation = {} }")
                .replace("[[robots]]\nid = 1", "[[robots]]\nid = 1"),
        ),
    ];
    for (name, text) in cases {
        let r = Scenario::from_toml(&text, "x");
        println!(
            "{name}: {:?}",
            r.map(|s| (s.robots[0].start, s.tracker.estimator.clone()))
                .map_err(|e| e.to_string())
        );
    }
    let hw = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/khepera-pair.toml"
    ))
    .unwrap();
    for (name, text) in [
        (
            "acq 9",
            hw.replace("acquisition_period_id = 1", "acquisition_period_id = 9"),
        ),
        ("watchdog", format!("{hw}watchdog_s = 0.05\n")),
    ] {
        let c: Result<tracker_app::hardware::HardwareConfig, _> = toml::from_str(&text);
        println!(
            "{name}: {:?}",
            c.map_err(|e| e.to_string()).and_then(|c| c
                .identity(1)
                .map(|_| c.link.acquisition_period_id)
                .map_err(|e| e.to_string()))
        );
    }
}
