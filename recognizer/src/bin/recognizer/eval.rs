//! `recognizer eval`: a model's accuracy on a CSV file, as text or JSON.

use crate::print_json;
use clap::Args;
use recognizer::data::Dataset;
use recognizer::model;
use recognizer::pipeline::{self, EvalReport};
use serde_json::json;
use std::path::PathBuf;

#[derive(Args)]
pub struct EvalArgs {
    /// Model JSON written by `recognizer train`.
    #[arg(long)]
    model: PathBuf,
    /// Test CSV.
    #[arg(long)]
    data: PathBuf,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn print_report(report: &EvalReport) {
    let pct = |v: Option<f64>| v.map_or("n/a".to_string(), |x| format!("{:.1} %", 100.0 * x));
    println!(
        "whole-gesteme accuracy : {} ({} gestemes)",
        pct(report.accuracy),
        report.segments
    );
    println!(
        "online accuracy        : {} ({} samples, {} restarts)",
        pct(report.online_accuracy),
        report.samples,
        report.restarts
    );
    println!("task-state accuracy    : {}", pct(report.state_accuracy));
    let width = report
        .labels
        .iter()
        .map(String::len)
        .max()
        .unwrap_or(4)
        .max(4);
    println!("confusion (rows: true, columns: predicted):");
    print!("{:>width$}", "");
    for l in &report.labels {
        print!(" {l:>width$}");
    }
    println!();
    for (l, row) in report.labels.iter().zip(&report.confusion) {
        print!("{l:>width$}");
        for c in row {
            print!(" {c:>width$}");
        }
        println!();
    }
}

pub fn eval_json(report: &EvalReport) -> serde_json::Value {
    json!({
        "accuracy": report.accuracy,
        "online_accuracy": report.online_accuracy,
        "state_accuracy": report.state_accuracy,
        "labels": report.labels,
        "confusion": report.confusion,
        "segments": report.segments,
        "samples": report.samples,
        "restarts": report.restarts,
    })
}

pub fn run_eval(a: &EvalArgs) -> Result<(), String> {
    let model = model::load_lhmm(&a.model).map_err(|e| e.to_string())?;
    let data = Dataset::load(&a.data).map_err(|e| e.to_string())?;
    let report = pipeline::evaluate(&model, &data).map_err(|e| e.to_string())?;
    if a.json {
        print_json(&eval_json(&report))
    } else {
        print_report(&report);
        Ok(())
    }
}
