//! From the engine's decision to the bus message and the GPIO state.

use hal::can::{Reason, SafetyMessage, WireState, codec::SEPARATION_NONE_MM};
use hal::gpio::OutputState;

use crate::safety::{Activity, Cause, Decision, Fault, Hold, State};

/// The reason code of a cause.
pub fn reason(cause: Option<&Cause>) -> Reason {
    match cause {
        None => Reason::None,
        Some(Cause::PowerUp) => Reason::PowerUp,
        Some(Cause::Separation { .. }) => Reason::Separation,
        Some(Cause::Zone { .. }) => Reason::Zone,
        Some(Cause::Rule { .. }) => Reason::Rule,
        Some(Cause::Fault(f)) => match f {
            Fault::CameraStale { .. } | Fault::CameraFrozen { .. } | Fault::TooFewCameras { .. } => Reason::CameraFault,
            Fault::StageOverrun(_) | Fault::FrameGap { .. } => Reason::StageFault,
            _ => Reason::OtherFault,
        },
    }
}

/// The message for a decision; `activity` is the tracked person's class, if any.
pub fn message(d: &Decision, activity: Option<Activity>) -> SafetyMessage {
    let state = match d.state {
        State::Run => WireState::Run,
        State::Warn => WireState::Warn,
        State::Stop => WireState::Stop,
    };
    let sep = if d.min_separation_m.is_finite() && d.min_separation_m >= 0.0 {
        (d.min_separation_m * 1000.0).round().min(f64::from(SEPARATION_NONE_MM - 1)) as u16
    } else {
        SEPARATION_NONE_MM
    };
    let activity = activity
        .and_then(|a| Activity::ALL.iter().position(|x| *x == a && a != Activity::Unknown))
        .map_or(0xFF, |i| i as u8);
    SafetyMessage {
        state,
        reason: if state == WireState::Run { Reason::None } else { reason(d.cause.as_ref()) },
        min_separation_mm: sep,
        activity,
        counter: 0,
        fault: matches!(d.cause, Some(Cause::Fault(_))),
        reset_required: matches!(d.hold, Hold::ManualReset),
    }
}

/// The GPIO state of a bus state.
pub fn output_state(s: WireState) -> OutputState {
    match s {
        WireState::Run => OutputState::Run,
        WireState::Warn => OutputState::Warn,
        WireState::Stop => OutputState::Stop,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::safety::Stage;

    #[test]
    fn faults_map_to_their_reason_class() {
        let f = |f| reason(Some(&Cause::Fault(f)));
        assert_eq!(f(Fault::CameraStale { camera: 1, age_ms: 300.0 }), Reason::CameraFault);
        assert_eq!(f(Fault::StageOverrun(Stage::Pose2d)), Reason::StageFault);
        assert_eq!(f(Fault::ModelMissing), Reason::OtherFault);
        assert_eq!(reason(None), Reason::None);
    }
}
