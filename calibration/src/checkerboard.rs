//! Checkerboard detection: finds a board's inner corners in a grayscale image, orders them like
//! OpenCV's `findChessboardCorners` (row by row, `cols` corners a row) and refines them to sub-pixel
//! accuracy like `cornerSubPix`.
//!
//! Method: the ChESS X-junction response (Bennett & Lasenby 2014) on a downscaled, blurred copy
//! finds candidate corners; a lattice is grown from a seed candidate and its neighbours (each step
//! predicted from the previous one, so perspective and lens distortion are followed); the grown
//! lattice (or a board-sized window of it, when a stray candidate or two in line with the board
//! extend it) must have the board's size and alternate dark/light squares, including the outer ring
//! of squares. Growing the whole lattice, not just the expected size, is what lets a wrong
//! `--board` be told apart from a partly hidden board. A found board whose edges are too soft
//! (estimated blur against the square size) is refused as blurred.

use std::collections::{HashMap, VecDeque};

use nalgebra::{Point2, Point3, Vector2};

use crate::gray::GrayImage;

/// A checkerboard: inner corners per row and per column, and the square's side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardSpec {
    /// Inner corners along a row (OpenCV's `patternSize.width`).
    pub cols: usize,
    /// Inner corners along a column (OpenCV's `patternSize.height`).
    pub rows: usize,
    /// Side of one square, metres.
    pub square_m: f64,
}

impl BoardSpec {
    /// Parses `checkerboard:<cols>x<rows>:<size><mm|cm|m>`, e.g. `checkerboard:4x7:60mm`. The
    /// counts are inner corners (OpenCV's convention), not squares.
    pub fn parse(spec: &str) -> Result<Self, String> {
        let help = "expected checkerboard:<cols>x<rows>:<square size>, e.g. checkerboard:4x7:60mm \
                    (inner corners, not squares)";
        let mut parts = spec.split(':');
        let (Some(kind), Some(dims), Some(size), None) = (parts.next(), parts.next(), parts.next(), parts.next())
        else {
            return Err(format!("board '{spec}': {help}"));
        };
        if kind != "checkerboard" {
            return Err(format!("board '{spec}': only checkerboards are supported; {help}"));
        }
        let (c, r) = dims.split_once(['x', 'X']).ok_or_else(|| format!("board '{spec}': {help}"))?;
        let cols: usize = c.trim().parse().map_err(|_| format!("board '{spec}': '{c}' is not a count; {help}"))?;
        let rows: usize = r.trim().parse().map_err(|_| format!("board '{spec}': '{r}' is not a count; {help}"))?;
        if cols < 2 || rows < 2 {
            return Err(format!("board '{spec}': a board needs at least 2x2 inner corners"));
        }
        let size = size.trim();
        let (num, unit) = if let Some(n) = size.strip_suffix("mm") {
            (n, 1e-3)
        } else if let Some(n) = size.strip_suffix("cm") {
            (n, 1e-2)
        } else if let Some(n) = size.strip_suffix('m') {
            (n, 1.0)
        } else {
            return Err(format!("board '{spec}': square size '{size}' needs a unit (mm, cm or m)"));
        };
        let v: f64 = num.trim().parse().map_err(|_| format!("board '{spec}': '{num}' is not a number"))?;
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("board '{spec}': the square size must be positive"));
        }
        Ok(BoardSpec { cols, rows, square_m: v * unit })
    }

    /// Number of inner corners.
    pub fn len(&self) -> usize {
        self.cols * self.rows
    }

    /// Whether the board has no corners (never, for a parsed board).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The corners in the board's frame (z = 0), metres, in detection order: corner `r * cols + c`
    /// is at `(c, r) * square`.
    pub fn object_points(&self) -> Vec<Point3<f64>> {
        (0..self.rows)
            .flat_map(|r| (0..self.cols).map(move |c| (c, r)))
            .map(|(c, r)| Point3::new(c as f64 * self.square_m, r as f64 * self.square_m, 0.0))
            .collect()
    }
}

