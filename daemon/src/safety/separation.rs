//! The protective separation distance of ISO/TS 15066 (now ISO 10218-2:2025),
//! S_p = S_h + S_r + S_s + C + Z_d + Z_r, and the two inputs of it that the box measures itself:
//! the pose uncertainty (Z_d) and the tracked joint speeds (v_h).
//!
//! How the terms are taken:
//! - T_r = stop-output latency + robot controller reaction + the measured pipeline latency
//!   (in `run`: from the capture of the previous frame set to this decision, since an event just
//!   after one capture is first seen in the next set); T_s = the robot's configured stopping time.
//! - S_h = v_h * (T_r + T_s). v_h follows ISO 13855 applied to the whole S_p: compute S_p with
//!   2.0 m/s; if that is at most 0.5 m keep it; otherwise recompute with 1.6 m/s and never go below
//!   0.5 m. If the joint's tracked speed is higher than the speed so chosen, the tracked speed is used.
//! - S_r = v_r * T_r and S_s = v_r * T_s, v_r being the CAN speed or else the configured maximum.
//!   S_s = v_r * T_s assumes no deceleration while stopping: an upper bound of the true integral.
//! - C = configured intrusion distance + the person's activity margin (a carried load, kneeling).
//! - Z_d = max(k * sigma_u, floor), sigma_u = sqrt(u^T Sigma u) the joint's standard deviation
//!   along the unit direction u to the hazard (std_max inside the hazard, where u is undefined).
//! - Z_r = configured robot position uncertainty.

use crate::skeleton::{Joint3D, NUM_JOINTS};

use super::config::{RobotConfig, SeparationConfig};
use super::inputs::PersonInput;

/// The terms of one S_p, for logs and the CAN message.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpTerms {
    /// Human approach speed used, m/s.
    pub v_h_mps: f64,
    /// Robot speed used, m/s.
    pub v_r_mps: f64,
    /// Reaction time T_r, s.
    pub t_r_s: f64,
    /// Stopping time T_s, s.
    pub t_s_s: f64,
    /// S_h = v_h (T_r + T_s), m (including any raise to ISO 13855's floor).
    pub s_h_m: f64,
    /// S_r = v_r T_r, m.
    pub s_r_m: f64,
    /// S_s = v_r T_s, m.
    pub s_s_m: f64,
    /// Intrusion distance C, m.
    pub c_m: f64,
    /// Person position uncertainty Z_d, m.
    pub z_d_m: f64,
    /// Robot position uncertainty Z_r, m.
    pub z_r_m: f64,
}

impl SpTerms {
    /// S_p, m.
    #[inline]
    pub fn total_m(&self) -> f64 {
        self.s_h_m + self.s_r_m + self.s_s_m + self.c_m + self.z_d_m + self.z_r_m
    }
}

/// What S_p depends on that is the same for every joint of a decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpContext {
    /// T_r, s.
    pub t_r_s: f64,
    /// T_s, s.
    pub t_s_s: f64,
    /// v_r, m/s.
    pub v_r_mps: f64,
}

impl SpContext {
    /// From the config, the measured pipeline latency and the robot speed (`None`: the maximum).
    pub fn new(sep: &SeparationConfig, robot: &RobotConfig, pipeline_latency_ms: f64, speed_mps: Option<f64>) -> Self {
        SpContext {
            t_r_s: (sep.output_latency_ms + robot.reaction_ms + pipeline_latency_ms) / 1000.0,
            t_s_s: robot.stop_time_ms / 1000.0,
            v_r_mps: speed_mps.unwrap_or(robot.max_speed_mps),
        }
    }
}

