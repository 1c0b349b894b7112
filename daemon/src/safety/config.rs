//! The hrc-guard config file (one TOML file: robot, separation, zones, activity rules, interlock,
//! faults, cameras, outputs): its schema, its defaults, and its validation at start-up, with errors
//! that name the key and the problem. `config_check` is what `hrc-guard config check <file>` prints.
//!
//! Unknown keys are errors everywhere (`deny_unknown_fields`): a mistyped `reach_n = 2` must not
//! silently leave a safety parameter at its default.

use std::path::Path;

use serde::Deserialize;

use super::inputs::{Activity, MAX_CAMERAS};
use super::zones::{Shape, Zone, ZoneKind};

/// Index of the robot's reach envelope in [`SafetyConfig::zones`] (always present, always a hazard).
pub const REACH_ZONE: usize = 0;
/// Name of the reach envelope zone (reserved: no configured zone may use it).
pub const REACH_ZONE_NAME: &str = "robot_reach";
/// Most zones (the reach envelope included); reasons carry the index as a `u8`.
pub const MAX_ZONES: usize = 32;
/// Most activity rules.
pub const MAX_RULES: usize = 32;

/// A config file that cannot be used, naming the file, the key and the problem.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not valid TOML, an unknown key, a missing key or a value of the wrong type.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message (it names the key and shows the line).
        message: String,
    },
    /// A value of the right type that is not acceptable.
    #[error("{file}: `{key}`: {problem}")]
    Invalid {
        /// The file.
        file: String,
        /// Dotted key, e.g. `zones[2].radius_m`.
        key: String,
        /// What is wrong and what is expected.
        problem: String,
    },
}

/// `[robot]`: where the robot is, how far it reaches and how fast it moves and stops.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Base position (x, y, z), m: the axis of the reach envelope.
    pub base_m: [f64; 3],
    /// Horizontal reach from the base axis including the tool, m.
    pub reach_m: f64,
    /// Lowest height the robot (tool included) can reach, m.
    #[serde(default)]
    pub z_min_m: f64,
    /// Highest height the robot can reach, m.
    pub z_max_m: f64,
    /// Maximum speed of any robot part, m/s: v_r when no CAN speed frame is available.
    pub max_speed_mps: f64,
    /// Robot controller reaction time from its stop input to braking, ms (part of T_r).
    pub reaction_ms: f64,
    /// Stopping time T_s from braking start to standstill at maximum speed and payload, ms.
    pub stop_time_ms: f64,
}

/// `[separation]`: the parameters of S_p = S_h + S_r + S_s + C + Z_d + Z_r.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SeparationConfig {
    /// Human approach speed away from the hazard (ISO 13855 K = 1600 mm/s), m/s.
    pub v_h_mps: f64,
    /// Human approach speed when S_p computed with it is at most `near_m` (ISO 13855: 2000 mm/s).
    pub v_h_near_mps: f64,
    /// ISO 13855's 500 mm: the S_p up to which `v_h_near_mps` applies, and S_p's floor otherwise.
    pub near_m: f64,
    /// Latency of the stop output path (GPIO/CAN) to the robot controller's input, ms (part of T_r).
    pub output_latency_ms: f64,
    /// Intrusion distance C, m: body beyond the tracked joints (hand past the wrist, toes, hair).
    pub intrusion_c_m: f64,
    /// k of Z_d = k * sigma, sigma being the joint's standard deviation towards the hazard.
    pub z_d_k_sigma: f64,
    /// Lower bound of Z_d, m: the calibration's systematic error, which no covariance shows.
    pub z_d_floor_m: f64,
    /// Robot position uncertainty Z_r, m.
    pub z_r_m: f64,
    /// WARN when the separation is within S_p + this, m.
    pub warn_margin_m: f64,
    /// Hysteresis, m: a state is left only once every distance clears its threshold by this much.
    pub hysteresis_m: f64,
    /// Window over which joint speeds are measured, ms (long enough that pose jitter is not speed).
    pub speed_window_ms: f64,
}

impl Default for SeparationConfig {
    fn default() -> Self {
        SeparationConfig {
            v_h_mps: 1.6,
            v_h_near_mps: 2.0,
            near_m: 0.5,
            output_latency_ms: 20.0,
            intrusion_c_m: 0.2,
            z_d_k_sigma: 3.0,
            z_d_floor_m: 0.03,
            z_r_m: 0.05,
            warn_margin_m: 0.5,
            hysteresis_m: 0.1,
            speed_window_ms: 100.0,
        }
    }
}

