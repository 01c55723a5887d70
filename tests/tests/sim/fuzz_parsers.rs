//! Every parser that reads outside input survives mutated and random inputs. CI runs a
//! short campaign; `cargo run --release -p integration-tests --example fuzz` runs the
//! long one (millions of inputs per target).

use integration_tests::fuzz::{fuzz, targets};

#[test]
fn parsers_never_panic_on_mutated_or_random_input() {
    for (name, target, seeds, max_len) in targets() {
        let inputs = if max_len > 2000 { 2_000 } else { 50_000 };
        let stats = fuzz(name, target, &seeds, max_len, inputs, 7)
            .unwrap_or_else(|failure| panic!("{name} panicked: {failure:?}"));
        assert_eq!(stats.inputs, inputs);
        // The mutations must reach both sides of each parser, or they test little.
        assert!(stats.rejected > 0, "{name}: nothing was rejected");
        assert!(
            stats.accepted > 0,
            "{name}: nothing was accepted: {stats:?}"
        );
    }
}
