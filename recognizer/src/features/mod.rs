//! Front-ends: from sampled positions (or any signal) to observation symbols.
//!
//! The paper's pipeline for motion (§3.2): the trajectory is *normalised* — resampled to a
//! fixed spatial step — and *differentiated*; every step becomes a unit direction. Three
//! quantisers turn directions into symbols:
//!
//! - **OD** ([`Kind::Od`]): one symbol, the nearest of M k-means centres of all training
//!   directions (M = 25 by default);
//! - **MD** ([`Kind::Md`]): one symbol per dimension, each component of the direction cut
//!   into M equal bins over [−1, 1] (M = 10);
//! - **MD-FT** ([`Kind::MdFt`]): per dimension, a 6-sample Hamming window slides with 50 %
//!   overlap (hop 3) over the direction components; of each window's FFT the signed mean
//!   (Re X₀ / Σw) and the first harmonic's magnitude (|X₁| / Σw) are kept, each cut into M
//!   bins spanning its training range. The paper does not say which coefficients it kept;
//!   these two carry the direction and how fast it turns.
//!
//! [`Features::Raw`] skips resampling and differencing, for signals that are not
//! positions: OD clusters the raw sample vectors, MD bins each channel over its training
//! range, MD-FT windows the raw channels. Values outside the training range clamp to the
//! edge bins. [`Features::RawSlope`] adds, per channel, the change over the last
//! [`SLOPE_LAG`] samples: a level says where a signal is, not where it is going, and two
//! signals that pass the same levels in another shape differ in their slopes.
//! [`Features::RawCurve`] adds the change of that change (a second difference): where a
//! signal bends, which a dip or a shoulder on the way up is.
//!
//! Offline encoding runs the same [`Encoder`] as the online engine, so the two cannot
//! disagree. The encoder is allocation-free after construction.
//!
//! Resampling is by chord: a new point is emitted where the polyline of the samples leaves
//! the sphere of radius `step` around the last emitted point, so consecutive points are
//! exactly `step` apart and the directions are unit vectors by construction.

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The quantiser family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// One-dimensional: k-means centres.
    Od,
    /// Multi-dimensional: equal bins per dimension.
    Md,
    /// Multi-dimensional on windowed FFT coefficients.
    #[serde(rename = "mdft")]
    #[value(name = "mdft")]
    MdFt,
}

/// What the channels are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Features {
    /// Positions: resample, differentiate, unit directions.
    Direction,
    /// Any signal: sample values as they are.
    Raw,
    /// Any signal: each channel's value and its change over the last 3 samples (kind md
    /// by default)
    RawSlope,
    /// Any signal: each channel's value, its change over the last 3 samples and that
    /// change's change (x_t − 2x_{t−3} + x_{t−6}; kind md by default)
    RawCurve,
}

impl Features {
    /// Whether the channels are positions (resampled, differentiated).
    pub fn is_direction(self) -> bool {
        self == Features::Direction
    }
    /// Values per channel in a feature vector (before MD-FT).
    pub fn per_channel(self) -> usize {
        match self {
            Features::Direction | Features::Raw => 1,
            Features::RawSlope => 2,
            Features::RawCurve => 3,
        }
    }

    /// Whether the values come with their changes (raw-slope, raw-curve): a value and a
    /// change have other units, so they are binned apart (MD) by default.
    pub fn has_changes(self) -> bool {
        matches!(self, Features::RawSlope | Features::RawCurve)
    }
}

/// The lag of [`Features::RawSlope`]'s change, samples: x_t − x_{t−3} (from the first
/// sample while fewer have come).
pub const SLOPE_LAG: usize = 3;
/// Samples an encoder remembers for the changes: x_{t−6} … x_{t−1}.
const HISTORY: usize = 2 * SLOPE_LAG;

/// The MD-FT window length (paper: 6).
pub const FT_WINDOW: usize = 6;
/// The MD-FT hop (50 % overlap).
pub const FT_HOP: usize = 3;
/// FFT features kept per channel in MD-FT.
const FT_FEATURES: usize = 2;
/// At most this many resampled points come out of one input sample; a longer jump is
/// cut short and counted (a tick path must have a bound).
pub const MAX_POINTS_PER_SAMPLE: usize = 64;