/// `[activity]`: when the activity stage's answer is trusted.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActivityConfig {
    /// Rules fire only for a class at least this probable.
    pub min_probability: f64,
}

impl Default for ActivityConfig {
    fn default() -> Self {
        ActivityConfig { min_probability: 0.6 }
    }
}

/// What an activity rule does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RuleAction {
    /// STOP when the person is within `within_m` of the reach envelope (0: inside it).
    Stop {
        /// Distance to the reach envelope, m.
        within_m: f64,
    },
    /// WARN when the person is within `within_m` of the reach envelope.
    Warn {
        /// Distance to the reach envelope, m.
        within_m: f64,
    },
    /// Add to the intrusion distance C for this person (e.g. a carried load extends the reach).
    Margin {
        /// Added to C, m.
        extra_c_m: f64,
    },
}

/// One `[[rules]]` entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rule {
    /// The activity it applies to.
    pub activity: Activity,
    /// What it does.
    pub action: RuleAction,
}

/// How the restart interlock lets the robot go after a STOP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResetMode {
    /// After the area has been clear for `clear_time_ms`.
    Auto,
    /// On a manual reset (rising edge of the reset input) while the area is clear.
    Manual,
}

/// `[interlock]`: hysteresis in time and the restart interlock.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InterlockConfig {
    /// How a STOP caused by a person (separation, zone, rule) is left.
    pub restart: ResetMode,
    /// How a STOP that saw a fault is left.
    pub fault_restart: ResetMode,
    /// Time the area must be clear before an automatic restart, ms.
    pub clear_time_ms: f64,
    /// Time the WARN conditions must be clear before WARN returns to RUN, ms.
    pub warn_hold_ms: f64,
}

impl Default for InterlockConfig {
    fn default() -> Self {
        InterlockConfig {
            restart: ResetMode::Auto,
            fault_restart: ResetMode::Manual,
            clear_time_ms: 2000.0,
            warn_hold_ms: 500.0,
        }
    }
}

/// `[faults]`: deadlines and thresholds of the fault checks.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultConfig {
    /// A camera whose newest frame is older than this is stale, ms.
    pub camera_stale_ms: f64,
    /// A camera reported frozen for longer than this is a fault, ms.
    pub camera_frozen_ms: f64,
    /// A gap between two decisions longer than this is a fault (the loop stalled), ms.
    pub max_frame_gap_ms: f64,
    /// A pose older than this at decision time is a fault, ms.
    pub max_pose_age_ms: f64,
    /// A person's pose confidence (mean over all 15 joints, missing ones counting 0) below this...
    pub min_pose_confidence: f64,
    /// ...while the person is within this distance of the reach envelope is a fault, m.
    pub low_confidence_within_m: f64,
}

impl Default for FaultConfig {
    fn default() -> Self {
        FaultConfig {
            camera_stale_ms: 200.0,
            camera_frozen_ms: 500.0,
            max_frame_gap_ms: 250.0,
            max_pose_age_ms: 200.0,
            min_pose_confidence: 0.3,
            low_confidence_within_m: 3.0,
        }
    }
}

/// One camera of `[[cameras.camera]]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraEntry {
    /// Name, as in the rig (calibration) file.
    pub name: String,
    /// Stable device path (`/dev/v4l/by-id/...` or `/dev/v4l/by-path/...`), never `/dev/videoN`,
    /// whose number changes with plug order.
    pub device: String,
}

/// `[cameras]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CamerasConfig {
    /// Fewer usable cameras than this is a fault.
    pub min_usable: usize,
    /// The cameras, in the order the supervisor reports their health.
    pub camera: Vec<CameraEntry>,
}

/// How the GPIO stop line signals "run".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GpioMode {
    /// High while RUN.
    Level,
    /// Toggling while RUN (a stuck line, high or low, reads as STOP at the receiver).
    Toggle,
}

/// `[outputs.gpio]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpioOutput {
    /// GPIO character device, `/dev/gpiochipN`.
    pub chip: String,
    /// Line offset on the chip.
    pub line: u32,
    /// Level or toggling.
    pub mode: GpioMode,
    /// Square-wave rate of `mode = "toggle"`, Hz (default 10).
    #[serde(default)]
    pub toggle_hz: Option<f64>,
    /// A second line, high only in RUN (a WARN / slow-down signal), if wired.
    #[serde(default)]
    pub warn_line: Option<u32>,
}