/// Why a board was not found in an image; `Display` says what to do.
#[derive(Debug, Clone, PartialEq)]
pub enum NotFound {
    /// No corner pattern at all.
    NoCorners,
    /// A complete board of another size was found.
    WrongSize {
        /// Inner corners per row found.
        cols: usize,
        /// Inner corners per column found.
        rows: usize,
    },
    /// The board was found but its edges are too soft for accurate corners.
    Blurred {
        /// Estimated blur (Gaussian sigma) of the board's edges, px.
        sigma_px: f64,
        /// The largest blur accepted for this board's square size, px.
        limit_px: f64,
    },
    /// Only part of the board was found.
    Partial {
        /// Corners found in the largest lattice.
        found: usize,
        /// Corners expected.
        expected: usize,
    },
}

impl std::fmt::Display for NotFound {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NotFound::NoCorners => {
                write!(f, "no checkerboard corners found: make sure the whole board is in view, sharp and evenly lit")
            }
            NotFound::WrongSize { cols, rows } => write!(
                f,
                "found a complete {cols}x{rows} board (inner corners), not the one given: check --board \
                 (count inner corners, not squares)"
            ),
            NotFound::Blurred { sigma_px, limit_px } => write!(
                f,
                "the board is blurred (edges {sigma_px:.1} px soft, at most {limit_px:.1} px accepted): focus the \
                 camera, hold the board still and light it better"
            ),
            NotFound::Partial { found, expected } => write!(
                f,
                "found only {found} of {expected} corners: the board is partly outside the image, hidden, \
                 blurred or too small; retake the photo with the whole board sharp in view"
            ),
        }
    }
}

/// Detection tuning; the defaults suit boards whose squares are 10 to 300 px.
#[derive(Debug, Clone, Copy)]
pub struct DetectOptions {
    /// Half-size of the sub-pixel refinement window, px (OpenCV's `winSize`), at most.
    pub subpix_half_window_px: usize,
    /// Edge blur (Gaussian sigma, px) always accepted; more is accepted on large squares (a tenth
    /// of the square's side), beyond that the image is refused as blurred.
    pub max_blur_px: f64,
}

impl Default for DetectOptions {
    fn default() -> Self {
        DetectOptions { subpix_half_window_px: 11, max_blur_px: 3.0 }
    }
}

/// Finds the board's inner corners, ordered row by row (`spec.cols` per row), sub-pixel refined.
pub fn detect(img: &GrayImage, spec: &BoardSpec, opts: &DetectOptions) -> Result<Vec<Point2<f64>>, NotFound> {
    let long = img.width.max(img.height);
    let base = (long / 1000).max(1);
    let mut factors = vec![base, base * 2];
    if base > 1 {
        factors.push(base / 2);
    }
    let mut best = NotFound::NoCorners;
    for f in factors {
        match detect_at(img, spec, f) {
            Ok(mut corners) => {
                let (sigma_px, square_px) = edge_blur(img, spec, &corners);
                let limit_px = (0.1 * square_px).max(opts.max_blur_px);
                if sigma_px > limit_px {
                    return Err(NotFound::Blurred { sigma_px, limit_px });
                }
                refine_grid(img, spec, &mut corners, opts);
                return Ok(corners);
            }
            Err(e) => best = more_informative(best, e),
        }
    }
    Err(best)
}

fn more_informative(a: NotFound, b: NotFound) -> NotFound {
    let rank = |n: &NotFound| match n {
        NotFound::NoCorners => 0,
        NotFound::Partial { found, .. } => 1 + *found,
        NotFound::Blurred { .. } => usize::MAX - 1,
        NotFound::WrongSize { .. } => usize::MAX,
    };
    if rank(&b) > rank(&a) { b } else { a }
}

/// A candidate X-junction: position in full-resolution pixels and its response.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    p: Vector2<f64>,
    score: f32,
}

