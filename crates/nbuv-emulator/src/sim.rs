//! Simulated rig hardware behind the embedded-hal traits (std): stepper
//! carriages on rails with a limit switch at each end, and the LED's PWM.
//! Shared through atomics so another thread can watch the carriages.
//!
//! Rail geometry per axis: the rail coordinate `u` runs from the min-end
//! switch (pressed at `u <= 0`) to the max-end switch (pressed at
//! `u >= max_travel + margin`). After homing towards positive (`$23` bit
//! clear) machine position `0` is the max switch's trigger point and
//! `-max_travel` lies `margin` clear of the min switch; homing towards
//! negative mirrors this.

use core::convert::Infallible;
use core::sync::atomic::{AtomicBool, AtomicI64, AtomicU32, Ordering};
use std::sync::Arc;

use nbuv_firmware::machine::Pins;
use nbuv_firmware::profile::{RigProfile, N_AXIS};

/// Margin between the end of travel opposite the home switch and that
/// end's limit switch, mm.
pub const RAIL_MARGIN_MM: f64 = 1.0;

/// PWM resolution of the simulated LED channel.
pub const LED_MAX_DUTY: u16 = 10_000;

/// One simulated carriage.
#[derive(Debug)]
pub struct SimAxis {
    /// Carriage position on the rail, steps from the min switch.
    pub rail_steps: AtomicI64,
    /// Direction pin level (high = towards negative).
    pub dir_high: AtomicBool,
    /// Step pin level.
    pub step_high: AtomicBool,
    /// Steps issued, total (both directions).
    pub steps_total: AtomicI64,
    /// Force the limit input pressed (fault injection).
    pub forced_limit: AtomicBool,
    /// Max-end switch position, steps.
    pub max_switch_steps: i64,
    /// Steps per mm (to convert for reports).
    pub steps_per_mm: f64,
}

/// The simulated rig: five carriages and the LED.
#[derive(Debug)]
pub struct SimRig {
    /// Carriages X Y Z A B.
    pub axes: [SimAxis; N_AXIS],
    /// LED duty, raw (0..=`LED_MAX_DUTY`).
    pub led_raw: AtomicU32,
}

impl SimRig {
    /// Rails sized from `profile` with every carriage in the middle.
    pub fn new(profile: &RigProfile) -> Arc<Self> {
        let axes = core::array::from_fn(|i| {
            let a = &profile.axes[i];
            let spm = a.steps_per_mm as f64;
            let max_sw = ((a.max_travel_mm as f64 + RAIL_MARGIN_MM) * spm).round() as i64;
            SimAxis {
                rail_steps: AtomicI64::new(max_sw / 2),
                dir_high: AtomicBool::new(false),
                step_high: AtomicBool::new(false),
                steps_total: AtomicI64::new(0),
                forced_limit: AtomicBool::new(false),
                max_switch_steps: max_sw,
                steps_per_mm: spm,
            }
        });
        Arc::new(Self {
            axes,
            led_raw: AtomicU32::new(0),
        })
    }

    /// Carriage position on the rail, mm from the min switch.
    pub fn rail_mm(&self, axis: usize) -> f64 {
        let a = &self.axes[axis];
        a.rail_steps.load(Ordering::Relaxed) as f64 / a.steps_per_mm
    }

    /// Put a carriage at `rail_mm` (mm from the min switch).
    pub fn place(&self, axis: usize, rail_mm: f64) {
        let a = &self.axes[axis];
        a.rail_steps
            .store((rail_mm * a.steps_per_mm).round() as i64, Ordering::Relaxed);
    }

    /// Whether the axis' limit switch is pressed (either end, or forced).
    pub fn switch_pressed(&self, axis: usize) -> bool {
        let a = &self.axes[axis];
        let u = a.rail_steps.load(Ordering::Relaxed);
        u <= 0 || u >= a.max_switch_steps || a.forced_limit.load(Ordering::Relaxed)
    }

    /// LED duty, 0..1.
    pub fn led_duty(&self) -> f64 {
        self.led_raw.load(Ordering::Relaxed) as f64 / LED_MAX_DUTY as f64
    }

    /// Pins for the firmware, bound to this rig.
    pub fn pins(self: &Arc<Self>) -> Pins<SimStepPin, SimDirPin, SimLimitPin, SimLed> {
        Pins {
            step: core::array::from_fn(|axis| SimStepPin {
                rig: self.clone(),
                axis,
            }),
            dir: core::array::from_fn(|axis| SimDirPin {
                rig: self.clone(),
                axis,
            }),
            limit: core::array::from_fn(|axis| SimLimitPin {
                rig: self.clone(),
                axis,
            }),
            led: SimLed { rig: self.clone() },
        }
    }
}

/// Step output: a rising edge moves the carriage one step.
#[derive(Debug)]
pub struct SimStepPin {
    rig: Arc<SimRig>,
    axis: usize,
}
/// Direction output.
#[derive(Debug)]
pub struct SimDirPin {
    rig: Arc<SimRig>,
    axis: usize,
}
/// Limit input: low while the switch is pressed.
#[derive(Debug)]
pub struct SimLimitPin {
    rig: Arc<SimRig>,
    axis: usize,
}
/// LED PWM channel.
#[derive(Debug)]
pub struct SimLed {
    rig: Arc<SimRig>,
}

impl embedded_hal::digital::ErrorType for SimStepPin {
    type Error = Infallible;
}
impl embedded_hal::digital::OutputPin for SimStepPin {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.rig.axes[self.axis]
            .step_high
            .store(false, Ordering::Relaxed);
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        let a = &self.rig.axes[self.axis];
        if !a.step_high.swap(true, Ordering::Relaxed) {
            let d = if a.dir_high.load(Ordering::Relaxed) {
                -1
            } else {
                1
            };
            a.rail_steps.fetch_add(d, Ordering::Relaxed);
            a.steps_total.fetch_add(1, Ordering::Relaxed);
        }
        Ok(())
    }
}
impl embedded_hal::digital::ErrorType for SimDirPin {
    type Error = Infallible;
}
impl embedded_hal::digital::OutputPin for SimDirPin {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.rig.axes[self.axis]
            .dir_high
            .store(false, Ordering::Relaxed);
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        self.rig.axes[self.axis]
            .dir_high
            .store(true, Ordering::Relaxed);
        Ok(())
    }
}
impl embedded_hal::digital::ErrorType for SimLimitPin {
    type Error = Infallible;
}
impl embedded_hal::digital::InputPin for SimLimitPin {
    fn is_high(&mut self) -> Result<bool, Infallible> {
        Ok(!self.rig.switch_pressed(self.axis))
    }
    fn is_low(&mut self) -> Result<bool, Infallible> {
        Ok(self.rig.switch_pressed(self.axis))
    }
}
impl embedded_hal::pwm::ErrorType for SimLed {
    type Error = Infallible;
}
impl embedded_hal::pwm::SetDutyCycle for SimLed {
    fn max_duty_cycle(&self) -> u16 {
        LED_MAX_DUTY
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        self.rig.led_raw.store(duty as u32, Ordering::Relaxed);
        Ok(())
    }
}

/// The firmware on simulated pins.
pub type SimFirmware = nbuv_firmware::machine::Firmware<SimStepPin, SimDirPin, SimLimitPin, SimLed>;
