//! Simulated camera and light for the simulated rig.
//!
//! [`SimCamera`] renders the scene with [`nbuv_model::render::render`] at the
//! pose its [`PoseSource`] reports (the simulated rig feeds it the
//! position the firmware emulator reports through the real GRBL backend),
//! scales the noise-free image by the light's duty and the exposure time,
//! and adds photon and read noise with [`nbuv_model::render::Frame::expose`].
//! [`SimLight`] keeps a duty the camera reads. Both go through the same
//! traits as the real devices. With [`SimPhysics::Full`] (`[sim] physics =
//! "full"`) the camera renders with the path tracer instead
//! ([`nbuv_model::render::pathtrace`]: every order of scattering).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::SystemTime;

use super::{check_duty, Camera, CapturedFrame, ErrorKind, HwError, Light, RigPosition};
use nbuv_model::geometry::{Bvh, Camera as PinholeCamera, Intrinsics, Pose, SpotLight, Surface};
use nbuv_model::math::Vec3;
use nbuv_model::optics::{Medium, Sensor};
use nbuv_model::render::pathtrace::{render_full, PathTraceSettings};
use nbuv_model::render::{render, RenderSettings, Scene};

/// What the simulated camera renders its frames with.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SimPhysics {
    /// The single-scattering image model (fast; the default).
    #[default]
    Model,
    /// The path tracer with these settings (every order of scattering).
    /// Each pose is traced with its own seed, derived from the settings'
    /// seed and the carriage positions, so that a pose always gives the
    /// same frame and different poses independent noise.
    Full(PathTraceSettings),
}

/// A noise-free frame of the simulated camera, e-.
#[derive(Debug, Clone)]
struct CleanFrame {
    width: usize,
    clean: Vec<f64>,
}

/// A seed for pose `pos` from `seed` (SplitMix64 over the positions' bits).
fn pose_seed(seed: u64, pos: &RigPosition) -> u64 {
    let mut h = seed;
    for v in pos.camera_xy_mm.iter().chain(&pos.light_xy_mm) {
        h = (h ^ v.to_bits()).wrapping_add(0x9E37_79B9_7F4A_7C15);
        h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h ^= h >> 31;
    }
    h
}

/// Where the carriages are; the simulated rig reports the emulator's
/// position here. Closures `FnMut() -> Result<RigPosition, HwError>` are
/// pose sources.
pub trait PoseSource {
    /// The current carriage positions, mm.
    fn rig_position(&mut self) -> Result<RigPosition, HwError>;
}

impl<F: FnMut() -> Result<RigPosition, HwError>> PoseSource for F {
    fn rig_position(&mut self) -> Result<RigPosition, HwError> {
        self()
    }
}

/// A light duty shared between a [`SimLight`] and the [`SimCamera`] that
/// sees it (0..=1, stored as `f64` bits).
#[derive(Debug, Clone, Default)]
pub struct SharedDuty(Arc<AtomicU64>);

impl SharedDuty {
    /// A new shared duty, initially 0 (off).
    pub fn new() -> Self {
        Self::default()
    }
    /// Current duty, 0..=1.
    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::SeqCst))
    }
    /// Set the duty (already checked).
    pub fn set(&self, duty: f64) {
        self.0.store(duty.to_bits(), Ordering::SeqCst)
    }
}

/// A simulated LED: remembers its duty for the camera to use.
#[derive(Debug, Clone, Default)]
pub struct SimLight {
    duty: SharedDuty,
}

impl SimLight {
    /// A light whose duty the camera reads through `duty`.
    pub fn new(duty: SharedDuty) -> Self {
        SimLight { duty }
    }
    /// Current duty, 0..=1.
    pub fn duty(&self) -> f64 {
        self.duty.get()
    }
}

impl Light for SimLight {
    fn set_duty(&mut self, duty: f64) -> Result<(), HwError> {
        self.duty.set(check_duty(duty)?);
        Ok(())
    }
    fn off(&mut self) -> Result<(), HwError> {
        self.duty.set(0.0);
        Ok(())
    }
}

/// How carriage positions become world poses, and what the devices are.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRigGeometry {
    /// World position of the camera's centre of projection with its
    /// carriage at (0, 0) mm, m. Carriage x, y move along world +x, +y.
    pub camera_origin_m: Vec3,
    /// World position of the light with its carriage at (0, 0) mm, m.
    pub light_origin_m: Vec3,
    /// Camera viewing direction (world), e.g. straight down `-z`.
    pub camera_direction: Vec3,
    /// World direction of the image top.
    pub camera_up: Vec3,
    /// Light aim direction (world).
    pub light_direction: Vec3,
    /// Camera intrinsics.
    pub intrinsics: Intrinsics,
    /// Light cone half-angle, rad.
    pub light_half_angle_rad: f64,
    /// Light intensity at full duty and the reference exposure, e- m^2/sr
    /// (see [`SpotLight::c0`]).
    pub light_c0_full: f64,
    /// Exposure time at which `light_c0_full` holds, s.
    pub reference_exposure_s: f64,
}