/// The ChESS response on a blurred image: high at X-junctions, low on edges and L-corners.
fn chess_response(g: &GrayImage, radius: f64) -> Vec<f32> {
    let ring: Vec<(isize, isize)> = (0..16)
        .map(|k| {
            let a = k as f64 * std::f64::consts::PI / 8.0;
            ((radius * a.cos()).round() as isize, (radius * a.sin()).round() as isize)
        })
        .collect();
    let r = radius.ceil() as usize + 1;
    let (w, h) = (g.width, g.height);
    let mut out = vec![0.0f32; w * h];
    if w <= 2 * r || h <= 2 * r {
        return out;
    }
    for y in r..h - r {
        for x in r..w - r {
            let mut s = [0.0f32; 16];
            for (k, (dx, dy)) in ring.iter().enumerate() {
                s[k] = g.data[(y as isize + dy) as usize * w + (x as isize + dx) as usize];
            }
            let mut sum_r = 0.0;
            for n in 0..4 {
                sum_r += ((s[n] + s[n + 8]) - (s[n + 4] + s[n + 12])).abs();
            }
            let mut diff_r = 0.0;
            for n in 0..8 {
                diff_r += (s[n] - s[n + 8]).abs();
            }
            let ring_mean: f32 = s.iter().sum::<f32>() / 16.0;
            let local = (g.at(x, y) + g.at(x - 1, y) + g.at(x + 1, y) + g.at(x, y - 1) + g.at(x, y + 1)) / 5.0;
            out[y * w + x] = sum_r - diff_r - 16.0 * (ring_mean - local).abs();
        }
    }
    out
}

fn candidates(img: &GrayImage, factor: usize) -> Vec<Candidate> {
    let small = img.downscale(factor).blur(1.0);
    let resp = chess_response(&small, 4.0);
    let (w, h) = (small.width, small.height);
    let max = resp.iter().cloned().fold(0.0f32, f32::max);
    // A real board's corners respond at a good fraction of the strongest one; the absolute floor
    // rejects sensor noise on a blank image (a 20-level contrast X-junction scores ~300).
    let thresh = (0.08 * max).max(60.0);
    let nms = 3usize;
    let mut out = Vec::new();
    for y in nms..h.saturating_sub(nms) {
        for x in nms..w.saturating_sub(nms) {
            let v = resp[y * w + x];
            if v < thresh {
                continue;
            }
            let mut is_max = true;
            'n: for yy in y - nms..=y + nms {
                for xx in x - nms..=x + nms {
                    let u = resp[yy * w + xx];
                    if u > v || (u == v && (yy, xx) < (y, x)) {
                        is_max = false;
                        break 'n;
                    }
                }
            }
            if is_max {
                // Quadratic peak interpolation for a better start of the growth.
                let fit = |a: f32, b: f32, c: f32| {
                    let d = a - 2.0 * b + c;
                    if d.abs() > 1e-6 { (0.5 * (a - c) / d).clamp(-0.5, 0.5) } else { 0.0 }
                };
                let ox = fit(resp[y * w + x - 1], v, resp[y * w + x + 1]) as f64;
                let oy = fit(resp[(y - 1) * w + x], v, resp[(y + 1) * w + x]) as f64;
                let f = factor as f64;
                let p = Vector2::new((x as f64 + ox + 0.5) * f - 0.5, (y as f64 + oy + 0.5) * f - 0.5);
                out.push(Candidate { p, score: v });
            }
        }
    }
    out.sort_by(|a, b| b.score.total_cmp(&a.score));
    out.truncate(600);
    out
}

type Lattice = HashMap<(i32, i32), usize>;

/// Grows a lattice from `seed` with first steps to candidates `a` (+i) and `b` (+j).
fn grow(c: &[Candidate], seed: usize, a: usize, b: usize) -> Lattice {
    let mut grid: Lattice = HashMap::new();
    let mut used = vec![false; c.len()];
    for (k, idx) in [((0, 0), seed), ((1, 0), a), ((0, 1), b)] {
        grid.insert(k, idx);
        used[idx] = true;
    }
    let u0 = c[a].p - c[seed].p;
    let v0 = c[b].p - c[seed].p;
    let mut queue: VecDeque<(i32, i32)> = [(0, 0), (1, 0), (0, 1)].into_iter().collect();
    while let Some((i, j)) = queue.pop_front() {
        let p = c[grid[&(i, j)]].p;
        for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let t = (i + di, j + dj);
            if grid.contains_key(&t) {
                continue;
            }
            let step = step_along(c, &grid, (i, j), (di, dj))
                .unwrap_or_else(|| if di != 0 { u0 * di as f64 } else { v0 * dj as f64 });
            let pred = p + step;
            let tol = 0.3 * step.norm();
            let mut best: Option<(usize, f64)> = None;
            for (k, cand) in c.iter().enumerate() {
                if used[k] {
                    continue;
                }
                let d = (cand.p - pred).norm();
                if d < tol && best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((k, d));
                }
            }
            if let Some((k, _)) = best {
                used[k] = true;
                grid.insert(t, k);
                queue.push_back(t);
            }
        }
    }
    grid
}