/// How to build a front-end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontEndConfig {
    /// Quantiser family.
    pub kind: Kind,
    /// What the input channels are.
    pub features: Features,
    /// Symbols: k-means centres (OD) or bins per dimension (MD, MD-FT).
    pub symbols: usize,
    /// Spatial step for direction features; `None` = the median sample spacing of the
    /// training data.
    pub resample: Option<f64>,
    /// Seed of the k-means initialisation.
    pub seed: u64,
}

impl FrontEndConfig {
    /// The paper's defaults for a kind: 25 centres for OD, 10 bins for MD and MD-FT.
    pub fn new(kind: Kind, features: Features) -> Self {
        FrontEndConfig {
            kind,
            features,
            symbols: if kind == Kind::Od { 25 } else { 10 },
            resample: None,
            seed: 0,
        }
    }
}

/// How sample values become symbols.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantiser {
    /// Nearest centre (OD).
    Centres {
        /// The k-means centres, one vector of `width` values each.
        centres: Vec<Vec<f64>>,
    },
    /// Equal bins per channel (MD, MD-FT).
    Bins {
        /// Lower edge per channel.
        lo: Vec<f64>,
        /// Upper edge per channel.
        hi: Vec<f64>,
        /// Bins per channel.
        bins: usize,
    },
}

/// A trained front-end: everything needed to turn samples into symbols.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrontEnd {
    /// Quantiser family.
    pub kind: Kind,
    /// Input interpretation.
    pub features: Features,
    /// Number of input channels (2 or 3 for positions).
    pub channels: usize,
    /// Spatial step of the resampling (direction features), in the data's units.
    pub resample_step: Option<f64>,
    /// The quantiser.
    pub quantiser: Quantiser,
}

/// Why a front-end could not be built or used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FeatureError {
    /// No training sample produced a feature.
    #[error("the training data produce no {0} features (sequences too short or not moving?)")]
    NoFeatures(&'static str),
    /// The number of symbols is zero.
    #[error("the number of symbols must be at least 1")]
    NoSymbols,
    /// More channels than an encoder takes, or none.
    #[error("{0} channels: the front-end takes 1 to {MAX_CHANNELS}")]
    ChannelCount(usize),
    /// Samples with the wrong number of channels.
    #[error("a sample has {found} channels, the front-end expects {expected}")]
    Channels {
        /// Expected.
        expected: usize,
        /// Found.
        found: usize,
    },
    /// A resampling step that is not a positive finite number.
    #[error("the resampling step must be positive and finite, not {0}")]
    BadStep(f64),
    /// The saved front-end is inconsistent.
    #[error("front-end: {0}")]
    Invalid(String),
}

impl FrontEnd {
    /// Trains a front-end on sequences of samples (`channels` values per sample, flat).
    pub fn train(
        config: &FrontEndConfig,
        channels: usize,
        sequences: &[&[f64]],
    ) -> Result<FrontEnd, FeatureError> {
        if config.symbols == 0 {
            return Err(FeatureError::NoSymbols);
        }
        if channels == 0 || channels > MAX_CHANNELS {
            return Err(FeatureError::ChannelCount(channels));
        }
        let resample_step = match config.features {
            Features::Raw | Features::RawSlope | Features::RawCurve => None,
            Features::Direction => Some(match config.resample {
                Some(s) if s.is_finite() && s > 0.0 => s,
                Some(s) => return Err(FeatureError::BadStep(s)),
                None => median_spacing(channels, sequences)
                    .ok_or(FeatureError::NoFeatures("direction"))?,
            }),
        };
        // Features before quantisation, through a placeholder quantiser.
        let probe = FrontEnd {
            kind: config.kind,
            features: config.features,
            channels,
            resample_step,
            quantiser: Quantiser::Bins {
                lo: vec![],
                hi: vec![],
                bins: 1,
            },
        };
        let width = probe.feature_width();
        let mut values: Vec<f64> = Vec::new();
        let mut enc = Encoder::new(&probe);
        for seq in sequences {
            enc.reset();
            for sample in seq.chunks_exact(channels) {
                enc.push_features(sample, |f| values.extend_from_slice(f));
            }
        }
        if values.is_empty() {
            return Err(FeatureError::NoFeatures(match config.features {
                Features::Direction => "direction",
                Features::Raw => "raw",
                Features::RawSlope => "raw-slope",
                Features::RawCurve => "raw-curve",
            }));
        }
        let quantiser = match (config.kind, config.features) {
            (Kind::Od, _) => Quantiser::Centres {
                centres: kmeans(&values, width, config.symbols, config.seed),
            },
            (Kind::Md, Features::Direction) => Quantiser::Bins {
                lo: vec![-1.0; width],
                hi: vec![1.0; width],
                bins: config.symbols,
            },
            _ => {
                let mut lo = vec![f64::INFINITY; width];
                let mut hi = vec![f64::NEG_INFINITY; width];
                for f in values.chunks_exact(width) {
                    for c in 0..width {
                        lo[c] = lo[c].min(f[c]);
                        hi[c] = hi[c].max(f[c]);
                    }
                }
                for c in 0..width {
                    if hi[c] - lo[c] < 1e-12 {
                        // A constant channel: give it a unit-wide range around its value.
                        lo[c] -= 0.5;
                        hi[c] += 0.5;
                    }
                }
                Quantiser::Bins {
                    lo,
                    hi,
                    bins: config.symbols,
                }
            }
        };
        Ok(FrontEnd { quantiser, ..probe })
    }

