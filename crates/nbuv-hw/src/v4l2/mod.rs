//! The V4L2 camera backend (cargo feature `v4l2`, crate `v4l`).
//!
//! Opens a device by path, negotiates one of GREY, Y16, YUYV, MJPG in the
//! caller's order of preference and reads back what the driver chose,
//! switches exposure and gain to manual, streams through MMAP buffers and
//! decodes with [`crate::decode`]. A capture drops every buffer whose
//! exposure may have started before the call (stale frames taken while the
//! carriage was still moving) and averages N fresh frames.

use std::time::{Duration, SystemTime};

use v4l::buffer::{Flags as BufFlags, Type};
use v4l::control::{Control, Value};
use v4l::io::traits::CaptureStream;
use v4l::prelude::*;
use v4l::video::Capture;
use v4l::{Format, FourCC};

use super::decode::{decode_frame, used_bytes, FrameAverager, FrameLayout, PixelFormat, Transfer};
use super::{Camera, CapturedFrame, ErrorKind, HwError};

/// `V4L2_CID_EXPOSURE_AUTO` (menu; 1 = manual).
pub const CID_EXPOSURE_AUTO: u32 = 0x009a_0901;
/// `V4L2_CID_EXPOSURE_ABSOLUTE`, units of 100 us.
pub const CID_EXPOSURE_ABSOLUTE: u32 = 0x009a_0902;
/// `V4L2_CID_AUTOGAIN` (boolean).
pub const CID_AUTOGAIN: u32 = 0x0098_0912;
/// `V4L2_CID_GAIN`, device units.
pub const CID_GAIN: u32 = 0x0098_0913;
/// `V4L2_CID_ANALOGUE_GAIN`, device units.
pub const CID_ANALOGUE_GAIN: u32 = 0x009e_0903;

/// How to open and drive a V4L2 camera.
#[derive(Debug, Clone)]
pub struct V4l2Options {
    /// Requested width, pixels (the driver may choose another).
    pub width: u32,
    /// Requested height, pixels.
    pub height: u32,
    /// Formats to try, most preferred first.
    pub formats: Vec<PixelFormat>,
    /// MMAP buffers to allocate.
    pub buffer_count: u32,
    /// Initial manual exposure, s.
    pub exposure_s: f64,
    /// Initial manual gain, device units (`None`: leave as is).
    pub gain: Option<f64>,
    /// Black level subtracted from every decoded value, DN.
    pub black_level_dn: f32,
    /// Transfer function of the stream (`None`: the format's default).
    pub transfer: Option<Transfer>,
    /// Longest wait for one buffer.
    pub frame_timeout: Duration,
    /// Set by Ctrl-C: a capture stops between frames with `Interrupted`.
    pub interrupt: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl Default for V4l2Options {
    fn default() -> Self {
        V4l2Options {
            width: 640,
            height: 480,
            formats: vec![
                PixelFormat::Y16,
                PixelFormat::Grey,
                PixelFormat::Yuyv,
                PixelFormat::Mjpg,
            ],
            buffer_count: 4,
            exposure_s: 0.01,
            gain: None,
            black_level_dn: 0.0,
            transfer: None,
            frame_timeout: Duration::from_secs(3),
            interrupt: None,
        }
    }
}

/// The first of `preferred` that the device offers.
pub fn choose_format(preferred: &[PixelFormat], offered: &[[u8; 4]]) -> Option<PixelFormat> {
    preferred
        .iter()
        .copied()
        .find(|f| offered.contains(&f.fourcc()))
}

/// Exposure in `V4L2_CID_EXPOSURE_ABSOLUTE` units (100 us), rounded.
pub fn exposure_units(exposure_s: f64) -> i64 {
    (exposure_s / 100e-6).round() as i64
}

/// Whether a buffer is certainly exposed after `t_call_s` (CLOCK_MONOTONIC
/// seconds): with a start-of-exposure stamp the stamp must be later; with
/// an end-of-frame stamp (the default) the stamp minus the exposure time.
/// Buffers without a monotonic stamp are never judged fresh by time.
pub fn is_fresh(flags: u32, stamp_s: f64, t_call_s: f64, exposure_s: f64) -> bool {
    let monotonic = flags & 0xe000 == 0x2000;
    if !monotonic {
        return false;
    }
    let soe = flags & 0x7_0000 == 0x1_0000;
    let start = if soe { stamp_s } else { stamp_s - exposure_s };
    start >= t_call_s
}

fn monotonic_now_s() -> f64 {
    use nix::time::{clock_gettime, ClockId};
    // CLOCK_MONOTONIC cannot fail on Linux; a zero stamp would judge every
    // buffer fresh by time, never stale.
    clock_gettime(ClockId::CLOCK_MONOTONIC)
        .map(|ts| ts.tv_sec() as f64 + ts.tv_nsec() as f64 * 1e-9)
        .unwrap_or(0.0)
}

/// A V4L2 camera streaming through MMAP buffers.
pub struct V4l2Camera {
    path: String,
    dev: Device,
    stream: Option<MmapStream<'static>>,
    layout: FrameLayout,
    options: V4l2Options,
    exposure_s: f64,
    gain: f64,
    gain_id: Option<u32>,
}

impl std::fmt::Debug for V4l2Camera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Camera")
            .field("path", &self.path)
            .field("layout", &self.layout)
            .finish()
    }
}

