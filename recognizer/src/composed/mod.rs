//! Composed inference: the two LHMM levels filtered as one flat HMM (an improvement beyond
//! the paper, which mentions the flattened model only as the single-layer equivalent of an
//! LHMM).
//!
//! The components are trained exactly as the paper trains them — one HMM per gesteme on
//! its labelled segments, the task HMM's B counted and A re-estimated on the bank's
//! winners — but online every task state `s` is expanded into the states of its gesteme's
//! model `λ_g(s)`, and the forward filter runs over the pairs (s, j):
//!
//! - inside a task state the gesteme model's own transitions apply;
//! - from the gesteme model's last state the task state is left with probability
//!   `e_s = N_g · (1 − A_ss)` (clamped to [1e-6, 0.95]): the task HMM's per-symbol leave
//!   probability 1 − A_ss is spread over the whole gesteme, but leaving is only possible
//!   from its end, whose expected dwell is about 1/N_g of the gesteme;
//! - the next task state s′ is drawn from the task HMM's row, A_ss′ / (1 − A_ss), and its
//!   gesteme model starts by its π;
//! - the emission of (s, j) is the gesteme model's b_j(o_t) of the raw observation.
//!
//! So the task layer no longer sees a hard winner that lags and confuses for a few symbols
//! after each change: the sub-task boundary is inferred jointly with the gesteme's
//! progress, and the same gesteme in two task states (c1 in S2 and S4) is told apart by
//! the order, as in the layered model. No CUSUM restart is needed for the task estimate
//! (the gesteme bank still runs for its own output).
//!
//! Which gesteme a task state performs is the most frequent winner of its counted B row.
//!
//! **Free motion** (optional, [`crate::task::FreeMotion`]): per task state `s` more flat
//! states, "none of the sub-tasks, having left `s`": with a one-channel front-end one per
//! direction symbol, each a straight motion in that direction, and one emitting uniformly
//! (see [`Anchors`]; with several channels the uniform one alone). From every pair (s, j) the filter moves
//! into free motion with probability `enter` per symbol; it stays with 1 − `leave` and,
//! leaving, resumes the task: by π after the task's last state (the transit from its end
//! back to its start: the task starts over), else by the task HMM's row of `s` (a wander
//! in the middle of the task carries on where it left) but for a `restart` share by π
//! (a transit taken on its way for a sub-task it passed near), each task state entered
//! at its gesteme's π. While the operator follows a sub-task its gesteme explains the symbols as
//! well as free motion does or better, and the task prior keeps free motion near zero;
//! when no sub-task explains them in their order (a transit, a motion off every path) its
//! probability rises and every task state's falls. [`ComposedFilter::probabilities`] then
//! sums to 1 − [`ComposedFilter::free_motion`].

//! **The place cue** (optional, [`crate::place`]): before a symbol,
//! [`ComposedFilter::locate`] weighs each task state by how near its demonstrations the
//! tool is, and the state's pairs emit b_j(o_t) · w_s; free motion is not weighed. The
//! same gesteme in two task states is then told apart by where it is done as well as by
//! the order.
//!
//! Per symbol the cost is O(Σ_s N_g² + S² + S·M) (and one distance per stored place
//! point) and nothing is allocated.
//!
//! [`FixedLag`] runs the same filter and answers, at each symbol k, P(task state at k − L |
//! o_1…o_k): the estimate of L symbols ago, revised with what came after (a fixed-lag
//! smoother; the backward pass over the last L symbols costs L times a forward step). It
//! trades a delay of L symbols for the few symbols after each change that no causal
//! recogniser can get right (a tangent line → arc change looks like the line until the tool
//! has turned). The loop's recogniser stays causal; the evaluation reports both.

use crate::bank::argmax;
use crate::hmm::Hmm;
use crate::place::Places;
use crate::rest::RestCue;
use crate::task::{FreeMotion, TaskHmm, TaskStep};

/// The flattened filter over (task state, gesteme state) pairs.
#[derive(Debug, Clone)]
pub struct ComposedFilter {
    models: Vec<Hmm>,
    stride: usize,
    gesteme_of: Vec<usize>,
    offset: Vec<usize>,
    task_start: Vec<f64>,
    /// Row-normalised off-diagonal task transitions A_ss′ / (1 − A_ss).
    switch: Vec<f64>,
    exit: Vec<f64>,
    emission: Vec<f64>,
    alpha: Vec<f64>,
    next: Vec<f64>,
    outflow: Vec<f64>,
    probs: Vec<f64>,
    first: bool,
    log_likelihood: f64,
    /// Free motion, if any: per task state a block of `anchors.count` flat states, the
    /// blocks from `free_index` on.
    free: Option<FreeMotion>,
    free_index: usize,
    /// Free motion's emission of the last observation, per anchor (see [`Anchors`]).
    free_emission: Vec<f64>,
    /// What free motion emits.
    anchors: Anchors,
    /// Where free motion resumes the task, per state left: row-major S × S.
    resume: Vec<f64>,
    /// Per task state: whether the trained order goes on after it (a rest at its end may
    /// hand on to the next; see [`ComposedFilter::rest`]).
    has_successor: Vec<bool>,
    /// Where each task state's demonstrations ended, flat (state-major; empty: unknown).
    ends: Vec<f64>,
    /// P(free motion, having left task state s | o_1…o_t).
    free_probs: Vec<f64>,
    /// The place cue, if any: where each task state's demonstrations went.
    places: Option<Places>,
    /// Each task state's place weight for the next symbol ([`ComposedFilter::locate`]).
    place_weight: Vec<f64>,
    /// Whether the stream was joined in the middle of the task
    /// ([`ComposedFilter::join`]): the first symbol's prediction is `joined_start`, each
    /// task state's gesteme entered at any of its states, instead of π.
    joined: bool,
    /// The first prediction's task-state weights when joined.
    joined_start: Vec<f64>,
}

impl ComposedFilter {
    /// Reads every cache line of what a symbol step reads (the models, the task
    /// transitions, the state vectors); the sum is for `std::hint::black_box` (see
    /// [`Hmm::touch`]).
    pub fn touch(&self) -> f64 {
        crate::hmm::touch_all(
            &self.models,
            &[
                &self.task_start,
                &self.switch,
                &self.exit,
                &self.emission,
                &self.alpha,
                &self.next,
                &self.outflow,
                &self.probs,
                &self.free_probs,
                &self.free_emission,
                &self.anchors.emit,
                &self.anchors.weight,
                &self.resume,
                &self.place_weight,
            ],
        ) + self.places.as_ref().map_or(0.0, Places::touch)
    }