    /// Values per feature vector before quantisation.
    pub fn feature_width(&self) -> usize {
        let values = self.channels * self.features.per_channel();
        match self.kind {
            Kind::MdFt => values * FT_FEATURES,
            _ => values,
        }
    }

    /// Symbols per observation (the HMM's emission dimensions).
    pub fn dims(&self) -> usize {
        match self.kind {
            Kind::Od => 1,
            _ => self.feature_width(),
        }
    }

    /// Symbols of each emission dimension.
    pub fn symbols(&self) -> Vec<usize> {
        match &self.quantiser {
            Quantiser::Centres { centres } => vec![centres.len()],
            Quantiser::Bins { bins, .. } => vec![*bins; self.dims()],
        }
    }

    /// Checks a loaded front-end for consistent sizes and finite numbers.
    pub fn validate(&self) -> Result<(), FeatureError> {
        let bad = |m: String| Err(FeatureError::Invalid(m));
        if self.channels == 0 || self.channels > MAX_CHANNELS {
            return bad(format!(
                "channels must be 1 to {MAX_CHANNELS}, not {}",
                self.channels
            ));
        }
        match (self.features, self.resample_step) {
            (Features::Direction, Some(s)) if !(s.is_finite() && s > 0.0) => {
                return Err(FeatureError::BadStep(s))
            }
            (Features::Direction, None) => {
                return bad("direction features need resample_step".into())
            }
            _ => {}
        }
        let width = self.feature_width();
        match &self.quantiser {
            Quantiser::Centres { centres } => {
                if self.kind != Kind::Od {
                    return bad("centres belong to the od kind".into());
                }
                if centres.is_empty() {
                    return bad("no centres".into());
                }
                for (i, c) in centres.iter().enumerate() {
                    if c.len() != width || c.iter().any(|v| !v.is_finite()) {
                        return bad(format!("centre {i} must have {width} finite values"));
                    }
                }
            }
            Quantiser::Bins { lo, hi, bins } => {
                if self.kind == Kind::Od {
                    return bad("the od kind needs centres".into());
                }
                if *bins == 0 || lo.len() != width || hi.len() != width {
                    return bad(format!("bins need {width} edges per side and ≥ 1 bin"));
                }
                for c in 0..width {
                    if !(lo[c].is_finite() && hi[c].is_finite() && hi[c] > lo[c]) {
                        return bad(format!("channel {c}: bin range must be finite, hi > lo"));
                    }
                }
            }
        }
        Ok(())
    }