fn io_err(path: &str, what: &str, e: std::io::Error) -> HwError {
    use nix::errno::Errno;
    let kind = match e.raw_os_error().map(Errno::from_raw) {
        Some(Errno::ENODEV | Errno::ENXIO) => ErrorKind::Disconnected,
        Some(Errno::EINVAL) => ErrorKind::Unsupported,
        _ => HwError::from(std::io::Error::new(e.kind(), "")).kind(),
    };
    HwError::new(kind, format!("camera {path}: {what}")).with_source(e)
}

/// Refuse a device that cannot stream video capture.
fn check_streaming(dev: &Device, path: &str) -> Result<(), HwError> {
    let caps = dev
        .query_caps()
        .map_err(|e| io_err(path, "query capabilities", e))?;
    use v4l::capability::Flags as C;
    if !caps.capabilities.contains(C::VIDEO_CAPTURE | C::STREAMING) {
        return Err(HwError::new(
            ErrorKind::Unsupported,
            format!("camera {path} ({}) cannot stream video capture", caps.card),
        ));
    }
    Ok(())
}

/// Pick the first requested format the device offers, set it at the
/// requested size, and read back the layout the driver chose.
fn negotiate_format(
    dev: &Device,
    path: &str,
    options: &V4l2Options,
) -> Result<FrameLayout, HwError> {
    let offered: Vec<[u8; 4]> = dev
        .enum_formats()
        .map_err(|e| io_err(path, "list formats", e))?
        .iter()
        .map(|d| d.fourcc.repr)
        .collect();
    let want = choose_format(&options.formats, &offered).ok_or_else(|| {
        HwError::new(
            ErrorKind::Unsupported,
            format!(
                "camera {path} offers {:?}, none of the requested {:?}",
                offered
                    .iter()
                    .map(|c| String::from_utf8_lossy(c).into_owned())
                    .collect::<Vec<_>>(),
                options.formats
            ),
        )
    })?;
    let got = dev
        .set_format(&Format::new(
            options.width,
            options.height,
            FourCC::new(&want.fourcc()),
        ))
        .map_err(|e| io_err(path, "set format", e))?;
    // Read back what the driver chose.
    let got_format = PixelFormat::from_fourcc(got.fourcc.repr).ok_or_else(|| {
        HwError::new(
            ErrorKind::Unsupported,
            format!(
                "camera {path} switched to format {:?} instead of {want:?}",
                String::from_utf8_lossy(&got.fourcc.repr)
            ),
        )
    })?;
    Ok(FrameLayout {
        format: got_format,
        width: got.width as usize,
        height: got.height as usize,
        stride_bytes: got.stride as usize,
        transfer: options.transfer.unwrap_or(got_format.default_transfer()),
        black_level_dn: options.black_level_dn,
    })
}