/// The step from node `n` in direction `d`, predicted from the lattice around it.
fn step_along(c: &[Candidate], g: &Lattice, n: (i32, i32), d: (i32, i32)) -> Option<Vector2<f64>> {
    let pos = |k: (i32, i32)| g.get(&k).map(|&i| c[i].p);
    let p = pos(n)?;
    // Continue the line through the previous node: follows perspective and distortion.
    if let Some(q) = pos((n.0 - d.0, n.1 - d.1)) {
        return Some(p - q);
    }
    // Otherwise copy the same step from a node beside this one.
    let side = if d.0 != 0 { [(0, 1), (0, -1)] } else { [(1, 0), (-1, 0)] };
    for s in side {
        let m = (n.0 + s.0, n.1 + s.1);
        if let (Some(a), Some(b)) = (pos(m), pos((m.0 + d.0, m.1 + d.1))) {
            return Some(b - a);
        }
    }
    None
}

/// A full rectangle of the lattice: (origin, width, height) when every node of its bounding box is
/// present.
fn bounds(g: &Lattice) -> ((i32, i32), usize, usize) {
    let imin = g.keys().map(|k| k.0).min().unwrap_or(0);
    let imax = g.keys().map(|k| k.0).max().unwrap_or(0);
    let jmin = g.keys().map(|k| k.1).min().unwrap_or(0);
    let jmax = g.keys().map(|k| k.1).max().unwrap_or(0);
    ((imin, jmin), (imax - imin + 1) as usize, (jmax - jmin + 1) as usize)
}

/// Whether the squares around and between the lattice's corners alternate dark/light, including
/// the outer ring of squares (which a real board has beyond its inner corners).
fn squares_alternate(img: &GrayImage, pts: &[Vector2<f64>], w: usize, h: usize) -> bool {
    let at = |i: isize, j: isize| -> Vector2<f64> {
        // Extrapolate one step beyond the lattice for the outer ring.
        let ci = i.clamp(0, w as isize - 1);
        let cj = j.clamp(0, h as isize - 1);
        let mut p = pts[cj as usize * w + ci as usize];
        if i != ci {
            let inner = pts[cj as usize * w + (ci - (i - ci)).clamp(0, w as isize - 1) as usize];
            p += p - inner;
        }
        if j != cj {
            let inner = pts[(cj - (j - cj)).clamp(0, h as isize - 1) as usize * w + ci as usize];
            p += p - inner;
        }
        p
    };
    let mut even = Vec::new();
    let mut odd = Vec::new();
    for j in -1..h as isize {
        for i in -1..w as isize {
            let centre = (at(i, j) + at(i + 1, j) + at(i, j + 1) + at(i + 1, j + 1)) / 4.0;
            if centre.x < 0.0
                || centre.y < 0.0
                || centre.x > img.width as f64 - 1.0
                || centre.y > img.height as f64 - 1.0
            {
                continue;
            }
            let v = img.sample(centre.x, centre.y);
            if (i + j).rem_euclid(2) == 0 { even.push(v) } else { odd.push(v) }
        }
    }
    if even.len() < 2 || odd.len() < 2 {
        return false;
    }
    let (emin, emax) = even.iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let (omin, omax) = odd.iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    // One class entirely darker than the other, by a visible margin.
    emax + 10.0 < omin || omax + 10.0 < emin
}

