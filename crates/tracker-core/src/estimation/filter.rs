//! A recursive bearing-only filter: an extended Kalman filter on a constant-velocity
//! target, fusing each bearing as it arrives, from any robot and from one robot alone.
//!
//! State x = [p_x, p_y, v_x, v_y]. A bearing beta from a ray origin o measures
//! atan2(p_y - o_y, p_x - o_x) with variance sigma^2; between bearings the state moves
//! with a white-noise acceleration of spectral density q (m^2/s^3 per axis).
//!
//! A single bearing carries no range, so the filter starts from a fix (two or more
//! crossing rays), with the position covariance of that fix (the inverse Fisher
//! information of its rays) and a broad velocity prior. From then on it takes every
//! bearing, so a robot that alone still sees the target keeps the estimate up to date.
//!
//! Teammates' bearings come over the radio up to about a second late, after this
//! robot's own later ones. The filter keeps the bearings of the last `lag` unfolded:
//! its estimate is the folded state run through them in time order, so a late bearing
//! is fused where it belongs instead of being dropped or fused out of order. A bearing
//! older than that window is refused and counted.
//!
//! Each bearing is gated on its innovation: one that misses the prediction by more
//! than `gate_sigmas` standard deviations (an outlier, a reflection, a forged frame) is
//! refused and counted. A run of refusals means the filter, not the bearings, is wrong
//! (the target turned harder than the model allows): it starts again from the next fix.

use std::collections::VecDeque;

use nalgebra::{Matrix2, Matrix4, RowVector4, Vector4};

use super::bound::fisher_information;
pub use super::estimator::{BearingOutcome, FilterCounters};
use super::estimator::{RangePrior, TargetEstimate, TargetEstimator};
use super::triangulation::BearingRay;
use crate::geometry::{Point2, Vector2, wrap_angle};
use crate::time::{OutOfRange, Span, Time};

/// The crossing's sine below which a start from bearings taken apart is widened no
/// more (the pair is refused below the tracker's `min_crossing_sin` anyway).
const MIN_CROSSING_FOR_SPREAD: f64 = 0.1;

/// Refused bearings in a row after which the filter starts again from the next fix.
pub const RESTART_AFTER_REFUSALS: u32 = 6;

/// Bearings held unfolded at most, so a burst cannot grow memory without limit.
const MAX_PENDING: usize = 256;

/// How a [`BearingFilter`] is tuned.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// Spectral density q of the target's white-noise acceleration, m^2/s^3: how hard
    /// the target may turn or change speed. A 3 cm/s target on a 0.4 m circle
    /// accelerates at 2.3 mm/s^2, a 5 cm/s one turning at 0.15 rad/s at 7.5 mm/s^2.
    pub acceleration_density: f64,
    /// The same for the manoeuvring model, m^2/s^3: a target turning a corner or
    /// changing speed is followed by this model while its bearings say so (an
    /// interacting multiple model of the two). 0 runs the steady model alone.
    pub manoeuvre_acceleration_density: f64,
    /// How often the target is expected to switch between steady and manoeuvring, per
    /// second.
    pub mode_switch_rate_per_s: f64,
    /// Standard deviation of each velocity component when the filter starts, m/s.
    pub initial_speed_sigma_mps: f64,
    /// How long bearings are held unfolded for late ones to be put in order, s.
    pub lag_s: f64,
    /// A bearing whose innovation exceeds this many standard deviations is refused.
    pub gate_sigmas: f64,
    /// The start covariance is the fix's inverse Fisher information times this: a
    /// single fix is further from the truth than its linearisation says at short range.
    pub initial_covariance_scale: f64,
    /// Above 0, two more models turn the target's velocity at this rate, rad/s, one
    /// anticlockwise and one clockwise (with the steady model's acceleration density):
    /// a bearing a second old is then carried along the curve the target turns on
    /// rather than along its tangent. 0 leaves the two straight models alone.
    pub turn_rate_rad_s: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            acceleration_density: 2.0e-6,
            manoeuvre_acceleration_density: 1.0e-4,
            mode_switch_rate_per_s: 0.1,
            initial_speed_sigma_mps: 0.05,
            lag_s: 4.0,
            gate_sigmas: 4.0,
            initial_covariance_scale: 2.0,
            turn_rate_rad_s: 0.05,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Gaussian {
    mean: Vector4<f64>,
    covariance: Matrix4<f64>,
}

/// The models a filter can run: steady, manoeuvring, turning anticlockwise, turning
/// clockwise ([`FilterConfig::turn_rate_rad_s`]).
const MODELS: usize = 4;

/// The models' states at one time and how likely each is: the steady model first, the
/// manoeuvring one second, then the two turning ones. A model the configuration does
/// not run keeps a weight of 0 and takes no part in anything.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Mixture {
    time: Time,
    models: [Gaussian; MODELS],
    weights: [f64; MODELS],
}

/// Whether the configuration runs model `j`.
fn runs(config: &FilterConfig, j: usize) -> bool {
    match j {
        0 => true,
        1 => config.manoeuvre_acceleration_density > 0.0,
        _ => config.turn_rate_rad_s > 0.0,
    }
}

/// The models the configuration runs, in order.
fn running(config: &FilterConfig) -> impl Iterator<Item = usize> + '_ {
    (0..MODELS).filter(move |&j| runs(config, j))
}

impl Mixture {
    /// The moment-matched single Gaussian (over the models with any weight).
    fn combined(&self) -> Gaussian {
        let weighted = || (0..MODELS).filter(|&j| self.weights[j] > 0.0);
        let mean = weighted()
            .map(|j| self.models[j].mean * self.weights[j])
            .reduce(|acc, term| acc + term)
            .unwrap_or(self.models[0].mean);
        let covariance = weighted().fold(Matrix4::zeros(), |acc, j| {
            let spread = self.models[j].mean - mean;
            acc + (self.models[j].covariance + spread * spread.transpose()) * self.weights[j]
        });
        Gaussian { mean, covariance }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct TimedBearing {
    time: Time,
    ray: BearingRay,
}

/// A bearing in the unfolded window with the state it leaves the filter in: a late
/// bearing then starts from its predecessor's state and re-runs only the bearings
/// newer than itself, not the whole window.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Held {
    bearing: TimedBearing,
    after: Mixture,
}

/// The filter of this module's documentation.
#[derive(Debug, Clone)]
pub struct BearingFilter {
    config: FilterConfig,
    lag: Span,
    /// The state with every bearing older than the window folded in.
    folded: Option<Mixture>,
    /// Bearings after `folded.time`, in time order, each with `folded` run through it
    /// and those before it. The last one's state is the head, which estimates are
    /// made from.
    pending: VecDeque<Held>,
    refusals_in_a_row: u32,
    last_taken: Option<Time>,
    /// The cameras' greatest range, if known ([`TargetEstimator::set_camera_range`]).
    max_range_m: Option<f64>,
    pub counters: FilterCounters,
}

impl BearingFilter {
    /// A filter whose `lag_s` is converted here: an error if it is not a time.
    pub fn new(config: FilterConfig) -> Result<Self, OutOfRange> {
        Ok(Self::with_lag(config, Span::from_secs_f64(config.lag_s)?))
    }

    /// A filter with its lag already a span (the configuration's `lag_s`, checked).
    pub fn with_lag(config: FilterConfig, lag: Span) -> Self {
        let lag = lag.max(Span::ZERO);
        Self {
            config,
            lag,
            folded: None,
            pending: VecDeque::new(),
            refusals_in_a_row: 0,
            last_taken: None,
            max_range_m: None,
            counters: FilterCounters::default(),
        }
    }

    /// Starts (or starts again) from a fix at `position` with this covariance.
    /// The start covariance of a fix from these rays: the inverse of their Fisher
    /// information, scaled; None where the rays do not cross.
    fn fix_covariance(&self, position: Point2<f64>, rays: &[BearingRay]) -> Option<Matrix2<f64>> {
        let observers: Vec<_> = rays.iter().map(|r| (r.origin, r.sigma_rad)).collect();
        fisher_information(&observers, &position)
            .try_inverse()
            .filter(|c| c.iter().all(|v| v.is_finite()) && c[(0, 0)] > 0.0 && c[(1, 1)] > 0.0)
            .map(|c| c * self.config.initial_covariance_scale)
    }

