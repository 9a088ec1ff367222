//! Fixed-size byte queues and GRBL-style number printing (no allocation).

/// A byte FIFO of fixed capacity `N`.
#[derive(Debug, Clone)]
pub struct ByteQueue<const N: usize> {
    buf: [u8; N],
    head: usize,
    len: usize,
}

impl<const N: usize> Default for ByteQueue<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> ByteQueue<N> {
    /// An empty queue.
    pub const fn new() -> Self {
        Self {
            buf: [0; N],
            head: 0,
            len: 0,
        }
    }
    /// Bytes queued.
    pub fn len(&self) -> usize {
        self.len
    }
    /// Whether nothing is queued.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Free space, bytes.
    pub fn free(&self) -> usize {
        N - self.len
    }
    /// Append one byte; `false` (byte dropped) when full.
    pub fn push(&mut self, b: u8) -> bool {
        if self.len == N {
            return false;
        }
        self.buf[(self.head + self.len) % N] = b;
        self.len += 1;
        true
    }
    /// Take the oldest byte.
    pub fn pop(&mut self) -> Option<u8> {
        if self.len == 0 {
            return None;
        }
        let b = self.buf[self.head];
        self.head = (self.head + 1) % N;
        self.len -= 1;
        Some(b)
    }
    /// Drop everything.
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }
}

impl<const N: usize> core::fmt::Write for ByteQueue<N> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for &b in s.as_bytes() {
            if !self.push(b) {
                return Err(core::fmt::Error);
            }
        }
        Ok(())
    }
}

/// Write `x` with `decimals` fractional digits the way GRBL's `printFloat`
/// does: round half away from zero, a `-` whenever `x < 0` (also when the
/// rounded value is zero).
pub fn write_fixed<W: core::fmt::Write>(w: &mut W, x: f32, decimals: u32) -> core::fmt::Result {
    let neg = x < 0.0;
    let scale = libm::powf(10.0, decimals as f32);
    let scaled = libm::roundf(libm::fabsf(x) * scale) as u64;
    let p = 10u64.pow(decimals);
    if neg {
        w.write_str("-")?;
    }
    if decimals == 0 {
        write!(w, "{}", scaled)
    } else {
        write!(
            w,
            "{}.{:0width$}",
            scaled / p,
            scaled % p,
            width = decimals as usize
        )
    }
}

/// Format into a fixed byte buffer (for tests and small messages).
#[derive(Debug)]
pub struct FixedString<const N: usize> {
    buf: [u8; N],
    len: usize,
}

impl<const N: usize> Default for FixedString<N> {
    fn default() -> Self {
        Self {
            buf: [0; N],
            len: 0,
        }
    }
}

impl<const N: usize> FixedString<N> {
    /// The text written so far.
    pub fn as_str(&self) -> &str {
        core::str::from_utf8(&self.buf[..self.len]).unwrap_or("")
    }
}

impl<const N: usize> core::fmt::Write for FixedString<N> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let b = s.as_bytes();
        if self.len + b.len() > N {
            return Err(core::fmt::Error);
        }
        self.buf[self.len..self.len + b.len()].copy_from_slice(b);
        self.len += b.len();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::fmt::Write;

    fn f(x: f32, d: u32) -> std::string::String {
        let mut s = FixedString::<32>::default();
        write_fixed(&mut s, x, d).unwrap();
        s.as_str().into()
    }

    #[test]
    fn fixed_point_like_grbl() {
        assert_eq!(f(0.0, 3), "0.000");
        assert_eq!(f(-2.0, 3), "-2.000");
        assert_eq!(f(12.3456, 3), "12.346");
        assert_eq!(f(-0.0001, 3), "-0.000");
        assert_eq!(f(599.5, 0), "600");
        assert_eq!(f(80.0, 3), "80.000");
    }

    #[test]
    fn queue_is_fifo_and_bounded() {
        let mut q = ByteQueue::<3>::new();
        assert!(q.push(1) && q.push(2) && q.push(3));
        assert!(!q.push(4));
        assert_eq!(q.pop(), Some(1));
        assert!(q.push(5));
        assert_eq!(
            (q.pop(), q.pop(), q.pop(), q.pop()),
            (Some(2), Some(3), Some(5), None)
        );
        assert!(write!(q, "abcd").is_err());
    }
}
