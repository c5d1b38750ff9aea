//! CDR (XCDR1) encoding: 4-byte encapsulation header (`00 00` big endian,
//! `00 01` little endian, then two option bytes), primitives aligned to
//! their size relative to the first byte after the header, strings as a
//! `u32` length including the NUL terminator, sequences as a `u32` count.

use super::Ros2Error;

/// A bounds-checked CDR reader. Never panics, never allocates more than the
/// input's size.
#[derive(Clone, Debug)]
pub struct CdrReader<'a> {
    body: &'a [u8],
    pos: usize,
    little: bool,
}

impl<'a> CdrReader<'a> {
    /// Reads the encapsulation header.
    pub fn new(bytes: &'a [u8]) -> Result<Self, Ros2Error> {
        if bytes.len() < 4 || bytes[0] != 0 || bytes[1] > 1 {
            return Err(Ros2Error::BadEncapsulation(
                bytes[..bytes.len().min(4)].to_vec(),
            ));
        }
        Ok(CdrReader {
            body: &bytes[4..],
            pos: 0,
            little: bytes[1] == 1,
        })
    }

    /// Bytes left after the current position.
    pub fn remaining(&self) -> usize {
        self.body.len().saturating_sub(self.pos)
    }

    /// Fails unless every byte was consumed (up to 3 bytes of final padding allowed).
    pub fn finish(&self) -> Result<(), Ros2Error> {
        match self.remaining() {
            0..=3 => Ok(()),
            n => Err(Ros2Error::Trailing(n)),
        }
    }

    fn take(&mut self, n: u64, align: usize, field: &'static str) -> Result<&'a [u8], Ros2Error> {
        let start = self.pos.div_ceil(align) * align;
        let left = self.body.len().saturating_sub(start);
        if start > self.body.len() || n > left as u64 {
            return Err(Ros2Error::Truncated {
                field,
                at: start,
                need: n,
                left,
            });
        }
        let n = n as usize;
        self.pos = start + n;
        Ok(&self.body[start..start + n])
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], Ros2Error> {
        let s = self.take(N as u64, N, field)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if !self.little {
            a.reverse();
        }
        Ok(a)
    }

    /// A `uint8` / `octet`.
    pub fn u8(&mut self, field: &'static str) -> Result<u8, Ros2Error> {
        Ok(self.take(1, 1, field)?[0])
    }

    /// A `bool`.
    pub fn bool(&mut self, field: &'static str) -> Result<bool, Ros2Error> {
        Ok(self.u8(field)? != 0)
    }

    /// A `uint32`.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, Ros2Error> {
        Ok(u32::from_le_bytes(self.array::<4>(field)?))
    }

    /// An `int32`.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, Ros2Error> {
        Ok(i32::from_le_bytes(self.array::<4>(field)?))
    }

    /// A `float64`.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, Ros2Error> {
        Ok(f64::from_le_bytes(self.array::<8>(field)?))
    }

    /// A `string`.
    pub fn string(&mut self, field: &'static str) -> Result<String, Ros2Error> {
        let n = self.u32(field)?;
        if n == 0 {
            return Err(Ros2Error::BadString {
                field,
                reason: "zero length (no NUL terminator)",
            });
        }
        let s = self.take(n as u64, 1, field)?;
        let (text, nul) = s.split_at(s.len() - 1);
        if nul != [0] {
            return Err(Ros2Error::BadString {
                field,
                reason: "missing NUL terminator",
            });
        }
        std::str::from_utf8(text)
            .map(str::to_owned)
            .map_err(|_| Ros2Error::BadString {
                field,
                reason: "not UTF-8",
            })
    }

    /// A `sequence<uint8>`.
    pub fn bytes(&mut self, field: &'static str) -> Result<Vec<u8>, Ros2Error> {
        let n = self.u32(field)?;
        Ok(self.take(n as u64, 1, field)?.to_vec())
    }

    /// A `sequence<double>`.
    pub fn f64_seq(&mut self, field: &'static str) -> Result<Vec<f64>, Ros2Error> {
        let n = self.u32(field)? as u64;
        // Bound the count by the bytes left before allocating.
        let start = self.pos.div_ceil(8) * 8;
        let left = self.body.len().saturating_sub(start) as u64;
        if n * 8 > left {
            return Err(Ros2Error::Truncated {
                field,
                at: start,
                need: n * 8,
                left: left as usize,
            });
        }
        (0..n).map(|_| self.f64(field)).collect()
    }

    /// A `double[N]`.
    pub fn f64_array<const N: usize>(
        &mut self,
        field: &'static str,
    ) -> Result<[f64; N], Ros2Error> {
        let mut a = [0.0; N];
        for v in &mut a {
            *v = self.f64(field)?;
        }
        Ok(a)
    }
}

/// A CDR writer (little or big endian).
#[derive(Clone, Debug)]
pub struct CdrWriter {
    buf: Vec<u8>,
    little: bool,
}

impl CdrWriter {
    /// A writer; `little` selects the `00 01` encapsulation.
    pub fn new(little: bool) -> Self {
        CdrWriter {
            buf: vec![0, if little { 1 } else { 0 }, 0, 0],
            little,
        }
    }

    fn align(&mut self, n: usize) {
        while (self.buf.len() - 4) % n != 0 {
            self.buf.push(0);
        }
    }

    fn put<const N: usize>(&mut self, mut le: [u8; N]) {
        self.align(N);
        if !self.little {
            le.reverse();
        }
        self.buf.extend_from_slice(&le);
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `bool`.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.put(v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.put(v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.put(v.to_le_bytes());
    }

    /// A `string`.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A `sequence<uint8>`.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }

    /// A `sequence<double>`.
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.f64(x);
        }
    }

    /// The encoded message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}
