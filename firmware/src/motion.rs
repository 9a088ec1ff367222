//! Motion planning: trapezoidal velocity profiles and the planner's block
//! queue.
//!
//! Every block starts and ends at rest (no junction blending): the rig moves
//! point to point and stops to take a picture, so this costs nothing and keeps
//! the profile exactly analysable.

use crate::profile::{RigProfile, N_AXIS};

/// A velocity profile over a path of `length_mm`: from `entry_mm_per_s`
/// accelerate at `accel_mm_per_s2` to the peak speed, cruise, decelerate to
/// rest exactly at the end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trapezoid {
    /// Speed at the start, mm/s.
    pub entry_mm_per_s: f32,
    /// Peak (cruise) speed actually reached, mm/s.
    pub peak_mm_per_s: f32,
    /// Acceleration and deceleration, mm/s^2.
    pub accel_mm_per_s2: f32,
    /// Path length, mm.
    pub length_mm: f32,
    /// Duration of the acceleration phase, s.
    pub t_accel_s: f32,
    /// Duration of the cruise phase, s.
    pub t_cruise_s: f32,
    /// Duration of the deceleration phase, s.
    pub t_decel_s: f32,
}

impl Trapezoid {
    /// Plan a profile over `length_mm` with entry speed `entry_mm_per_s`
    /// (at most what can still stop in `length_mm`), nominal speed
    /// `nominal_mm_per_s` and acceleration `accel_mm_per_s2`.
    pub fn new(
        length_mm: f32,
        entry_mm_per_s: f32,
        nominal_mm_per_s: f32,
        accel_mm_per_s2: f32,
    ) -> Self {
        let a = accel_mm_per_s2.max(1e-6);
        let l = length_mm.max(0.0);
        // Entry speed that can still stop within the length.
        let v0 = entry_mm_per_s.clamp(0.0, libm::sqrtf(2.0 * a * l));
        let vn = nominal_mm_per_s.max(v0).max(1e-6);
        // Triangle peak: accelerate from v0 and decelerate to 0 within l.
        let v_tri = libm::sqrtf((2.0 * a * l + v0 * v0) / 2.0);
        let vp = vn.min(v_tri).max(v0);
        let d_acc = (vp * vp - v0 * v0) / (2.0 * a);
        let d_dec = vp * vp / (2.0 * a);
        let d_cru = (l - d_acc - d_dec).max(0.0);
        Self {
            entry_mm_per_s: v0,
            peak_mm_per_s: vp,
            accel_mm_per_s2: a,
            length_mm: l,
            t_accel_s: (vp - v0) / a,
            t_cruise_s: if vp > 0.0 { d_cru / vp } else { 0.0 },
            t_decel_s: vp / a,
        }
    }

    /// A pure deceleration from `speed_mm_per_s` to rest (a feed hold).
    pub fn stop_from(speed_mm_per_s: f32, accel_mm_per_s2: f32) -> Self {
        let a = accel_mm_per_s2.max(1e-6);
        let v = speed_mm_per_s.max(0.0);
        Self::new(v * v / (2.0 * a), v, v, a)
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f32 {
        self.t_accel_s + self.t_cruise_s + self.t_decel_s
    }

    /// Distance covered after `t_s` seconds, mm (clamped to `[0, length]`).
    pub fn distance_at(&self, t_s: f32) -> f32 {
        let a = self.accel_mm_per_s2;
        let v0 = self.entry_mm_per_s;
        let vp = self.peak_mm_per_s;
        if t_s <= 0.0 {
            return 0.0;
        }
        let d_acc = (vp * vp - v0 * v0) / (2.0 * a);
        let s = if t_s < self.t_accel_s {
            v0 * t_s + 0.5 * a * t_s * t_s
        } else if t_s < self.t_accel_s + self.t_cruise_s {
            d_acc + vp * (t_s - self.t_accel_s)
        } else if t_s < self.duration_s() {
            let td = self.duration_s() - t_s;
            self.length_mm - 0.5 * a * td * td
        } else {
            self.length_mm
        };
        s.clamp(0.0, self.length_mm)
    }

    /// Speed after `t_s` seconds, mm/s.
    pub fn speed_at(&self, t_s: f32) -> f32 {
        let a = self.accel_mm_per_s2;
        if t_s <= 0.0 {
            self.entry_mm_per_s
        } else if t_s < self.t_accel_s {
            self.entry_mm_per_s + a * t_s
        } else if t_s < self.t_accel_s + self.t_cruise_s {
            self.peak_mm_per_s
        } else if t_s < self.duration_s() {
            a * (self.duration_s() - t_s)
        } else {
            0.0
        }
    }
}

/// One straight move in the planner queue.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Block {
    /// Absolute step counts per axis.
    pub steps: [u32; N_AXIS],
    /// Bit i set: axis i moves towards negative.
    pub dir_negative_mask: u8,
    /// Bresenham event count: the largest of `steps`.
    pub step_event_count: u32,
    /// Euclidean length over all axes, mm.
    pub millimeters: f32,
    /// Nominal speed along the path, mm/s (feed or rapid, limited per axis).
    pub nominal_mm_per_s: f32,
    /// Acceleration along the path, mm/s^2 (limited per axis).
    pub accel_mm_per_s2: f32,
    /// Whether this block is a jog (`$J=`).
    pub jog: bool,
}