    fn start(&mut self, time: Time, position: Point2<f64>, position_covariance: Matrix2<f64>) {
        let speed_var = self.config.initial_speed_sigma_mps.powi(2);
        let mut covariance = Matrix4::zeros();
        covariance
            .fixed_view_mut::<2, 2>(0, 0)
            .copy_from(&position_covariance);
        covariance[(2, 2)] = speed_var;
        covariance[(3, 3)] = speed_var;
        let model = Gaussian {
            mean: Vector4::new(position.x, position.y, 0.0, 0.0),
            covariance,
        };
        let count = running(&self.config).count() as f64;
        let mut weights = [0.0; MODELS];
        for j in running(&self.config) {
            weights[j] = 1.0 / count;
        }
        let state = Mixture {
            time,
            models: [model; MODELS],
            weights,
        };
        self.folded = Some(state);
        self.pending.clear();
        self.refusals_in_a_row = 0;
        self.last_taken = Some(time);
    }

    fn started(&self) -> bool {
        self.folded.is_some()
    }

    /// The folded state run through every pending bearing.
    fn head(&self) -> Option<&Mixture> {
        self.pending
            .back()
            .map(|held| &held.after)
            .or(self.folded.as_ref())
    }

    /// Fuses one bearing ray taken at `time`.
    pub fn observe_bearing(&mut self, time: Time, ray: BearingRay) -> BearingOutcome {
        if !(ray.is_finite() && ray.sigma_rad.is_finite() && ray.sigma_rad > 0.0) {
            return BearingOutcome::Invalid;
        }
        let Some(folded) = self.folded else {
            return BearingOutcome::NotStarted;
        };
        if time < folded.time {
            self.counters.bearings_too_late += 1;
            return BearingOutcome::TooLate;
        }
        // Gate against the estimate at the bearing's own time: the state the bearings
        // before it leave (a late teammate bearing is up to a second old, in which the
        // target moves centimetres, far outside the gate).
        let before = self
            .pending
            .partition_point(|held| held.bearing.time <= time);
        let then = match before {
            0 => folded,
            _ => self.pending[before - 1].after,
        };
        let prior = prior_at(&then, time, &self.config);
        if !within_gate(&prior.combined(), &ray, self.config.gate_sigmas) {
            self.counters.bearings_gated += 1;
            self.refusals_in_a_row += 1;
            if self.refusals_in_a_row >= RESTART_AFTER_REFUSALS {
                self.restart();
            }
            return BearingOutcome::Gated;
        }
        self.refusals_in_a_row = 0;
        self.counters.bearings_taken += 1;
        self.last_taken = Some(self.last_taken.map_or(time, |t| t.max(time)));
        let bearing = TimedBearing { time, ray };
        self.counters.fuses += 1;
        let after = update_models(&prior, &bearing, &self.config, self.max_range_m);
        self.pending.insert(before, Held { bearing, after });
        // The bearings newer than a late one are fused again after it, each from the
        // state before it; one in order has none.
        for k in before + 1..self.pending.len() {
            let previous = self.pending[k - 1].after;
            self.counters.fuses += 1;
            self.pending[k].after = fuse(
                &previous,
                &self.pending[k].bearing,
                &self.config,
                self.max_range_m,
            );
        }
        // Folding takes bearings from the window with the states they left, so the
        // head stays as it was.
        self.fold_older_than(self.newest_time() - self.lag);
        BearingOutcome::Taken
    }

    fn newest_time(&self) -> Time {
        let pending = self.pending.back().map(|held| held.bearing.time);
        let folded = self.folded.map(|g| g.time);
        pending.max(folded).unwrap_or(Time::ZERO)
    }

    /// Folds the bearings before `until` into the folded state for good.
    fn fold_older_than(&mut self, until: Time) {
        if self.folded.is_none() {
            return;
        }
        let keep_from = self
            .pending
            .partition_point(|held| held.bearing.time < until)
            .max(self.pending.len().saturating_sub(MAX_PENDING));
        if let Some(newest_folded) = self.pending.drain(..keep_from).next_back() {
            self.folded = Some(newest_folded.after);
        }
    }