fn detect_at(img: &GrayImage, spec: &BoardSpec, factor: usize) -> Result<Vec<Point2<f64>>, NotFound> {
    let c = candidates(img, factor);
    if c.len() < 4 {
        return Err(NotFound::NoCorners);
    }
    let blurred = img.downscale(factor).blur(1.0);
    let sample_img = UpScaled { g: &blurred, f: factor as f64 };
    let mut best_partial = 0usize;
    let mut wrong_size: Option<(usize, usize)> = None;
    let seeds = c.len().min(40);
    for seed in 0..seeds {
        let mut near: Vec<(usize, f64)> =
            (0..c.len()).filter(|&k| k != seed).map(|k| (k, (c[k].p - c[seed].p).norm())).collect();
        near.sort_by(|a, b| a.1.total_cmp(&b.1));
        near.truncate(4);
        for &(a, da) in &near {
            for &(b, db) in &near {
                if a == b {
                    continue;
                }
                let u = c[a].p - c[seed].p;
                let v = c[b].p - c[seed].p;
                let cos = u.dot(&v) / (da * db);
                // Right-handed pairs only: the other orientation grows the same lattice.
                if cos.abs() > 0.6 || !(0.4..2.5).contains(&(da / db)) || u.perp(&v) <= 0.0 {
                    continue;
                }
                let g = grow(&c, seed, a, b);
                let ((i0, j0), w, h) = bounds(&g);
                let complete = g.len() == w * h;
                if !complete || w < 2 || h < 2 {
                    // A stray candidate or two that line up with the board's lattice (clutter beside
                    // it) make it incomplete without hiding it: take the board-sized window.
                    if let Some((pts, ww, hh)) = board_window(&c, &g, spec, 2) {
                        if sample_img.alternates(&pts, ww, hh) {
                            return Ok(order(pts, ww, hh, (ww, hh) != (spec.cols, spec.rows)));
                        }
                    }
                    best_partial = best_partial.max(g.len());
                    continue;
                }
                let pts: Vec<Vector2<f64>> = (0..h)
                    .flat_map(|j| (0..w).map(move |i| (i, j)))
                    .map(|(i, j)| c[g[&(i0 + i as i32, j0 + j as i32)]].p)
                    .collect();
                if !sample_img.alternates(&pts, w, h) {
                    best_partial = best_partial.max(g.len().min(spec.len().saturating_sub(1)));
                    continue;
                }
                if (w, h) == (spec.cols, spec.rows) {
                    return Ok(order(pts, w, h, false));
                }
                if (w, h) == (spec.rows, spec.cols) {
                    return Ok(order(pts, w, h, true));
                }
                // A complete lattice of another size is another board when it is bigger, or when it
                // lies wholly inside the image (a board cut by the image's edge is only partial).
                let inside = !touches_edge(img, &pts, w, h);
                if w.min(h) >= 3 && (w * h > spec.len() || inside) {
                    let (cw, ch) = if (w < h) == (spec.cols < spec.rows) { (w, h) } else { (h, w) };
                    if wrong_size.is_none_or(|(a, b)| a * b < cw * ch) {
                        wrong_size = Some((cw, ch));
                    }
                }
                best_partial = best_partial.max(g.len());
            }
        }
    }
    if let Some((cols, rows)) = wrong_size {
        return Err(NotFound::WrongSize { cols, rows });
    }
    if best_partial >= 4 {
        Err(NotFound::Partial { found: best_partial.min(spec.len() - 1), expected: spec.len() })
    } else {
        Err(NotFound::NoCorners)
    }
}

