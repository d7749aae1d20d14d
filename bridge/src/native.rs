//! The loop's own messages between two bridges: the `#[repr(C)]` bytes as they lie in
//! shared memory, on keys that carry the contract version.
//!
//! `<ns>/teleop/v<contract>/state`, `…/command`, `…/intent`, `…/truth`: the payload is
//! exactly one message ([`PlantStateMsg`] 408 B, [`CommandMsg`] 120 B, [`IntentMsg`] 528 B,
//! [`GroundTruthMsg`] 192 B in contract v3), the layout docs/DRIVER.md pins, in the hosts' byte order (both little endian:
//! x86-64, AArch64). A bridge of another contract version uses other keys and never sees
//! these samples; a sample of the wrong size is counted as malformed and dropped. Every
//! field of these messages is an integer or a float, so any bytes of the right size are a
//! message: whether its numbers make sense is judged by the loop's own checks (the
//! controller refuses non-finite or out-of-range intents, the plant non-finite commands),
//! exactly as for a local publisher.

use shm_types::messages::{CommandMsg, GroundTruthMsg, IntentMsg, PlantStateMsg, CONTRACT_VERSION};

/// A loop message that travels as its raw bytes.
pub trait Native: Copy + Default + 'static {
    /// Its channel's name (`state`, `command`, `intent`, `truth`).
    const CHANNEL: &'static str;

    /// Its bytes (the `repr(C)` layout).
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: the messages are repr(C), made of integers and floats with explicit
        // padding fields, so every byte is initialised; the slice lives as long as `self`.
        unsafe {
            std::slice::from_raw_parts(
                (self as *const Self).cast::<u8>(),
                std::mem::size_of::<Self>(),
            )
        }
    }

    /// The message in `bytes`, or None when the size is not the message's.
    fn from_bytes(bytes: &[u8]) -> Option<Self> {
        (bytes.len() == std::mem::size_of::<Self>()).then(|| {
            // SAFETY: the size matches and every bit pattern is a valid value of each
            // field (integers and floats only); read_unaligned needs no alignment.
            unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<Self>()) }
        })
    }
}

impl Native for PlantStateMsg {
    const CHANNEL: &'static str = "state";
}
impl Native for CommandMsg {
    const CHANNEL: &'static str = "command";
}
impl Native for IntentMsg {
    const CHANNEL: &'static str = "intent";
}
impl Native for GroundTruthMsg {
    const CHANNEL: &'static str = "truth";
}

/// The native key of `channel` under namespace `ns`: `<ns>/teleop/v<contract>/<channel>`.
pub fn key(ns: &str, channel: &str) -> String {
    format!("{ns}/teleop/v{CONTRACT_VERSION}/{channel}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_round_trip_and_a_wrong_size_is_refused() {
        let mut i = IntentMsg {
            sequence: 77,
            state_count: 3,
            ..Default::default()
        };
        i.state_probs[2] = 0.5;
        let b = i.as_bytes().to_vec();
        assert_eq!(b.len(), 528);
        assert_eq!(IntentMsg::from_bytes(&b), Some(i));
        assert_eq!(IntentMsg::from_bytes(&b[1..]), None);
        assert_eq!(PlantStateMsg::from_bytes(&b), None);
        assert_eq!(key("teleop/x", "intent"), "teleop/x/teleop/v3/intent");
        let t = GroundTruthMsg {
            sequence: 9,
            sub_task: -1,
            ..Default::default()
        };
        assert_eq!(t.as_bytes().len(), 192);
        assert_eq!(GroundTruthMsg::from_bytes(t.as_bytes()), Some(t));
        assert_eq!(GroundTruthMsg::from_bytes(&b), None);
    }
}
