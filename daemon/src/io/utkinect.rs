//! UTKinect-Action3D skeletons: `joints_sNN_eMM.txt` (per line a frame id, then 20 Kinect v1 joints
//! as x y z metres; ids are sparse and sometimes repeat) and `actionLabel.txt` (per sequence, the
//! first and last frame id of each action). Kinect v1 camera space is converted to the world frame
//! ([`super::motion::kinect_to_world`]), levelled and grounded by the floor fitted to the whole
//! sequence's feet ([`super::motion::Floor`]: the sensor is tilted, and a hidden foot is often
//! placed under the floor; such joints are dropped), and resampled from the 30 Hz frame ids to
//! [`BOX_FPS`].
//!
//! Handling of the data's quirks: a repeated frame id keeps its first line; a gap in the ids is
//! interpolated up to 0.1 s, longer gaps leave the joints missing; an action whose range is not two
//! numbers (the set has one `carry: NaN NaN`) is skipped and named in [`UtkLoad::skipped`], as is a
//! sequence listed in `actionLabel.txt` whose joints file is absent. So is an action whose range
//! holds another action's whole range: the label file has one (`s03_e01 push: 2556 3622`, 35 s of
//! pushing around a `throw: 3226 3282`, most likely a typo for 3556), and training or scoring
//! on it would teach and test "push" on carrying, throwing and standing about.

use std::path::Path;

use super::motion::{BOX_FPS, Floor, MotionClip, finite, kinect_to_world, resample};
use super::{DataError, read_text};
use crate::skeleton::{NUM_JOINTS, Positions};

/// Kinect v1 joint index for each of the 15 joints (Head stands in for the nose in every
/// Kinect-based source).
pub const KINECT_V1: [usize; NUM_JOINTS] = [3, 4, 8, 5, 9, 6, 10, 12, 16, 13, 17, 14, 18, 15, 19];

/// The sensor's frame rate: the frame ids count 30 Hz frames.
const SOURCE_FPS: f64 = 30.0;

/// What a folder gave.
#[derive(Debug, Clone, Default)]
pub struct UtkLoad {
    /// One clip per labelled action.
    pub clips: Vec<MotionClip>,
    /// Actions skipped, with why.
    pub skipped: Vec<String>,
}

/// Reads every sequence listed in `dir/actionLabel.txt`.
pub fn read_dir(dir: &Path) -> Result<UtkLoad, DataError> {
    let label_path = dir.join("actionLabel.txt");
    let labels = parse_labels(&label_path, &read_text(&label_path)?)?;
    let mut out = UtkLoad::default();
    for (seq, actions) in labels {
        let path = dir.join(format!("joints_{seq}.txt"));
        if !path.is_file() {
            // The label file lists all ten subjects; a copy may hold fewer.
            out.skipped.push(format!("utkinect:{seq}: listed in actionLabel.txt, no {}", path.display()));
            continue;
        }
        let (ids, mut frames) = parse_joints(&path, &read_text(&path)?)?;
        // One sensor pose per sequence: its floor is fitted on every frame, walks included.
        if let Some(floor) = Floor::fit(&frames) {
            floor.apply(&mut frames);
        }
        let subject = seq.split('_').next().unwrap_or(&seq).to_owned();
        for (label, range) in &actions {
            let Some((start, end)) = *range else {
                out.skipped.push(format!("utkinect:{seq}:{label}: frame range is not two numbers"));
                continue;
            };
            if let Some((other, (a, b))) = actions
                .iter()
                .filter(|(l, _)| l != label)
                .find_map(|(l, r)| r.filter(|(a, b)| start <= *a && *b <= end).map(|r| (l, r)))
            {
                out.skipped.push(format!(
                    "utkinect:{seq}:{label}: range {start}..={end} holds all of `{other}` ({a}..={b}): a labelling error"
                ));
                continue;
            }
            let (t, f): (Vec<f64>, Vec<Positions>) = ids
                .iter()
                .zip(&frames)
                .filter(|(id, _)| (start..=end).contains(*id))
                .map(|(id, f)| (*id as f64 / SOURCE_FPS, *f))
                .unzip();
            if t.len() < 2 {
                out.skipped.push(format!("utkinect:{seq}:{label}: no frames in {start}..={end}"));
                continue;
            }
            let frames = resample(&t, &f, BOX_FPS, 0.1);
            out.clips.push(MotionClip {
                source: format!("utkinect:{seq}:{label}@{start}"),
                subject: format!("utkinect:{subject}"),
                label: label.clone(),
                fps: BOX_FPS,
                frames,
            });
        }
    }
    Ok(out)
}

/// Sequence name -> (action label, Some((first, last)) or None where the range is not numeric).
type Labels = Vec<(String, Vec<(String, Option<(u64, u64)>)>)>;

