//! The scoring kernel behind [`Hmm::log_likelihood`] and [`Hmm::log_likelihoods`] for one
//! emission dimension and the specialised sizes N ∈ {2…6, 8, 10}: fixed-size arrays, the
//! forward variables rescaled only near underflow, AVX2/FMA when the processor has them
//! (runtime detection, portable fallback), and two sequences in one loop.

use super::{Hmm, IMPOSSIBLE_STEP_LOG_LIKELIHOOD, ZERO_LIKELIHOOD};

impl Hmm {
    /// Scoring for one emission dimension and N = `N` states (see [`Hmm::score_step`]),
    /// on the widest vector unit the processor has.
    pub(super) fn score_fixed<const N: usize>(&self, seq: &[usize]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            return unsafe { self.score_one_avx2::<N>(seq) };
        }
        self.score_one::<N, false>(seq)
    }

    pub(super) fn score_many<const N: usize>(&self, seqs: &[&[usize]], out: &mut [f64]) -> bool {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            unsafe { self.score_many_avx2::<N>(seqs, out) };
            return true;
        }
        self.score_many_with::<N, false>(seqs, out);
        true
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn score_one_avx2<const N: usize>(&self, seq: &[usize]) -> f64 {
        self.score_one::<N, true>(seq)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn score_many_avx2<const N: usize>(&self, seqs: &[&[usize]], out: &mut [f64]) {
        self.score_many_with::<N, true>(seqs, out)
    }

    #[inline(always)]
    fn score_one<const N: usize, const FMA: bool>(&self, seq: &[usize]) -> f64 {
        let Some((&first, rest)) = seq.split_first() else {
            return 0.0;
        };
        let mut a = [0.0f64; N];
        let mut ll = 0.0;
        self.score_step::<N, FMA>(&mut a, &mut ll, first, true);
        for &o in rest {
            self.score_step::<N, FMA>(&mut a, &mut ll, o, false);
        }
        ll + a.iter().sum::<f64>().ln()
    }

    #[inline(always)]
    fn score_many_with<const N: usize, const FMA: bool>(&self, seqs: &[&[usize]], out: &mut [f64]) {
        let mut pairs = seqs.chunks_exact(2);
        let mut k = 0;
        for pair in pairs.by_ref() {
            let (x, y) = (pair[0], pair[1]);
            let common = x.len().min(y.len());
            if common == 0 {
                out[k] = self.score_one::<N, FMA>(x);
                out[k + 1] = self.score_one::<N, FMA>(y);
                k += 2;
                continue;
            }
            let (mut ax, mut ay) = ([0.0f64; N], [0.0f64; N]);
            let (mut lx, mut ly) = (0.0, 0.0);
            self.score_step::<N, FMA>(&mut ax, &mut lx, x[0], true);
            self.score_step::<N, FMA>(&mut ay, &mut ly, y[0], true);
            // Two independent recursions in one loop: each step's chain of dependent
            // multiply-adds hides the other's latency.
            for (&ox, &oy) in x[1..common].iter().zip(&y[1..common]) {
                self.score_step::<N, FMA>(&mut ax, &mut lx, ox, false);
                self.score_step::<N, FMA>(&mut ay, &mut ly, oy, false);
            }
            for &o in &x[common..] {
                self.score_step::<N, FMA>(&mut ax, &mut lx, o, false);
            }
            for &o in &y[common..] {
                self.score_step::<N, FMA>(&mut ay, &mut ly, o, false);
            }
            out[k] = lx + ax.iter().sum::<f64>().ln();
            out[k + 1] = ly + ay.iter().sum::<f64>().ln();
            k += 2;
        }
        for s in pairs.remainder() {
            out[k] = self.score_one::<N, FMA>(s);
            k += 1;
        }
    }

    /// One scoring step for N = `N` states: α_j ← b_j(o) · Σ_i α_i a_ij (b_j π_j first).
    /// The forward variables are left unnormalised and rescaled only when their mass
    /// nears underflow, which gives the same Σ ln c_t (up to rounding) with N fewer
    /// multiplications and no logarithm on most steps (c_t = mass after / mass before,
    /// since the rows of A sum to one). The prediction runs over the rows of A, α_i
    /// times row i, in two interleaved accumulators: a dependency chain of N/2
    /// multiply-adds instead of N, each over the N states at once in vector registers.
    /// `FMA`: fused multiply-adds (only where the processor has them).
    #[inline(always)]
    fn score_step<const N: usize, const FMA: bool>(
        &self,
        a: &mut [f64; N],
        ll: &mut f64,
        o: usize,
        first: bool,
    ) {
        #[inline(always)]
        fn madd<const FMA: bool>(x: f64, y: f64, z: f64) -> f64 {
            if FMA {
                x.mul_add(y, z)
            } else {
                x * y + z
            }
        }
        let b: &[f64; N] = self.emit0_t[o * N..(o + 1) * N]
            .try_into()
            .expect("N states");
        let mut p = [0.0f64; N];
        if first {
            p.copy_from_slice(&self.start[..N]);
        } else {
            let (rows, _) = self.trans.as_chunks::<N>();
            let (mut p0, mut p1) = ([0.0f64; N], [0.0f64; N]);
            let mut i = 0;
            while i + 1 < N {
                let (x, y) = (a[i], a[i + 1]);
                let (r, q) = (&rows[i], &rows[i + 1]);
                for j in 0..N {
                    p0[j] = madd::<FMA>(x, r[j], p0[j]);
                    p1[j] = madd::<FMA>(y, q[j], p1[j]);
                }
                i += 2;
            }
            if i < N {
                let (x, r) = (a[i], &rows[i]);
                for j in 0..N {
                    p0[j] = madd::<FMA>(x, r[j], p0[j]);
                }
            }
            for j in 0..N {
                p[j] = p0[j] + p1[j];
            }
        }
        let mut sum = 0.0;
        for j in 0..N {
            a[j] = p[j] * b[j];
            sum += a[j];
        }
        // Also true for NaN, which then takes the impossible-observation branch.
        if !(sum > 1e-200) {
            let before: f64 = p.iter().sum();
            if sum > before * ZERO_LIKELIHOOD && sum.is_finite() {
                *ll += sum.ln();
                let inv = 1.0 / sum;
                a.iter_mut().for_each(|v| *v *= inv);
            } else {
                // Impossible observation: carry on from the prediction, as forward_step.
                *ll += before.ln() + IMPOSSIBLE_STEP_LOG_LIKELIHOOD;
                let inv = 1.0 / before;
                for j in 0..N {
                    a[j] = p[j] * inv;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::Topology;
    use super::Hmm;
    use rand::Rng;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn specialised_scoring_equals_the_forward_pass_for_every_size() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for n in 1..=12 {
            for topology in [Topology::Ergodic, Topology::LeftRight { max_jump: 1 }] {
                let h = Hmm::random(n, &[7], topology, &mut rng);
                let seq: Vec<usize> = (0..3000).map(|_| rng.random_range(0..7)).collect();
                let fwd = h.forward(&seq).log_likelihood();
                let fast = h.log_likelihood(&seq);
                assert!(
                    (fwd - fast).abs() < 1e-9 * fwd.abs(),
                    "N={n}: {fwd} vs {fast}"
                );
            }
        }
        // The batch scorer gives each sequence's own score, bit for bit, whatever the
        // lengths (pairs of unequal and empty sequences, an odd count).
        for n in [2usize, 5, 7, 10] {
            let h = Hmm::random(n, &[9], Topology::Ergodic, &mut rng);
            let seqs: Vec<Vec<usize>> = [0usize, 1, 40, 13, 0, 200, 7]
                .iter()
                .map(|&t| (0..t).map(|_| rng.random_range(0..9)).collect())
                .collect();
            let refs: Vec<&[usize]> = seqs.iter().map(Vec::as_slice).collect();
            let batch = h.log_likelihoods(&refs);
            for (s, b) in refs.iter().zip(&batch) {
                assert_eq!(h.log_likelihood(s).to_bits(), b.to_bits(), "N={n}");
            }
        }
        // Impossible symbols cost the same on both paths.
        let h = Hmm::new(
            vec![1.0, 0.0],
            vec![vec![0.5, 0.5], vec![0.0, 1.0]],
            vec![vec![vec![1.0, 0.0, 0.0], vec![0.0, 0.5, 0.5]]],
        )
        .unwrap();
        for seq in [vec![2usize, 0, 1], vec![0, 0, 2, 0, 0, 1, 1], vec![1]] {
            let fwd = h.forward(&seq).log_likelihood();
            assert!((fwd - h.log_likelihood(&seq)).abs() < 1e-9, "{seq:?}");
        }
    }
}