impl Block {
    /// Build a block from the planner position to `target_steps`. `feed`
    /// is `None` for a rapid (G0: each axis's max rate). Returns `None` for a
    /// move with no steps.
    pub fn new(
        settings: &RigProfile,
        from_steps: &[i32; N_AXIS],
        target_steps: &[i32; N_AXIS],
        feed_mm_per_min: Option<f32>,
        jog: bool,
    ) -> Option<Self> {
        let mut steps = [0u32; N_AXIS];
        let mut mask = 0u8;
        let mut delta_mm = [0f32; N_AXIS];
        let mut sum2 = 0f32;
        for i in 0..N_AXIS {
            let d = target_steps[i] as i64 - from_steps[i] as i64;
            steps[i] = d.unsigned_abs() as u32;
            if d < 0 {
                mask |= 1 << i;
            }
            delta_mm[i] = d as f32 / settings.axes[i].steps_per_mm;
            sum2 += delta_mm[i] * delta_mm[i];
        }
        let step_event_count = *steps.iter().max().unwrap_or(&0);
        if step_event_count == 0 {
            return None;
        }
        let mm = libm::sqrtf(sum2);
        // Limit speed and acceleration so that no axis exceeds its own.
        let mut v_max = f32::INFINITY;
        let mut a_max = f32::INFINITY;
        for i in 0..N_AXIS {
            if delta_mm[i] != 0.0 {
                let unit = libm::fabsf(delta_mm[i]) / mm;
                v_max = v_max.min(settings.axes[i].max_rate_mm_per_min / 60.0 / unit);
                a_max = a_max.min(settings.axes[i].accel_mm_per_s2 / unit);
            }
        }
        let nominal = match feed_mm_per_min {
            Some(f) => (f / 60.0).min(v_max),
            None => v_max,
        };
        Some(Self {
            steps,
            dir_negative_mask: mask,
            step_event_count,
            millimeters: mm,
            nominal_mm_per_s: nominal,
            accel_mm_per_s2: a_max,
            jog,
        })
    }
}

/// Planner capacity, blocks (GRBL's 16; one is kept free, so `$I` reports 15).
pub const PLANNER_BLOCKS: usize = 16;

/// A FIFO of planned blocks.
#[derive(Debug, Clone)]
pub struct Planner {
    blocks: [Option<Block>; PLANNER_BLOCKS],
    head: usize,
    len: usize,
}

impl Default for Planner {
    fn default() -> Self {
        Self {
            blocks: [None; PLANNER_BLOCKS],
            head: 0,
            len: 0,
        }
    }
}