/// `[outputs.can]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanOutput {
    /// SocketCAN interface, e.g. `can0`.
    pub interface: String,
    /// Frame id of the cyclic safety message.
    pub id: u32,
    /// 29-bit id instead of 11-bit.
    #[serde(default)]
    pub extended: bool,
    /// Period of the cyclic message, ms.
    pub period_ms: u32,
}

/// `[outputs]`: at least one of GPIO and CAN.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputsConfig {
    /// The GPIO stop line.
    pub gpio: Option<GpioOutput>,
    /// The CAN safety message.
    pub can: Option<CanOutput>,
}

/// The validated config: what the engine runs on.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyConfig {
    /// Robot.
    pub robot: RobotConfig,
    /// S_p parameters.
    pub separation: SeparationConfig,
    /// Zones; `zones[REACH_ZONE]` is the robot's reach envelope, then the configured ones in order.
    pub zones: Vec<Zone>,
    /// Activity trust.
    pub activity: ActivityConfig,
    /// Activity rules, in order.
    pub rules: Vec<Rule>,
    /// Interlock.
    pub interlock: InterlockConfig,
    /// Fault thresholds.
    pub faults: FaultConfig,
    /// Cameras.
    pub cameras: CamerasConfig,
    /// Outputs.
    pub outputs: OutputsConfig,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    robot: RobotConfig,
    #[serde(default)]
    separation: SeparationConfig,
    #[serde(default)]
    zones: Vec<RawZone>,
    #[serde(default)]
    activity: ActivityConfig,
    #[serde(default = "default_rules")]
    rules: Vec<RawRule>,
    #[serde(default)]
    interlock: InterlockConfig,
    #[serde(default)]
    faults: FaultConfig,
    cameras: CamerasConfig,
    outputs: OutputsConfig,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawZone {
    name: String,
    kind: String,
    shape: String,
    min_m: Option<[f64; 3]>,
    max_m: Option<[f64; 3]>,
    center_m: Option<[f64; 2]>,
    radius_m: Option<f64>,
    z_min_m: Option<f64>,
    z_max_m: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRule {
    activity: String,
    action: String,
    within_m: Option<f64>,
    extra_c_m: Option<f64>,
}

/// The rules used when the file has no `rules` key (an explicit `rules = []` means none).
fn default_rules() -> Vec<RawRule> {
    let rule = |activity: &str, action: &str, within_m: Option<f64>, extra_c_m: Option<f64>| RawRule {
        activity: activity.into(),
        action: action.into(),
        within_m,
        extra_c_m,
    };
    vec![
        // On a ladder or with arms overhead a person cannot step back from the arm, so the stop
        // reaches further than S_p (within 0, i.e. inside the envelope, S_p already stops).
        rule("climbing_ladder", "stop", Some(2.0), None),
        rule("working_overhead", "stop", Some(2.0), None),
        // Kneeling under the arm: getting up and out takes longer than stepping back.
        rule("kneeling", "margin", None, Some(0.3)),
        // A carried load (board, pipe) extends the person's reach beyond the wrist.
        rule("lifting", "margin", None, Some(0.5)),
        rule("moving_object", "margin", None, Some(0.5)),
    ]
}

/// Builds `ConfigError::Invalid` for one file.
struct Checker<'a> {
    file: &'a str,
}

