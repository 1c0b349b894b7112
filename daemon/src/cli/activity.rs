//! `hrc-guard train`, `hrc-guard ensemble` and `hrc-guard eval activity`: the activity model from
//! the shared recordings, several of them as one, and their scores per camera count.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use serde_json::json;

use crate::activity::dataset::{self, LabelledClip, PrepConfig, Sequence, Source};
use crate::activity::features::{FeatureVec, NUM_FEATURES};
use crate::activity::infer::{Ensemble, MatVec};
use crate::activity::metrics::{self, Scored};
#[cfg(feature = "train")]
use crate::activity::model::Provenance;
use crate::activity::model::{InputKind, ModelFile};
#[cfg(feature = "train")]
use crate::activity::train::{TrainConfig, train};
use crate::activity::{CLASSES, WINDOW};
use crate::eval::progress;

/// How windows are split into train/validation/test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SplitKind {
    /// By subject: no window of a test subject is trained on (the honest one).
    Subject,
    /// The paper's random 65/15/20 split of windows (overlapping windows leak across).
    Random,
}

/// Options of `train`.
#[cfg(feature = "train")]
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Labelled data: utkinect:<dir>, msr:<dir>, bvh:<dir> (repeat).
    #[arg(long = "data", required = true)]
    pub data: Vec<Source>,
    /// Camera counts to train on, e.g. `2,3,4` (fused 3D) or `1` (one camera's 2D joints).
    #[arg(long, value_delimiter = ',', default_value = "2,3,4")]
    pub cameras: Vec<usize>,
    /// LSTM units (the paper's 500; 32, the shipped models' size, won the README's size table).
    #[arg(long, default_value_t = 32)]
    pub hidden: usize,
    /// Epochs at most (the paper's 100).
    #[arg(long, default_value_t = 100)]
    pub epochs: usize,
    /// Stop after this many epochs without a better validation accuracy.
    #[arg(long, default_value_t = 15)]
    pub patience: usize,
    /// Adam learning rate (the paper's 2e-4).
    #[arg(long, default_value_t = 2e-4)]
    pub lr: f64,
    /// Windows per batch.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Train on every k-th training window only (neighbouring windows overlap by 80 %; 2 halves the
    /// time per epoch at little cost).
    #[arg(long, default_value_t = 1)]
    pub train_stride: usize,
    /// Random placements of each clip in the lab per camera count.
    #[arg(long, default_value_t = 3)]
    pub placements: usize,
    /// The split.
    #[arg(long, value_enum, default_value_t = SplitKind::Subject)]
    pub split: SplitKind,
    /// Variants (mirrored, faster or slower, larger or smaller: `activity::augment`) of each
    /// training subject's clip added to the training windows; never validated or tested on.
    /// Needs `--split subject` (with the random split a variant would leak into the test).
    #[arg(long, default_value_t = 0)]
    pub augment: usize,
    /// Seed of everything: placements, split, variants and, unless `--train-seed` is given, the
    /// training.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seed of the training alone (initial weights, dropout masks, batch order), keeping the data
    /// and split of `--seed`: how much a model moves with its seed, measured on the same test.
    #[arg(long)]
    pub train_seed: Option<u64>,
    /// Train on the validation subjects too (their clips and, with `--augment`, their variants),
    /// for exactly `--epochs` epochs, the last one kept: a refit once a run with validation has
    /// chosen the epoch count. The test subjects stay held out. Needs `--split subject`.
    #[arg(long)]
    pub refit: bool,
    /// Threads for the data preparation.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Cache of prepared windows (empty: none).
    #[arg(long, default_value = "target/activity-cache")]
    pub cache: PathBuf,
    /// Where to write the model.
    #[arg(long)]
    pub out: PathBuf,
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
}

