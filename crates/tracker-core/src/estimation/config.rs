//! Which target estimator a configuration asks for, and building it: the one module
//! that knows every implementation.

use super::estimator::TargetEstimator;
use super::filter::{BearingFilter, FilterConfig};
use super::motion::{LineFitEstimator, TwoFixEstimator};
use super::quadratic::QuadraticFitEstimator;
use crate::time::{OutOfRange, Span};

/// Which estimator a scenario asks for: `{ kind = "bearing_filter" }` (the recursive
/// filter, its keys in [`FilterConfig`]), `{ kind = "two_fix", min_baseline_s = 0.5 }`,
/// `{ kind = "line_fit", window_s = 1.0 }` or `{ kind = "quadratic_fit", window_s = 2.0 }`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EstimatorConfig {
    TwoFix { min_baseline_s: f64 },
    LineFit { window_s: f64 },
    QuadraticFit { window_s: f64 },
    BearingFilter(FilterConfig),
}

/// Longest estimator window or baseline accepted.
pub const MAX_ESTIMATOR_WINDOW_S: f64 = 60.0;

impl EstimatorConfig {
    /// The window (or baseline) in seconds, under its name in the file.
    pub fn window_s(&self) -> (&'static str, f64) {
        match *self {
            Self::TwoFix { min_baseline_s } => ("estimator.min_baseline_s", min_baseline_s),
            Self::LineFit { window_s } | Self::QuadraticFit { window_s } => {
                ("estimator.window_s", window_s)
            }
            Self::BearingFilter(filter) => ("estimator.lag_s", filter.lag_s),
        }
    }

    /// Builds the estimator, its window in seconds converted here: an error if it
    /// is not a time the clock can hold.
    pub fn build(&self) -> Result<Box<dyn TargetEstimator>, OutOfRange> {
        Ok(self.build_with(Span::from_secs_f64(self.window_s().1)?))
    }

    /// Builds the estimator with its window (or the filter's lag) already a span, as
    /// the tracker's checked [`Timing`](crate::tracker::Timing) holds it.
    pub fn build_with(&self, window: Span) -> Box<dyn TargetEstimator> {
        let window = window.max(Span::ZERO);
        match self {
            Self::TwoFix { .. } => Box::new(TwoFixEstimator::new(window)),
            Self::LineFit { .. } => Box::new(LineFitEstimator::new(window)),
            Self::QuadraticFit { .. } => Box::new(QuadraticFitEstimator::new(window)),
            Self::BearingFilter(filter) => Box::new(BearingFilter::with_lag(*filter, window)),
        }
    }
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;
    use serde::de::value::{Error, MapDeserializer};
    use serde::de::{self, IntoDeserializer, Visitor};

    use super::*;
    use crate::geometry::{Point2, Vector2};
    use crate::time::Time;

    fn at(seconds: f64) -> Time {
        Time::from_secs_f64(seconds).expect("a test time")
    }

    /// A scalar of a scenario file; enough of a data format to check the serde
    /// attributes without a format crate.
    enum Scalar {
        Str(&'static str),
        Num(f64),
    }

    impl<'de> de::Deserializer<'de> for Scalar {
        type Error = Error;

        fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
            match self {
                Scalar::Str(s) => visitor.visit_borrowed_str(s),
                Scalar::Num(x) => visitor.visit_f64(x),
            }
        }

        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
            byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map
            struct enum identifier ignored_any
        }
    }

    impl<'de> IntoDeserializer<'de, Error> for Scalar {
        type Deserializer = Self;
        fn into_deserializer(self) -> Self {
            self
        }
    }

    fn parse(entries: Vec<(&'static str, Scalar)>) -> Result<EstimatorConfig, Error> {
        EstimatorConfig::deserialize(MapDeserializer::new(entries.into_iter()))
    }

    #[test]
    fn deserialises_both_kinds() {
        let two_fix = parse(vec![
            ("kind", Scalar::Str("two_fix")),
            ("min_baseline_s", Scalar::Num(0.5)),
        ]);
        assert_eq!(
            two_fix,
            Ok(EstimatorConfig::TwoFix {
                min_baseline_s: 0.5
            })
        );
        let line_fit = parse(vec![
            ("kind", Scalar::Str("line_fit")),
            ("window_s", Scalar::Num(1.0)),
        ]);
        assert_eq!(line_fit, Ok(EstimatorConfig::LineFit { window_s: 1.0 }));
        assert!(
            parse(vec![
                ("kind", Scalar::Str("kalman")),
                ("window_s", Scalar::Num(1.0))
            ])
            .is_err()
        );
        assert!(parse(vec![("kind", Scalar::Str("line_fit"))]).is_err());
    }

    #[test]
    fn builds_the_configured_estimator() {
        let mut est = EstimatorConfig::TwoFix {
            min_baseline_s: 0.5,
        }
        .build()
        .expect("an estimator");
        est.observe_fix(at(0.0), Point2::new(0.0, 0.0));
        est.observe_fix(at(0.5), Point2::new(0.015, 0.0));
        let ahead = est.estimate_at(at(1.0)).expect("fixes");
        assert!((ahead.position - Point2::new(0.03, 0.0)).norm() < 1e-15);
        let mut fit = EstimatorConfig::LineFit { window_s: 1.0 }
            .build()
            .expect("an estimator");
        for k in 0..5 {
            let t = k as f64 * 0.1;
            fit.observe_fix(at(t), Point2::new(0.0, 2.0 * t));
        }
        let v = fit.estimate_at(at(0.4)).expect("fixes").velocity;
        assert!((v - Vector2::new(0.0, 2.0)).norm() < 1e-12);
    }
}