impl Checker<'_> {
    fn err(&self, key: impl Into<String>, problem: impl Into<String>) -> ConfigError {
        ConfigError::Invalid { file: self.file.to_string(), key: key.into(), problem: problem.into() }
    }

    fn finite(&self, key: &str, v: f64) -> Result<f64, ConfigError> {
        if v.is_finite() { Ok(v) } else { Err(self.err(key, format!("must be a finite number, got {v}"))) }
    }

    fn min_max(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<f64, ConfigError> {
        if self.finite(key, v)? >= lo && v <= hi {
            Ok(v)
        } else {
            Err(self.err(key, format!("must lie in [{lo}, {hi}], got {v}")))
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64, ConfigError> {
        if self.finite(key, v)? > 0.0 { Ok(v) } else { Err(self.err(key, format!("must be > 0, got {v}"))) }
    }

    fn point<const N: usize>(&self, key: &str, p: [f64; N]) -> Result<[f64; N], ConfigError> {
        for v in p {
            self.finite(key, v)?;
        }
        Ok(p)
    }
}

impl SafetyConfig {
    /// Reads and validates the config file at `path`.
    pub fn load(path: &Path) -> Result<SafetyConfig, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { file: file.clone(), source })?;
        SafetyConfig::from_toml_str(&text, &file)
    }

    /// Parses and validates config text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<SafetyConfig, ConfigError> {
        let raw: RawConfig =
            toml::from_str(text).map_err(|e| ConfigError::Parse { file: file.into(), message: e.to_string() })?;
        raw.validate(&Checker { file })
    }

    /// Validates an already parsed TOML table (scenario files merge tables before validation).
    pub fn from_table(table: toml::Table, file: &str) -> Result<SafetyConfig, ConfigError> {
        let raw: RawConfig = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse { file: file.into(), message: e.to_string() })?;
        raw.validate(&Checker { file })
    }

    /// The zone's name for reasons and logs (`"?"` for an index out of range).
    pub fn zone_name(&self, index: u8) -> &str {
        self.zones.get(usize::from(index)).map_or("?", |z| z.name.as_str())
    }

    /// The reach envelope as a shape.
    pub fn reach_envelope(&self) -> Shape {
        self.zones[REACH_ZONE].shape
    }
}

impl RawConfig {
    fn validate(self, c: &Checker<'_>) -> Result<SafetyConfig, ConfigError> {
        let robot = validate_robot(c, self.robot)?;
        let separation = validate_separation(c, self.separation)?;
        let reach = Zone {
            name: REACH_ZONE_NAME.into(),
            kind: ZoneKind::Hazard,
            shape: Shape::Cylinder {
                center_m: [robot.base_m[0], robot.base_m[1]],
                radius_m: robot.reach_m,
                z_min_m: robot.z_min_m,
                z_max_m: robot.z_max_m,
            },
        };
        let mut zones = vec![reach];
        for (i, z) in self.zones.into_iter().enumerate() {
            let zone = validate_zone(c, i, z)?;
            if zones.iter().any(|o| o.name == zone.name) {
                return Err(c.err(format!("zones[{i}].name"), format!("`{}` is used twice or reserved", zone.name)));
            }
            zones.push(zone);
        }
        if zones.len() > MAX_ZONES {
            return Err(c.err("zones", format!("at most {} zones, got {}", MAX_ZONES - 1, zones.len() - 1)));
        }
        let activity = ActivityConfig {
            min_probability: c.min_max("activity.min_probability", self.activity.min_probability, 0.0, 1.0)?,
        };
        if self.rules.len() > MAX_RULES {
            return Err(c.err("rules", format!("at most {MAX_RULES} rules, got {}", self.rules.len())));
        }
        let rules =
            self.rules.into_iter().enumerate().map(|(i, r)| validate_rule(c, i, r)).collect::<Result<_, _>>()?;
        let interlock = validate_interlock(c, self.interlock)?;
        let faults = validate_faults(c, self.faults)?;
        let cameras = validate_cameras(c, self.cameras)?;
        let outputs = validate_outputs(c, self.outputs)?;
        Ok(SafetyConfig { robot, separation, zones, activity, rules, interlock, faults, cameras, outputs })
    }
}

fn validate_robot(c: &Checker<'_>, r: RobotConfig) -> Result<RobotConfig, ConfigError> {
    c.point("robot.base_m", r.base_m)?;
    c.positive("robot.reach_m", r.reach_m)?;
    c.finite("robot.z_min_m", r.z_min_m)?;
    if c.finite("robot.z_max_m", r.z_max_m)? <= r.z_min_m {
        return Err(c.err("robot.z_max_m", format!("must be above robot.z_min_m ({})", r.z_min_m)));
    }
    c.min_max("robot.max_speed_mps", r.max_speed_mps, 0.0, 10.0)?;
    c.min_max("robot.reaction_ms", r.reaction_ms, 0.0, 10_000.0)?;
    c.min_max("robot.stop_time_ms", r.stop_time_ms, 0.0, 10_000.0)?;
    Ok(r)
}