/// Options of `ensemble`.
#[derive(Debug, Args)]
pub struct EnsembleArgs {
    /// The models to combine (at least two), trained on the same data, placements and split
    /// (`train` with the same `--seed` and different `--train-seed`s).
    #[arg(required = true, num_args = 2..)]
    pub models: Vec<PathBuf>,
    /// The combined model file.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `ensemble`.
pub fn run_ensemble(a: EnsembleArgs) -> Result<()> {
    let parts = a.models.iter().map(|p| ModelFile::load(p)).collect::<Result<Vec<_>, _>>()?;
    let names: Vec<String> = a.models.iter().map(|p| p.display().to_string()).collect();
    let command = format!("hrc-guard ensemble {} --out {}", names.join(" "), a.out.display());
    let model =
        ModelFile::ensemble(&parts, command).map_err(|e| anyhow::anyhow!("{e} (models: {})", names.join(", ")))?;
    model.save(&a.out)?;
    let size = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    // A member refitted on its validation subjects (`train --refit`) has no validation figure.
    let validation = if model.members.iter().all(|m| m.provenance.val_accuracy > 0.0) {
        format!("validation accuracy {:.1} % (members' mean)", model.provenance.val_accuracy * 100.0)
    } else {
        "no validation figure (a member was refitted on its validation subjects)".to_owned()
    };
    println!(
        "{}: {} members ({:?}, {} units), {size} bytes; {validation}",
        a.out.display(),
        model.members.len(),
        model.input,
        model.hidden,
    );
    Ok(())
}

/// Options of `eval activity`.
#[derive(Debug, Args)]
pub struct EvalActivityArgs {
    /// The model file.
    #[arg(long)]
    pub model: PathBuf,
    /// Labelled data: utkinect:<dir>, msr:<dir>, bvh:<dir> (repeat).
    #[arg(long = "data", required = true)]
    pub data: Vec<Source>,
    /// Cameras, 1-4 (1 needs a 2D model, 2-4 a 3D one).
    #[arg(long, default_value_t = 4)]
    pub cameras: usize,
    /// Score every window, not only those of the model's test subjects (its training data included).
    #[arg(long)]
    pub all_subjects: bool,
    /// Threads for the data preparation.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Cache of prepared windows (empty: none).
    #[arg(long, default_value = "target/activity-cache")]
    pub cache: PathBuf,
    /// Folder for the confusion-matrix PNG and the precision-recall SVG.
    #[arg(long, default_value = "activity-report")]
    pub report: PathBuf,
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
}

fn cache(p: &std::path::Path) -> Option<&std::path::Path> {
    (!p.as_os_str().is_empty()).then_some(p)
}

fn load_and_prepare(
    data: &[Source],
    cameras: &[usize],
    placements: usize,
    seed: u64,
    threads: usize,
    cache_dir: Option<&std::path::Path>,
    require_all: bool,
) -> Result<(Vec<LabelledClip>, Vec<Sequence>, dataset::LoadReport)> {
    let (clips, report) = dataset::load(data, seed, require_all).context("loading the labelled data")?;
    tracing::info!(
        clips = clips.len(),
        excluded = report.excluded.len(),
        too_short = report.too_short.len(),
        "clips loaded"
    );
    let seqs = prepare_per_count(
        data,
        &clips,
        cameras,
        PrepConfig { cameras: 0, placements, seed },
        threads,
        cache_dir,
        "placing, simulating and fusing",
    )?;
    Ok((clips, seqs, report))
}

/// `clips` prepared as `like` says for every camera count, behind a progress bar saying `what`.
fn prepare_per_count(
    data: &[Source],
    clips: &[LabelledClip],
    cameras: &[usize],
    like: PrepConfig,
    threads: usize,
    cache_dir: Option<&std::path::Path>,
    what: &str,
) -> Result<Vec<Sequence>> {
    let mut seqs = Vec::new();
    for &c in cameras {
        let bar = progress(0, &format!("{what} ({c} camera{})", if c == 1 { "" } else { "s" }));
        let cfg = PrepConfig { cameras: c, ..like };
        seqs.extend(dataset::prepare_cached(data, clips, cfg, threads, cache_dir, &bar)?);
        bar.finish_and_clear();
    }
    Ok(seqs)
}

fn rows(seq: &Sequence, start: usize) -> impl Iterator<Item = &FeatureVec> + Clone {
    seq.window(start).chunks_exact(NUM_FEATURES).map(|r| r.try_into().expect("rows are NUM_FEATURES wide"))
}

/// Scores windows with a network.
pub fn score<M: MatVec>(net: &mut Ensemble<M>, seqs: &[Sequence], windows: &[(usize, usize)]) -> Vec<Scored> {
    windows
        .iter()
        .map(|&(i, s)| Scored {
            truth: seqs[i].class as usize,
            probs: net.window(rows(&seqs[i], s)),
            synthetic: seqs[i].synthetic,
        })
        .collect()
}

#[cfg(feature = "train")]
fn split_of(kind: SplitKind, seqs: &[Sequence], seed: u64) -> dataset::Split {
    match kind {
        SplitKind::Subject => dataset::split_by_subject(seqs, seed),
        SplitKind::Random => dataset::split_random(seqs, seed),
    }
}

/// Runs `train`.
#[cfg(feature = "train")]
pub fn run_train(a: TrainArgs) -> Result<()> {
    if a.cameras.is_empty() || a.cameras.iter().any(|c| !(1..=4).contains(c)) {
        bail!("--cameras: each count must be 1-4, got {:?}", a.cameras);
    }
    let two_d = a.cameras.contains(&1);
    if two_d && a.cameras.len() > 1 {
        bail!("--cameras: 1 (a 2D model) cannot be mixed with 2-4 (a 3D model)");
    }
    if !(1..=4096).contains(&a.hidden) || a.epochs == 0 || a.batch == 0 || a.placements == 0 {
        bail!("--hidden must be 1-4096 and --epochs, --batch, --placements at least 1");
    }
    if a.augment > 0 && a.split != SplitKind::Subject {
        bail!("--augment needs --split subject: with the random split a variant of a test window would be trained on");
    }
    if a.refit && a.split != SplitKind::Subject {
        bail!("--refit needs --split subject: it adds the validation subjects, which the random split does not have");
    }
    let t0 = Instant::now();
    let (clips, mut seqs, report) =
        load_and_prepare(&a.data, &a.cameras, a.placements, a.seed, a.threads, cache(&a.cache), true)?;
    let mut split = split_of(a.split, &seqs, a.seed);
    let subjects = |w: &[(usize, usize)], seqs: &[Sequence]| -> std::collections::BTreeSet<String> {
        w.iter().map(|(i, _)| seqs[*i].subject.clone()).collect()
    };
    let (train_subjects, val_subjects, test_subjects) =
        (subjects(&split.train, &seqs), subjects(&split.val, &seqs), subjects(&split.test, &seqs));
    if a.augment > 0 {
        // Of the training subjects only; the same variants with and without --refit.
        let held_out = val_subjects.union(&test_subjects).cloned().collect();
        let added = add_variants(&a, &clips, &mut seqs, &mut split, &held_out, a.seed)?;
        tracing::info!(sequences = added, "training variants added");
    }
    if a.refit {
        if a.augment > 0 {
            // The validation subjects' own variants, from a stream of their own.
            let held_out = train_subjects.union(&test_subjects).cloned().collect();
            let added = add_variants(&a, &clips, &mut seqs, &mut split, &held_out, a.seed.wrapping_add(1))?;
            tracing::info!(sequences = added, "validation subjects' variants added (refit)");
        }
        let val = std::mem::take(&mut split.val);
        tracing::info!(windows = val.len(), subjects = ?val_subjects, "validation windows trained on (refit)");
        split.train.extend(val);
    }
    let prep_s = t0.elapsed().as_secs_f64();
    let stride = a.train_stride.max(1);
    split.train = split.train.iter().copied().enumerate().filter(|(i, _)| i % stride == 0).map(|(_, w)| w).collect();
    if split.train.is_empty() || split.test.is_empty() {
        bail!("the split left no training or no test window ({} sequences)", seqs.len());
    }
    let cfg = TrainConfig {
        hidden: a.hidden,
        epochs: a.epochs,
        patience: a.patience,
        batch: a.batch,
        lr: a.lr,
        dropout: 0.5,
        seed: a.train_seed.unwrap_or(a.seed),
    };
    let bar = progress(a.epochs as u64, "training");
    let t1 = Instant::now();
    let trained = train(&seqs, &split.train, &split.val, &cfg, |_, loss, acc| {
        bar.set_message(format!("training (loss {loss:.3}, val {:.1} %)", acc * 100.0));
        tracing::info!(loss, val_accuracy = acc, "epoch done");
        bar.inc(1);
    })
    .map_err(|e| anyhow::anyhow!("training: {e}"))?;
    bar.finish_and_clear();
    let train_s = t1.elapsed().as_secs_f64();
    let provenance = Provenance {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        seed: a.seed,
        epochs: (trained.epochs_run, trained.best_epoch),
        train_windows: split.train.len(),
        val_accuracy: trained.val_accuracy,
        split: format!("{:?}", a.split).to_lowercase(),
        test_subjects: split.test_subjects.clone(),
        cameras: a.cameras.iter().map(|c| *c as u8).collect(),
        placements: a.placements,
    };
    let kind = if two_d { InputKind::Camera2D } else { InputKind::Fused3D };
    let model = ModelFile::new(kind, a.hidden, trained.mean, trained.inv_std, trained.weights, provenance);
    model.save(&a.out)?;
    let size = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    let int8 = score(&mut Ensemble::int8(&model), &seqs, &split.test);
    let float = score(&mut Ensemble::float(&model), &seqs, &split.test);
    let mut test = metrics::report(&int8);
    test["accuracy_float"] = json!(metrics::accuracy(&float));
    let real_float: Vec<Scored> = float.iter().filter(|s| !s.synthetic).copied().collect();
    test["accuracy_real_float"] = json!(metrics::accuracy(&real_float));
    let doc = json!({
        "model": a.out.display().to_string(),
        "model_bytes": size,
        "input": format!("{kind:?}"),
        "hidden": a.hidden,
        "cameras": a.cameras,
        "split": format!("{:?}", a.split).to_lowercase(),
        "test_subjects": split.test_subjects,
        "train_windows": split.train.len(),
        "val_windows": split.val.len(),
        "test_windows": split.test.len(),
        "epochs_run": trained.epochs_run,
        "best_epoch": trained.best_epoch,
        "val_accuracy": trained.val_accuracy,
        "history": trained.history,
        "prepare_s": prep_s,
        "train_s": train_s,
        "clips": report.clips,
        "excluded": report.excluded.len(),
        "too_short": report.too_short,
        "skipped": report.skipped,
        "test": test,
    });
    if a.json {
        println!("{doc}");
    } else {
        println!(
            "model {} ({} bytes, {} units): test accuracy {:.1} % int8 / {:.1} % float on {} windows ({} real: {:.1} %); {}",
            a.out.display(),
            size,
            a.hidden,
            metrics::accuracy(&int8) * 100.0,
            metrics::accuracy(&float) * 100.0,
            int8.len(),
            doc["test"]["real_windows"],
            doc["test"]["accuracy_real"].as_f64().unwrap_or(0.0) * 100.0,
            if a.refit {
                format!("{} epochs on the training and validation subjects (refit, no validation)", trained.epochs_run)
            } else {
                format!(
                    "best epoch {} of {}; val {:.1} %",
                    trained.best_epoch,
                    trained.epochs_run,
                    trained.val_accuracy * 100.0
                )
            }
        );
    }
    Ok(())
}

/// Adds `a.augment` variants of every clip of a subject not in `held_out` (at first the validation
/// and test subjects), seen like the originals (placements, camera counts), to `seqs` and their
/// windows to `split.train`. Returns how many sequences were added.
#[cfg(feature = "train")]
fn add_variants(
    a: &TrainArgs,
    clips: &[LabelledClip],
    seqs: &mut Vec<Sequence>,
    split: &mut dataset::Split,
    held_out: &std::collections::BTreeSet<String>,
    seed: u64,
) -> Result<usize> {
    let held_out: std::collections::BTreeSet<&str> = held_out.iter().map(String::as_str).collect();
    let variants = crate::activity::augment::training_variants(clips, &held_out, a.augment, seed);
    let first = seqs.len();
    let like = PrepConfig { cameras: 0, placements: a.placements, seed: seed ^ 0xA06 };
    let cache_dir = cache(&a.cache);
    seqs.extend(prepare_per_count(&a.data, &variants, &a.cameras, like, a.threads, cache_dir, "training variants")?);
    for (i, s) in seqs.iter().enumerate().skip(first) {
        split.train.extend(s.window_starts().map(|w| (i, w)));
    }
    Ok(seqs.len() - first)
}

/// The wrongly classified windows per clip (placements and camera subsets together): where a
/// model fails, by recording, most windows first.
fn errors_by_clip(seqs: &[Sequence], windows: &[(usize, usize)], scored: &[Scored]) -> serde_json::Value {
    #[derive(Default)]
    struct Row<'a> {
        truth: usize,
        windows: usize,
        wrong: usize,
        predicted: std::collections::BTreeMap<&'a str, usize>,
    }
    let mut by: std::collections::BTreeMap<&str, Row> = std::collections::BTreeMap::new();
    for ((i, _), s) in windows.iter().zip(scored) {
        let e = by.entry(seqs[*i].source.as_str()).or_default();
        e.truth = s.truth;
        e.windows += 1;
        if s.predicted() != s.truth {
            e.wrong += 1;
            *e.predicted.entry(CLASSES[s.predicted()].name()).or_default() += 1;
        }
    }
    let mut rows: Vec<_> = by.into_iter().filter(|(_, e)| e.wrong > 0).collect();
    rows.sort_by(|a, b| b.1.wrong.cmp(&a.1.wrong).then(a.0.cmp(b.0)));
    rows.into_iter()
        .map(|(src, e)| {
            json!({"clip": src, "truth": CLASSES[e.truth].name(), "windows": e.windows, "wrong": e.wrong, "predicted": e.predicted})
        })
        .collect()
}