    /// Encodes a whole sequence of samples: the symbols (flat, [`FrontEnd::dims`] per
    /// observation) and, per observation, the index of the sample that completed it.
    pub fn encode(&self, samples: &[f64]) -> Result<Encoded, FeatureError> {
        if !samples.len().is_multiple_of(self.channels) {
            return Err(FeatureError::Channels {
                expected: self.channels,
                found: samples.len() % self.channels,
            });
        }
        let mut enc = Encoder::new(self);
        let mut out = Encoded::default();
        let mut obs = vec![0usize; self.dims()];
        for (i, sample) in samples.chunks_exact(self.channels).enumerate() {
            enc.push(sample, &mut obs, |o| {
                out.symbols.extend_from_slice(o);
                out.source.push(i);
            });
        }
        Ok(out)
    }

    /// Quantises one feature vector into `out` ([`FrontEnd::dims`] symbols).
    #[inline]
    pub fn quantise(&self, feature: &[f64], out: &mut [usize]) {
        match &self.quantiser {
            Quantiser::Centres { centres } => {
                let (mut best, mut arg) = (f64::INFINITY, 0);
                for (k, c) in centres.iter().enumerate() {
                    let d: f64 = c.iter().zip(feature).map(|(a, b)| (a - b) * (a - b)).sum();
                    if d < best {
                        best = d;
                        arg = k;
                    }
                }
                out[0] = arg;
            }
            Quantiser::Bins { lo, hi, bins } => {
                for c in 0..feature.len() {
                    let x = (feature[c] - lo[c]) / (hi[c] - lo[c]);
                    // NaN lands in bin 0 via the clamp below (NaN as usize is 0).
                    let b = (x * *bins as f64).floor();
                    out[c] = if b.is_nan() {
                        0
                    } else {
                        (b.max(0.0) as usize).min(bins - 1)
                    };
                }
            }
        }
    }
}

/// The output of [`FrontEnd::encode`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Encoded {
    /// Observations, flat.
    pub symbols: Vec<usize>,
    /// For each observation, the index of the input sample that completed it.
    pub source: Vec<usize>,
}

/// The streaming encoder: samples in, observations out. Allocation-free after
/// construction.
pub struct Encoder {
    front: FrontEnd,
    state: EncoderState,
}

/// The encoder's moving parts, apart from the (read-only) front-end.
struct EncoderState {
    channels: usize,
    features: Features,
    kind: Kind,
    step: f64,
    /// Last emitted resampled point.
    anchor: [f64; MAX_CHANNELS],
    /// Last input sample.
    last: [f64; MAX_CHANNELS],
    started: bool,
    /// Values per feature vector before MD-FT (channels × values per channel).
    width: usize,
    /// Raw slope and curve: the last HISTORY samples, oldest first, and whether any has
    /// come.
    history: [[f64; MAX_CHANNELS]; HISTORY],
    primed: bool,
    /// MD-FT: the last FT_WINDOW feature vectors, oldest first.
    ring: [[f64; MAX_VALUES]; FT_WINDOW],
    /// Feature vectors seen since the last reset.
    seen: usize,
    fft: Arc<dyn Fft<f64>>,
    fft_buf: [Complex<f64>; FT_WINDOW],
    fft_scratch: Vec<Complex<f64>>,
    window: [f64; FT_WINDOW],
    feature: [f64; MAX_VALUES * FT_FEATURES],
    truncated: u64,
}

/// The most input channels an encoder takes (its buffers are fixed arrays: the tick path
/// allocates nothing).
pub const MAX_CHANNELS: usize = 32;
/// The most values in a feature vector before MD-FT (raw curve: three per channel).
const MAX_VALUES: usize = 3 * MAX_CHANNELS;

