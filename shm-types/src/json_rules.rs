//! The JSON rules of the messages' `serde` form (feature `serde`), field by field through
//! `#[serde(with = ...)]`; docs/RECORDING.md states them for readers:
//!
//! - floats are written as they are (serde_json's `float_roundtrip` reads them back
//!   bit-identical); JSON has no NaN or ∞, so a non-finite float is written as `null` and
//!   read back as NaN ([`nullable`], [`nullable_array`]);
//! - no integer beyond 2⁵³ is written as a JSON number (JavaScript readers such as Foxglove
//!   would round it): an unsigned field above 2⁵³ — a `CLOCK_MONOTONIC` stamp after 104
//!   days of uptime, a session id — is a decimal string ([`safe_u64`]);
//! - a sequence number's "none" (`u64::MAX`) is `null` ([`none_sequence`]).

/// `f64` that reads `null` as NaN (serde_json writes a non-finite float as `null`).
pub mod nullable {
    use serde::{Deserialize, Deserializer, Serializer};
    /// Writes the float as it is.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(*v)
    }
    /// Reads a float, `null` as NaN.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// `u64` written as a JSON number up to 2⁵³ (exact in every JSON reader) and as a decimal
/// string above; both forms are read back.
pub mod safe_u64 {
    use serde::{de::Error, Deserialize, Deserializer, Serializer};
    /// The largest integer a JSON reader with IEEE doubles holds exactly.
    pub const MAX_EXACT: u64 = 1 << 53;
    /// Writes a number up to [`MAX_EXACT`], a decimal string above.
    pub fn serialize<S: Serializer>(v: &u64, s: S) -> Result<S::Ok, S::Error> {
        if *v <= MAX_EXACT {
            s.serialize_u64(*v)
        } else {
            s.collect_str(v)
        }
    }
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Either {
        Number(u64),
        Text(String),
    }
    /// Reads a number or a decimal string.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        match Either::deserialize(d)? {
            Either::Number(v) => Ok(v),
            Either::Text(t) => t
                .parse()
                .map_err(|_| D::Error::custom(format!("{t:?} is not a u64"))),
        }
    }
}

/// A sequence number whose "none" (`u64::MAX`) is written as `null`.
pub mod none_sequence {
    use serde::{Deserialize, Deserializer, Serializer};
    /// Writes `null` for `u64::MAX`, else as [`super::safe_u64`].
    pub fn serialize<S: Serializer>(v: &u64, s: S) -> Result<S::Ok, S::Error> {
        if *v == u64::MAX {
            s.serialize_none()
        } else {
            super::safe_u64::serialize(v, s)
        }
    }
    /// Reads `null` as `u64::MAX`, else as [`super::safe_u64`].
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        #[derive(Deserialize)]
        struct Wrap(#[serde(with = "super::safe_u64")] u64);
        Ok(Option::<Wrap>::deserialize(d)?.map_or(u64::MAX, |w| w.0))
    }
}

/// `[f64; N]` that reads `null` entries as NaN (and works for any `N`, beyond serde's 32).
pub mod nullable_array {
    use serde::ser::SerializeTuple;
    use serde::{de::Error, Deserialize, Deserializer, Serializer};
    /// Writes the floats as a JSON array.
    pub fn serialize<S: Serializer, const N: usize>(v: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for x in v {
            t.serialize_element(x)?;
        }
        t.end()
    }
    /// Reads exactly `N` floats, `null` as NaN.
    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[f64; N], D::Error> {
        let v = Vec::<Option<f64>>::deserialize(d)?;
        if v.len() != N {
            return Err(D::Error::invalid_length(
                v.len(),
                &"the field's fixed length",
            ));
        }
        let mut out = [0.0; N];
        for (o, x) in out.iter_mut().zip(v) {
            *o = x.unwrap_or(f64::NAN);
        }
        Ok(out)
    }
}