/// How the real windows' accuracy splits by test subject, and how far it can be trusted: a 95 %
/// interval from resampling whole recordings (`metrics::cluster_bootstrap_ci95`).
fn real_by_subject(
    seqs: &[Sequence],
    windows: &[(usize, usize)],
    scored: &[Scored],
) -> serde_json::Map<String, serde_json::Value> {
    use std::collections::BTreeMap;
    let mut subjects: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    let mut clips: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for ((i, _), s) in windows.iter().zip(scored).filter(|(_, s)| !s.synthetic) {
        let right = usize::from(s.predicted() == s.truth);
        for (map, key) in [(&mut subjects, seqs[*i].subject.as_str()), (&mut clips, seqs[*i].source.as_str())] {
            let e = map.entry(key).or_default();
            e.0 += right;
            e.1 += 1;
        }
    }
    let groups: Vec<(usize, usize)> = clips.values().copied().collect();
    let ci = metrics::cluster_bootstrap_ci95(&groups, 2000, 1);
    let by_subject: serde_json::Map<_, _> = subjects
        .iter()
        .map(|(k, (right, n))| {
            (k.to_string(), json!({"windows": n, "right": right, "accuracy": *right as f64 / *n as f64}))
        })
        .collect();
    serde_json::Map::from_iter([
        ("accuracy_real_ci95".to_owned(), json!(ci.map(|(lo, hi)| vec![lo, hi]))),
        ("real_recordings".to_owned(), json!(groups.len())),
        ("accuracy_real_by_subject".to_owned(), by_subject.into()),
    ])
}