/// Switch auto exposure and auto gain off where the device has them;
/// returns the gain control's id (analogue gain first), if any.
fn manual_exposure_and_gain(dev: &Device, path: &str) -> Result<Option<u32>, HwError> {
    let controls = dev
        .query_controls()
        .map_err(|e| io_err(path, "list controls", e))?;
    let has = |id: u32| controls.iter().any(|c| c.id == id);
    if has(CID_EXPOSURE_AUTO) {
        dev.set_control(Control {
            id: CID_EXPOSURE_AUTO,
            value: Value::Integer(1),
        })
        .map_err(|e| io_err(path, "switch exposure to manual", e))?;
    }
    if has(CID_AUTOGAIN) {
        dev.set_control(Control {
            id: CID_AUTOGAIN,
            value: Value::Boolean(false),
        })
        .map_err(|e| io_err(path, "switch gain to manual", e))?;
    }
    Ok([CID_ANALOGUE_GAIN, CID_GAIN]
        .into_iter()
        .find(|id| has(*id)))
}

impl V4l2Camera {
    /// Open `path`, negotiate the format, set manual exposure and gain.
    pub fn open(path: &str, options: V4l2Options) -> Result<V4l2Camera, HwError> {
        let dev = Device::with_path(path).map_err(|e| io_err(path, "cannot open", e))?;
        check_streaming(&dev, path)?;
        let layout = negotiate_format(&dev, path, &options)?;
        let gain_id = manual_exposure_and_gain(&dev, path)?;
        let mut cam = V4l2Camera {
            path: path.to_string(),
            dev,
            stream: None,
            layout,
            exposure_s: options.exposure_s,
            gain: 0.0,
            gain_id,
            options: options.clone(),
        };
        cam.set_exposure_s(options.exposure_s)?;
        if let Some(g) = options.gain {
            cam.set_gain(g)?;
        } else if let Some(id) = gain_id {
            if let Ok(Control {
                value: Value::Integer(v),
                ..
            }) = cam.dev.control(id)
            {
                cam.gain = v as f64;
            }
        }
        Ok(cam)
    }

    /// The negotiated layout (format, size, stride) as the driver chose it.
    pub fn layout(&self) -> &FrameLayout {
        &self.layout
    }

    fn range(&self, id: u32) -> Option<(i64, i64)> {
        self.dev
            .query_controls()
            .ok()?
            .into_iter()
            .find(|c| c.id == id)
            .map(|c| (c.minimum, c.maximum))
    }

    fn set_int(&mut self, id: u32, v: i64, what: &str) -> Result<i64, HwError> {
        if let Some((lo, hi)) = self.range(id) {
            if v < lo || v > hi {
                return Err(HwError::new(
                    ErrorKind::OutOfLimits,
                    format!(
                        "camera {}: {what} {v} is outside the device range [{lo}, {hi}]",
                        self.path
                    ),
                ));
            }
        }
        self.dev
            .set_control(Control {
                id,
                value: Value::Integer(v),
            })
            .map_err(|e| io_err(&self.path, what, e))?;
        match self.dev.control(id) {
            Ok(Control {
                value: Value::Integer(r),
                ..
            }) => Ok(r),
            _ => Ok(v),
        }
    }
}

