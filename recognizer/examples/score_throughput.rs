//! Times `Hmm::log_likelihoods` (what `recognizer hmm score` runs) over the model and sequences of a JSON file written by
//! `benches/hmmlearn_compare.py` (the same data hmmlearn was timed on), and checks that
//! the total log-likelihood agrees with hmmlearn's. Prints JSON:
//! `{"median_ns_per_symbol": …, "total": …}`.

use recognizer::hmm::Hmm;
use serde_json::Value;
use std::time::Instant;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn main() {
    let path = std::env::args()
        .nth(1)
        .expect("usage: score_throughput FILE.json");
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(&path).expect("read")).expect("json");
    let m = &doc["model"];
    let rows = |v: &Value| {
        v.as_array()
            .expect("rows")
            .iter()
            .map(floats)
            .collect::<Vec<_>>()
    };
    let hmm = Hmm::new(
        floats(&m["start"]),
        rows(&m["trans"]),
        vec![rows(&m["emit"])],
    )
    .expect("model");
    let seqs: Vec<Vec<usize>> = doc["sequences"]
        .as_array()
        .expect("sequences")
        .iter()
        .map(|s| {
            s.as_array()
                .expect("seq")
                .iter()
                .map(|x| x.as_u64().expect("symbol") as usize)
                .collect()
        })
        .collect();
    let symbols: usize = seqs.iter().map(Vec::len).sum();
    let refs: Vec<&[usize]> = seqs.iter().map(Vec::as_slice).collect();
    let repeats = doc["repeats"].as_u64().unwrap_or(7) as usize;
    let mut times = Vec::new();
    let mut total = 0.0;
    for _ in 0..repeats {
        let t0 = Instant::now();
        total = hmm.log_likelihoods(&refs).iter().sum::<f64>();
        times.push(t0.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let expected = doc["expected_total"].as_f64().unwrap_or(total);
    assert!(
        (total - expected).abs() < 1e-6 * expected.abs(),
        "score {total} differs from hmmlearn's {expected}"
    );
    println!(
        "{}",
        serde_json::json!({"median_ns_per_symbol": times[repeats / 2] / symbols as f64 * 1e9, "total": total})
    );
}