fn validate_separation(c: &Checker<'_>, s: SeparationConfig) -> Result<SeparationConfig, ConfigError> {
    // ISO 13855's speeds are the floor: a smaller v_h would be an unsafe config, not a tuning.
    c.min_max("separation.v_h_mps", s.v_h_mps, 1.6, 10.0)?;
    c.min_max("separation.v_h_near_mps", s.v_h_near_mps, s.v_h_mps, 10.0)?;
    c.min_max("separation.near_m", s.near_m, 0.0, 10.0)?;
    c.min_max("separation.output_latency_ms", s.output_latency_ms, 0.0, 10_000.0)?;
    c.min_max("separation.intrusion_c_m", s.intrusion_c_m, 0.0, 5.0)?;
    // Below 2 sigma the margin would be exceeded by one joint estimate in 40, per frame.
    c.min_max("separation.z_d_k_sigma", s.z_d_k_sigma, 2.0, 10.0)?;
    c.min_max("separation.z_d_floor_m", s.z_d_floor_m, 0.0, 5.0)?;
    c.min_max("separation.z_r_m", s.z_r_m, 0.0, 5.0)?;
    c.min_max("separation.warn_margin_m", s.warn_margin_m, 0.0, 10.0)?;
    c.min_max("separation.hysteresis_m", s.hysteresis_m, 0.0, 2.0)?;
    c.min_max("separation.speed_window_ms", s.speed_window_ms, 10.0, 500.0)?;
    Ok(s)
}

fn validate_zone(c: &Checker<'_>, i: usize, z: RawZone) -> Result<Zone, ConfigError> {
    let key = |k: &str| format!("zones[{i}].{k}");
    if z.name.trim().is_empty() {
        return Err(c.err(key("name"), "must not be empty"));
    }
    let kind = match z.kind.as_str() {
        "hazard" => ZoneKind::Hazard,
        "stop" => ZoneKind::Stop,
        "warn" => ZoneKind::Warn,
        other => return Err(c.err(key("kind"), format!("`{other}`: expected hazard, stop or warn"))),
    };
    let need =
        |v: Option<f64>, k: &str| v.ok_or_else(|| c.err(key(k), format!("required for shape = \"{}\"", z.shape)));
    let shape = match z.shape.as_str() {
        "box" => {
            if z.center_m.is_some() || z.radius_m.is_some() || z.z_min_m.is_some() || z.z_max_m.is_some() {
                return Err(c.err(key("shape"), "a box takes min_m and max_m only"));
            }
            let min_m = c.point(&key("min_m"), z.min_m.ok_or_else(|| c.err(key("min_m"), "required for a box"))?)?;
            let max_m = c.point(&key("max_m"), z.max_m.ok_or_else(|| c.err(key("max_m"), "required for a box"))?)?;
            if (0..3).any(|a| max_m[a] <= min_m[a]) {
                return Err(c.err(key("max_m"), "each coordinate must be above min_m's"));
            }
            Shape::Box { min_m, max_m }
        }
        "cylinder" => {
            if z.min_m.is_some() || z.max_m.is_some() {
                return Err(c.err(key("shape"), "a cylinder takes center_m, radius_m, z_min_m and z_max_m only"));
            }
            let center_m = c.point(
                &key("center_m"),
                z.center_m.ok_or_else(|| c.err(key("center_m"), "required for a cylinder"))?,
            )?;
            let radius_m = c.positive(&key("radius_m"), need(z.radius_m, "radius_m")?)?;
            let z_min_m = c.finite(&key("z_min_m"), need(z.z_min_m, "z_min_m")?)?;
            let z_max_m = c.finite(&key("z_max_m"), need(z.z_max_m, "z_max_m")?)?;
            if z_max_m <= z_min_m {
                return Err(c.err(key("z_max_m"), "must be above z_min_m"));
            }
            Shape::Cylinder { center_m, radius_m, z_min_m, z_max_m }
        }
        other => return Err(c.err(key("shape"), format!("`{other}`: expected box or cylinder"))),
    };
    Ok(Zone { name: z.name, kind, shape })
}