impl Camera for V4l2Camera {
    fn capture(&mut self, n_average: usize) -> Result<CapturedFrame, HwError> {
        if n_average == 0 {
            return Err(HwError::config("capture of 0 frames"));
        }
        let t_call = monotonic_now_s();
        if self.stream.is_none() {
            let mut s =
                MmapStream::with_buffers(&self.dev, Type::VideoCapture, self.options.buffer_count)
                    .map_err(|e| io_err(&self.path, "allocate MMAP buffers", e))?;
            s.set_timeout(self.options.frame_timeout);
            self.stream = Some(s);
        }
        let stream = self
            .stream
            .as_mut()
            .ok_or_else(|| HwError::config("no stream"))?;
        let mut avg = FrameAverager::new();
        // Without usable time stamps drop as many buffers as can be queued.
        let mut blind_drops = self.options.buffer_count as usize + 1;
        let max_dequeues = n_average + 4 * self.options.buffer_count as usize + 30;
        let mut dequeues = 0;
        while avg.count() < n_average {
            if self
                .options
                .interrupt
                .as_ref()
                .is_some_and(|f| f.load(std::sync::atomic::Ordering::SeqCst))
            {
                return Err(HwError::new(
                    ErrorKind::Interrupted,
                    format!(
                        "camera {}: interrupted after {} of {n_average} frames",
                        self.path,
                        avg.count()
                    ),
                ));
            }
            dequeues += 1;
            if dequeues > max_dequeues {
                return Err(HwError::timeout(format!(
                    "camera {}: no fresh frame after {max_dequeues} buffers",
                    self.path
                )));
            }
            let (buf, meta) = CaptureStream::next(stream)
                .map_err(|e| io_err(&self.path, "dequeue a buffer", e))?;
            let flags: u32 = meta.flags.into();
            if meta.flags.contains(BufFlags::ERROR) {
                continue;
            }
            let stamp = meta.timestamp.sec as f64 + meta.timestamp.usec as f64 * 1e-6;
            let fresh = if flags & 0xe000 == 0x2000 {
                is_fresh(flags, stamp, t_call, self.exposure_s)
            } else if blind_drops > 0 {
                blind_drops -= 1;
                false
            } else {
                true
            };
            if !fresh {
                continue;
            }
            let bytes = used_bytes(buf, meta.bytesused as usize)?;
            let frame = decode_frame(bytes, &self.layout)?;
            avg.add(&frame)?;
        }
        Ok(CapturedFrame {
            width: self.layout.width,
            height: self.layout.height,
            data: avg.mean(),
            exposure_s: self.exposure_s,
            gain: self.gain,
            frames_averaged: avg.count(),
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
        let got = self.set_int(
            CID_EXPOSURE_ABSOLUTE,
            exposure_units(exposure_s).max(1),
            "exposure (100 us units)",
        )?;
        self.exposure_s = got as f64 * 100e-6;
        Ok(())
    }

    fn set_gain(&mut self, gain: f64) -> Result<(), HwError> {
        let id = self.gain_id.ok_or_else(|| {
            HwError::new(
                ErrorKind::Unsupported,
                format!("camera {} has no gain control", self.path),
            )
        })?;
        if !gain.is_finite() {
            return Err(HwError::new(ErrorKind::OutOfLimits, "gain must be finite"));
        }
        let got = self.set_int(id, gain.round() as i64, "gain")?;
        self.gain = got as f64;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_choice_follows_preference() {
        let offered = [*b"YUYV", *b"MJPG"];
        assert_eq!(
            choose_format(
                &[PixelFormat::Y16, PixelFormat::Mjpg, PixelFormat::Yuyv],
                &offered
            ),
            Some(PixelFormat::Mjpg)
        );
        assert_eq!(choose_format(&[PixelFormat::Grey], &offered), None);
    }

    #[test]
    fn exposure_units_are_100_us() {
        assert_eq!(exposure_units(0.01), 100);
        assert_eq!(exposure_units(0.00016), 2);
    }

    #[test]
    fn freshness_by_monotonic_stamp() {
        const MONO: u32 = 0x2000;
        const SOE: u32 = 0x1_0000;
        // End-of-frame stamp 10.05 s with 0.1 s exposure: started at 9.95.
        assert!(!is_fresh(MONO, 10.05, 10.0, 0.1));
        assert!(is_fresh(MONO, 10.15, 10.0, 0.1));
        // Start-of-exposure stamp.
        assert!(is_fresh(MONO | SOE, 10.05, 10.0, 0.1));
        // No monotonic stamp: never fresh by time.
        assert!(!is_fresh(0, 99.0, 10.0, 0.1));
    }

    #[cfg(feature = "hardware-tests")]
    #[test]
    fn real_device_captures_fresh_averaged_frames() {
        let Ok(path) = std::env::var("NBUV_V4L2_DEVICE") else {
            eprintln!("skipped: set NBUV_V4L2_DEVICE=/dev/videoN to test a real camera");
            return;
        };
        let mut cam = V4l2Camera::open(&path, V4l2Options::default()).expect("open");
        let l = *cam.layout();
        cam.set_exposure_s(0.005).expect("exposure");
        let f = cam.capture(3).expect("capture");
        assert_eq!((f.width, f.height), (l.width, l.height));
        assert_eq!(f.data.len(), l.width * l.height);
        assert_eq!(f.frames_averaged, 3);
        assert!(f.data.iter().all(|v| v.is_finite()));
        assert!((f.exposure_s - 0.005).abs() < 2e-4, "{}", f.exposure_s);
    }
}