    fn restart(&mut self) {
        self.counters.restarts += 1;
        self.folded = None;
        self.pending.clear();
        self.refusals_in_a_row = 0;
    }
}

/// One model predicted over `dt` seconds with acceleration density `density`.
fn predict_model(model: &Gaussian, dt: f64, density: f64, turn_rad_s: f64) -> Gaussian {
    let (dt2, dt3) = (dt * dt / 2.0, dt * dt * dt / 3.0);
    let q = Matrix4::new(
        dt3, 0.0, dt2, 0.0, //
        0.0, dt3, 0.0, dt2, //
        dt2, 0.0, dt, 0.0, //
        0.0, dt2, 0.0, dt,
    ) * density;
    if turn_rad_s == 0.0 {
        let m = &model.mean;
        return Gaussian {
            mean: Vector4::new(m[0] + dt * m[2], m[1] + dt * m[3], m[2], m[3]),
            covariance: straight_motion(&model.covariance, dt) + q,
        };
    }
    // The velocity turns at the rate; the position follows the arc.
    let (sin, cos) = (turn_rad_s * dt).sin_cos();
    let mut f = Matrix4::identity();
    f[(0, 2)] = sin / turn_rad_s;
    f[(0, 3)] = -(1.0 - cos) / turn_rad_s;
    f[(1, 2)] = (1.0 - cos) / turn_rad_s;
    f[(1, 3)] = sin / turn_rad_s;
    f[(2, 2)] = cos;
    f[(2, 3)] = -sin;
    f[(3, 2)] = sin;
    f[(3, 3)] = cos;
    Gaussian {
        mean: f * model.mean,
        covariance: f * model.covariance * f.transpose() + q,
    }
}

// The two products below skip the terms that the zeros of their matrices make and add
// the others in the order nalgebra's product adds them (term k = 0 to 3, each onto the
// sum so far), so their results are the dense products' to the bit; a skipped term
// could only have changed the sign of an entry that is exactly zero.

/// F P F^T for the straight motion over `dt` (F = [I dt I; 0 I]).
fn straight_motion(p: &Matrix4<f64>, dt: f64) -> Matrix4<f64> {
    // F P: the position rows gain dt times the velocity rows.
    let fp = Matrix4::from_fn(|i, j| match i {
        0 | 1 => p[(i, j)] + dt * p[(i + 2, j)],
        _ => p[(i, j)],
    });
    Matrix4::from_fn(|i, j| match j {
        0 | 1 => fp[(i, j)] + fp[(i, j + 2)] * dt,
        _ => fp[(i, j)],
    })
}

/// A P A^T for the Joseph form's A = I - K h of a measurement of the position alone
/// (h's velocity entries zero, so A's last two columns are the identity's).
fn joseph_product(a: &Matrix4<f64>, p: &Matrix4<f64>) -> Matrix4<f64> {
    let ap = Matrix4::from_fn(|i, j| {
        let sum = a[(i, 0)] * p[(0, j)] + a[(i, 1)] * p[(1, j)];
        if i < 2 { sum } else { sum + p[(i, j)] }
    });
    Matrix4::from_fn(|i, j| {
        let sum = ap[(i, 0)] * a[(j, 0)] + ap[(i, 1)] * a[(j, 1)];
        if j < 2 { sum } else { sum + ap[(i, j)] }
    })
}

/// Model `j`'s acceleration density and turn rate.
fn model_motion(config: &FilterConfig, j: usize) -> (f64, f64) {
    match j {
        0 => (config.acceleration_density, 0.0),
        1 => (config.manoeuvre_acceleration_density, 0.0),
        2 => (config.acceleration_density, config.turn_rate_rad_s),
        _ => (config.acceleration_density, -config.turn_rate_rad_s),
    }
}

/// The models predicted to `time`, without mixing (never backwards: a bearing a
/// little older than the state is fused against the state as it is).
fn predict(state: &Mixture, time: Time, config: &FilterConfig) -> Mixture {
    if time <= state.time {
        // No time passes: the prediction is the identity (F = I, Q = 0).
        return *state;
    }
    let dt = (time - state.time).as_secs_f64();
    let mut predicted = Mixture {
        time: state.time.max(time),
        ..*state
    };
    for j in running(config) {
        let (density, turn) = model_motion(config, j);
        predicted.models[j] = predict_model(&state.models[j], dt, density, turn);
    }
    predicted
}

/// The interacting-multiple-model mixing over `dt`: each model restarts from the
/// mixture of all, weighted by how likely the target switched into it (the switching
/// is symmetric: from any model to each other one alike).
fn mix(state: &Mixture, dt: f64, config: &FilterConfig) -> Mixture {
    let count = running(config).count();
    if count < 2 {
        return *state;
    }
    let switch = (config.mode_switch_rate_per_s * dt).clamp(0.0, 0.5);
    let stay = 1.0 - switch;
    let to_each_other = switch / (count - 1) as f64;
    let chance = |from: usize, into: usize| if from == into { stay } else { to_each_other };
    let mut mixed = *state;
    for j in running(config) {
        let into = running(config)
            .map(|i| chance(i, j) * state.weights[i])
            .sum::<f64>();
        if into <= 0.0 {
            continue;
        }
        let share = |i: usize| chance(i, j) * state.weights[i] / into;
        let mean = running(config)
            .map(|i| state.models[i].mean * share(i))
            .reduce(|acc, term| acc + term)
            .unwrap_or(state.models[j].mean);
        let covariance = running(config).fold(Matrix4::zeros(), |acc, i| {
            let spread = state.models[i].mean - mean;
            acc + (state.models[i].covariance + spread * spread.transpose()) * share(i)
        });
        mixed.models[j] = Gaussian { mean, covariance };
        mixed.weights[j] = into;
    }
    mixed
}

/// A bearing's linearisation at a prior: its measurement row h, its innovation and
/// the innovation's variance s; None where the geometry degenerates (the ray starts on
/// the estimate) or the innovation is outside `gate_sigmas`.
fn innovation(
    prior: &Gaussian,
    ray: &BearingRay,
    gate_sigmas: f64,
) -> Option<(RowVector4<f64>, f64, f64)> {
    let dx = prior.mean[0] - ray.origin.x;
    let dy = prior.mean[1] - ray.origin.y;
    let r2 = dx * dx + dy * dy;
    if !(r2.is_finite() && r2 > 1e-12) {
        return None;
    }
    let h = RowVector4::new(-dy / r2, dx / r2, 0.0, 0.0);
    let innovation = wrap_angle(ray.bearing_rad - dy.atan2(dx));
    let s = (h * prior.covariance * h.transpose())[(0, 0)] + ray.sigma_rad.powi(2);
    if !(s.is_finite() && s > 0.0) || innovation * innovation > gate_sigmas.powi(2) * s {
        return None;
    }
    Some((h, innovation, s))
}

/// Whether [`update`] would take the bearing, without making the update.
fn within_gate(prior: &Gaussian, ray: &BearingRay, gate_sigmas: f64) -> bool {
    innovation(prior, ray, gate_sigmas).is_some()
}

/// The Kalman update with one bearing and the bearing's likelihood, or None when its
/// innovation is outside `gate_sigmas` (or the geometry degenerates: the ray starts on
/// the estimate).
fn update(prior: &Gaussian, ray: &BearingRay, gate_sigmas: f64) -> Option<(Gaussian, f64)> {
    let (h, innovation, s) = self::innovation(prior, ray, gate_sigmas)?;
    let gain = prior.covariance * h.transpose() / s;
    let i_kh = Matrix4::identity() - gain * h;
    // Joseph form: stays symmetric positive definite through many small updates.
    let covariance =
        joseph_product(&i_kh, &prior.covariance) + gain * gain.transpose() * ray.sigma_rad.powi(2);
    let likelihood =
        (-0.5 * innovation * innovation / s).exp() / (2.0 * std::f64::consts::PI * s).sqrt();
    Some((
        Gaussian {
            mean: prior.mean + gain * innovation,
            covariance: (covariance + covariance.transpose()) / 2.0,
        },
        likelihood,
    ))
}

/// How firmly an estimate beyond the camera's range is pulled back to it, m: the
/// range's standard deviation in the pseudo-measurement at the limit.
const RANGE_LIMIT_SIGMA_M: f64 = 0.02;

/// The model with its position no farther than `max_m` from `origin`, whose camera saw
/// the target: bearings from one place say nothing of the range, and a wrong velocity
/// carries the estimate off along them, where no camera could have seen it. Beyond
/// the limit the range is measured there (a pseudo-measurement); inside it, nothing
/// changes, so the limit adds no information the bearings did not have.
fn within_range(model: &Gaussian, origin: Point2<f64>, max_m: f64) -> Gaussian {
    let dx = model.mean[0] - origin.x;
    let dy = model.mean[1] - origin.y;
    // Well inside the range (almost every bearing) the pull is nothing: known from
    // the squares, whose error is a few ulps, without the slower exact hypot.
    if dx * dx + dy * dy < max_m * max_m * (1.0 - 1e-9) {
        return *model;
    }
    let range = dx.hypot(dy);
    if !(range.is_finite() && range > max_m && max_m > 0.0) {
        return *model;
    }
    let h = RowVector4::new(dx / range, dy / range, 0.0, 0.0);
    let variance = RANGE_LIMIT_SIGMA_M.powi(2);
    let s = (h * model.covariance * h.transpose())[(0, 0)] + variance;
    if !(s.is_finite() && s > 0.0) {
        return *model;
    }
    let gain = model.covariance * h.transpose() / s;
    let i_kh = Matrix4::identity() - gain * h;
    let covariance = joseph_product(&i_kh, &model.covariance) + gain * gain.transpose() * variance;
    Gaussian {
        mean: model.mean + gain * (max_m - range),
        covariance: (covariance + covariance.transpose()) / 2.0,
    }
}

/// The models mixed and predicted to `time`: the prior a bearing taken then is gated
/// against and fused into.
fn prior_at(state: &Mixture, time: Time, config: &FilterConfig) -> Mixture {
    if time <= state.time {
        // No time passes: no model switches and none moves. A teammate's bearing of
        // the cycle of this robot's own lands here, half of all bearings.
        return *state;
    }
    let dt = (time - state.time).as_secs_f64();
    predict(&mix(state, dt, config), time, config)
}

/// Mixes, predicts to the bearing and fuses it into each model, weighing the models
/// by how well each predicted it.
fn fuse(
    state: &Mixture,
    bearing: &TimedBearing,
    config: &FilterConfig,
    max_range_m: Option<f64>,
) -> Mixture {
    let prior = prior_at(state, bearing.time, config);
    update_models(&prior, bearing, config, max_range_m)
}

/// Fuses a bearing into each model of the prior at its time, weighing the models by
/// how well each predicted it. A model whose gate refuses the bearing (the window was
/// run again after a late bearing) only moves in time and keeps its weight.
fn update_models(
    prior: &Mixture,
    bearing: &TimedBearing,
    config: &FilterConfig,
    max_range_m: Option<f64>,
) -> Mixture {
    let mut posterior = *prior;
    let mut likelihoods = [0.0; MODELS];
    for j in running(config) {
        if let Some((updated, likelihood)) =
            update(&prior.models[j], &bearing.ray, config.gate_sigmas)
        {
            posterior.models[j] = match max_range_m {
                Some(max_m) => within_range(&updated, bearing.ray.origin, max_m),
                None => updated,
            };
            likelihoods[j] = likelihood;
        }
    }
    let mut weighted = [0.0; MODELS];
    for j in running(config) {
        weighted[j] = prior.weights[j] * likelihoods[j];
    }
    let total = running(config).fold(0.0, |sum, j| sum + weighted[j]);
    if total.is_finite() && total > 0.0 {
        for j in running(config) {
            posterior.weights[j] = weighted[j] / total;
        }
    }
    posterior
}

impl TargetEstimator for BearingFilter {
    /// A fix without its rays: starts the filter with a 2 cm position sigma.
    fn observe_fix(&mut self, time: Time, position: Point2<f64>) {
        if !self.started() && position.x.is_finite() && position.y.is_finite() {
            self.start(time, position, Matrix2::identity() * 0.02f64.powi(2));
        }
    }

