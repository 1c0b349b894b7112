//! Activity rules: what a person's recognised activity changes. A rule fires only for the person's
//! most likely class and only if its probability reaches `activity.min_probability`; an `Unknown`
//! activity fires none, so until the activity stage lands the plain S_p applies.

use super::config::{RuleAction, SafetyConfig};
use super::decision::State;
use super::inputs::ActivityEstimate;

fn fires(cfg: &SafetyConfig, activity: &ActivityEstimate, rule: usize) -> bool {
    activity.class == cfg.rules[rule].activity && activity.probability >= cfg.activity.min_probability
}

/// The margin added to C for this person: the largest of the matching margin rules, m.
pub fn activity_margin_m(cfg: &SafetyConfig, activity: &ActivityEstimate) -> f64 {
    (0..cfg.rules.len())
        .filter(|&i| fires(cfg, activity, i))
        .filter_map(|i| match cfg.rules[i].action {
            RuleAction::Margin { extra_c_m } => Some(extra_c_m),
            _ => None,
        })
        .fold(0.0, f64::max)
}

/// The matching stop and warn rules: (rule index, the state it demands, its `within_m`).
pub fn limit_rules<'a>(
    cfg: &'a SafetyConfig,
    activity: &'a ActivityEstimate,
) -> impl Iterator<Item = (u8, State, f64)> + 'a {
    (0..cfg.rules.len()).filter(|&i| fires(cfg, activity, i)).filter_map(|i| match cfg.rules[i].action {
        RuleAction::Stop { within_m } => Some((i as u8, State::Stop, within_m)),
        RuleAction::Warn { within_m } => Some((i as u8, State::Warn, within_m)),
        RuleAction::Margin { .. } => None,
    })
}