impl SimRigGeometry {
    /// The camera at carriage position `xy_mm`.
    pub fn camera_at(&self, xy_mm: [f64; 2]) -> PinholeCamera {
        let eye = self.camera_origin_m + Vec3::new(xy_mm[0] * 1e-3, xy_mm[1] * 1e-3, 0.0);
        PinholeCamera::new(
            self.intrinsics,
            Pose::looking(eye, self.camera_direction, self.camera_up),
        )
    }

    /// The light (at full duty) at carriage position `xy_mm`.
    pub fn light_at(&self, xy_mm: [f64; 2]) -> SpotLight {
        let p = self.light_origin_m + Vec3::new(xy_mm[0] * 1e-3, xy_mm[1] * 1e-3, 0.0);
        SpotLight::new(
            p,
            self.light_direction,
            self.light_half_angle_rad,
            self.light_c0_full,
        )
    }
}

/// A camera that renders the scene at the reported carriage positions.
pub struct SimCamera<P: PoseSource> {
    surface: Surface,
    bvh: Bvh,
    medium: Medium,
    sensor: Sensor,
    settings: RenderSettings,
    geometry: SimRigGeometry,
    pose: P,
    duty: SharedDuty,
    exposure_s: f64,
    gain: f64,
    seed: u64,
    physics: SimPhysics,
    cache: Option<(RigPosition, CleanFrame)>,
}

impl<P: PoseSource> std::fmt::Debug for SimCamera<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimCamera")
            .field("geometry", &self.geometry)
            .field("exposure_s", &self.exposure_s)
            .field("gain", &self.gain)
            .finish()
    }
}

impl<P: PoseSource> SimCamera<P> {
    /// A simulated camera over `surface` in `medium`, with noise from
    /// `sensor`; `duty` is shared with the [`SimLight`]; `seed` starts the
    /// noise sequence (each frame gets the next seed).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        surface: Surface,
        medium: Medium,
        sensor: Sensor,
        settings: RenderSettings,
        geometry: SimRigGeometry,
        pose: P,
        duty: SharedDuty,
        seed: u64,
    ) -> Result<Self, HwError> {
        sensor
            .validate()
            .map_err(|e| HwError::config(format!("simulated sensor: {e}")))?;
        geometry
            .intrinsics
            .validate()
            .map_err(|e| HwError::config(format!("simulated camera intrinsics: {e}")))?;
        if !(geometry.reference_exposure_s.is_finite() && geometry.reference_exposure_s > 0.0) {
            return Err(HwError::config(
                "simulated camera: reference_exposure_s must be > 0",
            ));
        }
        let bvh = Bvh::new(&surface.mesh);
        Ok(SimCamera {
            surface,
            bvh,
            medium,
            sensor,
            settings,
            exposure_s: geometry.reference_exposure_s,
            geometry,
            pose,
            duty,
            gain: 1.0,
            seed,
            physics: SimPhysics::Model,
            cache: None,
        })
    }

    /// Render with `physics` (default [`SimPhysics::Model`]).
    pub fn with_physics(mut self, physics: SimPhysics) -> Self {
        self.physics = physics;
        self.cache = None;
        self
    }

    /// The noise-free render (at full duty, reference exposure) for `pos`,
    /// cached while the carriages stay put.
    fn frame_at(&mut self, pos: RigPosition) -> Result<&CleanFrame, HwError> {
        if self.cache.as_ref().is_none_or(|c| c.0 != pos) {
            let scene = Scene {
                surface: &self.surface,
                bvh: &self.bvh,
                medium: self.medium,
            };
            let cam = self.geometry.camera_at(pos.camera_xy_mm);
            let light = self.geometry.light_at(pos.light_xy_mm);
            let f = match self.physics {
                SimPhysics::Model => {
                    let f = render(&scene, &cam, &light, &self.settings);
                    CleanFrame {
                        width: f.width,
                        clean: f.clean,
                    }
                }
                SimPhysics::Full(s) => {
                    let s = PathTraceSettings {
                        seed: pose_seed(s.seed, &pos),
                        ..s
                    };
                    let f = render_full(&scene, &cam, &light, &s).map_err(|e| {
                        HwError::config(format!("simulated camera, path tracer: {e}"))
                    })?;
                    CleanFrame {
                        width: f.width,
                        clean: f.image,
                    }
                }
            };
            self.cache = Some((pos, f));
        }
        Ok(&self.cache.as_ref().expect("cache filled above").1)
    }
}

