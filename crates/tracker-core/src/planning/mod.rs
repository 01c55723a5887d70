//! The high-level planner: at each event, re-anchor the formation on the newest target
//! estimate and hand each robot a constant-(v, omega) reference arc until the next event;
//! and, for a robot that does not see the target, where to look ([`search`]).

mod arc;
mod arc_design;
pub mod design;
mod event;
mod formation;
pub mod search;

pub use arc::ReferenceArc;
pub use event::{
    EventPlan, PlannerConfig, Reanchoring, StepReading, TeammatePosition, heading_offset,
    plan_event, slot_arc,
};
pub use formation::{
    FeasibilityError, FormationConfig, LINE_OF_SIGHT_CLEARANCE_M, MIN_SEPARATION_M, Role, Slot,
};
pub use search::{SearchBasis, SearchConfig, SearchGoal, Sweep};