    /// Builds the flattened filter from the gesteme models and the task HMM.
    pub fn new(models: &[Hmm], task: &TaskHmm) -> ComposedFilter {
        let s = task.hmm.n_states();
        let k = models.len();
        let b = task.hmm.emit_rows(0);
        let gesteme_of: Vec<usize> = (0..s).map(|i| argmax(&b[i]).min(k - 1)).collect();
        let mut offset = Vec::with_capacity(s + 1);
        let mut total = 0;
        for &g in &gesteme_of {
            offset.push(total);
            total += models[g].n_states();
        }
        offset.push(total);
        let a = task.hmm.trans();
        let mut switch = vec![0.0; s * s];
        let mut exit = vec![0.0; s];
        for i in 0..s {
            let leave: f64 = (0..s).filter(|&j| j != i).map(|j| a[i * s + j]).sum();
            for j in 0..s {
                if j != i && leave > 0.0 {
                    switch[i * s + j] = a[i * s + j] / leave;
                }
            }
            let n = models[gesteme_of[i]].n_states() as f64;
            exit[i] = if leave > 0.0 {
                (n * leave).clamp(1e-6, 0.95)
            } else {
                0.0
            };
        }
        let stride = models.iter().map(Hmm::n_states).max().unwrap_or(1);
        let free = task.free_motion;
        let anchors = Anchors::new(models);
        let free_emission = vec![anchors.uniform; anchors.count];
        // Free motion: one block of anchors per task state left.
        let flat = total + if free.is_some() { s * anchors.count } else { 0 };
        let pi = task.hmm.start();
        // Leaving free motion: after the task's end (a state no trained transition
        // leaves; its row holds only the floor) the task starts over by π — the transit
        // back to the start; from any other state it carries on by that state's row — a
        // detour mid-task resumes where it left — but for the `restart` share, which
        // starts over by π (a transit taken on its way for a sub-task it passed).
        let restart = free.map_or(0.0, |f| f.restart);
        let floor = (0..s * s)
            .filter(|x| x / s != x % s)
            .map(|x| a[x])
            .fold(f64::INFINITY, f64::min);
        let has_successor: Vec<bool> = (0..s)
            .map(|q| (0..s).any(|j| j != q && a[q * s + j] > 2.0 * floor))
            .collect();
        let resume = (0..s * s)
            .map(|x| {
                if has_successor[x / s] {
                    (1.0 - restart) * a[x] + restart * pi[x % s]
                } else {
                    pi[x % s]
                }
            })
            .collect();
        ComposedFilter {
            models: models.to_vec(),
            stride,
            gesteme_of,
            offset,
            task_start: task.hmm.start().to_vec(),
            switch,
            exit,
            emission: vec![0.0; k * stride],
            alpha: vec![0.0; flat],
            next: vec![0.0; flat],
            outflow: vec![0.0; s],
            probs: task.hmm.start().to_vec(),
            first: true,
            log_likelihood: 0.0,
            free,
            free_index: total,
            free_emission,
            anchors,
            resume,
            has_successor,
            ends: task.ends.concat(),
            free_probs: vec![0.0; s],
            places: task
                .place
                .filter(|_| task.places.len() == s)
                .map(|cue| Places::new(cue, task.places.clone())),
            place_weight: vec![1.0; s],
            joined: false,
            joined_start: vec![0.0; s],
        }
    }

