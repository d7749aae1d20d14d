//! A CDR writer for the ROS 2 messages the bridge publishes (XCDR1, little endian: what
//! ROS 2's DDS middlewares and the Zenoh–ROS 2 DDS bridge put on the wire).
//!
//! A serialised message is the 4-byte encapsulation header `00 01 00 00` (CDR_LE, no
//! options) followed by the fields in IDL order. Each primitive is aligned to its own size
//! (8 for `float64`), counted from the first byte *after* the header; a `string` is a
//! `uint32` length that counts the terminating NUL, the bytes and the NUL; a sequence is a
//! `uint32` element count and the elements. Structs add no padding of their own.
//!
//! The writer appends to a buffer it keeps, so a bridge that reuses one writer per channel
//! allocates only while the buffer first grows.

/// The CDR little-endian encapsulation header (representation identifier CDR_LE, options 0).
pub const ENCAPSULATION_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Appends CDR little-endian fields to a reusable buffer.
#[derive(Debug, Default)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    /// Starts a new message: clears the buffer and writes the encapsulation header.
    pub fn begin(&mut self) -> &mut Self {
        self.buf.clear();
        self.buf.extend_from_slice(&ENCAPSULATION_LE);
        self
    }

    /// The message so far (header included).
    pub fn bytes(&self) -> &[u8] {
        &self.buf
    }

    fn align(&mut self, n: usize) {
        // Alignment is relative to the end of the encapsulation header.
        let offset = self.buf.len() - ENCAPSULATION_LE.len();
        let pad = (n - offset % n) % n;
        self.buf.extend(std::iter::repeat_n(0u8, pad));
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `string` (length with the NUL, bytes, NUL).
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// A `sequence<float64>`.
    pub fn f64_seq(&mut self, v: &[f64]) -> &mut Self {
        self.u32(v.len() as u32);
        for x in v {
            self.f64(*x);
        }
        self
    }

    /// A `sequence<string>`.
    pub fn string_seq<S: AsRef<str>>(&mut self, v: &[S]) -> &mut Self {
        self.u32(v.len() as u32);
        for s in v {
            self.string(s.as_ref());
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_header() {
        let mut w = CdrWriter::default();
        w.begin().string("a").f64(1.0);
        // header, len 2, 'a', NUL, then padding to offset 8 from the header's end.
        let b = w.bytes();
        assert_eq!(&b[..4], &ENCAPSULATION_LE);
        assert_eq!(&b[4..8], &2u32.to_le_bytes());
        assert_eq!(&b[8..10], b"a\0");
        assert_eq!(&b[10..12], &[0, 0]);
        assert_eq!(&b[12..20], &1.0f64.to_le_bytes());
        assert_eq!(b.len(), 20);
    }

    #[test]
    fn begin_starts_afresh() {
        let mut w = CdrWriter::default();
        w.begin().u32(7);
        w.begin().i32(-1);
        assert_eq!(w.bytes(), &[0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff]);
    }
}
