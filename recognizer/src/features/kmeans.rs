//! The quantiser's codebook: k-means on feature vectors, seeded.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// k-means with k-means++ seeding (seeded) and Lloyd iterations; `k` is cut to the number
/// of distinct points. Returns the centres.
pub fn kmeans(values: &[f64], width: usize, k: usize, seed: u64) -> Vec<Vec<f64>> {
    let points: Vec<&[f64]> = values.chunks_exact(width).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dist2 =
        |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum() };
    let mut centres: Vec<Vec<f64>> = vec![points[rng.random_range(0..points.len())].to_vec()];
    let mut nearest: Vec<f64> = points.iter().map(|p| dist2(p, &centres[0])).collect();
    while centres.len() < k {
        let total: f64 = nearest.iter().sum();
        if total <= 1e-18 {
            break; // fewer distinct points than k
        }
        let mut u = rng.random::<f64>() * total;
        let mut pick = points.len() - 1;
        for (i, &d) in nearest.iter().enumerate() {
            if u < d {
                pick = i;
                break;
            }
            u -= d;
        }
        centres.push(points[pick].to_vec());
        let c = centres.last().unwrap();
        for (n, p) in nearest.iter_mut().zip(&points) {
            *n = n.min(dist2(p, c));
        }
    }
    let k = centres.len();
    let mut assign = vec![usize::MAX; points.len()];
    for _ in 0..100 {
        let mut changed = false;
        for (i, p) in points.iter().enumerate() {
            let (mut best, mut arg) = (f64::INFINITY, 0);
            for (j, c) in centres.iter().enumerate() {
                let d = dist2(p, c);
                if d < best {
                    best = d;
                    arg = j;
                }
            }
            if assign[i] != arg {
                assign[i] = arg;
                changed = true;
            }
        }
        let mut sums = vec![vec![0.0; width]; k];
        let mut counts = vec![0usize; k];
        for (p, &a) in points.iter().zip(&assign) {
            counts[a] += 1;
            for (s, v) in sums[a].iter_mut().zip(p.iter()) {
                *s += v;
            }
        }
        for j in 0..k {
            if counts[j] > 0 {
                centres[j] = sums[j].iter().map(|s| s / counts[j] as f64).collect();
            } else {
                // An empty cluster takes the point farthest from its centre.
                let (far, _) = points
                    .iter()
                    .enumerate()
                    .map(|(i, p)| (i, dist2(p, &centres[assign[i]])))
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .unwrap();
                centres[j] = points[far].to_vec();
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    centres
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kmeans_finds_separated_clusters_and_caps_k() {
        let pts: Vec<f64> = (0..30)
            .flat_map(|i| {
                if i % 3 == 0 {
                    [0.0, 0.0]
                } else if i % 3 == 1 {
                    [5.0, 5.0]
                } else {
                    [10.0, 0.0]
                }
            })
            .collect();
        let c = kmeans(&pts, 2, 8, 1);
        assert_eq!(c.len(), 3);
        let c = kmeans(&pts, 2, 3, 2);
        let mut xs: Vec<f64> = c.iter().map(|v| v[0]).collect();
        xs.sort_by(f64::total_cmp);
        assert_eq!(xs, vec![0.0, 5.0, 10.0]);
    }
}