impl<P: PoseSource> Camera for SimCamera<P> {
    fn capture(&mut self, n_average: usize) -> Result<CapturedFrame, HwError> {
        if n_average == 0 {
            return Err(HwError::config("capture of 0 frames"));
        }
        let pos = self.pose.rig_position()?;
        let k = self.duty.get() * self.exposure_s / self.geometry.reference_exposure_s;
        // Analogue gain g: fewer electrons per DN.
        let mut sensor = self.sensor;
        sensor.gain_e_per_dn /= self.gain;
        let black = sensor.black_level_dn as f32;
        let frame = self.frame_at(pos)?;
        let width = frame.width;
        let scaled: Vec<f64> = frame.clean.iter().map(|v| v * k).collect();
        let mut sum = vec![0.0f64; scaled.len()];
        for _ in 0..n_average {
            let e = sensor.expose(&scaled, width, self.seed);
            self.seed = self.seed.wrapping_add(1);
            for (s, d) in sum.iter_mut().zip(&e.dn) {
                *s += *d as f64;
            }
        }
        let inv = 1.0 / n_average as f64;
        Ok(CapturedFrame {
            width,
            height: scaled.len() / width.max(1),
            data: sum.iter().map(|s| (s * inv) as f32 - black).collect(),
            exposure_s: self.exposure_s,
            gain: self.gain,
            frames_averaged: n_average,
            timestamp: SystemTime::now(),
        })
    }

    fn set_exposure_s(&mut self, exposure_s: f64) -> Result<(), HwError> {
        if !(exposure_s.is_finite() && exposure_s > 0.0) {
            return Err(HwError::new(
                ErrorKind::OutOfLimits,
                format!("exposure {exposure_s} s must be finite and > 0"),
            ));
        }
        self.exposure_s = exposure_s;
        Ok(())
    }

    fn reseed(&mut self, seed: u64) {
        self.seed = seed;
    }