/// S_p for one joint: `speed_mps` its tracked speed, `z_d_m` its uncertainty term, `extra_c_m` the
/// person's activity margin.
#[inline]
pub fn protective_distance(
    sep: &SeparationConfig,
    ctx: &SpContext,
    speed_mps: f64,
    z_d_m: f64,
    extra_c_m: f64,
) -> SpTerms {
    let with_v_h = |v_h_mps: f64| SpTerms {
        v_h_mps,
        v_r_mps: ctx.v_r_mps,
        t_r_s: ctx.t_r_s,
        t_s_s: ctx.t_s_s,
        s_h_m: v_h_mps * (ctx.t_r_s + ctx.t_s_s),
        s_r_m: ctx.v_r_mps * ctx.t_r_s,
        s_s_m: ctx.v_r_mps * ctx.t_s_s,
        c_m: sep.intrusion_c_m + extra_c_m,
        z_d_m,
        z_r_m: sep.z_r_m,
    };
    let near = with_v_h(sep.v_h_near_mps.max(speed_mps));
    if near.total_m() <= sep.near_m {
        return near;
    }
    let mut far = with_v_h(sep.v_h_mps.max(speed_mps));
    far.s_h_m += (sep.near_m - far.total_m()).max(0.0);
    far
}

/// Z_d for a joint whose direction to the hazard is `towards` (`None`: inside the hazard).
#[inline]
pub fn z_d(sep: &SeparationConfig, joint: &Joint3D, towards: Option<[f64; 3]>) -> f64 {
    let sigma = match towards {
        Some(u) => {
            let s = &joint.covariance_m2;
            let var: f64 = (0..3).map(|r| (0..3).map(|c| u[r] * s[r][c] * u[c]).sum::<f64>()).sum();
            var.max(0.0).sqrt()
        }
        None => joint.std_max_m(),
    };
    (sep.z_d_k_sigma * sigma).max(sep.z_d_floor_m)
}

/// Most people tracked at once (more is a fault: their speeds could not be measured).
pub const MAX_PERSONS: usize = 8;
/// Samples kept per person for speed estimation.
const HISTORY: usize = 16;

#[derive(Debug, Clone, Copy)]
struct Track {
    id: Option<u32>,
    len: usize,
    head: usize,
    t_ns: [u64; HISTORY],
    pos: [[Option<[f64; 3]>; NUM_JOINTS]; HISTORY],
    speed_mps: [f64; NUM_JOINTS],
}

const EMPTY_TRACK: Track = Track {
    id: None,
    len: 0,
    head: 0,
    t_ns: [0; HISTORY],
    pos: [[None; NUM_JOINTS]; HISTORY],
    speed_mps: [0.0; NUM_JOINTS],
};

/// Per-person joint speeds from a fixed ring of past positions: the displacement over the newest
/// sample at least `speed_window_ms` old (or the oldest kept), so frame-to-frame jitter does not
/// read as speed. A joint not seen in that sample has speed 0 (v_h's default then covers it).
#[derive(Debug, Clone)]
pub struct SpeedTracker {
    tracks: [Track; MAX_PERSONS],
}

impl Default for SpeedTracker {
    fn default() -> Self {
        SpeedTracker { tracks: [EMPTY_TRACK; MAX_PERSONS] }
    }
}

impl SpeedTracker {
    /// Adds this decision's poses; forgets ids no longer present. People past `MAX_PERSONS` are
    /// not tracked (the fault check stops the robot for them).
    pub fn update(&mut self, now_ns: u64, window_ms: f64, persons: &[PersonInput]) {
        for t in &mut self.tracks {
            if t.id.is_some_and(|id| !persons.iter().any(|p| p.id == id)) {
                *t = EMPTY_TRACK;
            }
        }
        for p in persons {
            let slot = match self.tracks.iter().position(|t| t.id == Some(p.id)) {
                Some(i) => i,
                None => match self.tracks.iter().position(|t| t.id.is_none()) {
                    Some(i) => i,
                    None => continue,
                },
            };
            let t = &mut self.tracks[slot];
            t.id = Some(p.id);
            let now_pos = p.pose.joints.map(|j| j.map(|j| j.position_m));
            // Reference: newest sample old enough, else the oldest one.
            let window_ns = (window_ms * 1e6) as u64;
            let reference = (0..t.len)
                .map(|k| (t.head + HISTORY - 1 - k) % HISTORY)
                .find(|&i| now_ns.saturating_sub(t.t_ns[i]) >= window_ns)
                .or_else(|| (t.len > 0).then(|| (t.head + HISTORY - t.len) % HISTORY));
            t.speed_mps = [0.0; NUM_JOINTS];
            if let Some(r) = reference {
                let dt_s = now_ns.saturating_sub(t.t_ns[r]) as f64 * 1e-9;
                for ((speed, then), now) in t.speed_mps.iter_mut().zip(&t.pos[r]).zip(&now_pos) {
                    if let (Some(a), Some(b), true) = (then, now, dt_s > 0.0) {
                        let d2: f64 = (0..3).map(|k| (b[k] - a[k]).powi(2)).sum();
                        *speed = d2.sqrt() / dt_s;
                    }
                }
            }
            t.t_ns[t.head] = now_ns;
            t.pos[t.head] = now_pos;
            t.head = (t.head + 1) % HISTORY;
            t.len = (t.len + 1).min(HISTORY);
        }
    }