/// Runs `eval activity`.
pub fn run_eval(a: EvalActivityArgs) -> Result<()> {
    let model = ModelFile::load(&a.model)?;
    if !(1..=4).contains(&a.cameras) {
        bail!("--cameras must be 1-4, got {}", a.cameras);
    }
    match (model.input, a.cameras) {
        (InputKind::Camera2D, c) if c != 1 => bail!("{}: a one-camera (2D) model; pass --cameras 1", a.model.display()),
        (InputKind::Fused3D, 1) => {
            bail!("{}: a fused-3D model needs 2-4 cameras; use a 2D model for --cameras 1", a.model.display())
        }
        _ => {}
    }
    let p = &model.provenance;
    let (_, seqs, _) =
        load_and_prepare(&a.data, &[a.cameras], p.placements.max(1), p.seed, a.threads, cache(&a.cache), false)?;
    let windows: Vec<(usize, usize)> = seqs
        .iter()
        .enumerate()
        .filter(|(_, s)| a.all_subjects || p.test_subjects.is_empty() || p.test_subjects.contains(&s.subject))
        .flat_map(|(i, s)| s.window_starts().map(move |w| (i, w)))
        .collect();
    if windows.is_empty() {
        bail!(
            "no window to score: none of the model's test subjects {:?} is in the data (pass --all-subjects?)",
            p.test_subjects
        );
    }
    let t0 = Instant::now();
    let int8 = score(&mut Ensemble::int8(&model), &seqs, &windows);
    let us_per_window = t0.elapsed().as_secs_f64() * 1e6 / windows.len() as f64;
    let float = score(&mut Ensemble::float(&model), &seqs, &windows);
    std::fs::create_dir_all(&a.report).with_context(|| format!("creating {}", a.report.display()))?;
    let png = a.report.join(format!("confusion-{}cam.png", a.cameras));
    metrics::confusion_png(&int8, &png).with_context(|| format!("writing {}", png.display()))?;
    let svg = a.report.join(format!("pr-curves-{}cam.svg", a.cameras));
    std::fs::write(&svg, metrics::pr_svg(&int8)).with_context(|| format!("writing {}", svg.display()))?;
    let mut doc = metrics::report(&int8);
    doc["accuracy_float"] = json!(metrics::accuracy(&float));
    doc["cameras"] = json!(a.cameras);
    doc["model"] = json!(a.model.display().to_string());
    doc["members"] = json!(model.members.len());
    doc["split"] = json!(if a.all_subjects { "all".to_owned() } else { p.split.clone() });
    doc["test_subjects"] = json!(p.test_subjects);
    doc["us_per_window_int8"] = json!(us_per_window);
    doc["confusion_png"] = json!(png.display().to_string());
    doc["pr_curves_svg"] = json!(svg.display().to_string());
    doc["errors_by_clip"] = errors_by_clip(&seqs, &windows, &int8);
    doc.as_object_mut().expect("the report is an object").extend(real_by_subject(&seqs, &windows, &int8));
    if a.json {
        println!("{doc}");
    } else {
        println!(
            "{} cameras, {} windows ({} real): accuracy {:.1} % (real {:.1} %, synthetic {:.1} %), macro F1 {:.3}; float {:.1} %",
            a.cameras,
            doc["windows"],
            doc["real_windows"],
            doc["accuracy"].as_f64().unwrap_or(0.0) * 100.0,
            doc["accuracy_real"].as_f64().unwrap_or(0.0) * 100.0,
            doc["accuracy_synthetic"].as_f64().unwrap_or(0.0) * 100.0,
            doc["macro_f1"].as_f64().unwrap_or(0.0),
            metrics::accuracy(&float) * 100.0
        );
        for (c, name) in CLASSES.iter().map(|c| c.name()).enumerate() {
            let pc = &doc["per_class"][name];
            println!(
                "  {name:<17} P {:.2} R {:.2} F1 {:.2} n {}",
                pc["precision"].as_f64().unwrap_or(0.0),
                pc["recall"].as_f64().unwrap_or(0.0),
                pc["f1"].as_f64().unwrap_or(0.0),
                doc["confusion"][c].as_array().map_or(0, |r| r.iter().filter_map(|v| v.as_u64()).sum::<u64>())
            );
        }
        if let Some(ci) = doc["accuracy_real_ci95"].as_array() {
            println!(
                "  real windows: 95 % interval {:.1}-{:.1} % (resampling {} recordings)",
                ci[0].as_f64().unwrap_or(0.0) * 100.0,
                ci[1].as_f64().unwrap_or(0.0) * 100.0,
                doc["real_recordings"]
            );
        }
        println!("wrote {} and {}", png.display(), svg.display());
    }
    let _ = WINDOW;
    Ok(())
}
