//! The JR3 6-axis force-torque sensor, modelled as its manual describes it (the paper §5.3; the sensor's numbers are in docs/PLANT.md).
//!
//! Per 8 kHz sample:
//!
//! 1. **True wrench** in the sensor frame: what the tool beyond the sensor pushes on it, from
//!    the tool's equations of motion with the known applied forces ([`tool_wrench`]): the
//!    hand force at the tool point, the scene's contact force, the tool's weight and its
//!    inertia (`−m·a` of its centre of mass). Joint impulses of the physics engine are never
//!    read (they read wrong).
//! 2. **Electrical bias** (a per-axis constant, drawn from the seed) plus **Gaussian noise**
//!    (seeded ChaCha8), in SI.
//! 3. **16-bit counts** against full scale: ±16384 counts = ±full scale (default 100, 100,
//!    200 N and 5, 5, 5 N·m). A reading beyond full scale is clamped to ±16384 and sets that
//!    axis's *saturated* bit; one beyond 90 % of full scale sets its *near-saturation* bit.
//! 4. **Offsets** (counts) are subtracted; [`Jr3::rezero`] sets them so that the current
//!    reading becomes zero, as the JR3's offset command does. The result is *filter0*.
//! 5. **Filter bank**: filter1…6 are cascaded low-passes, each a 2nd-order Butterworth with
//!    its cutoff at 1/16 of its own update rate; filter1 runs at 8 kHz (cutoff 500 Hz),
//!    filter *k* runs at 8 kHz/4^(k−1) on filter *k−1*'s output, so the cutoffs are 500,
//!    125, 31.25, 7.8, 1.95 and 0.49 Hz. Outputs are whole counts, as the JR3 reports them.
//!
//! filter3 (31.25 Hz, updated at 500 Hz) is the default output, as in the paper.
//!
//! ```
//! use plant_sim::jr3::{Jr3, Jr3Config};
//! let mut sensor = Jr3::new(Jr3Config::default(), 1).unwrap();
//! // 10 N along the sensor's z axis for 0.5 s.
//! for _ in 0..4000 {
//!     sensor.sample(&[0.0, 0.0, 10.0, 0.0, 0.0, 0.0]);
//! }
//! sensor.rezero();
//! for _ in 0..4000 {
//!     sensor.sample(&[0.0, 0.0, 10.0, 0.0, 0.0, 0.0]);
//! }
//! let w = sensor.wrench(3);
//! assert!(w[2].abs() < 0.2, "re-zeroed: {}", w[2]);
//! ```

use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use shm_types::messages::sensor_status;

/// Internal sampling rate, Hz.
pub const SAMPLE_RATE_HZ: f64 = 8000.0;
/// Counts that stand for full scale.
pub const FULL_SCALE_COUNTS: i32 = 16384;
/// Number of filters (filter0 … filter6).
pub const FILTERS: usize = 7;
/// Axes: Fx, Fy, Fz (N), Mx, My, Mz (N·m).
pub const AXES: usize = 6;
/// A reading beyond this fraction of full scale sets the near-saturation bit.
pub const NEAR_SATURATION: f64 = 0.9;

/// The sensor's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jr3Config {
    /// Full scale per axis: N for forces, N·m for moments.
    pub full_scale: [f64; AXES],
    /// Standard deviation of the white noise per 8 kHz sample, SI.
    pub noise_sigma: [f64; AXES],
    /// Largest electrical bias per axis, as a fraction of full scale; each axis draws its
    /// bias uniformly from ±this at start-up (seeded).
    pub bias_fraction: f64,
    /// The filter whose output is the sensor's default reading (0…6).
    pub output_filter: usize,
}

impl Default for Jr3Config {
    /// Full scale 100, 100, 200 N and 5, 5, 5 N·m; noise 0.05 N and 0.002 N·m per sample
    /// (filter3 brings it below the count resolution); bias up to 2 % of full scale;
    /// filter3 the output.
    fn default() -> Self {
        Jr3Config {
            full_scale: [100.0, 100.0, 200.0, 5.0, 5.0, 5.0],
            noise_sigma: [0.05, 0.05, 0.05, 0.002, 0.002, 0.002],
            bias_fraction: 0.02,
            output_filter: 3,
        }
    }
}