/// A complete board-sized window of a lattice that has at most `max_extra` nodes outside it (so a
/// whole extra row, i.e. a bigger board, is not mistaken for this one): its points row-major and
/// its width and height in lattice steps.
fn board_window(
    c: &[Candidate],
    g: &Lattice,
    spec: &BoardSpec,
    max_extra: usize,
) -> Option<(Vec<Vector2<f64>>, usize, usize)> {
    if g.len() < spec.len() || g.len() > spec.len() + max_extra {
        return None;
    }
    let ((i0, j0), w, h) = bounds(g);
    for (ww, hh) in [(spec.cols, spec.rows), (spec.rows, spec.cols)] {
        if ww > w || hh > h {
            continue;
        }
        for oj in 0..=(h - hh) as i32 {
            for oi in 0..=(w - ww) as i32 {
                let keys: Vec<(i32, i32)> =
                    (0..hh as i32).flat_map(|j| (0..ww as i32).map(move |i| (i0 + oi + i, j0 + oj + j))).collect();
                if keys.iter().all(|k| g.contains_key(k)) {
                    return Some((keys.iter().map(|k| c[g[k]].p).collect(), ww, hh));
                }
            }
        }
    }
    None
}

/// Whether the lattice, extended by one square on every side, leaves the image.
fn touches_edge(img: &GrayImage, pts: &[Vector2<f64>], w: usize, h: usize) -> bool {
    let p = |i: usize, j: usize| pts[j * w + i];
    let mut outer = Vec::new();
    for i in 0..w {
        outer.push(p(i, 0) * 2.0 - p(i, 1));
        outer.push(p(i, h - 1) * 2.0 - p(i, h - 2));
    }
    for j in 0..h {
        outer.push(p(0, j) * 2.0 - p(1, j));
        outer.push(p(w - 1, j) * 2.0 - p(w - 2, j));
    }
    outer.iter().any(|q| q.x < 0.0 || q.y < 0.0 || q.x > img.width as f64 - 1.0 || q.y > img.height as f64 - 1.0)
}

/// Median edge blur (Gaussian sigma, px) of the edges between neighbouring corners, and the median
/// square side, px. For a blurred step of contrast C the steepest slope is C / (sigma sqrt(2 pi)).
fn edge_blur(img: &GrayImage, spec: &BoardSpec, corners: &[Point2<f64>]) -> (f64, f64) {
    let mut sigmas = Vec::new();
    let mut sides = Vec::new();
    for r in 0..spec.rows {
        for c in 0..spec.cols {
            let a = corners[r * spec.cols + c].coords;
            for (dc, dr) in [(1, 0), (0, 1)] {
                if c + dc >= spec.cols || r + dr >= spec.rows {
                    continue;
                }
                let b = corners[(r + dr) * spec.cols + c + dc].coords;
                let len = (b - a).norm();
                sides.push(len);
                let m = (a + b) / 2.0;
                let n = Vector2::new(-(b - a).y, (b - a).x) / len;
                let half = 0.4 * len;
                let steps = (2.0 * half / 0.5).ceil() as usize;
                let prof: Vec<f64> = (0..=steps)
                    .map(|k| {
                        img.sample((m + n * (-half + 0.5 * k as f64)).x, (m + n * (-half + 0.5 * k as f64)).y) as f64
                    })
                    .collect();
                let contrast = (prof[steps] - prof[0]).abs();
                let slope = prof.windows(3).map(|w| (w[2] - w[0]).abs() / 1.0).fold(0.0, f64::max);
                if contrast > 20.0 && slope > 0.0 {
                    sigmas.push(contrast / (slope * (2.0 * std::f64::consts::PI).sqrt()));
                }
            }
        }
    }
    let median = |v: &mut Vec<f64>| {
        if v.is_empty() {
            return 0.0;
        }
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    (median(&mut sigmas), median(&mut sides))
}

/// Samples a downscaled image at full-resolution coordinates.
struct UpScaled<'a> {
    g: &'a GrayImage,
    f: f64,
}

impl UpScaled<'_> {
    fn alternates(&self, pts: &[Vector2<f64>], w: usize, h: usize) -> bool {
        let small: Vec<Vector2<f64>> =
            pts.iter().map(|p| (p.add_scalar(0.5)) / self.f - Vector2::repeat(0.5)).collect();
        squares_alternate(self.g, &small, w, h)
    }
}