    /// The stream's first position, before its first symbol: with the place cue, a tool
    /// far from where the task starts — the prior's most probable state weighed down to
    /// the place cue's floor — is taken to join the task in its middle (a recogniser
    /// restarted during a run, an operator who starts elsewhere). The first prediction
    /// then weighs each task state by its place weight here instead of by π, and enters
    /// its gesteme at any of its states, not only at the start. Returns whether it did;
    /// [`ComposedFilter::probabilities`] are then those weights, normalised. Near the
    /// start, without places, after the first symbol, or at a position not finite, nothing
    /// changes. Allocation-free.
    ///
    /// Why: π is the training's start, every demonstration began in the first sub-task;
    /// a filter restarted mid-task that believes π names the first sub-task (and the
    /// fixture guides toward its path) until enough symbols outweigh a prior of about
    /// 1 − 10⁻⁷, while where the tool is says which sub-task it is in at once.
    pub fn join(&mut self, position: &[f64]) -> bool {
        let Some(places) = &self.places else {
            return false;
        };
        if !self.first || position.iter().any(|v| !v.is_finite()) {
            return false;
        }
        places.weigh(position, &mut self.joined_start);
        let prior_state = argmax(&self.task_start);
        let floor = places.cue().floor;
        if self.joined_start[prior_state] > floor {
            return false;
        }
        let total: f64 = self.joined_start.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return false;
        }
        self.joined_start.iter_mut().for_each(|w| *w /= total);
        self.probs.copy_from_slice(&self.joined_start);
        self.joined = true;
        true
    }

    /// The tool is at `position` for the next symbol: with the place cue, each task
    /// state's emissions are weighted by how near its demonstrations the tool is
    /// ([`crate::place`]); without it (or with a position not finite) nothing is.
    /// Allocation-free.
    pub fn locate(&mut self, position: &[f64]) {
        // Without places the weights stay at the 1 they were built with.
        if let Some(p) = &self.places {
            p.weigh(position, &mut self.place_weight);
        }
    }

    /// The operator has come to rest at `position`: hands the `share` of each task state's
    /// mass at its gesteme's end (its last `tail` fraction of states, [`RestCue`]) on to
    /// the next task state, by the task HMM's switch, entering its gesteme at π — for the
    /// task states whose demonstrations ended within `reach` of `position`
    /// ([`TaskHmm::ends`]). Returns whether the estimate moved.
    ///
    /// Why: the chords that would show the next sub-task come only once the tool moves
    /// again, and an operator who stops at a sub-task's end starts the next one slowly
    /// (a minimum-jerk start covers its first 5 mm in about a second). A rest is evidence
    /// of an end only where the gesteme is near its end, so mass elsewhere stays (a pause
    /// mid-sub-task moves little, and none away from the sub-task's end), and `share` < 1
    /// leaves the old sub-task able to explain motion that carries on along it. The task's last state hands on nothing (nothing
    /// follows it in the trained order). No symbol is consumed; call it once per rest.
    /// Allocation-free.
    pub fn rest(&mut self, cue: &RestCue, position: &[f64]) -> bool {
        let share = cue.share;
        let c = position.len();
        if self.first || !cue.is_valid() || c == 0 || self.ends.len() != self.outflow.len() * c {
            return false;
        }
        let s = self.task_start.len();
        self.next.iter_mut().for_each(|v| *v = 0.0);
        let mut moved = 0.0;
        for q in 0..s {
            self.outflow[q] = 0.0;
            let end = &self.ends[q * c..(q + 1) * c];
            let d2: f64 = end
                .iter()
                .zip(position)
                .map(|(e, p)| (e - p) * (e - p))
                .sum();
            if self.has_successor[q] && d2 <= cue.reach * cue.reach {
                let n = self.offset[q + 1] - self.offset[q];
                let tail = cue.tail_states(n);
                for last in self.offset[q + 1] - tail..self.offset[q + 1] {
                    let m = share * self.alpha[last];
                    self.alpha[last] -= m;
                    self.outflow[q] += m;
                }
                moved += self.outflow[q];
            }
        }
        if moved <= 0.0 {
            return false;
        }
        self.switch_outflow();
        for (a, n) in self.alpha.iter_mut().zip(&self.next) {
            *a += n;
        }
        self.sum_task_probs();
        true
    }

    /// Back to the start of a task.
    pub fn reset(&mut self) {
        self.first = true;
        self.joined = false;
        self.log_likelihood = 0.0;
        self.probs.copy_from_slice(&self.task_start);
        self.free_probs.iter_mut().for_each(|p| *p = 0.0);
        self.place_weight.iter_mut().for_each(|w| *w = 1.0);
    }

    /// P(task state | o_1…o_t); with a free-motion state they sum to 1 − P(free motion).
    pub fn probabilities(&self) -> &[f64] {
        &self.probs
    }

    /// P(free motion | o_1…o_t): none of the sub-tasks (0 without a free-motion state).
    pub fn free_motion(&self) -> f64 {
        self.free_probs.iter().sum()
    }

    /// log P(o_1…o_t) under the flattened model.
    pub fn log_likelihood(&self) -> f64 {
        self.log_likelihood
    }

    /// Which gesteme model each task state was expanded into.
    pub fn gesteme_of_states(&self) -> &[usize] {
        &self.gesteme_of
    }

    /// Number of (task state, gesteme state) pairs.
    pub fn flat_len(&self) -> usize {
        self.alpha.len()
    }

    /// The filtered distribution over the pairs after the last observation (sums to 1).
    pub fn flat_alpha(&self) -> &[f64] {
        &self.alpha
    }

    /// The last observation's emission probability of every pair, into `out`.
    pub fn flat_emission(&self, out: &mut [f64]) {
        let st = self.stride;
        for q in 0..self.task_start.len() {
            let g = self.gesteme_of[q];
            for j in 0..self.models[g].n_states() {
                out[self.offset[q] + j] = self.emission[g * st + j] * self.place_weight[q];
            }
        }
        if self.free.is_some() {
            let a = self.anchors.count;
            for block in out[self.free_index..].chunks_exact_mut(a) {
                block.copy_from_slice(&self.free_emission);
            }
        }
    }

    /// One step of the backward recursion: `out`(x) = Σ_y T(x, y)·`v`(y), T the flattened
    /// transition (the same one [`Self::push`] applies forwards).
    pub fn backward_step(&self, v: &[f64], out: &mut [f64]) {
        let s = self.task_start.len();
        for q in 0..s {
            let m = &self.models[self.gesteme_of[q]];
            let n = m.n_states();
            let base = self.offset[q];
            let trans = m.trans();
            for i in 0..n {
                let row = &trans[i * n..(i + 1) * n];
                let stay: f64 = row.iter().zip(&v[base..base + n]).map(|(a, b)| a * b).sum();
                out[base + i] = if i == n - 1 {
                    let mut enter = 0.0;
                    for to in 0..s {
                        let w = self.switch[q * s + to];
                        if w > 0.0 {
                            let mt = &self.models[self.gesteme_of[to]];
                            let o = self.offset[to];
                            let start: f64 =
                                mt.start().iter().zip(&v[o..]).map(|(a, b)| a * b).sum();
                            enter += w * start;
                        }
                    }
                    (1.0 - self.exit[q]) * stay + self.exit[q] * enter
                } else {
                    stay
                };
            }
        }
        if let Some(f) = self.free {
            let base = self.free_index;
            // v at a task state's entry (its gesteme's π).
            let entry = |to: usize| -> f64 {
                let m = &self.models[self.gesteme_of[to]];
                let o = self.offset[to];
                m.start().iter().zip(&v[o..]).map(|(a, b)| a * b).sum()
            };
            let a = self.anchors.count;
            let w = &self.anchors.weight;
            for q in 0..s {
                let free = &v[base + q * a..base + (q + 1) * a];
                let into: f64 = w.iter().zip(free).map(|(w, v)| w * v).sum();
                for x in &mut out[self.offset[q]..self.offset[q + 1]] {
                    *x = (1.0 - f.enter) * *x + f.enter * into;
                }
                let resume: f64 = (0..s).map(|to| self.resume[q * s + to] * entry(to)).sum();
                for k in 0..a {
                    let x = base + q * a + k;
                    out[x] = (1.0 - f.leave) * v[x] + f.leave * resume;
                }
            }
        }
    }

    /// Sums a distribution over the pairs into one over the task states.
    pub fn task_marginal(&self, flat: &[f64], out: &mut [f64]) {
        for (q, o) in out.iter_mut().enumerate() {
            *o = flat[self.offset[q]..self.offset[q + 1]].iter().sum();
        }
    }

    /// The free-motion transitions on top of the pairs' own (`next` holds the pairs'
    /// predicted mass, `probs` and `free_probs` the last filtered distribution): every
    /// pair moves into its task state's free motion with `enter`; free motion stays with
    /// 1 − `leave`, else resumes the task by `resume`.
    fn free_motion_step(&mut self, f: FreeMotion) {
        let s = self.task_start.len();
        let base = self.free_index;
        self.next[..base]
            .iter_mut()
            .for_each(|x| *x *= 1.0 - f.enter);
        let a = self.anchors.count;
        for q in 0..s {
            let stay = self.free_probs[q];
            for k in 0..a {
                let x = base + q * a + k;
                self.next[x] = f.enter * self.probs[q] * self.anchors.weight[k]
                    + (1.0 - f.leave) * self.alpha[x];
            }
            let out = f.leave * stay;
            if out > 0.0 {
                for to in 0..s {
                    let w = out * self.resume[q * s + to];
                    if w > 0.0 {
                        self.enter(to, w);
                    }
                }
            }
        }
    }

    /// The prediction of the first symbol: every task state by π, its gesteme model by
    /// that model's start.
    fn start_step(&mut self) {
        for q in 0..self.task_start.len() {
            if self.joined {
                // Somewhere in its gesteme: every state alike.
                let n = self.models[self.gesteme_of[q]].n_states();
                let w = self.joined_start[q] / n as f64;
                let base = self.offset[q];
                self.next[base..base + n].iter_mut().for_each(|v| *v += w);
            } else {
                self.enter(q, self.task_start[q]);
            }
        }
    }

    /// Adds the mass leaving each task state (`outflow`) to the prediction, spread over
    /// the next task states by the task HMM's switch.
    fn switch_outflow(&mut self) {
        let s = self.task_start.len();
        for to in 0..s {
            let inflow: f64 = (0..s)
                .map(|from| self.outflow[from] * self.switch[from * s + to])
                .sum();
            if inflow > 0.0 {
                self.enter(to, inflow);
            }
        }
    }

    /// Each task state's probability: the sum of its gesteme states' filtered mass.
    fn sum_task_probs(&mut self) {
        for q in 0..self.task_start.len() {
            self.probs[q] = self.alpha[self.offset[q]..self.offset[q + 1]].iter().sum();
        }
    }

    /// Adds `weight` to the prediction, entering task state `to` by its gesteme model's
    /// start distribution.
    #[inline]
    fn enter(&mut self, to: usize, weight: f64) {
        let m = &self.models[self.gesteme_of[to]];
        for (j, p) in m.start().iter().enumerate() {
            self.next[self.offset[to] + j] += weight * p;
        }
    }

    /// The prediction of a later symbol: inside each gesteme model by its transitions,
    /// out of each model's last state (its exit) into the next task state's model by the
    /// task HMM's switch, and free motion's entering and leaving.
    fn predict_step(&mut self) {
        let s = self.task_start.len();
        for q in 0..s {
            let m = &self.models[self.gesteme_of[q]];
            let n = m.n_states();
            let base = self.offset[q];
            let trans = m.trans();
            self.outflow[q] = 0.0;
            for i in 0..n {
                let mut a = self.alpha[base + i];
                if i == n - 1 {
                    self.outflow[q] = a * self.exit[q];
                    a -= self.outflow[q];
                }
                if a != 0.0 {
                    for j in 0..n {
                        self.next[base + j] += a * trans[i * n + j];
                    }
                }
            }
        }
        self.switch_outflow();
        if let Some(f) = self.free {
            self.free_motion_step(f);
        }
    }

    /// The correction by this symbol's emissions, normalised; returns the step's log
    /// likelihood. A symbol nothing explains keeps the state estimate (module docs).
    fn correct_step(&mut self) -> f64 {
        let s = self.task_start.len();
        let st = self.stride;
        let mut c = 0.0;
        for q in 0..s {
            let g = self.gesteme_of[q];
            let w = self.place_weight[q];
            for j in 0..self.models[g].n_states() {
                let x = self.offset[q] + j;
                self.alpha[x] = self.next[x] * self.emission[g * st + j] * w;
                c += self.alpha[x];
            }
        }
        if self.free.is_some() {
            let a = self.anchors.count;
            for x in self.free_index..self.alpha.len() {
                self.alpha[x] = self.next[x] * self.free_emission[(x - self.free_index) % a];
                c += self.alpha[x];
            }
        }
        if c > 1e-300 && c.is_finite() {
            self.alpha.iter_mut().for_each(|a| *a /= c);
            return c.ln();
        }
        // Nothing explains the symbol (all emissions floored away): keep the state
        // estimate and restart every gesteme model inside its task state.
        for q in 0..s {
            let m = &self.models[self.gesteme_of[q]];
            for (j, p) in m.start().iter().enumerate() {
                self.alpha[self.offset[q] + j] = self.probs[q] * p;
            }
        }
        if self.free.is_some() {
            let a = self.anchors.count;
            for (q, block) in self.alpha[self.free_index..]
                .chunks_exact_mut(a)
                .enumerate()
            {
                block.fill(self.free_probs[q] / a as f64);
            }
        }
        crate::hmm::IMPOSSIBLE_STEP_LOG_LIKELIHOOD
    }

    /// Feeds one observation (the front-end's symbols; they must be in range).
    pub fn push(&mut self, obs: &[usize]) -> TaskStep {
        let st = self.stride;
        for (k, m) in self.models.iter().enumerate() {
            m.emission_probs(obs, &mut self.emission[k * st..k * st + m.n_states()]);
        }
        if self.free.is_some() {
            self.anchors.emission(obs, &mut self.free_emission);
        }
        self.next.iter_mut().for_each(|v| *v = 0.0);
        if self.first {
            self.start_step();
        } else {
            self.predict_step();
        }
        let log_c = self.correct_step();
        self.first = false;
        self.log_likelihood += log_c;
        self.sum_task_probs();
        if self.free.is_some() {
            let a = self.anchors.count;
            for (q, block) in self.alpha[self.free_index..].chunks_exact(a).enumerate() {
                self.free_probs[q] = block.iter().sum();
            }
        }
        let state = argmax(&self.probs);
        TaskStep {
            state,
            probability: self.probs[state],
            confidence: log_c.exp(),
        }
    }
}

