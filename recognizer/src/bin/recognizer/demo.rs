//! `recognizer demo`: train and evaluate on the shipped example data.

use crate::eval::{eval_json, print_report};
use crate::print_json;
use crate::train::train_to_file;
use clap::Args;
use recognizer::data::Dataset;
use recognizer::pipeline;
use recognizer::train::TrainOptions;
use std::path::PathBuf;
use teleop_cli::Level;

#[derive(Args)]
pub struct DemoArgs {
    /// Folder for the trained model and the report.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// The shipped example: the paper's five-state task l1, c1, l2, c1, l3 performed by the
/// synthetic operator (see data/README.md for how the files were made).
const DEMO_TRAIN: &str = include_str!("../../../data/five_state_train.csv");
const DEMO_TEST: &str = include_str!("../../../data/five_state_test.csv");

pub fn run_demo(a: &DemoArgs, level: Level) -> Result<(), String> {
    teleop_cli::out_dir("--out", &a.out).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| format!("{}: cannot create: {e}", a.out.display()))?;
    let train_path = a.out.join("train.csv");
    let test_path = a.out.join("test.csv");
    for (p, text) in [(&train_path, DEMO_TRAIN), (&test_path, DEMO_TEST)] {
        std::fs::write(p, text).map_err(|e| format!("{}: cannot write: {e}", p.display()))?;
    }
    let options = TrainOptions::default();
    let model_path = a.out.join("model.json");
    if !a.json && level >= Level::Normal {
        eprintln!(
            "demo: training an LHMM on {} (the paper's five-state task, 3 runs)",
            train_path.display()
        );
    }
    let level = if a.json { Level::Quiet } else { level };
    let model = train_to_file(&train_path, &model_path, &options, level)?;
    let data = Dataset::load(&test_path).map_err(|e| e.to_string())?;
    let report = pipeline::evaluate(&model, &data).map_err(|e| e.to_string())?;
    let report_path = a.out.join("report.json");
    std::fs::write(
        &report_path,
        serde_json::to_string_pretty(&eval_json(&report)).unwrap_or_default(),
    )
    .map_err(|e| format!("{}: cannot write: {e}", report_path.display()))?;
    if a.json {
        print_json(&eval_json(&report))
    } else {
        println!("held-out runs: {}", test_path.display());
        print_report(&report);
        println!(
            "model: {}  report: {}",
            model_path.display(),
            report_path.display()
        );
        Ok(())
    }
}