/// Parses `actionLabel.txt`.
pub fn parse_labels(path: &Path, text: &str) -> Result<Labels, DataError> {
    let mut out: Labels = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        match line.split_once(':') {
            None => out.push((line.to_owned(), Vec::new())),
            Some((label, range)) => {
                let Some((_, actions)) = out.last_mut() else {
                    return Err(DataError::content(
                        path,
                        format!("line {}", i + 1),
                        "an action before any sequence name",
                    ));
                };
                let nums: Vec<&str> = range.split_whitespace().collect();
                let range = match nums.as_slice() {
                    [a, b] => match (a.parse::<u64>(), b.parse::<u64>()) {
                        (Ok(a), Ok(b)) if a <= b => Some((a, b)),
                        (Ok(_), Ok(_)) => {
                            return Err(DataError::content(
                                path,
                                format!("line {}", i + 1),
                                "range ends before it starts",
                            ));
                        }
                        _ if nums.iter().all(|n| n.eq_ignore_ascii_case("nan")) => None,
                        _ => {
                            return Err(DataError::content(
                                path,
                                format!("line {}", i + 1),
                                "range is not two frame ids",
                            ));
                        }
                    },
                    _ => {
                        return Err(DataError::content(
                            path,
                            format!("line {}", i + 1),
                            "expected `label: first last`",
                        ));
                    }
                };
                actions.push((label.trim().to_owned(), range));
            }
        }
    }
    Ok(out)
}

/// Parses a `joints_*.txt` file: frame ids (increasing, repeats dropped) and the 15 joints per frame.
pub fn parse_joints(path: &Path, text: &str) -> Result<(Vec<u64>, Vec<Positions>), DataError> {
    let (mut ids, mut frames) = (Vec::new(), Vec::new());
    for (i, line) in text.lines().enumerate() {
        let cols: Vec<&str> = line.split_whitespace().collect();
        if cols.is_empty() {
            continue;
        }
        if cols.len() != 61 {
            return Err(DataError::content(
                path,
                format!("line {}", i + 1),
                format!("{} columns, expected a frame id and 20 x 3 coordinates", cols.len()),
            ));
        }
        let id: u64 = cols[0]
            .parse()
            .map_err(|_| DataError::content(path, format!("line {}", i + 1), "frame id is not a number"))?;
        if ids.last().is_some_and(|&last| id <= last) {
            continue; // a repeated (or out-of-order) id: keep the first
        }
        let mut f = [None; NUM_JOINTS];
        for (slot, &k) in f.iter_mut().zip(&KINECT_V1) {
            let c = &cols[1 + 3 * k..4 + 3 * k];
            if let (Some(x), Some(y), Some(z)) = (finite(c[0]), finite(c[1]), finite(c[2])) {
                *slot = Some(kinect_to_world([x, y, z]));
            }
        }
        ids.push(id);
        frames.push(f);
    }
    Ok((ids, frames))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_with_nan_are_kept_as_unusable() {
        let l = parse_labels(Path::new("x"), "s01_e01\nwalk: 1 5\ncarry:  NaN NaN\n").unwrap();
        assert_eq!(l[0].1[0], ("walk".into(), Some((1, 5))));
        assert_eq!(l[0].1[1], ("carry".into(), None));
        let e = parse_labels(Path::new("x"), "s01\nwalk: 5 1\n").unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        assert!(parse_labels(Path::new("x"), "walk: 1 2\n").is_err());
    }

    #[test]
    fn repeated_ids_keep_the_first_line() {
        let row = |id: u64, v: f64| format!("{id} {}\n", vec![format!("{v}"); 60].join(" "));
        let text = row(3, 1.0) + &row(3, 2.0) + &row(7, 3.0);
        let (ids, frames) = parse_joints(Path::new("x"), &text).unwrap();
        assert_eq!(ids, vec![3, 7]);
        assert_eq!(frames[0][0].unwrap()[2], 1.0);
        let e = parse_joints(Path::new("x"), "1 2 3\n").unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("columns"), "{e}");
    }

    #[test]
    fn a_range_holding_another_action_is_skipped_by_name() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("actionLabel.txt"), "s03_e01\nthrow: 20 30\npush: 10 60\npull: 61 80\n")
            .unwrap();
        let rows: String = (0..90u64).map(|id| format!("{id} {}\n", vec!["0.5"; 60].join(" "))).collect();
        std::fs::write(dir.path().join("joints_s03_e01.txt"), rows).unwrap();
        let l = read_dir(dir.path()).unwrap();
        let names: Vec<&str> = l.clips.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(names, ["throw", "pull"]);
        assert!(l.skipped.iter().any(|s| s.contains("s03_e01:push") && s.contains("`throw`")), "{:?}", l.skipped);
    }
}
