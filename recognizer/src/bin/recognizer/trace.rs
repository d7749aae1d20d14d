//! `recognizer trace`: the online engine over a CSV file, one CSV line per sample.

use clap::Args;
use recognizer::data::Dataset;
use recognizer::model;
use std::path::PathBuf;

#[derive(Args)]
pub struct TraceArgs {
    /// Model JSON written by `recognizer train`.
    #[arg(long)]
    model: PathBuf,
    /// Data CSV.
    #[arg(long)]
    data: PathBuf,
}

pub fn run_trace(a: &TraceArgs) -> Result<(), String> {
    use std::io::Write;
    let model = model::load_lhmm(&a.model).map_err(|e| e.to_string())?;
    let data = Dataset::load(&a.data).map_err(|e| e.to_string())?;
    if data.channel_count() != model.bank.front.channels {
        return Err(format!(
            "{}: {} channels, the model was trained on {}",
            data.origin,
            data.channel_count(),
            model.bank.front.channels
        ));
    }
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let mut header = String::from(
        "sequence,sample,label,state,symbols,gesteme,task_state,confidence,alarm,cusum_g,cusum_y",
    );
    for l in &model.bank.labels {
        header.push_str(&format!(",p_gesteme_{l}"));
    }
    if let Some(t) = &model.task {
        for s in &t.states {
            header.push_str(&format!(",p_state_{s}"));
        }
    }
    let io = |e: std::io::Error| format!("stdout: {e}");
    writeln!(out, "{header}").map_err(io)?;
    let mut online = recognizer::lhmm::OnlineLhmm::new(&model);
    let c = data.channel_count();
    for seq in &data.sequences {
        online.reset();
        for (t, sample) in seq.samples.chunks_exact(c).enumerate() {
            online.push_sample(sample);
            let e = online.estimate();
            let state_name = seq
                .states
                .as_ref()
                .map_or("", |s| data.states[s[t]].as_str());
            let (g, y) = online
                .bank()
                .cusum()
                .map_or((0.0, 0.0), |d| (d.statistic(), d.filtered()));
            let mut line = format!(
                "{},{t},{},{state_name},{},{},{},{:.6e},{},{g:.4},{y:.4}",
                seq.id,
                data.labels[seq.labels[t]],
                e.symbols,
                model.bank.labels[e.gesteme],
                e.state
                    .and_then(|s| model.task.as_ref().map(|t| t.states[s].clone()))
                    .unwrap_or_default(),
                e.confidence,
                u8::from(e.alarm),
            );
            for p in e.gesteme_probs.iter().chain(&e.state_probs) {
                line.push_str(&format!(",{p:.5}"));
            }
            writeln!(out, "{line}").map_err(io)?;
        }
    }
    Ok(())
}