/// What was wrong with a sensor configuration.
#[derive(Debug, thiserror::Error)]
pub enum Jr3ConfigError {
    /// A full scale is not finite and positive.
    #[error("full scale of axis {axis} is {value}; it must be finite and positive")]
    FullScale {
        /// 0-based axis.
        axis: usize,
        /// The value.
        value: f64,
    },
    /// A noise level or the bias fraction is negative or not finite.
    #[error("noise and bias must be finite and ≥ 0 (axis {axis}: {value})")]
    Noise {
        /// 0-based axis (6 for the bias fraction).
        axis: usize,
        /// The value.
        value: f64,
    },
    /// The output filter is not 0…6.
    #[error("output filter {0} does not exist (0…6)")]
    Filter(usize),
}

/// Status bits of the sensor: per axis saturated (bits 0–5) and near saturation (8–13), as
/// the contract defines them ([`sensor_status`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorStatus(pub u32);

impl SensorStatus {
    /// Bit of axis `axis` (0–5) being saturated.
    pub const fn saturated(axis: usize) -> u32 {
        sensor_status::saturated(axis)
    }
    /// Bit of axis `axis` (0–5) being near saturation.
    pub const fn near_saturation(axis: usize) -> u32 {
        sensor_status::near_saturation(axis)
    }
    /// Any axis saturated.
    pub fn any_saturated(self) -> bool {
        self.0 & sensor_status::SATURATED != 0
    }
}

/// The low-pass every filter stage uses: 2nd-order Butterworth at 1/16 of its update rate
/// (bilinear transform, pre-warped so the −3 dB point is exact).
#[derive(Debug, Clone, Copy, PartialEq)]
struct StageDesign {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
}

impl StageDesign {
    fn butterworth_sixteenth() -> Self {
        let k = (std::f64::consts::PI / 16.0).tan();
        let q = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + q * k + k * k);
        let b0 = k * k * norm;
        StageDesign {
            b0,
            b1: 2.0 * b0,
            b2: b0,
            a1: 2.0 * (k * k - 1.0) * norm,
            a2: (1.0 - q * k + k * k) * norm,
        }
    }
}

/// Direct-form-I state of one stage on one axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct StageState {
    x1: f64,
    x2: f64,
    y1: f64,
    y2: f64,
}

impl StageState {
    fn update(&mut self, d: &StageDesign, x: f64) -> f64 {
        let y = d.b0 * x + d.b1 * self.x1 + d.b2 * self.x2 - d.a1 * self.y1 - d.a2 * self.y2;
        self.x2 = self.x1;
        self.x1 = x;
        self.y2 = self.y1;
        self.y1 = y;
        y
    }
    fn preset(&mut self, value: f64) {
        *self = StageState {
            x1: value,
            x2: value,
            y1: value,
            y2: value,
        };
    }
}

/// The cascaded filter bank: filter0 (the input) and filter1…6.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterBank {
    design: StageDesign,
    stages: [[StageState; AXES]; FILTERS - 1],
    /// Outputs of filter0…6, counts (unrounded).
    outputs: [[f64; AXES]; FILTERS],
    samples: u64,
}

impl Default for FilterBank {
    fn default() -> Self {
        FilterBank {
            design: StageDesign::butterworth_sixteenth(),
            stages: [[StageState::default(); AXES]; FILTERS - 1],
            outputs: [[0.0; AXES]; FILTERS],
            samples: 0,
        }
    }
}

impl FilterBank {
    /// Update period of filter `k` in 8 kHz samples: 1 for filter0 and filter1, 4^(k−1).
    pub fn period(k: usize) -> u64 {
        if k <= 1 {
            1
        } else {
            4u64.pow(k as u32 - 1)
        }
    }

    /// Cutoff (−3 dB) of filter `k` (1…6), Hz: 500 / 4^(k−1).
    pub fn cutoff_hz(k: usize) -> f64 {
        SAMPLE_RATE_HZ / 16.0 / Self::period(k) as f64
    }