impl Encoder {
    /// A fresh encoder for `front` (the front-end is copied in).
    ///
    /// # Panics
    /// With more than [`MAX_CHANNELS`] channels, which [`FrontEnd::train`] and
    /// [`FrontEnd::validate`] refuse.
    pub fn new(front: &FrontEnd) -> Encoder {
        assert!(
            front.channels <= MAX_CHANNELS,
            "at most {MAX_CHANNELS} channels"
        );
        let fft = FftPlanner::new().plan_fft_forward(FT_WINDOW);
        let scratch_len = fft.get_inplace_scratch_len();
        let mut window = [0.0; FT_WINDOW];
        for (k, w) in window.iter_mut().enumerate() {
            // Hamming window.
            *w = 0.54
                - 0.46 * (2.0 * std::f64::consts::PI * k as f64 / (FT_WINDOW - 1) as f64).cos();
        }
        Encoder {
            front: front.clone(),
            state: EncoderState {
                channels: front.channels,
                features: front.features,
                kind: front.kind,
                step: front.resample_step.unwrap_or(1.0),
                anchor: [0.0; MAX_CHANNELS],
                last: [0.0; MAX_CHANNELS],
                started: false,
                width: front.channels * front.features.per_channel(),
                history: [[0.0; MAX_CHANNELS]; HISTORY],
                primed: false,
                ring: [[0.0; MAX_VALUES]; FT_WINDOW],
                seen: 0,
                fft,
                fft_buf: [Complex::new(0.0, 0.0); FT_WINDOW],
                fft_scratch: vec![Complex::new(0.0, 0.0); scratch_len],
                window,
                feature: [0.0; MAX_VALUES * FT_FEATURES],
                truncated: 0,
            },
        }
    }

    /// The front-end this encoder applies.
    pub fn front_end(&self) -> &FrontEnd {
        &self.front
    }

    /// Jumps cut short by [`MAX_POINTS_PER_SAMPLE`] so far.
    pub fn truncated(&self) -> u64 {
        self.state.truncated
    }

    /// Forgets the past: the next sample starts a new trajectory.
    pub fn reset(&mut self) {
        self.state.started = false;
        self.state.seen = 0;
        self.state.primed = false;
    }

    /// Feeds one sample; `emit` is called with each completed observation (0 or more).
    /// Samples of the wrong width or with a non-finite value are ignored (the caller
    /// counts them). `obs` is scratch of [`FrontEnd::dims`] symbols.
    #[inline]
    pub fn push(&mut self, sample: &[f64], obs: &mut [usize], mut emit: impl FnMut(&[usize])) {
        let front = &self.front;
        self.state.push_features(sample, |f| {
            front.quantise(f, obs);
            emit(obs);
        });
    }

    /// Feeds one sample; `emit` gets each completed feature vector before quantisation.
    pub fn push_features(&mut self, sample: &[f64], emit: impl FnMut(&[f64])) {
        self.state.push_features(sample, emit);
    }
}

impl EncoderState {
    fn push_features(&mut self, sample: &[f64], mut emit: impl FnMut(&[f64])) {
        let c = self.channels;
        if sample.len() != c || sample.iter().any(|v| !v.is_finite()) {
            return;
        }
        match self.features {
            Features::Raw => {
                let mut v = [0.0; MAX_VALUES];
                v[..c].copy_from_slice(sample);
                self.feature_vector(&v, &mut emit);
            }
            Features::RawSlope | Features::RawCurve => {
                if !self.primed {
                    for h in &mut self.history {
                        h[..c].copy_from_slice(sample);
                    }
                }
                let per = self.features.per_channel();
                let mut v = [0.0; MAX_VALUES];
                for k in 0..c {
                    let (now, lag, lag2) =
                        (sample[k], self.history[SLOPE_LAG][k], self.history[0][k]);
                    v[per * k] = now;
                    v[per * k + 1] = now - lag;
                    if per == 3 {
                        v[per * k + 2] = (now - lag) - (lag - lag2);
                    }
                }
                self.history.rotate_left(1);
                self.history[HISTORY - 1][..c].copy_from_slice(sample);
                self.primed = true;
                self.feature_vector(&v, &mut emit);
            }
            Features::Direction => {
                if !self.started {
                    self.started = true;
                    self.anchor[..c].copy_from_slice(sample);
                    self.last[..c].copy_from_slice(sample);
                    return;
                }
                let mut emitted = 0;
                // Walk the segment last → sample, emitting points `step` from the anchor.
                let mut from = self.last;
                while let Some(u) = sphere_exit(&self.anchor[..c], &from[..c], sample, self.step) {
                    if emitted == MAX_POINTS_PER_SAMPLE {
                        // Resume the direction stream at the sample.
                        self.truncated += 1;
                        self.anchor[..c].copy_from_slice(sample);
                        break;
                    }
                    let mut point = [0.0; MAX_CHANNELS];
                    let mut dir = [0.0; MAX_VALUES];
                    for k in 0..c {
                        point[k] = from[k] + u * (sample[k] - from[k]);
                        dir[k] = (point[k] - self.anchor[k]) / self.step;
                    }
                    self.anchor = point;
                    from = point;
                    emitted += 1;
                    self.feature_vector(&dir, &mut emit);
                }
                self.last[..c].copy_from_slice(sample);
            }
        }
    }

