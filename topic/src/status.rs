//! The one-line status of a running loop, once a second: what `controller demo --clock
//! realtime` prints while it runs (read-only, like the topic tools).

use crate::{RateWindow, Stamped};
use shm_types::messages::{state_flags, CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::services::{ChannelError, LoopNode, Reader, ServiceNames};

/// Attached to the three channels of one run; drains them and summarises each window.
pub struct LoopStatus {
    states: Reader<PlantStateMsg>,
    commands: Reader<CommandMsg>,
    intents: Reader<IntentMsg>,
    state_names: Vec<String>,
    /// Recent states' (sequence, publish_ns, period_ns), for the commands' deadlines.
    recent: [(u64, u64, u64); 64],
    rates: RateWindow,
    last_state: Option<PlantStateMsg>,
    last_intent: Option<IntentMsg>,
    last_command: Option<CommandMsg>,
    late: u64,
    answered: u64,
    watchdog: bool,
}

impl LoopStatus {
    /// Attaches to run `names`' channels (they must exist: the loop is running).
    pub fn attach(
        node: &LoopNode,
        names: &ServiceNames,
        state_names: Vec<String>,
    ) -> Result<LoopStatus, ChannelError> {
        Ok(LoopStatus {
            states: Reader::attach(node, &names.state)?,
            commands: Reader::attach(node, &names.command)?,
            intents: Reader::attach(node, &names.intent)?,
            state_names,
            recent: [(u64::MAX, 0, 0); 64],
            rates: RateWindow::default(),
            last_state: None,
            last_intent: None,
            last_command: None,
            late: 0,
            answered: 0,
            watchdog: false,
        })
    }

    /// Takes every buffered message (call it more often than the buffers fill: every
    /// 250 µs keeps up with 8 kHz).
    pub fn poll(&mut self) -> Result<(), ChannelError> {
        while let Some(s) = self.states.receive()? {
            self.rates.push(s.stamp());
            let period_ns = if s.period.is_finite() && s.period > 0.0 {
                (s.period * 1e9) as u64
            } else {
                0
            };
            self.recent[(s.sequence % 64) as usize] = (s.sequence, s.publish_ns, period_ns);
            self.watchdog |= s.flags & state_flags::WATCHDOG_HALT != 0;
            self.last_state = Some(s);
        }
        while let Some(c) = self.commands.receive()? {
            let (seq, published, period) = self.recent[(c.sequence % 64) as usize];
            // The plant's rule: a command is due one period after its state was published.
            if seq == c.sequence && period > 0 {
                self.answered += 1;
                if c.send_ns > published + period {
                    self.late += 1;
                }
            }
            self.last_command = Some(c);
        }
        while let Some(i) = self.intents.receive()? {
            self.last_intent = Some(i);
        }
        Ok(())
    }

    /// The window's line, then a new window.
    pub fn line(&mut self) -> String {
        let mut out = String::new();
        match &self.last_state {
            Some(s) => out.push_str(&format!("t {:7.2} s  tick {:>8}", s.time, s.sequence)),
            None => out.push_str("no state yet"),
        }
        if let Some(r) = self.rates.report() {
            out.push_str(&format!("  {:6.0} Hz", r.rate_hz));
        }
        out.push_str(&format!("  late commands {}/{}", self.late, self.answered));
        match &self.last_intent {
            Some(i) => {
                let k = i.most_probable as usize;
                let name = self
                    .state_names
                    .get(k)
                    .cloned()
                    .unwrap_or_else(|| format!("state {k}"));
                let p = i.state_probs.get(k).copied().unwrap_or(f64::NAN);
                out.push_str(&format!("  {name} p {p:.2}"));
            }
            _ => out.push_str("  no estimate yet"),
        }
        if let Some(c) = &self.last_command {
            out.push_str(&format!("  fixture weight {:.2}", c.fixture_weight));
        }
        if self.watchdog {
            out.push_str("  WATCHDOG HALT");
        }
        self.rates.next_window();
        self.late = 0;
        self.answered = 0;
        self.watchdog = false;
        out
    }
}