    fn observe_fix_rays(&mut self, time: Time, position: Point2<f64>, rays: &[BearingRay]) {
        if self.started() || !(position.x.is_finite() && position.y.is_finite()) {
            return;
        }
        if let Some(covariance) = self.fix_covariance(position, rays) {
            self.start(time, position, covariance);
            // The rays that made the fix are its information: fusing them again would
            // count it twice.
        }
    }

    fn start_from_rays_apart(
        &mut self,
        time: Time,
        position: Point2<f64>,
        rays: &[BearingRay],
        apart: Span,
    ) -> bool {
        if self.started() || !(position.x.is_finite() && position.y.is_finite()) {
            return false;
        }
        let Some(covariance) = self.fix_covariance(position, rays) else {
            return false;
        };
        // Between the two rays the target moved about its prior speed times the time
        // between them, in any direction; along the rays that shifts the crossing by
        // the move over the sine of the angle between them.
        let crossing = match rays {
            [first, second, ..] => wrap_angle(first.bearing_rad - second.bearing_rad)
                .sin()
                .abs(),
            _ => 1.0,
        };
        let moved = self.config.initial_speed_sigma_mps * apart.as_secs_f64().abs()
            / crossing.max(MIN_CROSSING_FOR_SPREAD);
        self.start(
            time,
            position,
            covariance + Matrix2::identity() * moved * moved,
        );
        self.counters.starts_apart += 1;
        true
    }

    fn start_from_one_ray(&mut self, time: Time, ray: &BearingRay, range: RangePrior) -> bool {
        let valid = ray.origin.x.is_finite()
            && ray.origin.y.is_finite()
            && ray.bearing_rad.is_finite()
            && ray.sigma_rad.is_finite()
            && ray.sigma_rad > 0.0
            && range.mean_m.is_finite()
            && range.mean_m > 0.0
            && range.sigma_m.is_finite()
            && range.sigma_m > 0.0;
        if self.started() || !valid {
            return false;
        }
        // Along the ray the range prior's spread, across it the bearing's at that
        // range (scaled as a fix's start is).
        let along = crate::geometry::unit(ray.bearing_rad);
        let across = Vector2::new(-along.y, along.x);
        let across_sigma = range.mean_m * ray.sigma_rad;
        let covariance = (along * along.transpose()) * range.sigma_m.powi(2)
            + (across * across.transpose())
                * (across_sigma.powi(2) * self.config.initial_covariance_scale);
        self.start(time, ray.origin + range.mean_m * along, covariance);
        self.counters.starts_alone += 1;
        true
    }

    fn set_camera_range(&mut self, max_m: f64) {
        self.max_range_m = (max_m.is_finite() && max_m > 0.0).then_some(max_m);
    }

    fn observe_bearing(&mut self, time: Time, ray: BearingRay) -> BearingOutcome {
        BearingFilter::observe_bearing(self, time, ray)
    }

    fn estimate_at(&self, time: Time) -> Option<TargetEstimate> {
        let head = self.head()?;
        let state = predict(head, time, &self.config).combined();
        // Asked about the past (a fix a little older than the newest bearing): the
        // mean runs back along the velocity; the covariance stays the head's.
        let back = (head.time - time).as_secs_f64().max(0.0);
        let mean = state.mean - Vector4::new(state.mean[2], state.mean[3], 0.0, 0.0) * back;
        Some(TargetEstimate {
            time,
            position: Point2::new(mean[0], mean[1]),
            velocity: Vector2::new(mean[2], mean[3]),
            position_covariance: Some(state.covariance.fixed_view::<2, 2>(0, 0).into_owned()),
            velocity_covariance: Some(state.covariance.fixed_view::<2, 2>(2, 2).into_owned()),
        })
    }

    fn has_estimate_at(&self, _time: Time) -> bool {
        self.head().is_some()
    }

    fn last_fix_time(&self) -> Option<Time> {
        self.head().and(self.last_taken)
    }

    fn reset(&mut self) {
        self.folded = None;
        self.pending.clear();
        self.refusals_in_a_row = 0;
        self.last_taken = None;
    }

    fn filter_counters(&self) -> Option<FilterCounters> {
        Some(self.counters)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::direction;

    const SIGMA: f64 = 0.02 / 1.732_050_807_568_877_2;

    fn at(seconds: f64) -> Time {
        Time::from_secs_f64(seconds).expect("a test time")
    }

    /// A target at (0, 0.2) moving +x at 3 cm/s.
    fn target(t: f64) -> Point2<f64> {
        Point2::new(0.03 * t, 0.2)
    }

    /// Two robots 9 cm apart, 20 cm behind the target, moving with it.
    fn observers(t: f64) -> [Point2<f64>; 2] {
        [
            Point2::new(0.03 * t - 0.045, 0.0),
            Point2::new(0.03 * t + 0.045, 0.0),
        ]
    }

    fn ray(origin: Point2<f64>, toward: Point2<f64>, noise: f64) -> BearingRay {
        BearingRay {
            origin,
            bearing_rad: direction(&(toward - origin)) + noise,
            sigma_rad: SIGMA,
        }
    }

    /// Uniform noise in [-0.02, 0.02], SplitMix64-driven so the tests are seeded.
    struct Noise(u64);
    impl Noise {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.04
        }
    }

    #[test]
    fn a_start_from_rays_apart_is_a_fix_start_widened_by_the_target_s_possible_move() {
        let config = FilterConfig::default();
        let rays = observers(0.0).map(|o| ray(o, target(0.0), 0.0));
        let mut from_fix = BearingFilter::new(config).expect("a filter");
        from_fix.observe_fix_rays(at(0.0), target(0.0), &rays);
        let mut apart = BearingFilter::new(config).expect("a filter");
        let gap = Span::from_millis(600);
        assert!(apart.start_from_rays_apart(at(0.0), target(0.0), &rays, gap));
        assert_eq!(apart.counters.starts_apart, 1);
        let crossing = wrap_angle(rays[0].bearing_rad - rays[1].bearing_rad)
            .sin()
            .abs();
        let moved = config.initial_speed_sigma_mps * 0.6 / crossing;
        let covariance = |f: &BearingFilter| {
            f.estimate_at(at(0.0))
                .and_then(|e| e.position_covariance)
                .expect("started")
        };
        let widened = covariance(&apart) - covariance(&from_fix);
        for (i, j, want) in [(0, 0, moved * moved), (1, 1, moved * moved), (0, 1, 0.0)] {
            assert!(
                (widened[(i, j)] - want).abs() < 1e-12,
                "({i}, {j}): {} against {want}",
                widened[(i, j)]
            );
        }
        // Once started it is not started again, from a fix or apart.
        let elsewhere = Point2::new(0.3, 0.3);
        assert!(!apart.start_from_rays_apart(at(0.1), elsewhere, &rays, gap));
        assert_eq!(apart.counters.starts_apart, 1);
        let position = apart.estimate_at(at(0.0)).expect("started").position;
        assert!((position - target(0.0)).norm() < 1e-9, "{position:?}");
        // Nor from a position that is not a number.
        let mut fresh = BearingFilter::new(config).expect("a filter");
        let nowhere = Point2::new(f64::NAN, 0.2);
        assert!(!fresh.start_from_rays_apart(at(0.0), nowhere, &rays, gap));
        assert!(fresh.estimate_at(at(0.0)).is_none());
    }

    #[test]
    fn estimators_built_on_fixes_do_not_start_from_rays_apart() {
        let rays = observers(0.0).map(|o| ray(o, target(0.0), 0.0));
        let mut two_fix = super::super::motion::TwoFixEstimator::new(Span::from_millis(500));
        let gap = Span::from_millis(600);
        assert!(!two_fix.start_from_rays_apart(at(0.0), target(0.0), &rays, gap));
        assert!(two_fix.estimate_at(at(0.0)).is_none());
    }

    fn started_filter(config: FilterConfig) -> BearingFilter {
        let mut filter = BearingFilter::new(config).expect("a filter");
        let rays = observers(0.0).map(|o| ray(o, target(0.0), 0.0));
        filter.observe_fix_rays(at(0.0), target(0.0), &rays);
        filter
    }