/// What free motion emits: a straight motion in a direction of its own.
///
/// Free motion's first design emitted uniformly (1/M per channel). But a transit is no
/// random walk: it is a straight motion in some direction, and a gesteme state whose
/// emission covers that direction (an arc's, above all its absorbing last state) explained
/// it better than uniform — the transit was taken for an arc (docs/LOOP.md). So with a
/// one-channel front-end (OD) each free-motion state is split into M *anchored* states,
/// one per direction symbol a, and the uniform state of the first design: entered with
/// ½ for the uniform one and ½/M for each anchor, and kept while free motion lasts (the
/// uniform one explains motion in a direction the gestemes never showed: every other
/// anchor emits it at the floor, and its own has only ½/M of the entering mass). Anchor
/// a emits as the gesteme states that emit a do, on
/// average:
///
/// e_a(o) = κ_a Σ_k e_k(a) e_k(o) / Σ_k e_k(a) + (1 − κ_a)/M,
///
/// over every state k of every gesteme model, where κ_a = clamp(M·max_k e_k(a) − 1, 0, 1)
/// is how much the gestemes know of direction a: an anchor that no state emits above
/// uniform (a transit away from every sub-task) emits uniformly, as the first design did,
/// instead of at the emission floor. A straight motion in any direction, for any
/// duration, is explained about as well as by the best state that covers its direction,
/// with no gesteme's order or dwell; a turning one is not (its symbols leave the anchor),
/// so arcs stay with their gestemes, and a sub-task's gesteme still wins while the
/// operator follows it (the task prior favours it). Built from the models alone: nothing
/// more is stored in a model file. With several channels (MD, MD-FT) there is only the
/// uniform state, as before.
#[derive(Debug, Clone)]
struct Anchors {
    /// States per free-motion state: M anchored ones and the uniform one (M + 1), or the
    /// uniform one alone (1).
    count: usize,
    /// Each one's share of entering free motion (the uniform one last).
    weight: Vec<f64>,
    /// Row-major M × M: e_a(o) (empty with the uniform state alone).
    emit: Vec<f64>,
    /// M of the one channel (0: uniform).
    symbols: usize,
    /// Π 1/M_c (the uniform emission).
    uniform: f64,
}