    /// The joint's speed for person `id` as of the last update, m/s (0 when untracked).
    #[inline]
    pub fn speed_mps(&self, id: u32, joint: usize) -> f64 {
        self.tracks.iter().find(|t| t.id == Some(id)).map_or(0.0, |t| t.speed_mps[joint])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> RobotConfig {
        RobotConfig {
            base_m: [0.0; 3],
            reach_m: 1.0,
            z_min_m: 0.0,
            z_max_m: 2.0,
            max_speed_mps: 1.0,
            reaction_ms: 100.0,
            stop_time_ms: 300.0,
        }
    }

    #[test]
    fn terms_add_up_per_the_formula() {
        let sep = SeparationConfig::default();
        let ctx = SpContext::new(&sep, &robot(), 80.0, None);
        assert!((ctx.t_r_s - 0.2).abs() < 1e-12);
        let t = protective_distance(&sep, &ctx, 0.0, 0.06, 0.1);
        assert_eq!(t.v_h_mps, 1.6);
        assert!((t.s_h_m - 1.6 * 0.5).abs() < 1e-12);
        assert!((t.s_r_m - 0.2).abs() < 1e-12 && (t.s_s_m - 0.3).abs() < 1e-12);
        assert!((t.total_m() - (0.8 + 0.2 + 0.3 + 0.3 + 0.06 + 0.05)).abs() < 1e-12);
    }

    #[test]
    fn iso13855_near_speed_and_floor() {
        let sep = SeparationConfig { intrusion_c_m: 0.0, z_r_m: 0.0, ..SeparationConfig::default() };
        // A fast robot cell: T_r + T_s = 0.1 s, robot at rest. With 2.0 m/s S_p = 0.2 + 0.03 <= 0.5.
        let ctx = SpContext { t_r_s: 0.05, t_s_s: 0.05, v_r_mps: 0.0 };
        let t = protective_distance(&sep, &ctx, 0.0, 0.03, 0.0);
        assert_eq!(t.v_h_mps, 2.0);
        assert!((t.total_m() - 0.23).abs() < 1e-12);
        // T_r + T_s = 0.25 s: 2.0 m/s gives 0.53 > 0.5, so 1.6 m/s -> 0.43, raised to the 0.5 m floor.
        let ctx = SpContext { t_r_s: 0.125, t_s_s: 0.125, v_r_mps: 0.0 };
        let t = protective_distance(&sep, &ctx, 0.0, 0.03, 0.0);
        assert_eq!(t.v_h_mps, 1.6);
        assert!((t.total_m() - 0.5).abs() < 1e-12);
        // A running joint's speed wins over the default.
        let t = protective_distance(&sep, &ctx, 3.0, 0.03, 0.0);
        assert_eq!(t.v_h_mps, 3.0);
    }

    #[test]
    fn z_d_is_directional_k_sigma_with_floor() {
        let sep = SeparationConfig::default();
        let j = Joint3D {
            position_m: [0.0; 3],
            covariance_m2: [[0.01, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-6]],
            confidence: 1.0,
        };
        assert!((z_d(&sep, &j, Some([1.0, 0.0, 0.0])) - 0.3).abs() < 1e-12);
        assert!((z_d(&sep, &j, Some([0.0, 1.0, 0.0])) - 0.03).abs() < 1e-12);
        assert_eq!(z_d(&sep, &j, Some([0.0, 0.0, 1.0])), sep.z_d_floor_m);
        assert!((z_d(&sep, &j, None) - 0.3).abs() < 1e-9);
    }
}