    /// Runs both robots' bearings every 50 ms for `seconds`, in time order.
    fn run(filter: &mut BearingFilter, seconds: f64, noise: &mut Noise) {
        let steps = (seconds / 0.05).round() as usize;
        for k in 1..=steps {
            let t = k as f64 * 0.05;
            for origin in observers(t) {
                filter.observe_bearing(at(t), ray(origin, target(t), noise.next()));
            }
        }
    }

    #[test]
    fn bearings_alone_do_not_start_it_and_a_fix_does() {
        let mut filter = BearingFilter::new(FilterConfig::default()).expect("a filter");
        let one = ray(observers(0.0)[0], target(0.0), 0.0);
        assert_eq!(
            filter.observe_bearing(at(0.0), one),
            BearingOutcome::NotStarted
        );
        assert_eq!(filter.estimate_at(at(0.0)), None);
        assert!(!filter.has_estimate_at(at(0.0)));
        let rays = observers(0.0).map(|o| ray(o, target(0.0), 0.0));
        filter.observe_fix_rays(at(0.0), target(0.0), &rays);
        let estimate = filter.estimate_at(at(0.0)).expect("started");
        assert!(filter.has_estimate_at(at(0.0)) && filter.has_estimate_at(at(5.0)));
        assert_eq!(estimate.position, target(0.0));
        let covariance = estimate.position_covariance.expect("a covariance");
        // The fix's own information, doubled: millimetres, not centimetres or metres.
        assert!(covariance[(0, 0)].sqrt() > 1e-4 && covariance[(1, 1)].sqrt() < 0.05);
        filter.reset();
        assert!(!filter.has_estimate_at(at(0.0)));
    }

    #[test]
    fn it_converges_on_a_moving_target_and_learns_its_velocity() {
        let mut filter = started_filter(FilterConfig::default());
        run(&mut filter, 10.0, &mut Noise(7));
        let estimate = filter.estimate_at(at(10.0)).expect("an estimate");
        assert!(
            (estimate.position - target(10.0)).norm() < 0.004,
            "{estimate:?}"
        );
        assert!(
            (estimate.velocity - Vector2::new(0.03, 0.0)).norm() < 0.004,
            "{estimate:?}"
        );
        assert_eq!(filter.counters.bearings_taken, 400);
        assert_eq!(filter.counters.bearings_gated, 0);
    }

    #[test]
    fn a_late_bearing_is_fused_where_it_belongs() {
        let config = FilterConfig::default();
        let mut in_order = started_filter(config);
        let mut late = started_filter(config);
        let bearings: Vec<(f64, BearingRay)> = (1..=20)
            .flat_map(|k| {
                let t = k as f64 * 0.05;
                observers(t).map(|o| (t, ray(o, target(t), 0.003 * (k % 3) as f64)))
            })
            .collect();
        for (t, r) in &bearings {
            in_order.observe_bearing(at(*t), *r);
        }
        // The second robot's bearings come 0.4 s (eight cycles) late.
        let (own, mate): (Vec<_>, Vec<_>) =
            bearings.iter().enumerate().partition(|(i, _)| i % 2 == 0);
        let mut mate = mate.into_iter().map(|(_, b)| b).peekable();
        for (_, (t, r)) in own {
            late.observe_bearing(at(*t), *r);
            while let Some((tm, rm)) = mate.next_if(|(tm, _)| *tm <= t - 0.4 + 1e-9) {
                late.observe_bearing(at(*tm), *rm);
            }
        }
        for (tm, rm) in mate {
            late.observe_bearing(at(*tm), *rm);
        }
        let (a, b) = (
            in_order.estimate_at(at(1.0)).expect("estimate"),
            late.estimate_at(at(1.0)).expect("estimate"),
        );
        assert!((a.position - b.position).norm() < 1e-9, "{a:?} {b:?}");
        assert!((a.velocity - b.velocity).norm() < 1e-9, "{a:?} {b:?}");
    }

    /// `team` robots side by side behind the target, 9 cm apart, moving with it.
    fn team_at(team: usize, t: f64) -> Vec<Point2<f64>> {
        (0..team)
            .map(|i| Point2::new(0.03 * t + 0.09 * (i as f64 - (team - 1) as f64 / 2.0), 0.0))
            .collect()
    }