/// The uniform state's share of entering free motion (the anchored ones share the rest).
const UNIFORM_SHARE: f64 = 0.5;

impl Anchors {
    fn new(models: &[Hmm]) -> Anchors {
        let symbols = models.first().map_or(Vec::new(), Hmm::symbols);
        let uniform = symbols.iter().map(|&m| 1.0 / m as f64).product();
        if symbols.len() != 1 {
            return Anchors {
                count: 1,
                weight: vec![1.0],
                emit: Vec::new(),
                symbols: 0,
                uniform,
            };
        }
        let m = symbols[0];
        let rows: Vec<Vec<f64>> = models.iter().flat_map(|h| h.emit_rows(0)).collect();
        let mut emit = Vec::with_capacity(m * m);
        for a in 0..m {
            let weight: f64 = rows.iter().map(|r| r[a]).sum();
            // How much the gestemes know of direction a: nothing if no state emits it above
            // uniform (a transit away from every sub-task: the anchor emits uniformly),
            // all if one emits it at twice uniform or more.
            let peak = rows.iter().map(|r| r[a]).fold(0.0, f64::max);
            let known = ((peak - uniform) / uniform).clamp(0.0, 1.0);
            for o in 0..m {
                let co = if weight > 0.0 {
                    rows.iter().map(|r| r[a] * r[o]).sum::<f64>() / weight
                } else {
                    uniform
                };
                emit.push(known * co + (1.0 - known) * uniform);
            }
        }
        let mut weight = vec![(1.0 - UNIFORM_SHARE) / m as f64; m];
        weight.push(UNIFORM_SHARE);
        Anchors {
            count: m + 1,
            weight,
            emit,
            symbols: m,
            uniform,
        }
    }

    /// Every anchor's emission of `obs`, into `out` (`count` entries).
    fn emission(&self, obs: &[usize], out: &mut [f64]) {
        if self.symbols == 0 {
            out.fill(self.uniform);
            return;
        }
        let o = obs[0];
        let (anchored, uniform) = out.split_at_mut(self.symbols);
        for (a, e) in anchored.iter_mut().enumerate() {
            *e = self.emit[a * self.symbols + o];
        }
        uniform[0] = self.uniform;
    }
}