fn validate_rule(c: &Checker<'_>, i: usize, r: RawRule) -> Result<Rule, ConfigError> {
    let key = |k: &str| format!("rules[{i}].{k}");
    let activity = match Activity::from_name(&r.activity) {
        Some(Activity::Unknown) | None => {
            return Err(c.err(key("activity"), format!("`{}`: expected one of DESIGN.md's ten classes", r.activity)));
        }
        Some(a) => a,
    };
    let action = match (r.action.as_str(), r.within_m, r.extra_c_m) {
        ("stop", w, None) => RuleAction::Stop { within_m: c.min_max(&key("within_m"), w.unwrap_or(0.0), 0.0, 100.0)? },
        ("warn", w, None) => RuleAction::Warn { within_m: c.min_max(&key("within_m"), w.unwrap_or(0.0), 0.0, 100.0)? },
        ("margin", None, Some(e)) => RuleAction::Margin { extra_c_m: c.min_max(&key("extra_c_m"), e, 0.0, 5.0)? },
        ("margin", _, _) => return Err(c.err(key("action"), "a margin rule takes extra_c_m (and no within_m)")),
        ("stop" | "warn", _, Some(_)) => return Err(c.err(key("extra_c_m"), "only for action = \"margin\"")),
        (other, _, _) => return Err(c.err(key("action"), format!("`{other}`: expected stop, warn or margin"))),
    };
    Ok(Rule { activity, action })
}

fn validate_interlock(c: &Checker<'_>, i: InterlockConfig) -> Result<InterlockConfig, ConfigError> {
    // Zero would let one clear frame restart the robot: that is no interlock.
    c.min_max("interlock.clear_time_ms", i.clear_time_ms, 100.0, 600_000.0)?;
    c.min_max("interlock.warn_hold_ms", i.warn_hold_ms, 0.0, 600_000.0)?;
    Ok(i)
}

fn validate_faults(c: &Checker<'_>, f: FaultConfig) -> Result<FaultConfig, ConfigError> {
    c.min_max("faults.camera_stale_ms", f.camera_stale_ms, 1.0, 10_000.0)?;
    c.min_max("faults.camera_frozen_ms", f.camera_frozen_ms, 0.0, 10_000.0)?;
    c.min_max("faults.max_frame_gap_ms", f.max_frame_gap_ms, 1.0, 10_000.0)?;
    c.min_max("faults.max_pose_age_ms", f.max_pose_age_ms, 1.0, 10_000.0)?;
    c.min_max("faults.min_pose_confidence", f.min_pose_confidence, 0.0, 1.0)?;
    c.min_max("faults.low_confidence_within_m", f.low_confidence_within_m, 0.0, 100.0)?;
    Ok(f)
}

fn validate_cameras(c: &Checker<'_>, cams: CamerasConfig) -> Result<CamerasConfig, ConfigError> {
    if cams.camera.is_empty() || cams.camera.len() > MAX_CAMERAS {
        return Err(c.err("cameras.camera", format!("1 to {MAX_CAMERAS} cameras, got {}", cams.camera.len())));
    }
    if cams.min_usable == 0 || cams.min_usable > cams.camera.len() {
        return Err(
            c.err("cameras.min_usable", format!("must lie in [1, {}], got {}", cams.camera.len(), cams.min_usable))
        );
    }
    for (i, cam) in cams.camera.iter().enumerate() {
        if cam.name.trim().is_empty() {
            return Err(c.err(format!("cameras.camera[{i}].name"), "must not be empty"));
        }
        if !(cam.device.starts_with("/dev/v4l/by-id/") || cam.device.starts_with("/dev/v4l/by-path/")) {
            return Err(c.err(
                format!("cameras.camera[{i}].device"),
                format!("`{}`: use a stable path under /dev/v4l/by-id/ or /dev/v4l/by-path/ (a /dev/videoN number changes with plug order)", cam.device),
            ));
        }
        if cams.camera[..i].iter().any(|o| o.name == cam.name || o.device == cam.device) {
            return Err(c.err(format!("cameras.camera[{i}]"), format!("name `{}` or device used twice", cam.name)));
        }
    }
    Ok(cams)
}