    #[test]
    fn a_teammate_bearing_a_tick_late_costs_a_few_fuses_whatever_the_window() {
        for team in [2, 3, 6] {
            for lag_s in [0.5, 2.5, 4.0, 10.0] {
                let config = FilterConfig {
                    lag_s,
                    ..FilterConfig::default()
                };
                let start = |filter: &mut BearingFilter| {
                    let rays: Vec<_> = team_at(team, 0.0)
                        .into_iter()
                        .map(|o| ray(o, target(0.0), 0.0))
                        .collect();
                    filter.observe_fix_rays(at(0.0), target(0.0), &rays);
                };
                let (mut late, mut in_order) = (
                    BearingFilter::new(config).expect("a filter"),
                    BearingFilter::new(config).expect("a filter"),
                );
                start(&mut late);
                start(&mut in_order);
                let mut noise = Noise(team as u64);
                let ticks: Vec<Vec<(f64, BearingRay)>> = (1..=300)
                    .map(|k| {
                        let t = k as f64 * 0.05;
                        team_at(team, t)
                            .into_iter()
                            .map(|o| (t, ray(o, target(t), noise.next() * 0.1)))
                            .collect()
                    })
                    .collect();
                let mut most = 0;
                let mut observe = |filter: &mut BearingFilter, (t, r): (f64, BearingRay)| {
                    let fuses = filter.counters.fuses;
                    assert_eq!(filter.observe_bearing(at(t), r), BearingOutcome::Taken);
                    most = most.max(filter.counters.fuses - fuses);
                };
                // This robot's bearing of a tick first, then its teammates' bearings of
                // the tick before, one radio latency late.
                for k in 0..ticks.len() {
                    observe(&mut late, ticks[k][0]);
                    for &mate in ticks.get(k.wrapping_sub(1)).map_or(&[][..], |t| &t[1..]) {
                        observe(&mut late, mate);
                    }
                }
                for &mate in &ticks[ticks.len() - 1][1..] {
                    observe(&mut late, mate);
                }
                let taken = late.counters.bearings_taken;
                assert_eq!(taken, 300 * team as u64);
                assert!(
                    most <= team as u64 + 2,
                    "team {team}, lag {lag_s} s: {most} fuses for one bearing"
                );
                // Each bearing once, and each own bearing once more after every
                // teammate bearing of the cycle before it.
                let late_ones = 299 * (team as u64 - 1);
                assert_eq!(
                    late.counters.fuses,
                    taken + late_ones,
                    "{:?}",
                    late.counters
                );
                // Late or in order, the bearings make the same estimate.
                for &bearing in ticks.iter().flatten() {
                    in_order.observe_bearing(at(bearing.0), bearing.1);
                }
                let (a, b) = (
                    in_order.estimate_at(at(15.0)).expect("estimate"),
                    late.estimate_at(at(15.0)).expect("estimate"),
                );
                assert!((a.position - b.position).norm() < 1e-9, "{a:?} {b:?}");
                assert!((a.velocity - b.velocity).norm() < 1e-9, "{a:?} {b:?}");
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn the_structured_products_are_the_dense_ones_to_the_bit(
            entries in proptest::array::uniform16(-1.0f64..1.0),
            gain in proptest::array::uniform4(-1.0f64..1.0),
            (h0, h1) in (-50.0f64..50.0, -50.0f64..50.0),
            dt in 0.001f64..3.0,
        ) {
            let p = Matrix4::from_row_slice(&entries);
            let mut f = Matrix4::identity();
            f[(0, 2)] = dt;
            f[(1, 3)] = dt;
            let bits = |m: Matrix4<f64>| m.map(f64::to_bits);
            let model = Gaussian { mean: Vector4::from(gain), covariance: p };
            let q = predict_model(&model, dt, 0.0, 0.0);
            proptest::prop_assert_eq!(q.mean.map(f64::to_bits), (f * model.mean).map(f64::to_bits));
            proptest::prop_assert_eq!(bits(straight_motion(&p, dt)), bits(f * p * f.transpose()));
            let i_kh = Matrix4::identity()
                - Vector4::from(gain) * RowVector4::new(h0, h1, 0.0, 0.0);
            proptest::prop_assert_eq!(
                bits(joseph_product(&i_kh, &p)),
                bits(i_kh * p * i_kh.transpose())
            );
        }
    }

    #[test]
    fn a_bearing_older_than_the_window_is_refused_and_counted() {
        let config = FilterConfig::default();
        let mut filter = started_filter(config);
        // Bearings up to half a second past the window after the one at 1 s.
        run(&mut filter, 1.5 + config.lag_s, &mut Noise(1));
        let old = ray(observers(1.0)[0], target(1.0), 0.0);
        assert_eq!(
            filter.observe_bearing(at(1.0), old),
            BearingOutcome::TooLate
        );
        assert_eq!(filter.counters.bearings_too_late, 1);
    }

    #[test]
    fn an_outlier_bearing_is_gated_and_does_not_move_the_estimate() {
        let mut filter = started_filter(FilterConfig::default());
        run(&mut filter, 5.0, &mut Noise(3));
        let before = filter.estimate_at(at(5.05)).expect("estimate");
        let outlier = ray(observers(5.05)[0], target(5.05), 0.25);
        assert_eq!(
            filter.observe_bearing(at(5.05), outlier),
            BearingOutcome::Gated
        );
        assert_eq!(filter.counters.bearings_gated, 1);
        assert_eq!(filter.estimate_at(at(5.05)), Some(before));
    }

    #[test]
    fn a_run_of_refused_bearings_starts_it_again_from_the_next_fix() {
        let mut filter = started_filter(FilterConfig::default());
        run(&mut filter, 2.0, &mut Noise(5));
        for k in 0..RESTART_AFTER_REFUSALS {
            let t = 2.05 + 0.05 * f64::from(k);
            let wrong = ray(observers(t)[0], target(t), -0.3);
            assert_eq!(filter.observe_bearing(at(t), wrong), BearingOutcome::Gated);
        }
        assert_eq!(filter.counters.restarts, 1);
        assert_eq!(filter.estimate_at(at(2.5)), None);
        let moved = Point2::new(0.5, 0.5);
        filter.observe_fix(at(2.5), moved);
        assert_eq!(filter.estimate_at(at(2.5)).map(|e| e.position), Some(moved));
    }

    #[test]
    fn one_robot_alone_keeps_the_estimate_on_its_bearing_line() {
        let mut filter = started_filter(FilterConfig::default());
        run(&mut filter, 5.0, &mut Noise(9));
        // From 5 s only the first robot sees the target, and it has stopped; the
        // target turns to +y.
        let origin = observers(5.0)[0];
        let turned = |t: f64| target(5.0) + Vector2::new(0.0, 0.03 * (t - 5.0));
        for k in 1..=40 {
            let t = 5.0 + 0.05 * f64::from(k);
            filter.observe_bearing(at(t), ray(origin, turned(t), 0.0));
        }
        let estimate = filter.estimate_at(at(7.0)).expect("estimate");
        let seen = direction(&(turned(7.0) - origin));
        let estimated = direction(&(estimate.position - origin));
        assert!((seen - estimated).abs() < 0.01, "{seen} {estimated}");
    }

    #[test]
    fn a_start_from_one_ray_puts_the_range_prior_along_it_and_the_bearing_across() {
        let config = FilterConfig::default();
        let origin = Point2::new(0.1, -0.1);
        let along = crate::geometry::unit(0.7);
        let one = BearingRay {
            origin,
            bearing_rad: 0.7,
            sigma_rad: SIGMA,
        };
        let prior = RangePrior {
            mean_m: 0.2,
            sigma_m: 0.05,
        };
        let mut filter = BearingFilter::new(config).expect("a filter");
        assert!(filter.start_from_one_ray(at(1.0), &one, prior));
        assert_eq!(filter.counters.starts_alone, 1);
        let estimate = filter.estimate_at(at(1.0)).expect("started");
        assert!((estimate.position - (origin + 0.2 * along)).norm() < 1e-12);
        let covariance = estimate.position_covariance.expect("the filter's");
        let across = Vector2::new(-along.y, along.x);
        let variance = |u: Vector2<f64>| (u.transpose() * covariance * u)[(0, 0)];
        assert!((variance(along) - 0.05f64.powi(2)).abs() < 1e-12);
        let across_var = (0.2 * SIGMA).powi(2) * config.initial_covariance_scale;
        assert!((variance(across) - across_var).abs() < 1e-12);
        assert!((along.transpose() * covariance * across)[(0, 0)].abs() < 1e-12);
        // Once started, never again; nor from a prior that is not a range.
        assert!(!filter.start_from_one_ray(at(1.1), &one, prior));
        assert_eq!(filter.counters.starts_alone, 1);
        for bad in [0.0, -0.1, f64::NAN] {
            let mut fresh = BearingFilter::new(config).expect("a filter");
            let prior = RangePrior {
                mean_m: bad,
                sigma_m: 0.05,
            };
            assert!(!fresh.start_from_one_ray(at(1.0), &one, prior));
            let prior = RangePrior {
                mean_m: 0.2,
                sigma_m: bad,
            };
            assert!(!fresh.start_from_one_ray(at(1.0), &one, prior));
            assert!(fresh.estimate_at(at(1.0)).is_none());
        }
        // Nor from a ray with no bearing noise (its across-ray variance would be 0).
        let mut fresh = BearingFilter::new(config).expect("a filter");
        let exact = BearingRay {
            sigma_rad: 0.0,
            ..one
        };
        assert!(!fresh.start_from_one_ray(at(1.0), &exact, prior));
        // Estimators built on fixes do not start from one ray.
        let mut two_fix = super::super::motion::TwoFixEstimator::new(Span::from_millis(500));
        assert!(!two_fix.start_from_one_ray(at(1.0), &one, prior));
    }

    #[test]
    fn the_range_limit_is_a_range_measurement_at_the_limit_and_nothing_within_it() {
        // A model 0.35 m from the origin along (0.6, 0.8), its position sigma the
        // limit's own (2 cm) and uncorrelated: the update goes half way to 0.25 m.
        let origin = Point2::new(0.1, -0.2);
        let along = Vector2::new(0.6, 0.8);
        let at_range = |r: f64| {
            let p = origin + r * along;
            let mut covariance = Matrix4::identity() * 1e-4;
            covariance[(0, 0)] = RANGE_LIMIT_SIGMA_M.powi(2);
            covariance[(1, 1)] = RANGE_LIMIT_SIGMA_M.powi(2);
            Gaussian {
                mean: Vector4::new(p.x, p.y, 0.01, -0.02),
                covariance,
            }
        };
        let beyond = at_range(0.35);
        let pulled = within_range(&beyond, origin, 0.25);
        let moved = Point2::new(pulled.mean[0], pulled.mean[1]) - origin;
        assert!((moved.norm() - 0.30).abs() < 1e-12, "{}", moved.norm());
        assert!(
            (moved / moved.norm() - along).norm() < 1e-12,
            "along the range only"
        );
        assert_eq!((pulled.mean[2], pulled.mean[3]), (0.01, -0.02));
        // Along the range the variance halves; across it and the velocity's stay.
        let h = Vector4::new(along.x, along.y, 0.0, 0.0);
        let across = Vector4::new(-along.y, along.x, 0.0, 0.0);
        let variance = |g: &Gaussian, u: &Vector4<f64>| (u.transpose() * g.covariance * u)[(0, 0)];
        let half = RANGE_LIMIT_SIGMA_M.powi(2) / 2.0;
        assert!((variance(&pulled, &h) - half).abs() < 1e-15);
        assert!((variance(&pulled, &across) - 2.0 * half).abs() < 1e-15);
        assert_eq!(pulled.covariance[(2, 2)], 1e-4);
        // At the limit, inside it, or with no limit: untouched.
        for (model, max_m) in [(at_range(0.25), 0.25), (at_range(0.2), 0.25), (beyond, 0.0)] {
            assert_eq!(within_range(&model, origin, max_m), model);
        }
    }

    /// The two robots' run for 5 s (the filter learns the target's 3 cm/s along +x),
    /// then the target stops and only the first robot, stopped too, sees it for 20 s:
    /// its bearings say nothing of the range, and the learnt velocity's part along
    /// its line of sight carries the estimate off along it. The estimate at 25 s, and
    /// the robot's place.
    fn stopped_and_seen_by_one(max_range_m: Option<f64>) -> (TargetEstimate, Point2<f64>) {
        let mut filter = started_filter(FilterConfig::default());
        if let Some(max_m) = max_range_m {
            filter.set_camera_range(max_m);
        }
        let mut noise = Noise(21);
        run(&mut filter, 5.0, &mut noise);
        let origin = observers(5.0)[0];
        for k in 1..=400 {
            let t = 5.0 + 0.05 * f64::from(k);
            filter.observe_bearing(at(t), ray(origin, target(5.0), noise.next()));
        }
        (filter.estimate_at(at(25.0)).expect("estimate"), origin)
    }

    #[test]
    fn an_estimate_is_kept_within_the_camera_s_range_of_the_bearings_that_saw_it() {
        let (free, origin) = stopped_and_seen_by_one(None);
        let (limited, _) = stopped_and_seen_by_one(Some(0.25));
        let range = |e: &TargetEstimate| (e.position - origin).norm();
        // The robot sees the target, so it is within the camera's 25 cm; without the
        // limit the estimate drifts beyond, with it it is held there (to the pull's
        // softness) and nearer the truth.
        assert!(range(&free) > 0.27, "free {}", range(&free));
        // A range that is no range sets no limit.
        for nothing in [0.0, -1.0, f64::NAN] {
            let (unlimited, _) = stopped_and_seen_by_one(Some(nothing));
            assert_eq!(unlimited, free, "{nothing}");
        }
        assert!(range(&limited) < 0.255, "limited {}", range(&limited));
        let truth = target(5.0);
        assert!(
            (limited.position - truth).norm() < (free.position - truth).norm(),
            "limited {:?}, free {:?}",
            limited.position,
            free.position
        );
        // Within range the limit changes nothing: the two robots' run.
        let mut inside = started_filter(FilterConfig::default());
        inside.set_camera_range(0.25);
        let mut plain = started_filter(FilterConfig::default());
        run(&mut inside, 5.0, &mut Noise(23));
        run(&mut plain, 5.0, &mut Noise(23));
        assert_eq!(inside.estimate_at(at(5.0)), plain.estimate_at(at(5.0)));
    }

    #[test]
    fn a_turn_shifts_the_weight_to_the_manoeuvring_model() {
        let mut filter = started_filter(FilterConfig::default());
        run(&mut filter, 10.0, &mut Noise(11));
        let steady = filter.head().expect("started").weights[0];
        assert!(steady > 0.5, "steady weight {steady}");
        // A right-angle turn: from 10 s the target goes +y at 3 cm/s.
        let turned = |t: f64| target(10.0) + Vector2::new(0.0, 0.03 * (t - 10.0));
        let mut lowest: f64 = 1.0;
        for k in 1..=40 {
            let t = 10.0 + 0.05 * f64::from(k);
            for origin in observers(10.0) {
                filter.observe_bearing(at(t), ray(origin, turned(t), 0.0));
            }
            lowest = lowest.min(filter.head().expect("started").weights[0]);
        }
        assert!(
            lowest < 0.5,
            "steady weight stayed at {lowest} through the turn"
        );
        let estimate = filter.estimate_at(at(12.0)).expect("estimate");
        assert!(
            (estimate.position - turned(12.0)).norm() < 0.01,
            "{estimate:?}"
        );
    }

    #[test]
    fn a_later_fix_does_not_restart_a_started_filter() {
        let mut filter = started_filter(FilterConfig::default());
        run(&mut filter, 5.0, &mut Noise(13));
        let before = filter.estimate_at(at(5.0)).expect("estimate");
        let far = Point2::new(1.0, 1.0);
        let rays = observers(5.0).map(|o| ray(o, far, 0.0));
        filter.observe_fix_rays(at(5.0), far, &rays);
        filter.observe_fix(at(5.0), far);
        assert_eq!(filter.estimate_at(at(5.0)), Some(before));
    }

    #[test]
    fn a_bearing_that_is_not_a_number_is_refused_without_a_count() {
        let mut filter = started_filter(FilterConfig::default());
        let good = ray(observers(0.05)[0], target(0.05), 0.0);
        for bad in [
            BearingRay {
                sigma_rad: 0.0,
                ..good
            },
            BearingRay {
                sigma_rad: f64::NAN,
                ..good
            },
            BearingRay {
                sigma_rad: f64::INFINITY,
                ..good
            },
            BearingRay {
                bearing_rad: f64::NAN,
                ..good
            },
            BearingRay {
                origin: Point2::new(f64::INFINITY, 0.0),
                ..good
            },
        ] {
            assert_eq!(
                filter.observe_bearing(at(0.05), bad),
                BearingOutcome::Invalid,
                "{bad:?}"
            );
        }
        assert_eq!(filter.counters, FilterCounters::default());
        assert_eq!(
            filter.observe_bearing(at(0.05), good),
            BearingOutcome::Taken
        );
    }

    #[test]
    fn the_models_start_equally_likely_unless_the_manoeuvring_one_is_off() {
        let all = started_filter(FilterConfig::default());
        assert_eq!(all.head().expect("started").weights, [0.25; 4]);
        let straight = FilterConfig {
            turn_rate_rad_s: 0.0,
            ..FilterConfig::default()
        };
        let both = started_filter(straight);
        assert_eq!(both.head().expect("started").weights, [0.5, 0.5, 0.0, 0.0]);
        let steady = started_filter(FilterConfig {
            manoeuvre_acceleration_density: 0.0,
            ..straight
        });
        assert_eq!(
            steady.head().expect("started").weights,
            [1.0, 0.0, 0.0, 0.0]
        );
    }

    /// A still model at (x, 0) with 1 cm standard deviations.
    fn still_at(x: f64) -> Gaussian {
        Gaussian {
            mean: Vector4::new(x, 0.0, 0.0, 0.0),
            covariance: Matrix4::identity() * 1e-4,
        }
    }

    #[test]
    fn the_combined_estimate_counts_the_spread_between_the_models() {
        let mixture = Mixture {
            time: at(0.0),
            models: [still_at(0.0), still_at(0.1), still_at(9.0), still_at(9.0)],
            weights: [0.75, 0.25, 0.0, 0.0],
        };
        let combined = mixture.combined();
        assert!((combined.mean[0] - 0.025).abs() < 1e-12);
        // 1e-4 plus the spread: 0.75 * 0.025^2 + 0.25 * 0.075^2 = 0.001875.
        assert!((combined.covariance[(0, 0)] - (1e-4 + 0.001875)).abs() < 1e-12);
        assert!((combined.covariance[(1, 1)] - 1e-4).abs() < 1e-12);
    }

    #[test]
    fn prediction_adds_the_white_acceleration_noise_of_its_interval() {
        let model = Gaussian {
            mean: Vector4::new(1.0, 2.0, 0.5, -0.25),
            covariance: Matrix4::zeros(),
        };
        let predicted = predict_model(&model, 2.0, 1.0, 0.0);
        assert_eq!(predicted.mean, Vector4::new(2.0, 1.5, 0.5, -0.25));
        let c = predicted.covariance;
        // q [dt^3/3, dt^2/2; dt^2/2, dt] per axis, dt = 2.
        for (row, col, expected) in [
            (0, 0, 8.0 / 3.0),
            (0, 2, 2.0),
            (2, 2, 2.0),
            (1, 1, 8.0 / 3.0),
            (1, 3, 2.0),
            (3, 3, 2.0),
            (0, 1, 0.0),
        ] {
            assert!(
                (c[(row, col)] - expected).abs() < 1e-12,
                "({row}, {col}) = {}",
                c[(row, col)]
            );
        }
    }

    #[test]
    fn a_turning_model_carries_the_target_along_its_arc() {
        // 3 cm/s along +x, turning anticlockwise at 0.5 rad/s for 2 s: a quarter
        // circle... of 1 rad, on a circle of radius 0.06 m.
        let model = Gaussian {
            mean: Vector4::new(0.0, 0.0, 0.03, 0.0),
            covariance: Matrix4::zeros(),
        };
        let turned = predict_model(&model, 2.0, 0.0, 0.5);
        let radius = 0.03 / 0.5;
        let expected = Vector4::new(
            radius * 1f64.sin(),
            radius * (1.0 - 1f64.cos()),
            0.03 * 1f64.cos(),
            0.03 * 1f64.sin(),
        );
        assert!((turned.mean - expected).norm() < 1e-12, "{:?}", turned.mean);
        // Clockwise mirrors it; a rate of 0 is the straight model.
        let clockwise = predict_model(&model, 2.0, 0.0, -0.5);
        assert!((clockwise.mean[1] + expected[1]).abs() < 1e-12);
        // Heading +y, the same arc turned a quarter: x goes negative.
        let north = Gaussian {
            mean: Vector4::new(0.0, 0.0, 0.0, 0.03),
            covariance: Matrix4::zeros(),
        };
        let turned_north = predict_model(&north, 2.0, 0.0, 0.5);
        let rotated = Vector4::new(-expected[1], expected[0], -expected[3], expected[2]);
        assert!(
            (turned_north.mean - rotated).norm() < 1e-12,
            "{:?}",
            turned_north.mean
        );
        // The two turning models turn one each way, at the steady model's density.
        let config = FilterConfig::default();
        assert_eq!(
            model_motion(&config, 2),
            (config.acceleration_density, config.turn_rate_rad_s)
        );
        assert_eq!(
            model_motion(&config, 3),
            (config.acceleration_density, -config.turn_rate_rad_s)
        );
        assert_eq!(
            predict_model(&model, 2.0, 0.0, 0.0).mean,
            Vector4::new(0.06, 0.0, 0.03, 0.0)
        );
    }

    #[test]
    fn the_turning_models_follow_a_turning_target_seen_seldom_better_than_the_straight_ones() {
        // A target on a 0.4 m circle at 3 cm/s (0.075 rad/s), two robots behind it,
        // each bearing a second after the other's: the straight models lag the turn.
        let on_circle = |t: f64| {
            let a = 0.075 * t;
            Point2::new(0.4 * a.cos(), 0.4 * a.sin())
        };
        let error_after = |turn_rate_rad_s: f64| {
            let config = FilterConfig {
                turn_rate_rad_s,
                ..FilterConfig::default()
            };
            let mut filter = BearingFilter::new(config).expect("a filter");
            let behind = |t: f64, side: f64| {
                let a = 0.075 * t;
                let back = Vector2::new(a.sin(), -a.cos()) * 0.2;
                let across = Vector2::new(-a.cos(), -a.sin()) * side;
                on_circle(t) + back + across
            };
            let start = [
                ray(behind(0.0, 0.045), on_circle(0.0), 0.0),
                ray(behind(0.0, -0.045), on_circle(0.0), 0.0),
            ];
            filter.observe_fix_rays(at(0.0), on_circle(0.0), &start);
            let mut noise = Noise(29);
            let mut worst: f64 = 0.0;
            for k in 1..=60 {
                let t = f64::from(k);
                let side = if k % 2 == 0 { 0.045 } else { -0.045 };
                filter.observe_bearing(at(t), ray(behind(t, side), on_circle(t), noise.next()));
                if k > 20 {
                    let estimate = filter.estimate_at(at(t)).expect("estimate");
                    worst = worst.max((estimate.position - on_circle(t)).norm());
                }
            }
            worst
        };
        let straight = error_after(0.0);
        let turning = error_after(0.05);
        assert!(turning < straight, "turning {turning}, straight {straight}");
    }

    #[test]
    fn mixing_moves_weight_by_the_switch_rate_and_not_without_a_manoeuvre_model() {
        let state = Mixture {
            time: at(0.0),
            models: [still_at(0.0), still_at(0.1), still_at(0.2), still_at(0.3)],
            weights: [1.0, 0.0, 0.0, 0.0],
        };
        // The two straight models alone: all the switching goes to the other one.
        let config = FilterConfig {
            turn_rate_rad_s: 0.0,
            ..FilterConfig::default()
        };
        let mixed = mix(&state, 1.0, &config);
        let switch = config.mode_switch_rate_per_s;
        assert!(
            (mixed.weights[0] - (1.0 - switch)).abs() < 1e-12,
            "{:?}",
            mixed.weights
        );
        assert!(
            (mixed.weights[1] - switch).abs() < 1e-12,
            "{:?}",
            mixed.weights
        );
        assert_eq!(&mixed.weights[2..], &[0.0, 0.0]);
        // With the turning models it is shared among the three others alike.
        let four = mix(&state, 1.0, &FilterConfig::default());
        for j in 1..4 {
            assert!(
                (four.weights[j] - switch / 3.0).abs() < 1e-12,
                "{:?}",
                four.weights
            );
        }
        // All the weight came from the steady model: both restart from it.
        assert_eq!(mixed.models[1].mean, state.models[0].mean);
        assert_eq!(mix(&state, 0.0, &config).weights, [1.0, 0.0, 0.0, 0.0]);
        let steady_only = FilterConfig {
            manoeuvre_acceleration_density: 0.0,
            ..config
        };
        assert_eq!(mix(&state, 1.0, &steady_only), state);
    }

    #[test]
    fn bearings_older_than_the_window_are_folded_and_one_at_the_fold_is_still_taken() {
        // A window shorter than the run, whatever the default.
        let config = FilterConfig {
            lag_s: 2.5,
            ..FilterConfig::default()
        };
        let mut filter = started_filter(config);
        run(&mut filter, 3.0, &mut Noise(17));
        // Two more bearings between the cycles, so the window's new edges fall between
        // bearings rather than on one (the second moves the edge past 0.55 s).
        let between = 3.081;
        for t in [3.037, between] {
            let late_ray = ray(observers(t)[0], target(t), 0.0);
            assert_eq!(
                filter.observe_bearing(at(t), late_ray),
                BearingOutcome::Taken
            );
        }
        let lag = Span::from_secs_f64(config.lag_s).expect("lag");
        let newest = filter.pending.back().expect("pending").bearing.time;
        assert_eq!(newest, at(between));
        assert!(
            filter
                .pending
                .iter()
                .all(|held| held.bearing.time >= newest - lag)
        );
        // Both robots' bearings of the cycles from 0.6 s to 3 s, and the two between.
        assert_eq!(filter.pending.len(), 2 * 49 + 2);
        let folded = filter.folded.expect("started").time;
        assert!(
            folded >= newest - lag - Span::from_millis(50),
            "{folded} {newest}"
        );
        let at_fold = ray(
            observers(folded.as_secs_f64())[0],
            target(folded.as_secs_f64()),
            0.0,
        );
        assert_eq!(
            filter.observe_bearing(folded, at_fold),
            BearingOutcome::Taken
        );
    }

    /// Consistency: over seeded runs of the scene above, with the model matching the
    /// target (constant velocity, nearly no process noise), the mean NEES of the
    /// position is near its 2 degrees of freedom. (The default's process noise makes
    /// it conservative on this steady target: about 1.3.)
    #[test]
    fn its_covariance_matches_its_errors() {
        let runs = 60;
        let mut total = 0.0;
        let matched = FilterConfig {
            acceleration_density: 1e-9,
            manoeuvre_acceleration_density: 0.0,
            ..FilterConfig::default()
        };
        for seed in 0..runs {
            let mut filter = started_filter(matched);
            run(&mut filter, 8.0, &mut Noise(1000 + seed));
            let estimate = filter.estimate_at(at(8.0)).expect("estimate");
            let error = estimate.position - target(8.0);
            let covariance = estimate.position_covariance.expect("covariance");
            let inverse = covariance.try_inverse().expect("invertible");
            total += (error.transpose() * inverse * error)[(0, 0)];
        }
        let anees = total / runs as f64;
        // chi-square(120) / 60 has its 99 % band at about [1.45, 2.63].
        assert!((1.45..=2.63).contains(&anees), "ANEES {anees}");
    }
}