    fn feature_vector(&mut self, v: &[f64; MAX_VALUES], emit: &mut impl FnMut(&[f64])) {
        let c = self.width;
        if self.kind != Kind::MdFt {
            emit(&v[..c]);
            return;
        }
        self.ring.rotate_left(1);
        self.ring[FT_WINDOW - 1] = *v;
        self.seen += 1;
        // The first full window emits, then every FT_HOP vectors (50 % overlap).
        if self.seen < FT_WINDOW || !(self.seen - FT_WINDOW).is_multiple_of(FT_HOP) {
            return;
        }
        let wsum: f64 = self.window.iter().sum();
        for ch in 0..c {
            for k in 0..FT_WINDOW {
                self.fft_buf[k] = Complex::new(self.ring[k][ch] * self.window[k], 0.0);
            }
            self.fft
                .process_with_scratch(&mut self.fft_buf, &mut self.fft_scratch);
            self.feature[ch * FT_FEATURES] = self.fft_buf[0].re / wsum;
            self.feature[ch * FT_FEATURES + 1] = self.fft_buf[1].norm() / wsum;
        }
        emit(&self.feature[..c * FT_FEATURES]);
    }
}

/// Where on the segment from → to (parameter u ∈ (0, 1]) the distance from `anchor` first
/// reaches `r`, if it does. `from` is inside the sphere (or on it).
fn sphere_exit(anchor: &[f64], from: &[f64], to: &[f64], r: f64) -> Option<f64> {
    // |from + u·(to − from) − anchor|² = r²  →  a u² + 2 b u + c = 0.
    let (mut a, mut b, mut cc) = (0.0, 0.0, 0.0);
    for k in 0..anchor.len() {
        let d = to[k] - from[k];
        let f = from[k] - anchor[k];
        a += d * d;
        b += d * f;
        cc += f * f;
    }
    cc -= r * r;
    if a <= 0.0 {
        return None;
    }
    let disc = b * b - a * cc;
    if disc < 0.0 {
        return None;
    }
    let u = (-b + disc.sqrt()) / a;
    // Strictly beyond `from` (a point already on the sphere was emitted), and a sample that
    // lands on the sphere up to rounding counts as reaching it.
    if u > 1e-9 && u <= 1.0 + 1e-9 {
        Some(u.min(1.0))
    } else {
        None
    }
}

/// The median distance between consecutive samples over all sequences.
pub(crate) fn median_spacing(channels: usize, sequences: &[&[f64]]) -> Option<f64> {
    let mut d: Vec<f64> = Vec::new();
    for seq in sequences {
        for pair in seq.chunks_exact(channels).collect::<Vec<_>>().windows(2) {
            let s: f64 = pair[0]
                .iter()
                .zip(pair[1])
                .map(|(a, b)| (a - b) * (a - b))
                .sum();
            if s.is_finite() && s > 0.0 {
                d.push(s.sqrt());
            }
        }
    }
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(d[d.len() / 2])
}