fn validate_outputs(c: &Checker<'_>, o: OutputsConfig) -> Result<OutputsConfig, ConfigError> {
    if o.gpio.is_none() && o.can.is_none() {
        return Err(c.err("outputs", "configure at least one of [outputs.gpio] and [outputs.can]"));
    }
    if let Some(g) = &o.gpio
        && !g.chip.strip_prefix("/dev/gpiochip").is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
    {
        return Err(c.err("outputs.gpio.chip", format!("`{}`: expected /dev/gpiochipN", g.chip)));
    }
    if let Some(g) = &o.gpio {
        if let Some(hz) = g.toggle_hz
            && !(hz.is_finite() && hz > 0.0 && hz <= 100.0)
        {
            return Err(c.err("outputs.gpio.toggle_hz", format!("must lie in (0, 100], got {hz}")));
        }
        if g.warn_line == Some(g.line) {
            return Err(c.err("outputs.gpio.warn_line", "is the same line as outputs.gpio.line"));
        }
    }
    if let Some(can) = &o.can {
        if can.interface.is_empty() || can.interface.len() > 15 {
            return Err(c.err("outputs.can.interface", "1 to 15 characters (a Linux interface name)"));
        }
        let max_id = if can.extended { 0x1FFF_FFFF } else { 0x7FF };
        if can.id > max_id {
            return Err(c.err("outputs.can.id", format!("{:#x} exceeds {max_id:#x}", can.id)));
        }
        if !(1..=1000).contains(&can.period_ms) {
            return Err(c.err("outputs.can.period_ms", format!("must lie in [1, 1000], got {}", can.period_ms)));
        }
    }
    Ok(o)
}

impl SafetyConfig {
    /// A human summary for technicians: what the box will do with this file.
    pub fn summary(&self) -> String {
        use std::fmt::Write as _;
        let r = &self.robot;
        let sep = &self.separation;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "robot: base ({:.2}, {:.2}, {:.2}) m, reach {:.2} m, z {:.2}..{:.2} m, max speed {:.2} m/s, reaction {} ms, stop time {} ms",
            r.base_m[0],
            r.base_m[1],
            r.base_m[2],
            r.reach_m,
            r.z_min_m,
            r.z_max_m,
            r.max_speed_mps,
            r.reaction_ms,
            r.stop_time_ms
        );
        let ctx = super::separation::SpContext::new(sep, r, 0.0, None);
        let still = super::separation::protective_distance(sep, &ctx, 0.0, sep.z_d_floor_m, 0.0);
        let ctx100 = super::separation::SpContext::new(sep, r, 100.0, None);
        let slower = super::separation::protective_distance(sep, &ctx100, 0.0, sep.z_d_floor_m, 0.0);
        let _ = writeln!(
            s,
            "separation: S_p = {:.2} m at v_h {:.1} m/s with zero pipeline latency and Z_d at its floor; +{:.2} m per 100 ms of measured latency; Z_d = {} sigma (floor {:.2} m); WARN within S_p + {:.2} m; hysteresis {:.2} m",
            still.total_m(),
            still.v_h_mps,
            slower.total_m() - still.total_m(),
            sep.z_d_k_sigma,
            sep.z_d_floor_m,
            sep.warn_margin_m,
            sep.hysteresis_m
        );
        let _ = writeln!(s, "zones: {}", self.zones.len());
        for z in &self.zones {
            let _ = writeln!(s, "  {} ({}): {:?}", z.name, z.kind.name(), z.shape);
        }
        let _ =
            writeln!(s, "activity rules (min probability {:.2}): {}", self.activity.min_probability, self.rules.len());
        for rule in &self.rules {
            let _ = writeln!(s, "  {}: {:?}", rule.activity.name(), rule.action);
        }
        let i = &self.interlock;
        let _ = writeln!(
            s,
            "interlock: restart {:?}, after a fault {:?}, clear time {} ms, warn hold {} ms",
            i.restart, i.fault_restart, i.clear_time_ms, i.warn_hold_ms
        );
        let _ = writeln!(s, "cameras: {} (at least {} usable)", self.cameras.camera.len(), self.cameras.min_usable);
        for c in &self.cameras.camera {
            let _ = writeln!(s, "  {}: {}", c.name, c.device);
        }
        if let Some(g) = &self.outputs.gpio {
            let _ = writeln!(s, "output gpio: {} line {} ({:?})", g.chip, g.line, g.mode);
        }
        if let Some(c) = &self.outputs.can {
            let _ = writeln!(s, "output can: {} id {:#x} every {} ms", c.interface, c.id, c.period_ms);
        }
        s
    }
}

/// `hrc-guard config check <file>`: loads and validates the file; on success a human summary,
/// otherwise the first problem (file, key, what is wrong).
pub fn config_check(path: &Path) -> Result<String, ConfigError> {
    Ok(format!("{}: OK\n{}", path.display(), SafetyConfig::load(path)?.summary()))
}