/// Orders a `w` x `h` lattice (row-major, right-handed in the image) into the board's order:
/// `cols` per row; then picks, of the two orders a 180-degree turn allows, the one starting nearest
/// the image's top-left corner, so the order does not depend on which corner seeded the growth.
fn order(pts: Vec<Vector2<f64>>, w: usize, h: usize, transpose: bool) -> Vec<Point2<f64>> {
    let (cols, rows) = if transpose { (h, w) } else { (w, h) };
    let get = |c: usize, r: usize| if transpose { pts[c * w + r] } else { pts[r * w + c] };
    let mut out: Vec<Vector2<f64>> =
        (0..rows).flat_map(|r| (0..cols).map(move |c| (c, r))).map(|(c, r)| get(c, r)).collect();
    // Keep the order right-handed in the image (x right, y down): a transpose flips it.
    let cross = (out[1] - out[0]).perp(&(out[cols] - out[0]));
    if cross < 0.0 {
        let mut flipped = Vec::with_capacity(out.len());
        for r in (0..rows).rev() {
            flipped.extend_from_slice(&out[r * cols..(r + 1) * cols]);
        }
        out = flipped;
    }
    let first = out[0].x + out[0].y;
    let last = out[out.len() - 1].x + out[out.len() - 1].y;
    if last < first {
        out.reverse();
    }
    out.into_iter().map(Point2::from).collect()
}

/// Refines every corner with [`corner_subpix`], the window sized to the local square size.
fn refine_grid(img: &GrayImage, spec: &BoardSpec, corners: &mut [Point2<f64>], opts: &DetectOptions) {
    let (cols, rows) = (spec.cols, spec.rows);
    let before: Vec<Point2<f64>> = corners.to_vec();
    for r in 0..rows {
        for c in 0..cols {
            let i = r * cols + c;
            let mut step = f64::MAX;
            for (dc, dr) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (cc, rr) = (c as i64 + dc, r as i64 + dr);
                if cc >= 0 && rr >= 0 && (cc as usize) < cols && (rr as usize) < rows {
                    step = step.min((before[rr as usize * cols + cc as usize] - before[i]).norm());
                }
            }
            let half = ((0.4 * step).floor() as usize).clamp(2, opts.subpix_half_window_px);
            corners[i] = corner_subpix(img, before[i], half);
        }
    }
}

