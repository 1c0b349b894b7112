//! The datasets' labels -> hrc-guard's ten classes. Every label a dataset can carry is listed: a
//! label outside these lists is an error naming it and the clip (never silently dropped).
//!
//! | source label | class | why |
//! |---|---|---|
//! | `walk`, `walk-turn-left`, `walk-turn-right`, `walking`, `jogging` (MSR) | walking | |
//! | `sitDown` | sitting | the clip ends seated |
//! | `pickUp`, `bend`, `pickUpThrow` | lifting | bending to the floor and rising with the load |
//! | `carry`, `push`, `pull` | moving_object | |
//! | `hammer` | hammering | |
//! | `raise-up-both-hands`, `raise-up-left-hand`, `raise-up-right-hand` | working_overhead | arms above the head |
//! | `waveHands`, `clapHands`, `handClap`, `wave-both-hands`, `wave-left-hand`, `wave-right-hand` | standing | standing in place, hands busy without a tool or load |
//! | `standUp` | excluded | a transition between sitting and standing, neither class |
//! | `throw`, `highThrow`, `run`, boxing, kicks, sports swings, drawing gestures | excluded | no construction activity of the ten |
//!
//! A label equal to one of the ten class names (`kneeling`, `climbing_ladder`, ...) maps to itself,
//! so a user's own recordings (for example CMU BVH in a folder per class) need no table entry.

use crate::safety::Activity;

/// What a source label means for training.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mapped {
    /// One of the ten classes.
    Class(Activity),
    /// Known, deliberately not used (the reason).
    Excluded(&'static str),
}

/// An unknown label.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{source_name}: label `{label}` is not in the label table (activity/labels.rs); name the class it belongs to, or rename the folder to a class name"
)]
pub struct UnknownLabel {
    /// The label.
    pub label: String,
    /// The clip it came from.
    pub source_name: String,
}

/// Maps one label of the clip `source`.
pub fn map(label: &str, source: &str) -> Result<Mapped, UnknownLabel> {
    use Activity::*;
    if let Some(a) = Activity::from_name(label).filter(|a| *a != Unknown) {
        return Ok(Mapped::Class(a));
    }
    let m = match label {
        "walk" | "walk-turn-left" | "walk-turn-right" | "jogging" => Mapped::Class(Walking),
        "sitDown" => Mapped::Class(Sitting),
        "pickUp" | "bend" | "pickUpThrow" => Mapped::Class(Lifting),
        "carry" | "push" | "pull" => Mapped::Class(MovingObject),
        "hammer" => Mapped::Class(Hammering),
        "raise-up-both-hands" | "raise-up-left-hand" | "raise-up-right-hand" => Mapped::Class(WorkingOverhead),
        "waveHands" | "clapHands" | "handClap" | "wave-both-hands" | "wave-left-hand" | "wave-right-hand" => {
            Mapped::Class(Standing)
        }
        "standUp" => Mapped::Excluded("a transition between sitting and standing"),
        "throw" | "highThrow" | "run" | "highArmWave" | "horizontalArmWave" | "handCatch" | "forwardPunch"
        | "drawX" | "drawTick" | "drawCircle" | "twoHandWave" | "sideBoxing" | "forwardKick" | "sideKick"
        | "tennisSwing" | "tennisServe" | "golfSwing" => Mapped::Excluded("not one of the ten construction activities"),
        _ => return Err(UnknownLabel { label: label.to_owned(), source_name: source.to_owned() }),
    };
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_and_unknown_labels() {
        assert_eq!(map("walk", "x"), Ok(Mapped::Class(Activity::Walking)));
        assert_eq!(map("climbing_ladder", "x"), Ok(Mapped::Class(Activity::ClimbingLadder)));
        assert!(matches!(map("standUp", "x"), Ok(Mapped::Excluded(_))));
        let e = map("juggle", "bvh:01_02").unwrap_err().to_string();
        assert!(e.contains("juggle") && e.contains("bvh:01_02"), "{e}");
        assert!(map("unknown", "x").is_err(), "`unknown` is not a class to train");
    }
}