mod kmeans;
pub use kmeans::kmeans;

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize, dir: [f64; 2], spacing: f64) -> Vec<f64> {
        (0..n)
            .flat_map(|i| [dir[0] * spacing * i as f64, dir[1] * spacing * i as f64])
            .collect()
    }

    #[test]
    fn resampling_gives_unit_directions_at_a_fixed_step() {
        // Uneven samples along a line at 45°.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let xs: Vec<f64> = [0.0, 0.13, 0.2, 0.61, 0.65, 1.3, 2.05]
            .iter()
            .flat_map(|&t| [t * s, t * s])
            .collect();
        let cfg = FrontEndConfig {
            resample: Some(0.1),
            ..FrontEndConfig::new(Kind::Md, Features::Direction)
        };
        let front = FrontEnd::train(&cfg, 2, &[&xs]).unwrap();
        let mut dirs = Vec::new();
        let mut enc = Encoder::new(&front);
        for p in xs.chunks_exact(2) {
            enc.push_features(p, |f| dirs.push([f[0], f[1]]));
        }
        assert_eq!(dirs.len(), 20);
        for d in &dirs {
            assert!((d[0] - s).abs() < 1e-9 && (d[1] - s).abs() < 1e-9, "{d:?}");
        }
    }

    #[test]
    fn od_md_and_mdft_separate_two_directions() {
        let a = line(60, [1.0, 0.0], 0.05);
        let b = line(60, [0.0, 1.0], 0.05);
        for kind in [Kind::Od, Kind::Md, Kind::MdFt] {
            let cfg = FrontEndConfig {
                symbols: 4,
                ..FrontEndConfig::new(kind, Features::Direction)
            };
            let front = FrontEnd::train(&cfg, 2, &[&a, &b]).unwrap();
            front.validate().unwrap();
            let ea = front.encode(&a).unwrap();
            let eb = front.encode(&b).unwrap();
            assert!(!ea.symbols.is_empty());
            assert_ne!(
                ea.symbols[..front.dims()],
                eb.symbols[..front.dims()],
                "{kind:?}"
            );
            // Constant direction → constant symbols.
            assert!(ea
                .symbols
                .chunks(front.dims())
                .all(|o| o == &ea.symbols[..front.dims()]));
            if kind == Kind::MdFt {
                // 59 directions, windows of 6 with hop 3: 1 + (59 − 6) / 3 = 18.
                assert_eq!(ea.source.len(), 18);
            }
        }
    }

    #[test]
    fn raw_features_clamp_out_of_range_values() {
        let train: Vec<f64> = (0..100).map(|i| i as f64 / 10.0).collect();
        let cfg = FrontEndConfig {
            symbols: 10,
            ..FrontEndConfig::new(Kind::Md, Features::Raw)
        };
        let front = FrontEnd::train(&cfg, 1, &[&train]).unwrap();
        let e = front.encode(&[-100.0, 0.0, 4.95, 9.9, 1e9]).unwrap();
        assert_eq!(e.symbols, vec![0, 0, 5, 9, 9]);
        let od = FrontEnd::train(
            &FrontEndConfig {
                symbols: 3,
                ..FrontEndConfig::new(Kind::Od, Features::Raw)
            },
            1,
            &[&train],
        )
        .unwrap();
        assert_eq!(od.symbols(), vec![3]);
    }

    #[test]
    fn raw_slope_features_are_each_channels_value_and_its_change_over_three_samples() {
        // Two channels: a ramp up and a ramp down at another rate.
        let seq: Vec<f64> = (0..8).flat_map(|t| [t as f64, -2.0 * t as f64]).collect();
        let probe = FrontEnd::train(
            &FrontEndConfig {
                symbols: 4,
                ..FrontEndConfig::new(Kind::Md, Features::RawSlope)
            },
            2,
            &[&seq],
        )
        .unwrap();
        assert_eq!((probe.feature_width(), probe.dims()), (4, 4));
        let mut enc = Encoder::new(&probe);
        let mut got = Vec::new();
        for sample in seq.chunks_exact(2) {
            enc.push_features(sample, |f| got.push(f.to_vec()));
        }
        // (value, x_t − x_{t−3}) per channel; from the first sample while fewer have come.
        assert_eq!(got[0], vec![0.0, 0.0, 0.0, 0.0]);
        assert_eq!(got[2], vec![2.0, 2.0, -4.0, -4.0]);
        assert_eq!(got[5], vec![5.0, 3.0, -10.0, -6.0]);
        assert_eq!(got[7], vec![7.0, 3.0, -14.0, -6.0]);
        // A reset forgets the history: the next sample's change is zero again.
        enc.reset();
        enc.push_features(&[9.0, 9.0], |f| assert_eq!(f, &[9.0, 0.0, 9.0, 0.0]));
        // Bins span each feature's training range; the same levels falling or rising
        // give other symbols.
        let up: Vec<f64> = (0..10).map(|t| t as f64).collect();
        let down: Vec<f64> = (0..10).rev().map(|t| t as f64).collect();
        let front = FrontEnd::train(
            &FrontEndConfig {
                symbols: 3,
                ..FrontEndConfig::new(Kind::Md, Features::RawSlope)
            },
            1,
            &[&up, &down],
        )
        .unwrap();
        let (eu, ed) = (front.encode(&up).unwrap(), front.encode(&down).unwrap());
        assert_eq!(eu.source.len(), 10);
        assert_eq!(eu.symbols[10..12], [1, 2]); // value 5 of 0–9, slope +3 of −3…+3
        assert_eq!(ed.symbols[8..10], [1, 0]); // value 5, slope −3
    }

    #[test]
    fn raw_curve_features_add_the_change_of_the_change() {
        // A parabola x = t²: slope x_t − x_{t−3} = 6t − 9, its change over three samples 18.
        let seq: Vec<f64> = (0..10).map(|t| (t * t) as f64).collect();
        let front = FrontEnd::train(
            &FrontEndConfig {
                symbols: 4,
                ..FrontEndConfig::new(Kind::Md, Features::RawCurve)
            },
            1,
            &[&seq],
        )
        .unwrap();
        assert_eq!((front.feature_width(), front.dims()), (3, 3));
        let mut enc = Encoder::new(&front);
        let mut got = Vec::new();
        for sample in seq.chunks_exact(1) {
            enc.push_features(sample, |f| got.push(f.to_vec()));
        }
        // From the first sample while fewer have come: x_{t−3}, x_{t−6} read as x_0.
        assert_eq!(got[0], vec![0.0, 0.0, 0.0]);
        assert_eq!(got[3], vec![9.0, 9.0, 9.0]);
        assert_eq!(got[6], vec![36.0, 27.0, 18.0]);
        assert_eq!(got[9], vec![81.0, 45.0, 18.0]);
        // The slope's part is raw-slope's, sample for sample.
        let slope = FrontEnd::train(
            &FrontEndConfig {
                symbols: 4,
                ..FrontEndConfig::new(Kind::Md, Features::RawSlope)
            },
            1,
            &[&seq],
        )
        .unwrap();
        let mut enc = Encoder::new(&slope);
        for (t, sample) in seq.chunks_exact(1).enumerate() {
            enc.push_features(sample, |f| assert_eq!(f, &got[t][..2]));
        }
    }

    #[test]
    fn too_many_channels_are_refused_not_a_panic() {
        let cfg = FrontEndConfig::new(Kind::Md, Features::Raw);
        let wide = vec![0.5; 2 * (MAX_CHANNELS + 1)];
        assert_eq!(
            FrontEnd::train(&cfg, MAX_CHANNELS + 1, &[&wide]),
            Err(FeatureError::ChannelCount(MAX_CHANNELS + 1))
        );
        let mut front = FrontEnd::train(&cfg, 1, &[&[0.0, 1.0, 2.0]]).unwrap();
        front.channels = MAX_CHANNELS + 1;
        assert!(
            front.validate().is_err(),
            "a saved front-end is checked too"
        );
    }

    #[test]
    fn bad_input_is_refused_or_ignored() {
        let cfg = FrontEndConfig::new(Kind::Md, Features::Direction);
        assert!(FrontEnd::train(&cfg, 2, &[&[1.0, 1.0]]).is_err());
        let cfg = FrontEndConfig {
            resample: Some(-1.0),
            ..cfg
        };
        assert!(matches!(
            FrontEnd::train(&cfg, 2, &[&line(5, [1.0, 0.0], 0.1)]),
            Err(FeatureError::BadStep(_))
        ));
        let front = FrontEnd::train(
            &FrontEndConfig::new(Kind::Md, Features::Direction),
            2,
            &[&line(20, [1.0, 0.0], 0.1)],
        )
        .unwrap();
        let mut with_nan = line(20, [1.0, 0.0], 0.1);
        with_nan[7] = f64::NAN;
        assert_eq!(front.encode(&with_nan).unwrap().source.len(), 19);
        assert!(front.encode(&[1.0, 2.0, 3.0]).is_err());
    }
}