impl Planner {
    /// Blocks queued (including the one executing).
    pub fn len(&self) -> usize {
        self.len
    }
    /// Whether no block is queued.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Free slots as GRBL reports them (`Bf:` first field).
    pub fn available(&self) -> usize {
        PLANNER_BLOCKS - 1 - self.len
    }
    /// Whether another block can be queued.
    pub fn is_full(&self) -> bool {
        self.available() == 0
    }
    /// Queue a block; `false` when full.
    pub fn push(&mut self, b: Block) -> bool {
        if self.is_full() {
            return false;
        }
        self.blocks[(self.head + self.len) % PLANNER_BLOCKS] = Some(b);
        self.len += 1;
        true
    }
    /// The oldest block.
    pub fn front(&self) -> Option<&Block> {
        if self.len == 0 {
            None
        } else {
            self.blocks[self.head].as_ref()
        }
    }
    /// Remove the oldest block.
    pub fn pop(&mut self) -> Option<Block> {
        if self.len == 0 {
            return None;
        }
        let b = self.blocks[self.head].take();
        self.head = (self.head + 1) % PLANNER_BLOCKS;
        self.len -= 1;
        b
    }
    /// Remove all blocks.
    pub fn clear(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::DEFAULT_PROFILE;

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn trapezoid_with_cruise_matches_closed_form() {
        // 100 mm at 50 mm/s, 200 mm/s^2: accel 0.25 s over 6.25 mm, decel the same,
        // cruise 87.5 mm / 50 = 1.75 s, total 2.25 s.
        let t = Trapezoid::new(100.0, 0.0, 50.0, 200.0);
        assert!(close(t.t_accel_s, 0.25, 1e-6));
        assert!(close(t.t_cruise_s, 1.75, 1e-5));
        assert!(close(t.duration_s(), 2.25, 1e-5));
        assert!(close(t.distance_at(0.25), 6.25, 1e-4));
        assert!(close(t.distance_at(0.1), 0.5 * 200.0 * 0.01, 1e-5));
        assert!(close(t.distance_at(1.0), 6.25 + 50.0 * 0.75, 1e-4));
        assert!(close(
            t.distance_at(2.25 - 0.1),
            100.0 - 0.5 * 200.0 * 0.01,
            1e-4
        ));
        assert_eq!(t.distance_at(3.0), 100.0);
        assert!(close(t.speed_at(1.0), 50.0, 1e-6));
        assert!(close(t.speed_at(2.2), 200.0 * 0.05, 1e-3));
    }

    #[test]
    fn short_move_is_a_triangle() {
        // 4 mm at 200 mm/s^2 never reaches 50 mm/s: peak sqrt(a L) = sqrt(800).
        let t = Trapezoid::new(4.0, 0.0, 50.0, 200.0);
        let vp = 800f32.sqrt();
        assert!(close(t.peak_mm_per_s, vp, 1e-4));
        assert_eq!(t.t_cruise_s, 0.0);
        assert!(close(t.duration_s(), 2.0 * vp / 200.0, 1e-5));
        assert!(close(t.distance_at(vp / 200.0), 2.0, 1e-4));
    }

    #[test]
    fn stop_profile_decelerates_over_v2_over_2a() {
        let t = Trapezoid::stop_from(40.0, 200.0);
        assert!(close(t.length_mm, 4.0, 1e-5));
        assert!(close(t.duration_s(), 0.2, 1e-6));
        assert!(close(
            t.distance_at(0.1),
            40.0 * 0.1 - 0.5 * 200.0 * 0.01,
            1e-4
        ));
    }

    #[test]
    fn block_limits_speed_and_accel_per_axis() {
        let p = DEFAULT_PROFILE;
        let from = [0; N_AXIS];
        // 10 mm X, 10 mm A: unit vector components 1/sqrt(2).
        let to = [800, 0, 0, 800, 0];
        let b = Block::new(&p, &from, &to, Some(6000.0), false).unwrap();
        assert_eq!(b.step_event_count, 800);
        assert!(close(b.millimeters, 200f32.sqrt(), 1e-4));
        // Each axis may do 50 mm/s, so the path may do 50*sqrt(2).
        assert!(close(b.nominal_mm_per_s, 50.0 * 2f32.sqrt(), 1e-3));
        assert!(close(b.accel_mm_per_s2, 200.0 * 2f32.sqrt(), 1e-2));
        assert_eq!(b.dir_negative_mask, 0);
        let back = Block::new(&p, &to, &from, None, false).unwrap();
        assert_eq!(back.dir_negative_mask, 0b01001);
        assert!(Block::new(&p, &from, &from, None, false).is_none());
    }

    #[test]
    fn planner_keeps_one_slot_free() {
        let p = DEFAULT_PROFILE;
        let b = Block::new(&p, &[0; N_AXIS], &[1, 0, 0, 0, 0], None, false).unwrap();
        let mut q = Planner::default();
        for _ in 0..15 {
            assert!(q.push(b));
        }
        assert!(q.is_full() && !q.push(b));
        assert_eq!(q.available(), 0);
        q.pop();
        assert_eq!(q.available(), 1);
    }
}