    /// Feeds one 8 kHz sample (filter0, counts); updates the filters that are due.
    pub fn push(&mut self, input: &[f64; AXES]) {
        self.outputs[0] = *input;
        self.samples += 1;
        for k in 1..FILTERS {
            if !self.samples.is_multiple_of(Self::period(k)) {
                break; // Periods are nested: when filter k is not due, no later one is.
            }
            for a in 0..AXES {
                let x = self.outputs[k - 1][a];
                self.outputs[k][a] = self.stages[k - 1][a].update(&self.design, x);
            }
        }
    }

    /// Output of filter `k` (0…6), counts.
    pub fn output(&self, k: usize) -> &[f64; AXES] {
        &self.outputs[k.min(FILTERS - 1)]
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Shifts every stage's memory by `delta` counts per axis, as if the input had always
    /// been offset by it (used when the offsets change).
    fn shift(&mut self, delta: &[f64; AXES]) {
        for output in self.outputs.iter_mut() {
            for (o, d) in output.iter_mut().zip(delta) {
                *o += d;
            }
        }
        for stage in self.stages.iter_mut() {
            for (s, d) in stage.iter_mut().zip(delta) {
                s.x1 += d;
                s.x2 += d;
                s.y1 += d;
                s.y2 += d;
            }
        }
    }

    fn preset(&mut self, value: &[f64; AXES]) {
        for k in 0..FILTERS {
            self.outputs[k] = *value;
        }
        for stage in self.stages.iter_mut() {
            for a in 0..AXES {
                stage[a].preset(value[a]);
            }
        }
    }
}

/// The sensor.
#[derive(Debug, Clone)]
pub struct Jr3 {
    config: Jr3Config,
    rng: ChaCha8Rng,
    bias: [f64; AXES],
    offsets: [i32; AXES],
    raw: [i32; AXES],
    status: SensorStatus,
    filters: FilterBank,
}

impl Jr3 {
    /// A sensor with `config`, bias and noise drawn from `seed`. Its filters start settled
    /// on the first sample it is given.
    pub fn new(config: Jr3Config, seed: u64) -> Result<Jr3, Jr3ConfigError> {
        for (axis, &v) in config.full_scale.iter().enumerate() {
            if !(v.is_finite() && v > 0.0) {
                return Err(Jr3ConfigError::FullScale { axis, value: v });
            }
        }
        for (axis, &v) in config
            .noise_sigma
            .iter()
            .chain(std::iter::once(&config.bias_fraction))
            .enumerate()
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Jr3ConfigError::Noise { axis, value: v });
            }
        }
        if config.output_filter >= FILTERS {
            return Err(Jr3ConfigError::Filter(config.output_filter));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let bias = std::array::from_fn(|a| {
            config.full_scale[a] * config.bias_fraction * (2.0 * rng.random::<f64>() - 1.0)
        });
        Ok(Jr3 {
            config,
            rng,
            bias,
            offsets: [0; AXES],
            raw: [0; AXES],
            status: SensorStatus(0),
            filters: FilterBank::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &Jr3Config {
        &self.config
    }

    /// Takes one 8 kHz sample of the true wrench (sensor frame, SI: N and N·m).
    /// A non-finite component reads as full scale of its sign (saturated); NaN as zero,
    /// saturated. Allocation-free.
    pub fn sample(&mut self, true_wrench: &[f64; AXES]) {
        let mut status = 0;
        let mut decoupled = [0.0; AXES];
        for a in 0..AXES {
            let fs = self.config.full_scale[a];
            let noise: f64 = self.rng.sample(StandardNormal);
            let value = true_wrench[a] + self.bias[a] + self.config.noise_sigma[a] * noise;
            let counts = if value.is_nan() {
                status |= SensorStatus::saturated(a);
                0.0
            } else {
                value / fs * FULL_SCALE_COUNTS as f64
            };
            let limit = FULL_SCALE_COUNTS as f64;
            if counts.abs() >= limit {
                status |= SensorStatus::saturated(a);
            }
            if counts.abs() >= NEAR_SATURATION * limit {
                status |= SensorStatus::near_saturation(a);
            }
            let raw = counts.clamp(-limit, limit).round() as i32;
            self.raw[a] = raw;
            decoupled[a] = (raw - self.offsets[a]) as f64;
        }
        self.status = SensorStatus(status);
        if self.filters.samples() == 0 {
            // Power-up: the filters start settled on the first reading.
            self.filters.preset(&decoupled);
        }
        self.filters.push(&decoupled);
    }

    /// Sets the offsets so that the current reading of the output filter becomes zero,
    /// as the JR3's offset command does; the filters' memories follow at once.
    pub fn rezero(&mut self) {
        let k = self.config.output_filter;
        let mut delta = [0.0; AXES];
        for ((offset, d), reading) in self
            .offsets
            .iter_mut()
            .zip(&mut delta)
            .zip(self.filters.output(k))
        {
            let reading = reading.round() as i32;
            *offset += reading;
            *d = -(reading as f64);
        }
        self.filters.shift(&delta);
    }

    /// The offsets, counts.
    pub fn offsets(&self) -> &[i32; AXES] {
        &self.offsets
    }

    /// Raw counts of the last sample, before offsets (clamped to ±16384).
    pub fn raw_counts(&self) -> &[i32; AXES] {
        &self.raw
    }

    /// Output of filter `k` (0…6) in whole counts, as the sensor reports it.
    pub fn counts(&self, k: usize) -> [i16; AXES] {
        let f = self.filters.output(k);
        std::array::from_fn(|a| {
            f[a].round().clamp(
                -2.0 * FULL_SCALE_COUNTS as f64,
                2.0 * FULL_SCALE_COUNTS as f64 - 1.0,
            ) as i16
        })
    }

    /// Output of filter `k` in SI (N, N·m): its whole counts times full scale / 16384.
    pub fn wrench(&self, k: usize) -> [f64; AXES] {
        let c = self.counts(k);
        std::array::from_fn(|a| c[a] as f64 * self.config.full_scale[a] / FULL_SCALE_COUNTS as f64)
    }

    /// Status bits of the last sample.
    pub fn status(&self) -> SensorStatus {
        self.status
    }

    /// The filter bank (for inspection).
    pub fn filters(&self) -> &FilterBank {
        &self.filters
    }
}

/// The forces acting on the tool beyond the sensor, base frame, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolLoads {
    /// The operator's hand force, applied at the tool point.
    pub hand_force: Vector3<f64>,
    /// The scene's contact force on the tool, and where it acts.
    pub contact_force: Vector3<f64>,
    /// Where the contact force acts.
    pub contact_point: Vector3<f64>,
    /// Acceleration of the tool's centre of mass.
    pub com_acceleration: Vector3<f64>,
    /// Gravity, m/s².
    pub gravity: Vector3<f64>,
}

/// The wrench the tool pushes on the sensor, in the sensor frame: force (N) then moment
/// about the sensor's measuring point (N·m).
///
/// The tool (mass `tool_mass` lumped at `tool_com`) obeys `m·a = F_s + F_hand + F_contact +
/// m·g`, where `F_s` is what the sensor pushes on the tool; the sensor reads the reaction
/// `−F_s = F_hand + F_contact + m·(g − a)`, and the moment of those forces about its
/// measuring point. The tool's rotational inertia is neglected (a light, short tool turning
/// slowly).
pub fn tool_wrench(
    sensor_pose: &Isometry3<f64>,
    tool_point: &Vector3<f64>,
    tool_com: &Vector3<f64>,
    tool_mass: f64,
    loads: &ToolLoads,
) -> [f64; AXES] {
    let o = sensor_pose.translation.vector;
    let inertial = (loads.gravity - loads.com_acceleration) * tool_mass;
    let force = loads.hand_force + loads.contact_force + inertial;
    let moment = (tool_point - o).cross(&loads.hand_force)
        + (loads.contact_point - o).cross(&loads.contact_force)
        + (tool_com - o).cross(&inertial);
    let f = sensor_pose.rotation.inverse() * force;
    let m = sensor_pose.rotation.inverse() * moment;
    [f.x, f.y, f.z, m.x, m.y, m.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet() -> Jr3Config {
        Jr3Config {
            noise_sigma: [0.0; AXES],
            bias_fraction: 0.0,
            ..Jr3Config::default()
        }
    }

    /// Steady-state gain of filter `k` for a sine of `freq` Hz on axis 0, by a least-squares
    /// fit of sine and cosine to the filter's output at its update instants.
    fn gain(k: usize, freq: f64) -> f64 {
        let mut sensor = Jr3::new(quiet(), 0).unwrap();
        let amplitude = 50.0; // N on Fx: 8192 counts.
        let w = 2.0 * std::f64::consts::PI * freq;
        // Settle for 12 time constants of the slowest pole involved, then fit 8 periods.
        let settle = (12.0 / (2.0 * std::f64::consts::PI * FilterBank::cutoff_hz(k))
            * SAMPLE_RATE_HZ) as u64;
        let measure = (8.0 / freq * SAMPLE_RATE_HZ) as u64;
        let period = FilterBank::period(k);
        let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for n in 0..settle + measure {
            let t = n as f64 / SAMPLE_RATE_HZ;
            sensor.sample(&[amplitude * (w * t).sin(), 0.0, 0.0, 0.0, 0.0, 0.0]);
            if n >= settle && (n + 1) % period == 0 {
                let y = sensor.filters().output(k)[0];
                let (s, c) = (w * t).sin_cos();
                ss += s * s;
                sc += s * c;
                cc += c * c;
                ys += y * s;
                yc += y * c;
            }
        }
        let det = ss * cc - sc * sc;
        let a = (ys * cc - yc * sc) / det;
        let b = (yc * ss - ys * sc) / det;
        (a * a + b * b).sqrt() / (amplitude / 100.0 * FULL_SCALE_COUNTS as f64)
    }

    #[test]
    fn every_filter_has_its_minus_3_db_point_within_10_percent_of_nominal() {
        let nominal = [500.0, 125.0, 31.25, 7.8125, 1.953125, 0.48828125];
        for k in 1..FILTERS {
            let fc = FilterBank::cutoff_hz(k);
            assert!((fc - nominal[k - 1]).abs() < 1e-9);
            // Bisection on the gain, which falls monotonically through 1/√2.
            let (mut lo, mut hi) = (0.5 * fc, 2.0 * fc);
            assert!(gain(k, lo) > std::f64::consts::FRAC_1_SQRT_2);
            assert!(gain(k, hi) < std::f64::consts::FRAC_1_SQRT_2);
            for _ in 0..10 {
                let mid = (lo * hi).sqrt();
                if gain(k, mid) > std::f64::consts::FRAC_1_SQRT_2 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let f3 = (lo * hi).sqrt();
            assert!(
                (f3 / fc - 1.0).abs() < 0.10,
                "filter{k}: −3 dB at {f3} Hz, nominal {fc}"
            );
            // And it passes DC: a low frequency keeps its amplitude.
            assert!((gain(k, 0.05 * fc) - 1.0).abs() < 0.01, "filter{k} DC gain");
        }
    }

    #[test]
    fn filters_update_at_8_khz_over_4_to_the_k_minus_1() {
        let mut sensor = Jr3::new(Jr3Config::default(), 3).unwrap();
        // The first sample presets (settles) the bank; count updates after it.
        sensor.sample(&[0.0; AXES]);
        let mut last: [[f64; AXES]; FILTERS] = std::array::from_fn(|k| *sensor.filters().output(k));
        let mut changes = [0u64; FILTERS];
        let mut changed_at = vec![Vec::new(); FILTERS];
        let n = 4 * 1024 * 2;
        for i in 1..=n {
            // A ramp: every filter's output changes whenever it updates.
            sensor.sample(&[i as f64 * 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]);
            let sample = sensor.filters().samples();
            for k in 0..FILTERS {
                let out = sensor.filters().output(k);
                if *out != last[k] {
                    changes[k] += 1;
                    changed_at[k].push(sample);
                    last[k] = *out;
                }
            }
        }
        for k in 0..FILTERS {
            let p = FilterBank::period(k);
            // Samples 2..=n+1 hold n/p multiples of p (n is a multiple of every period).
            assert_eq!(changes[k], n / p, "filter{k}");
            assert!(
                changed_at[k].iter().all(|s| s % p == 0),
                "filter{k} off its clock"
            );
        }
        assert_eq!(FilterBank::period(3), 16, "filter3 at 500 Hz");
    }

    #[test]
    fn saturation_and_near_saturation_bits_per_axis() {
        let mut sensor = Jr3::new(quiet(), 0).unwrap();
        sensor.sample(&[95.0, 50.0, 250.0, 0.0, -5.5, f64::NAN]);
        let s = sensor.status();
        assert_eq!(s.0 & SensorStatus::saturated(0), 0);
        assert_ne!(s.0 & SensorStatus::near_saturation(0), 0);
        assert_eq!(s.0 & SensorStatus::near_saturation(1), 0);
        assert_ne!(s.0 & SensorStatus::saturated(2), 0);
        assert_ne!(s.0 & SensorStatus::saturated(4), 0);
        assert_ne!(s.0 & SensorStatus::saturated(5), 0);
        assert_eq!(s.0 & SensorStatus::saturated(3), 0);
        assert_eq!(sensor.raw_counts()[2], FULL_SCALE_COUNTS);
        assert_eq!(sensor.raw_counts()[4], -FULL_SCALE_COUNTS);
        assert_eq!(sensor.raw_counts()[1], FULL_SCALE_COUNTS / 2);
        sensor.sample(&[0.0; AXES]);
        assert_eq!(sensor.status(), SensorStatus(0));
    }

    #[test]
    fn rezeroing_removes_bias_and_the_current_load_but_not_later_changes() {
        let mut sensor = Jr3::new(Jr3Config::default(), 9).unwrap();
        let load = [3.0, -2.0, 12.0, 0.1, 0.0, -0.05];
        for _ in 0..8000 {
            sensor.sample(&load);
        }
        // Before: the reading is load + bias.
        assert!((sensor.wrench(3)[2] - 12.0).abs() < 0.02 * 200.0 + 0.1);
        sensor.rezero();
        for _ in 0..8000 {
            sensor.sample(&load);
        }
        let w = sensor.wrench(3);
        for (a, v) in w.iter().enumerate() {
            let resolution = sensor.config().full_scale[a] / FULL_SCALE_COUNTS as f64;
            assert!(v.abs() <= 3.0 * resolution + 0.02, "axis {a}: {v}");
        }
        let mut more = load;
        more[0] += 5.0;
        for _ in 0..8000 {
            sensor.sample(&more);
        }
        assert!(
            (sensor.wrench(3)[0] - 5.0).abs() < 0.05,
            "{}",
            sensor.wrench(3)[0]
        );
    }

    #[test]
    fn same_seed_same_readings() {
        let run = |seed| {
            let mut s = Jr3::new(Jr3Config::default(), seed).unwrap();
            (0..500)
                .map(|i| {
                    s.sample(&[(i as f64).sin(), 0.0, 1.0, 0.0, 0.0, 0.0]);
                    s.counts(1)
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(4), run(4));
        assert_ne!(run(4), run(5));
    }

    #[test]
    fn tool_wrench_of_a_hanging_tool_is_its_weight() {
        // Sensor frame turned upside down (tool pointing down), tool 0.1 m below it.
        let pose = Isometry3::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 1.0),
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let tip = Vector3::new(0.0, 0.0, 0.9);
        let com = Vector3::new(0.0, 0.0, 0.95);
        let loads = ToolLoads {
            hand_force: Vector3::new(2.0, 0.0, 0.0),
            contact_force: Vector3::zeros(),
            contact_point: tip,
            com_acceleration: Vector3::zeros(),
            gravity: Vector3::new(0.0, 0.0, -9.81),
        };
        let w = tool_wrench(&pose, &tip, &com, 0.5, &loads);
        // Weight −4.905 N along base z = +4.905 along the flipped sensor z.
        assert!((w[2] - 4.905).abs() < 1e-9, "{w:?}");
        // Hand force 2 N along base x = sensor x; lever 0.1 m along base −z: moment about
        // base y = (−0.1 ẑ) × (2 x̂) = −0.2 ŷ, which is +0.2 about the flipped sensor y.
        assert!((w[0] - 2.0).abs() < 1e-9);
        assert!((w[4] - 0.2).abs() < 1e-9, "{w:?}");
        // Bad inputs are refused: full scale zero.
        let mut bad = Jr3Config::default();
        bad.full_scale[1] = 0.0;
        assert!(Jr3::new(bad, 0).is_err());
    }
}