/// Sub-pixel corner position, as OpenCV's `cornerSubPix`: the point where every image gradient in
/// a Gaussian-weighted window is orthogonal to the vector from it, iterated to convergence. A
/// result that leaves the window is rejected and the start returned.
pub fn corner_subpix(img: &GrayImage, start: Point2<f64>, half_window: usize) -> Point2<f64> {
    let h = half_window as i64;
    let coeff = 1.0 / (h as f64 * h as f64);
    let mut p = start;
    for _ in 0..40 {
        let (mut a, mut b, mut c, mut bb1, mut bb2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for dy in -h..=h {
            let wy = (-(dy * dy) as f64 * coeff).exp();
            for dx in -h..=h {
                let w = wy * (-(dx * dx) as f64 * coeff).exp();
                let (x, y) = (p.x + dx as f64, p.y + dy as f64);
                let gx = 0.5 * (img.sample(x + 1.0, y) - img.sample(x - 1.0, y)) as f64;
                let gy = 0.5 * (img.sample(x, y + 1.0) - img.sample(x, y - 1.0)) as f64;
                let (gxx, gxy, gyy) = (gx * gx * w, gx * gy * w, gy * gy * w);
                a += gxx;
                b += gxy;
                c += gyy;
                bb1 += gxx * dx as f64 + gxy * dy as f64;
                bb2 += gxy * dx as f64 + gyy * dy as f64;
            }
        }
        let det = a * c - b * b;
        if det.abs() < 1e-12 {
            break;
        }
        let sx = (c * bb1 - b * bb2) / det;
        let sy = (a * bb2 - b * bb1) / det;
        p = Point2::new(p.x + sx, p.y + sy);
        if sx * sx + sy * sy < 1e-6 {
            break;
        }
    }
    if (p - start).norm() > half_window as f64 || !p.x.is_finite() || !p.y.is_finite() { start } else { p }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic board: `sq` px squares, inner corners `cols` x `rows`, anti-aliased by
    /// supersampling, with its first inner corner at `origin`.
    pub(crate) fn synthetic(cols: usize, rows: usize, sq: f64, origin: (f64, f64), size: (usize, usize)) -> GrayImage {
        let mut g = GrayImage::new(size.0, size.1);
        for y in 0..size.1 {
            for x in 0..size.0 {
                let mut s = 0.0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let u = (x as f64 + (sx as f64 + 0.5) / 4.0 - 0.5 - origin.0) / sq + 1.0;
                        let v = (y as f64 + (sy as f64 + 0.5) / 4.0 - 0.5 - origin.1) / sq + 1.0;
                        let inside = u >= 0.0 && v >= 0.0 && u < (cols + 1) as f64 && v < (rows + 1) as f64;
                        let dark = inside && (u.floor() as i64 + v.floor() as i64) % 2 == 0;
                        s += if dark { 30.0 } else { 220.0 };
                    }
                }
                g.data[y * size.0 + x] = s / 16.0;
            }
        }
        g
    }

    #[test]
    fn parses_board_specs() {
        let b = BoardSpec::parse("checkerboard:4x7:60mm").unwrap();
        assert_eq!((b.cols, b.rows), (4, 7));
        assert!((b.square_m - 0.06).abs() < 1e-12);
        assert!(BoardSpec::parse("checkerboard:4x7").unwrap_err().contains("expected"));
        assert!(BoardSpec::parse("checkerboard:4x7:60").unwrap_err().contains("unit"));
        assert!(BoardSpec::parse("charuco:4x7:60mm").unwrap_err().contains("only checkerboards"));
        let pts = b.object_points();
        assert_eq!(pts.len(), 28);
        assert!((pts[5] - Point3::new(0.06, 0.06, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn finds_a_synthetic_board_to_sub_pixel() {
        let (sq, ox, oy) = (40.0, 100.3, 80.7);
        let g = synthetic(4, 7, sq, (ox, oy), (400, 480));
        let spec = BoardSpec { cols: 4, rows: 7, square_m: 0.06 };
        let corners = detect(&g, &spec, &DetectOptions::default()).unwrap();
        assert_eq!(corners.len(), 28);
        for (k, p) in corners.iter().enumerate() {
            let (c, r) = (k % 4, k / 4);
            let want = Point2::new(ox + c as f64 * sq, oy + r as f64 * sq);
            assert!((p - want).norm() < 0.05, "corner {k}: {p} vs {want}");
        }
    }

    #[test]
    fn a_stray_corner_beside_the_board_does_not_hide_it() {
        let (sq, ox, oy) = (40.0, 100.0, 80.0);
        let mut g = synthetic(4, 7, sq, (ox, oy), (400, 480));
        // A small X-junction one square right of the board's outer squares, on a row of corners.
        let (cx, cy) = (ox + 4.0 * sq, oy + 2.0 * sq);
        for y in (cy as usize - 8)..(cy as usize + 8) {
            for x in (cx as usize - 8)..(cx as usize + 8) {
                let dark = (x as f64 >= cx) == (y as f64 >= cy);
                g.data[y * 400 + x] = if dark { 30.0 } else { 220.0 };
            }
        }
        let spec = BoardSpec { cols: 4, rows: 7, square_m: 0.06 };
        let corners = detect(&g, &spec, &DetectOptions::default()).unwrap();
        assert!((corners[0] - Point2::new(ox, oy)).norm() < 0.1, "{}", corners[0]);
    }

    #[test]
    fn wrong_board_size_is_named() {
        let g = synthetic(4, 7, 40.0, (100.0, 80.0), (400, 480));
        let spec = BoardSpec { cols: 4, rows: 6, square_m: 0.06 };
        assert_eq!(detect(&g, &spec, &DetectOptions::default()), Err(NotFound::WrongSize { cols: 4, rows: 7 }));
    }

    #[test]
    fn blank_image_has_no_corners() {
        let g = GrayImage { width: 300, height: 200, data: vec![128.0; 60000] };
        let spec = BoardSpec { cols: 4, rows: 7, square_m: 0.06 };
        assert_eq!(detect(&g, &spec, &DetectOptions::default()), Err(NotFound::NoCorners));
    }
}
