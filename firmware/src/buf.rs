//! Fixed-size byte queues (on `heapless::Deque`) and GRBL-style number
//! printing (no allocation).

/// A byte FIFO of fixed capacity `N`: a [`heapless::Deque`] that drops what
/// does not fit and can be written to with `write!`.
#[derive(Debug, Clone)]
pub struct ByteQueue<const N: usize> {
    q: heapless::Deque<u8, N>,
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
            q: heapless::Deque::new(),
        }
    }
    /// Bytes queued.
    pub fn len(&self) -> usize {
        self.q.len()
    }
    /// Whether nothing is queued.
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }
    /// Free space, bytes.
    pub fn free(&self) -> usize {
        N - self.q.len()
    }
    /// Append one byte; `false` (byte dropped) when full.
    pub fn push(&mut self, b: u8) -> bool {
        self.q.push_back(b).is_ok()
    }
    /// Take the oldest byte.
    pub fn pop(&mut self) -> Option<u8> {
        self.q.pop_front()
    }
    /// Drop everything.
    pub fn clear(&mut self) {
        self.q.clear();
    }
}

/// Writes byte by byte: what fits is queued, the rest dropped, and the
/// write fails.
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

#[cfg(test)]
mod tests {
    use super::*;
    use core::fmt::Write;

    fn f(x: f32, d: u32) -> std::string::String {
        let mut s = heapless::String::<32>::new();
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
        // what fitted stays, in order
        assert_eq!((q.len(), q.free()), (3, 0));
        assert_eq!(
            (q.pop(), q.pop(), q.pop()),
            (Some(b'a'), Some(b'b'), Some(b'c'))
        );
        assert!(q.is_empty());
    }

    #[test]
    fn the_queue_wraps_around_its_end_many_times() {
        let mut q = ByteQueue::<5>::new();
        let mut next_in = 0u8;
        let mut next_out = 0u8;
        for round in 0..100usize {
            for _ in 0..(round % 3 + 1) {
                assert!(q.push(next_in));
                next_in = next_in.wrapping_add(1);
            }
            while q.len() > round % 3 {
                assert_eq!(q.pop(), Some(next_out));
                next_out = next_out.wrapping_add(1);
            }
        }
        q.clear();
        assert_eq!((q.len(), q.free(), q.pop()), (0, 5, None));
    }
}