    fn set_gain(&mut self, gain: f64) -> Result<(), HwError> {
        if !(gain.is_finite() && gain > 0.0) {
            return Err(HwError::new(
                ErrorKind::OutOfLimits,
                format!("gain {gain} must be finite and > 0"),
            ));
        }
        self.gain = gain;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nbuv_model::geometry::Albedo;
    use nbuv_model::scenes::primitives::plane;
    use std::cell::Cell;
    use std::rc::Rc;

    fn geometry() -> SimRigGeometry {
        SimRigGeometry {
            camera_origin_m: Vec3::new(0.0, 0.0, 0.2),
            light_origin_m: Vec3::new(0.05, 0.0, 0.2),
            camera_direction: Vec3::new(0.0, 0.0, -1.0),
            camera_up: Vec3::new(0.0, 1.0, 0.0),
            light_direction: Vec3::new(0.0, 0.0, -1.0),
            intrinsics: Intrinsics::from_hfov(24, 16, 50f64.to_radians()),
            light_half_angle_rad: 40f64.to_radians(),
            light_c0_full: 2000.0,
            reference_exposure_s: 0.01,
        }
    }

    fn settings() -> RenderSettings {
        RenderSettings {
            light_map_size: 128,
            ..RenderSettings::default()
        }
    }

    fn camera(pose: impl PoseSource, duty: SharedDuty) -> SimCamera<impl PoseSource> {
        let mesh = plane(Vec3::new(0.0, 0.0, 0.0), 0.6, 0.6, 6, 6);
        SimCamera::new(
            Surface::new(mesh, Albedo::Uniform(0.5)),
            Medium::new(5.0, 0.6),
            Sensor {
                read_noise_e: 5.0,
                ..Sensor::default()
            },
            settings(),
            geometry(),
            pose,
            duty,
            1,
        )
        .unwrap()
    }

    fn mean(v: &[f32]) -> f64 {
        v.iter().map(|x| *x as f64).sum::<f64>() / v.len() as f64
    }

    #[test]
    fn dark_frame_is_read_noise_and_signal_scales_with_duty_and_exposure() {
        let duty = SharedDuty::new();
        let at = RigPosition {
            camera_xy_mm: [0.0, 0.0],
            light_xy_mm: [0.0, 0.0],
        };
        let mut light = SimLight::new(duty.clone());
        let mut cam = camera(move || Ok(at), duty.clone());
        // Light off: zero signal; the mean of the noise is ~0 (clipping at
        // 0 DN biases it up by at most sigma / sqrt(2 pi) = 2 DN).
        let dark = cam.capture(4).unwrap();
        assert_eq!((dark.width, dark.height), (24, 16));
        assert!(mean(&dark.data).abs() < 2.5, "{}", mean(&dark.data));
        light.set_duty(1.0).unwrap();
        let full = mean(&cam.capture(4).unwrap().data);
        assert!(full > 50.0, "{full}");
        light.set_duty(0.5).unwrap();
        let half = mean(&cam.capture(4).unwrap().data);
        assert!((half / full - 0.5).abs() < 0.03, "{half} vs {full}");
        cam.set_exposure_s(0.02).unwrap();
        let twice = mean(&cam.capture(4).unwrap().data);
        assert!((twice / full - 1.0).abs() < 0.03, "{twice} vs {full}");
        // Gain 2: twice the DN for the same light.
        cam.set_gain(2.0).unwrap();
        let g2 = mean(&cam.capture(4).unwrap().data);
        assert!((g2 / twice - 2.0).abs() < 0.06, "{g2} vs {twice}");
        assert!(cam.set_exposure_s(0.0).is_err());
        assert!(light.set_duty(2.0).is_err());
        assert!(cam.capture(0).is_err());
    }

    #[test]
    fn averaging_reduces_noise_by_sqrt_n() {
        let duty = SharedDuty::new();
        duty.set(1.0);
        let at = RigPosition {
            camera_xy_mm: [0.0, 0.0],
            light_xy_mm: [0.0, 0.0],
        };
        let mut cam = camera(move || Ok(at), duty);
        // Pixel-wise spread between two independent captures.
        let spread = |cam: &mut SimCamera<_>, n: usize| {
            let a = cam.capture(n).unwrap().data;
            let b = cam.capture(n).unwrap().data;
            let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| (x - y) as f64).collect();
            (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt()
        };
        let s1 = spread(&mut cam, 1);
        let s16 = spread(&mut cam, 16);
        let ratio = s1 / s16;
        assert!((ratio - 4.0).abs() < 1.0, "noise ratio {ratio}");
    }

    /// `physics = "full"`: the frames are path traced (every order of
    /// scattering: brighter than the single-scattering model in this turbid
    /// water), the same pose gives the same frame, and the noise seeds
    /// still advance per capture.
    #[test]
    fn full_physics_path_traces_the_frames() {
        let duty = SharedDuty::new();
        duty.set(1.0);
        let at = RigPosition {
            camera_xy_mm: [0.0, 0.0],
            light_xy_mm: [0.0, 0.0],
        };
        let mut model = camera(move || Ok(at), duty.clone());
        let settings = PathTraceSettings {
            spp: 16,
            passes: 4,
            ..PathTraceSettings::default()
        };
        let mut full =
            camera(move || Ok(at), duty.clone()).with_physics(SimPhysics::Full(settings));
        let m = mean(&model.capture(8).unwrap().data);
        let f = mean(&full.capture(8).unwrap().data);
        assert!(f > 1.3 * m, "full {f} vs model {m}");
        let a = full.frame_at(at).unwrap().clean.clone();
        full.cache = None;
        let b = full.frame_at(at).unwrap().clean.clone();
        assert_eq!(a, b);
        let moved = RigPosition {
            camera_xy_mm: [1.0, 0.0],
            ..at
        };
        assert_ne!(pose_seed(1, &at), pose_seed(1, &moved));
    }

    #[test]
    fn renders_at_the_reported_pose() {
        let duty = SharedDuty::new();
        duty.set(1.0);
        let calls = Rc::new(Cell::new(0));
        let c2 = Rc::clone(&calls);
        let mut x = 0.0;
        let mut cam = camera(
            move || {
                c2.set(c2.get() + 1);
                x += 100.0;
                Ok(RigPosition {
                    camera_xy_mm: [0.0, 0.0],
                    // The light moves 100 mm further away each capture.
                    light_xy_mm: [x, 0.0],
                })
            },
            duty,
        );
        let near = mean(&cam.capture(1).unwrap().data);
        let far = mean(&cam.capture(1).unwrap().data);
        assert_eq!(calls.get(), 2);
        assert!(far < 0.8 * near, "light moved away: {far} vs {near}");
        // Failing pose source: the error passes through.
        let mut cam = camera(
            || Err(HwError::disconnected("emulator gone")),
            SharedDuty::new(),
        );
        assert_eq!(cam.capture(1).unwrap_err().kind(), ErrorKind::Disconnected);
    }
}