mod fixed_lag;
pub use fixed_lag::FixedLag;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{LabelledRun, TaskConfig, TaskInput};

    /// Two one-state "gesteme" models emitting symbol 0 or 1; a task A→B→A′ where A and
    /// A′ perform the same gesteme.
    #[test]
    fn same_gesteme_in_two_states_is_told_apart_by_order() {
        let g =
            |p: f64| Hmm::new(vec![1.0], vec![vec![1.0]], vec![vec![vec![p, 1.0 - p]]]).unwrap();
        let models = vec![g(0.9), g(0.1)];
        let one = || {
            let mut winners = Vec::new();
            let mut states = Vec::new();
            for (q, w) in [(0, 0), (1, 1), (2, 0)] {
                for _ in 0..10 {
                    winners.push(w);
                    states.push(q);
                }
            }
            LabelledRun { winners, states }
        };
        let names = vec!["A".to_string(), "B".into(), "A2".into()];
        let task = TaskHmm::train(
            names,
            2,
            &[one(), one()],
            TaskInput::Composed,
            &TaskConfig::default(),
        )
        .unwrap();
        let mut f = ComposedFilter::new(&models, &task);
        assert_eq!(f.gesteme_of_states(), [0, 1, 0]);
        let run = one();
        let mut right = 0;
        for (&o, &q) in run.winners.iter().zip(&run.states) {
            right += usize::from(f.push(&[o]).state == q);
        }
        assert!(right >= 27, "{right} of 30");
        let p: f64 = f.probabilities().iter().sum();
        assert!((p - 1.0).abs() < 1e-9);
        f.reset();
        assert_eq!(f.probabilities(), task.hmm.start());
    }

    /// Two-state gesteme models over three symbols; task A → B → A2 (A and A2 the same
    /// gesteme), trained composed.
    fn two_state_task() -> (Vec<Hmm>, TaskHmm, Vec<usize>) {
        let g = |e0: [f64; 3], e1: [f64; 3]| {
            Hmm::new(
                vec![1.0, 0.0],
                vec![vec![0.7, 0.3], vec![0.0, 1.0]],
                vec![vec![e0.to_vec(), e1.to_vec()]],
            )
            .unwrap()
        };
        let models = vec![
            g([0.8, 0.1, 0.1], [0.5, 0.4, 0.1]),
            g([0.1, 0.2, 0.7], [0.1, 0.6, 0.3]),
        ];
        let mut winners = Vec::new();
        let mut states = Vec::new();
        for (q, w) in [(0, 0), (1, 1), (2, 0)] {
            for _ in 0..6 {
                winners.push(w);
                states.push(q);
            }
        }
        let names = vec!["A".to_string(), "B".into(), "A2".into()];
        let run = LabelledRun { winners, states };
        let task = TaskHmm::train(
            names,
            2,
            &[run.clone(), run],
            TaskInput::Composed,
            &TaskConfig::default(),
        )
        .unwrap();
        let obs = vec![0, 0, 1, 0, 2, 2, 1, 2, 1, 0, 0, 1, 0, 0];
        (models, task, obs)
    }

    /// The smoother against forward-backward on the dense flattened transition matrix
    /// (read off `backward_step` with unit vectors): the dense forward pass must equal the
    /// filter, every row must be a distribution, and `lagged(d)` must equal
    /// P(state at k − d | o_1…o_k) computed densely.
    #[test]
    fn fixed_lag_matches_dense_forward_backward() {
        let (models, task, obs) = two_state_task();
        fixed_lag_against_dense(&models, &task, &obs);
    }

    #[test]
    fn fixed_lag_matches_dense_forward_backward_with_free_motion() {
        let (models, mut task, obs) = two_state_task();
        task.free_motion = Some(FreeMotion {
            enter: 0.05,
            leave: 0.2,
            restart: 0.0,
        });
        fixed_lag_against_dense(&models, &task, &obs);
    }

    fn fixed_lag_against_dense(models: &[Hmm], task: &TaskHmm, obs: &[usize]) {
        let filter = ComposedFilter::new(models, task);
        let n = filter.flat_len();
        let mut t = vec![vec![0.0; n]; n];
        let mut unit = vec![0.0; n];
        let mut col = vec![0.0; n];
        for y in 0..n {
            unit.iter_mut().for_each(|u| *u = 0.0);
            unit[y] = 1.0;
            filter.backward_step(&unit, &mut col);
            for x in 0..n {
                t[x][y] = col[x];
            }
        }
        for row in &t {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{row:?}");
        }
        let mut start = vec![0.0; n];
        for q in 0..3 {
            let m = &models[filter.gesteme_of[q]];
            for (j, p) in m.start().iter().enumerate() {
                start[filter.offset[q] + j] = task.hmm.start()[q] * p;
            }
        }
        let mut f = filter.clone();
        let mut e = vec![0.0; n];
        let mut alphas: Vec<Vec<f64>> = Vec::new();
        let mut emissions: Vec<Vec<f64>> = Vec::new();
        for (k, &o) in obs.iter().enumerate() {
            f.push(&[o]);
            f.flat_emission(&mut e);
            let prior: Vec<f64> = if k == 0 {
                start.clone()
            } else {
                (0..n)
                    .map(|y| (0..n).map(|x| alphas[k - 1][x] * t[x][y]).sum())
                    .collect()
            };
            let mut a: Vec<f64> = prior.iter().zip(&e).map(|(p, e)| p * e).collect();
            let c: f64 = a.iter().sum();
            a.iter_mut().for_each(|v| *v /= c);
            for (x, y) in a.iter().zip(f.flat_alpha()) {
                assert!((x - y).abs() < 1e-12);
            }
            alphas.push(a);
            emissions.push(e.clone());
        }
        let dense_lagged = |k: usize, d: usize| -> Vec<f64> {
            let mut beta = vec![1.0; n];
            for j in (k - d + 1..=k).rev() {
                beta = (0..n)
                    .map(|x| (0..n).map(|y| t[x][y] * emissions[j][y] * beta[y]).sum())
                    .collect();
            }
            let g: Vec<f64> = (0..n).map(|x| alphas[k - d][x] * beta[x]).collect();
            let mut p = vec![0.0; 3];
            filter.task_marginal(&g, &mut p);
            let z: f64 = g.iter().sum();
            p.iter().map(|v| v / z).collect()
        };
        for lag in [0, 1, 3] {
            let mut sm = FixedLag::new(filter.clone(), lag);
            assert!(sm.lagged(lag).is_none());
            for (k, &o) in obs.iter().enumerate() {
                let causal = sm.push(&[o]);
                assert_eq!(causal.state, argmax(sm.filter().probabilities()));
                for d in 0..=lag.min(k) {
                    let got = sm.lagged(d).unwrap().to_vec();
                    let want = dense_lagged(k, d);
                    for (a, b) in got.iter().zip(&want) {
                        assert!(
                            (a - b).abs() < 1e-9,
                            "lag {lag} k {k} d {d}: {got:?} vs {want:?}"
                        );
                    }
                }
                if lag == 0 {
                    let filtered = sm.filter().probabilities().to_vec();
                    for (a, b) in sm.lagged(0).unwrap().iter().zip(&filtered) {
                        assert!((a - b).abs() < 1e-12);
                    }
                }
            }
            sm.reset();
            assert!(sm.lagged(0).is_none());
        }
    }

    /// The task A → B, composed, trained on two runs of `a` symbols of A then `b` of B.
    fn a_then_b(a: usize, b: usize, free_motion: Option<FreeMotion>) -> TaskHmm {
        let labelled = LabelledRun {
            winners: [vec![0; a], vec![1; b]].concat(),
            states: [vec![0; a], vec![1; b]].concat(),
        };
        TaskHmm::train(
            vec!["A".into(), "B".into()],
            2,
            &[labelled.clone(), labelled],
            TaskInput::Composed,
            &TaskConfig {
                transition_floor: 1e-7,
                free_motion,
                ..TaskConfig::default()
            },
        )
        .unwrap()
    }

    /// A task A → B over one-state gestemes of four symbols (A emits 0, B emits 1; 2 and 3
    /// belong to neither), run A, B, then a "transit" of 2s and 3s, then A again.
    fn transit_run(free_motion: Option<FreeMotion>) -> (Vec<usize>, Vec<f64>) {
        let g = |k: usize| {
            let mut e = vec![0.03; 4];
            e[k] = 0.91;
            Hmm::new(vec![1.0], vec![vec![1.0]], vec![vec![e]]).unwrap()
        };
        let models = vec![g(0), g(1)];
        let task = a_then_b(10, 10, free_motion);
        let mut f = ComposedFilter::new(&models, &task);
        let stream = [vec![0; 10], vec![1; 10], [2, 3].repeat(6), vec![0; 10]].concat();
        let (mut states, mut free) = (Vec::new(), Vec::new());
        for o in stream {
            states.push(f.push(&[o]).state);
            free.push(f.free_motion());
            let sum: f64 = f.probabilities().iter().sum::<f64>() + f.free_motion();
            assert!((sum - 1.0).abs() < 1e-9, "{sum}");
        }
        (states, free)
    }

    #[test]
    fn a_rest_hands_only_a_gesteme_end_on_to_the_next_sub_task() {
        // Five-state strictly left-right gestemes: A emits 0, B emits 1.
        let g = |k: usize| {
            let n = 5;
            let mut trans = vec![vec![0.0; n]; n];
            for (i, row) in trans.iter_mut().enumerate() {
                row[i] = if i + 1 < n { 0.5 } else { 1.0 };
                if i + 1 < n {
                    row[i + 1] = 0.5;
                }
            }
            let mut e = vec![0.05; 2];
            e[k] = 0.95;
            let mut start = vec![0.0; n];
            start[0] = 1.0;
            Hmm::new(start, trans, vec![vec![e; n]]).unwrap()
        };
        let models = vec![g(0), g(1)];
        // One channel: A's demonstrations ended at 1.0, B's at 2.0.
        let task = TaskHmm {
            ends: vec![vec![1.0], vec![2.0]],
            ..a_then_b(20, 20, None)
        };
        let cue = RestCue {
            radius: 0.002,
            hold: 0.3,
            tail: 0.4,
            share: 0.8,
            reach: 0.1,
        };
        let at_a_end = [1.05];
        let p_b = |symbols_of_a: usize, position: &[f64]| {
            let mut f = ComposedFilter::new(&models, &task);
            assert!(
                !f.rest(&cue, position),
                "before any symbol a rest tells nothing"
            );
            for _ in 0..symbols_of_a {
                f.push(&[0]);
            }
            let before = f.probabilities()[1];
            let moved = f.rest(&cue, position);
            let sum: f64 = f.probabilities().iter().sum();
            assert!((sum - 1.0).abs() < 1e-12, "{sum}");
            (before, f.probabilities()[1], moved, f)
        };
        // Early in A (its gesteme in its first states): a rest (a pause) moves almost
        // nothing.
        let (before, after, _, _) = p_b(2, &at_a_end);
        assert!(after - before < 0.01, "{before} → {after}");
        // At A's end (its last two states): 0.8 of that mass goes on to B, which the next
        // symbol of B then confirms at once.
        let (before, after, moved, mut f) = p_b(20, &at_a_end);
        assert!(moved && before < 0.2 && after > 0.6, "{before} → {after}");
        assert_eq!(f.push(&[1]).state, 1);
        // The same rest away from where A's demonstrations ended moves nothing.
        let (before, after, moved, _) = p_b(20, &[1.5]);
        assert!(!moved && before == after, "{before} → {after}");
        // The task's last state hands on nothing: B at its end stays B.
        let (_, _, _, mut f) = p_b(20, &at_a_end);
        for _ in 0..20 {
            f.push(&[1]);
        }
        let before = f.probabilities().to_vec();
        assert!(!f.rest(&cue, &[2.0]));
        assert_eq!(f.probabilities(), &before[..]);
        // An invalid cue, or a position of another width, does nothing.
        let (_, _, _, mut f) = p_b(20, &at_a_end);
        assert!(!f.rest(&RestCue { share: 0.0, ..cue }, &at_a_end));
        assert!(!f.rest(&cue, &[1.0, 0.0]));
        // Without known ends (a model trained from winners alone) nothing moves either.
        let mut f = ComposedFilter::new(&models, &a_then_b(20, 20, None));
        for _ in 0..20 {
            f.push(&[0]);
        }
        assert!(!f.rest(&cue, &at_a_end));
    }

    #[test]
    fn free_motion_takes_a_transit_and_the_task_starts_over_after_it() {
        let fm = FreeMotion {
            enter: 0.002,
            leave: 0.1,
            restart: 0.0,
        };
        let (states, free) = transit_run(Some(fm));
        // While a sub-task is followed, free motion stays negligible…
        assert!(free[..20].iter().all(|&p| p < 0.01), "{:?}", &free[..20]);
        assert_eq!(&states[..20], [vec![0; 10], vec![1; 10]].concat());
        // …the transit's symbols, which neither gesteme explains, are free motion…
        assert!(free[24..32].iter().all(|&p| p > 0.9), "{:?}", &free[20..32]);
        // …and afterwards the task starts over at A within three symbols, although B → A
        // was never trained.
        assert!(states[35..].iter().all(|&s| s == 0), "{:?}", &states[32..]);
        // Free motion lets go while A's symbols come: A explains its symbol better than the
        // anchor of that direction does (an average over the states that emit it), so it
        // falls by a quarter or more per symbol until it is below 2 %, within five.
        for k in 32..41 {
            if free[k] > 0.02 {
                assert!(free[k + 1] < 0.75 * free[k], "{:?}", &free[32..]);
            }
        }
        assert!(free[37..].iter().all(|&p| p < 0.02), "{:?}", &free[32..]);
        // Without the state the transit is forced onto a sub-task (its probabilities sum
        // to 1, checked in `transit_run`): the fixture would pull.
        let (_, free) = transit_run(None);
        assert!(free.iter().all(|&p| p == 0.0));
    }

    /// A task A → B → C over one-state gestemes (A emits 0, B 1, C 2; 3 and 4 belong to
    /// none): A, part of B, a transit of 3s and 4s, then `after`. Returns the states
    /// after the transit and A's share of the sub-tasks' mass when it ended.
    fn wander_mid_task(restart: f64, after: usize) -> (Vec<usize>, f64) {
        let g = |k: usize| {
            // Weakly told apart (3 : 1 per symbol), as directions are by a noisy hand.
            let mut e = vec![0.19, 0.19, 0.19, 0.01, 0.01];
            e[k] = 0.6;
            Hmm::new(vec![1.0], vec![vec![1.0]], vec![vec![e]]).unwrap()
        };
        let models = vec![g(0), g(1), g(2)];
        let labelled = LabelledRun {
            winners: [vec![0; 10], vec![1; 10], vec![2; 10]].concat(),
            states: [vec![0; 10], vec![1; 10], vec![2; 10]].concat(),
        };
        let task = TaskHmm::train(
            vec!["A".into(), "B".into(), "C".into()],
            3,
            &[labelled.clone(), labelled],
            TaskInput::Composed,
            &TaskConfig {
                transition_floor: 1e-7,
                free_motion: Some(FreeMotion {
                    enter: 0.003,
                    leave: 0.15,
                    restart,
                }),
                ..TaskConfig::default()
            },
        )
        .unwrap();
        let mut f = ComposedFilter::new(&models, &task);
        let stream = [vec![0; 10], vec![1; 40], [3, 4].repeat(10)].concat();
        for o in stream {
            f.push(&[o]);
        }
        assert!(f.free_motion() > 0.9, "the transit is free motion");
        // The sub-task mass the transit leaves to A: where the next pass can start.
        let a_share = f.probabilities()[0] / f.probabilities().iter().sum::<f64>();
        let states = (0..10).map(|_| f.push(&[after]).state).collect();
        (states, a_share)
    }

    /// Free motion left from a sub-task in the middle resumes by that sub-task's row, and
    /// with a `restart` share by π as well: the task started over after a transit begins
    /// from more and is named sooner; a wander that comes back to the sub-task it left
    /// still resumes it at once.
    #[test]
    fn a_restart_share_lets_the_task_start_over_after_a_mid_task_transit() {
        let first_a = |restart| {
            let (states, share) = wander_mid_task(restart, 0);
            (states.iter().position(|&s| s == 0), share)
        };
        let ((without, share_without), (with, share_with)) = (first_a(0.0), first_a(0.01));
        // π gets the restart share back: A starts the next pass from more (0.065 against
        // 0.055 here, where the weak emissions keep A's mass alive through the transit; in
        // the loop the place cue holds it at the floor's level) and is named sooner.
        assert!(
            share_with > share_without,
            "{share_with} vs {share_without}"
        );
        assert!(
            with.is_some_and(|k| without.is_none_or(|w| k < w)),
            "first A after the transit: restart 0 {without:?}, 0.01 {with:?}"
        );
        for restart in [0.0, 0.01] {
            let (back, _) = wander_mid_task(restart, 1);
            assert!(back.iter().all(|&s| s == 1), "restart {restart}: {back:?}");
        }
    }

    /// The transit that the uniform design took for an arc: a straight motion in a
    /// direction that the middle state of an arc gesteme covers. A emits symbol 0; B is a
    /// three-state arc through directions 1, 2, 3; twelve symbols in all.
    #[test]
    fn a_straight_transit_in_an_arcs_direction_is_free_motion_and_the_arc_is_not() {
        let fm = FreeMotion {
            enter: 0.003,
            leave: 0.15,
            restart: 0.0,
        };
        let row = |peaks: &[(usize, f64)]| {
            let rest = (1.0 - peaks.iter().map(|p| p.1).sum::<f64>()) / 12.0;
            let mut e = vec![rest; 12];
            for &(k, p) in peaks {
                e[k] += p;
            }
            e
        };
        let a = Hmm::new(vec![1.0], vec![vec![1.0]], vec![vec![row(&[(0, 0.88)])]]).unwrap();
        let b = Hmm::new(
            vec![1.0, 0.0, 0.0],
            vec![
                vec![0.5, 0.5, 0.0],
                vec![0.0, 0.5, 0.5],
                vec![0.0, 0.0, 1.0],
            ],
            vec![vec![
                row(&[(1, 0.55), (2, 0.25)]),
                row(&[(2, 0.55), (1, 0.15), (3, 0.15)]),
                row(&[(3, 0.7), (2, 0.1)]),
            ]],
        )
        .unwrap();
        let models = vec![a, b];
        let arc = [1, 1, 2, 2, 3, 3];
        let task = a_then_b(10, 6, Some(fm));
        let mut f = ComposedFilter::new(&models, &task);
        let stream = [vec![0; 10], arc.to_vec(), vec![2; 40], vec![0; 12]].concat();
        let (mut states, mut free) = (Vec::new(), Vec::new());
        for o in stream {
            states.push(f.push(&[o]).state);
            free.push(f.free_motion());
        }
        // A, then the arc, each its sub-task, with free motion negligible…
        assert_eq!(&states[..16], [vec![0; 10], vec![1; 6]].concat());
        assert!(free[..16].iter().all(|&p| p < 0.05), "{:?}", &free[..16]);
        // …the straight run in the arc's middle direction becomes free motion (the arc's
        // middle state explains the symbol better than its anchor, but it lasts two
        // symbols, not forty; the uniform design left free motion near zero here)…
        assert!(free[46..56].iter().all(|&p| p > 0.9), "{:?}", &free[16..56]);
        // …and after it the task starts over at A (B is the task's end).
        assert!(states[60..].iter().all(|&s| s == 0), "{:?}", &states[56..]);
    }

    #[test]
    fn smoothing_moves_a_change_back_to_where_it_happened() {
        // Hindsight places the A → B change no later than the causal filter does.
        let (models, task, obs) = two_state_task();
        let mut causal = ComposedFilter::new(&models, &task);
        let first_b_causal = obs
            .iter()
            .position(|&o| causal.push(&[o]).state == 1)
            .unwrap();
        let mut sm = FixedLag::new(ComposedFilter::new(&models, &task), 3);
        let mut smoothed = vec![None; obs.len()];
        for (k, &o) in obs.iter().enumerate() {
            sm.push(&[o]);
            if k >= 3 {
                smoothed[k - 3] = Some(argmax(sm.lagged(3).unwrap()));
            }
        }
        let first_b_smoothed = smoothed.iter().position(|&s| s == Some(1)).unwrap();
        assert!(
            first_b_smoothed <= first_b_causal,
            "{first_b_smoothed} vs {first_b_causal}"
        );
    }

    #[test]
    fn the_place_cue_tells_one_gesteme_in_two_sub_tasks_apart_by_where_it_is_done() {
        // A then B, both performing gesteme 0 (one state, emits symbol 0): the symbols
        // alone cannot show where A ends. A's demonstrations lie at 0–0.1 m, B's at
        // 0.3–0.4 m (one channel).
        let g = Hmm::new(vec![1.0], vec![vec![1.0]], vec![vec![vec![0.9, 0.1]]]).unwrap();
        let labelled = LabelledRun {
            winners: vec![0; 40],
            states: [vec![0; 20], vec![1; 20]].concat(),
        };
        let trained = TaskHmm::train(
            vec!["A".into(), "B".into()],
            1,
            &[labelled.clone(), labelled],
            TaskInput::Composed,
            &TaskConfig {
                transition_floor: 1e-7,
                ..TaskConfig::default()
            },
        )
        .unwrap();
        let points = |from: f64| (0..=10).map(|i| from + 0.01 * i as f64).collect();
        let placed = TaskHmm {
            place: Some(crate::place::PlaceCue {
                sigma: 0.02,
                floor: 0.05,
                step: 0.01,
            }),
            places: vec![points(0.0), points(0.3)],
            ..trained.clone()
        };
        // The operator does A for 5 symbols (short of its demonstrations' 20) and then
        // B's part: B must be named within 3 symbols of the tool reaching B's place.
        let run = |task: &TaskHmm| {
            let mut f = ComposedFilter::new(&[g.clone()], task);
            (0..20)
                .map(|k| {
                    f.locate(&[if k < 5 {
                        0.02 * k as f64
                    } else {
                        0.3 + 0.005 * k as f64
                    }]);
                    f.push(&[0]).state
                })
                .collect::<Vec<_>>()
        };
        let with = run(&placed);
        assert!(with[..5].iter().all(|&q| q == 0), "{with:?}");
        assert!(with[8..].iter().all(|&q| q == 1), "{with:?}");
        // Without the cue (or without places) the order alone keeps A far longer.
        let without = run(&trained);
        assert!(without[..12].iter().all(|&q| q == 0), "{without:?}");
        let no_places = TaskHmm {
            places: Vec::new(),
            ..placed.clone()
        };
        assert_eq!(run(&no_places), without);
    }
}
