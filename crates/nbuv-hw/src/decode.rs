//! Decoders of camera buffers to linear `f32`, black-level subtracted.
//!
//! Plain functions on bytes (no device access), so they are tested on
//! made-up buffers and used by the V4L2 backend. Supported formats: 8-bit
//! grey (`GREY`), 16-bit little-endian grey (`Y16 `), packed YUV 4:2:2
//! (`YUYV`, luma only) and Motion-JPEG (`MJPG`, including the UVC variant
//! without Huffman tables). Values stay in DN of the format's native
//! scale (0..255 for 8-bit formats, 0..65535 for Y16).

/// Pixel formats the decoders understand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    /// `GREY`: 8 bits per pixel.
    Grey,
    /// `Y16 `: 16 bits per pixel, little-endian.
    Y16,
    /// `YUYV`: Y0 U Y1 V, 2 bytes per pixel; the luma is used.
    Yuyv,
    /// `MJPG`: one JPEG image per buffer.
    Mjpg,
}

impl PixelFormat {
    /// The V4L2 four-character code.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Grey => *b"GREY",
            PixelFormat::Y16 => *b"Y16 ",
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Mjpg => *b"MJPG",
        }
    }

    /// The format of a four-character code, if supported.
    pub fn from_fourcc(code: [u8; 4]) -> Option<PixelFormat> {
        [
            PixelFormat::Grey,
            PixelFormat::Y16,
            PixelFormat::Yuyv,
            PixelFormat::Mjpg,
        ]
        .into_iter()
        .find(|f| f.fourcc() == code)
    }

    /// Bytes per pixel of the uncompressed formats (`None` for MJPG).
    pub fn bytes_per_pixel(self) -> Option<usize> {
        match self {
            PixelFormat::Grey => Some(1),
            PixelFormat::Y16 | PixelFormat::Yuyv => Some(2),
            PixelFormat::Mjpg => None,
        }
    }

    /// The transfer function frames of this format usually carry: raw
    /// sensor formats are linear, YUYV and MJPG from UVC cameras are
    /// gamma-encoded (treated as sRGB).
    pub fn default_transfer(self) -> Transfer {
        match self {
            PixelFormat::Grey | PixelFormat::Y16 => Transfer::Linear,
            PixelFormat::Yuyv | PixelFormat::Mjpg => Transfer::Srgb,
        }
    }
}

/// How stored values relate to light.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transfer {
    /// Values are proportional to light (raw sensor data).
    Linear,
    /// sRGB-encoded 8-bit values: inverted with the sRGB EOTF back to a
    /// linear 0..255 scale.
    Srgb,
}

/// The geometry of one buffer and how to interpret it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameLayout {
    /// Pixel format.
    pub format: PixelFormat,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Bytes per row (`bytesperline`; 0 means tightly packed).
    pub stride_bytes: usize,
    /// Transfer function of the stored values.
    pub transfer: Transfer,
    /// Black level subtracted from every linear value, DN.
    pub black_level_dn: f32,
}

/// A buffer that cannot be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The buffer is shorter than the layout needs.
    #[error("frame buffer too short: {got} bytes, the {format:?} layout needs {need}")]
    TooShort {
        /// Format.
        format: PixelFormat,
        /// Bytes available.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
    /// `bytesused` is zero or exceeds the buffer.
    #[error("driver reported bytesused = {bytesused} for a buffer of {len} bytes")]
    BadBytesUsed {
        /// Reported bytes used.
        bytesused: usize,
        /// Buffer length.
        len: usize,
    },
    /// The layout itself is impossible.
    #[error("invalid frame layout: {0}")]
    Layout(String),
    /// The JPEG data is invalid (the decoder's error is the source).
    #[error("MJPG frame: {0}")]
    Jpeg(#[source] JpegError),
    /// The JPEG data decoded but told no frame size.
    #[error("MJPG frame: no frame header")]
    JpegNoHeader,
    /// The JPEG image is of another size than negotiated.
    #[error(
        "MJPG frame: image is {got_width}x{got_height}, the negotiated size is {width}x{height}"
    )]
    JpegSize {
        /// The image's size, px.
        got_width: usize,
        got_height: usize,
        /// The negotiated size, px.
        width: usize,
        height: usize,
    },
    /// The JPEG's pixel format is neither grey nor RGB of the frame's size.
    #[error(
        "MJPG frame: unsupported JPEG pixel format {format} ({bytes} bytes for {pixels} pixels)"
    )]
    JpegPixelFormat {
        /// The decoder's name of the format.
        format: String,
        /// Decoded bytes.
        bytes: usize,
        /// Pixels of the frame.
        pixels: usize,
    },
}

/// The JPEG decoder's error, shared so that [`DecodeError`] stays `Clone`
/// (errors compare by their message).
#[derive(Debug, Clone)]
pub struct JpegError(std::sync::Arc<jpeg_decoder::Error>);

impl std::fmt::Display for JpegError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for JpegError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(self.0.as_ref())
    }
}

impl PartialEq for JpegError {
    fn eq(&self, other: &Self) -> bool {
        self.0.to_string() == other.0.to_string()
    }
}

impl Eq for JpegError {}

impl From<DecodeError> for crate::HwError {
    fn from(e: DecodeError) -> Self {
        crate::HwError::protocol("frame buffer").with_source(e)
    }
}

/// The filled part of a driver buffer: `&buf[..bytesused]`, checked.
pub fn used_bytes(buf: &[u8], bytesused: usize) -> Result<&[u8], DecodeError> {
    if bytesused == 0 || bytesused > buf.len() {
        return Err(DecodeError::BadBytesUsed {
            bytesused,
            len: buf.len(),
        });
    }
    Ok(&buf[..bytesused])
}

/// Inverse sRGB transfer of an 8-bit code value, on a linear 0..255 scale.
pub fn srgb_to_linear_255(v: f32) -> f32 {
    let c = (v / 255.0).clamp(0.0, 1.0);
    let l = if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    };
    l * 255.0
}

fn finish(v: f32, layout: &FrameLayout, lut: Option<&[f32; 256]>) -> f32 {
    let lin = match lut {
        Some(t) => t[(v as usize).min(255)],
        None => v,
    };
    lin - layout.black_level_dn
}

fn srgb_lut() -> [f32; 256] {
    std::array::from_fn(|i| srgb_to_linear_255(i as f32))
}

/// Decode one buffer (already sliced to `bytesused`) to row-major linear
/// `f32`, black level subtracted.
pub fn decode_frame(bytes: &[u8], layout: &FrameLayout) -> Result<Vec<f32>, DecodeError> {
    let (w, h) = (layout.width, layout.height);
    if w == 0 || h == 0 || w > 1 << 15 || h > 1 << 15 {
        return Err(DecodeError::Layout(format!("size {w}x{h}")));
    }
    if !layout.black_level_dn.is_finite() {
        return Err(DecodeError::Layout("black level is not finite".into()));
    }
    let lut_store;
    let lut = match layout.transfer {
        Transfer::Linear => None,
        Transfer::Srgb => {
            if layout.format == PixelFormat::Y16 {
                return Err(DecodeError::Layout(
                    "sRGB transfer is defined for 8-bit formats only".into(),
                ));
            }
            lut_store = srgb_lut();
            Some(&lut_store)
        }
    };
    if layout.format == PixelFormat::Mjpg {
        return decode_mjpg(bytes, layout, lut);
    }
    let bpp = layout.format.bytes_per_pixel().unwrap_or(1);
    if layout.format == PixelFormat::Yuyv && w % 2 != 0 {
        return Err(DecodeError::Layout(format!("YUYV width {w} is odd")));
    }
    let row = w * bpp;
    let stride = if layout.stride_bytes == 0 {
        row
    } else {
        layout.stride_bytes
    };
    if stride < row {
        return Err(DecodeError::Layout(format!(
            "bytes per line {stride} < {row} for width {w}"
        )));
    }
    let need = stride * (h - 1) + row;
    if bytes.len() < need {
        return Err(DecodeError::TooShort {
            format: layout.format,
            got: bytes.len(),
            need,
        });
    }
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        let r = &bytes[y * stride..y * stride + row];
        match layout.format {
            PixelFormat::Grey => out.extend(r.iter().map(|&v| finish(v as f32, layout, lut))),
            PixelFormat::Y16 => out.extend(
                r.chunks_exact(2)
                    .map(|c| finish(u16::from_le_bytes([c[0], c[1]]) as f32, layout, lut)),
            ),
            // Y0 U Y1 V: luma at even bytes.
            PixelFormat::Yuyv => {
                out.extend(r.iter().step_by(2).map(|&v| finish(v as f32, layout, lut)))
            }
            PixelFormat::Mjpg => {} // decoded above
        }
    }
    Ok(out)
}

fn decode_mjpg(
    bytes: &[u8],
    layout: &FrameLayout,
    lut: Option<&[f32; 256]>,
) -> Result<Vec<f32>, DecodeError> {
    let mut d = jpeg_decoder::Decoder::new(bytes);
    // Never allocate more than the negotiated frame needs (plus RGB).
    d.set_max_decoding_buffer_size(layout.width * layout.height * 4 + 1024);
    let pixels = d
        .decode()
        .map_err(|e| DecodeError::Jpeg(JpegError(std::sync::Arc::new(e))))?;
    let info = d.info().ok_or(DecodeError::JpegNoHeader)?;
    if info.width as usize != layout.width || info.height as usize != layout.height {
        return Err(DecodeError::JpegSize {
            got_width: info.width as usize,
            got_height: info.height as usize,
            width: layout.width,
            height: layout.height,
        });
    }
    let n = layout.width * layout.height;
    let lin = |v: u8| match lut {
        Some(t) => t[v as usize],
        None => v as f32,
    };
    let out: Vec<f32> = match info.pixel_format {
        jpeg_decoder::PixelFormat::L8 if pixels.len() == n => pixels
            .iter()
            .map(|&v| lin(v) - layout.black_level_dn)
            .collect(),
        // Relative luminance from linear RGB (Rec. 709 / sRGB primaries).
        jpeg_decoder::PixelFormat::RGB24 if pixels.len() == 3 * n => pixels
            .chunks_exact(3)
            .map(|p| {
                0.2126 * lin(p[0]) + 0.7152 * lin(p[1]) + 0.0722 * lin(p[2]) - layout.black_level_dn
            })
            .collect(),
        f => {
            return Err(DecodeError::JpegPixelFormat {
                format: format!("{f:?}"),
                bytes: pixels.len(),
                pixels: n,
            })
        }
    };
    Ok(out)
}

/// Accumulates frames and returns their mean (for averaging N captures).
#[derive(Debug, Clone, Default)]
pub struct FrameAverager {
    sum: Vec<f64>,
    count: usize,
}

impl FrameAverager {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add one frame; all frames must have the same length.
    pub fn add(&mut self, frame: &[f32]) -> Result<(), DecodeError> {
        if self.count == 0 {
            self.sum = vec![0.0; frame.len()];
        } else if frame.len() != self.sum.len() {
            return Err(DecodeError::Layout(format!(
                "frame of {} pixels among frames of {}",
                frame.len(),
                self.sum.len()
            )));
        }
        for (s, v) in self.sum.iter_mut().zip(frame) {
            *s += *v as f64;
        }
        self.count += 1;
        Ok(())
    }

    /// Frames added so far.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The mean of the frames added (empty if none).
    pub fn mean(&self) -> Vec<f32> {
        if self.count == 0 {
            return Vec::new();
        }
        let k = 1.0 / self.count as f64;
        self.sum.iter().map(|s| (s * k) as f32).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn layout(format: PixelFormat, w: usize, h: usize) -> FrameLayout {
        FrameLayout {
            format,
            width: w,
            height: h,
            stride_bytes: 0,
            transfer: Transfer::Linear,
            black_level_dn: 0.0,
        }
    }

    #[test]
    fn grey_with_stride_padding_and_black_level() {
        // 3x2 image, 4 bytes per line (1 padding byte, value 99).
        let bytes = [10, 20, 30, 99, 40, 50, 60];
        let mut l = layout(PixelFormat::Grey, 3, 2);
        l.stride_bytes = 4;
        l.black_level_dn = 10.0;
        assert_eq!(
            decode_frame(&bytes, &l).unwrap(),
            vec![0.0, 10.0, 20.0, 30.0, 40.0, 50.0]
        );
        let e = decode_frame(&bytes[..6], &l).unwrap_err();
        assert_eq!(
            e,
            DecodeError::TooShort {
                format: PixelFormat::Grey,
                got: 6,
                need: 7
            }
        );
    }

    #[test]
    fn y16_is_little_endian() {
        let bytes = [0x34, 0x12, 0xff, 0xff, 0x00, 0x01, 0x01, 0x00];
        let mut l = layout(PixelFormat::Y16, 2, 2);
        l.black_level_dn = 1.0;
        assert_eq!(
            decode_frame(&bytes, &l).unwrap(),
            vec![4659.0, 65534.0, 255.0, 0.0]
        );
        l.transfer = Transfer::Srgb;
        assert!(decode_frame(&bytes, &l).is_err());
    }

    #[test]
    fn yuyv_takes_luma_and_inverts_srgb() {
        // Y0 U Y1 V per pixel pair.
        let bytes = [0, 128, 255, 128, 128, 1, 200, 2];
        let l = layout(PixelFormat::Yuyv, 4, 1);
        assert_eq!(
            decode_frame(&bytes, &l).unwrap(),
            vec![0.0, 255.0, 128.0, 200.0]
        );
        let mut s = l;
        s.transfer = Transfer::Srgb;
        let v = decode_frame(&bytes, &s).unwrap();
        assert_eq!(v[0], 0.0);
        assert!((v[1] - 255.0).abs() < 1e-3);
        // sRGB code 128 is 21.586% linear.
        assert!((v[2] - 0.215_861 * 255.0).abs() < 0.01, "{}", v[2]);
        assert!(decode_frame(&bytes[..6], &layout(PixelFormat::Yuyv, 3, 1)).is_err());
    }

    #[test]
    fn bytesused_slices_and_is_checked() {
        let buf = [1u8, 2, 3, 4, 5, 6];
        assert_eq!(used_bytes(&buf, 4).unwrap(), &[1, 2, 3, 4]);
        assert!(used_bytes(&buf, 0).is_err());
        assert!(used_bytes(&buf, 7).is_err());
        // A frame shorter than the layout after slicing is an error.
        let used = used_bytes(&buf, 3).unwrap();
        assert!(decode_frame(used, &layout(PixelFormat::Grey, 2, 2)).is_err());
    }

    fn encode_jpeg(pixels: &[u8], w: u16, h: u16, color: jpeg_encoder::ColorType) -> Vec<u8> {
        let mut out = Vec::new();
        jpeg_encoder::Encoder::new(&mut out, 100)
            .encode(pixels, w, h, color)
            .unwrap();
        out
    }

    #[test]
    fn mjpg_grey_and_rgb_decode_to_the_encoded_image() {
        let (w, h) = (32usize, 16usize);
        let grey: Vec<u8> = (0..w * h).map(|i| ((i % w) * 8) as u8).collect();
        let jpg = encode_jpeg(&grey, w as u16, h as u16, jpeg_encoder::ColorType::Luma);
        let l = layout(PixelFormat::Mjpg, w, h);
        let v = decode_frame(&jpg, &l).unwrap();
        let max_err = v
            .iter()
            .zip(&grey)
            .map(|(a, b)| (a - *b as f32).abs())
            .fold(0.0, f32::max);
        assert!(max_err <= 4.0, "max error {max_err} DN");
        // An RGB image of uniform grey 128: luminance 128 (linear), or the
        // sRGB-linearised 55.04.
        let rgb = vec![128u8; w * h * 3];
        let jpg = encode_jpeg(&rgb, w as u16, h as u16, jpeg_encoder::ColorType::Rgb);
        let v = decode_frame(&jpg, &l).unwrap();
        assert!(v.iter().all(|x| (x - 128.0).abs() <= 2.0), "{}", v[0]);
        let mut s = l;
        s.transfer = Transfer::Srgb;
        s.black_level_dn = 5.0;
        let v = decode_frame(&jpg, &s).unwrap();
        assert!(
            v.iter().all(|x| (x - (55.04 - 5.0)).abs() <= 1.0),
            "{}",
            v[0]
        );
        // Size other than negotiated.
        let e = decode_frame(&jpg, &layout(PixelFormat::Mjpg, 16, 16)).unwrap_err();
        assert!(e.to_string().contains("negotiated"), "{e}");
    }

    #[test]
    fn garbage_jpeg_is_an_error_not_a_panic() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let grey = vec![77u8; 16 * 16];
        let good = encode_jpeg(&grey, 16, 16, jpeg_encoder::ColorType::Luma);
        let l = layout(PixelFormat::Mjpg, 16, 16);
        for i in 0..300 {
            let mut b = good.clone();
            if i % 3 == 0 {
                b.truncate(rng.gen_range(0..b.len()));
            } else {
                for _ in 0..rng.gen_range(1..8) {
                    let k = rng.gen_range(0..b.len());
                    b[k] = rng.gen();
                }
            }
            let _ = decode_frame(&b, &l);
        }
        assert!(decode_frame(&[0xff, 0xd8], &l).is_err());
        assert!(decode_frame(&[], &l).is_err());
    }

    #[test]
    fn jpeg_errors_are_typed_and_keep_the_decoders_cause() {
        let grey = vec![77u8; 16 * 16];
        let good = encode_jpeg(&grey, 16, 16, jpeg_encoder::ColorType::Luma);
        let e = decode_frame(&good, &layout(PixelFormat::Mjpg, 32, 16)).unwrap_err();
        assert_eq!(
            e,
            DecodeError::JpegSize {
                got_width: 16,
                got_height: 16,
                width: 32,
                height: 16
            }
        );
        assert!(
            e.to_string()
                .contains("16x16, the negotiated size is 32x16"),
            "{e}"
        );
        let e =
            decode_frame(&good[..good.len() / 2], &layout(PixelFormat::Mjpg, 16, 16)).unwrap_err();
        assert!(matches!(e, DecodeError::Jpeg(_)), "{e:?}");
        let source = std::error::Error::source(&e).expect("the decoder's error is kept");
        assert!(
            std::error::Error::source(source).is_some(),
            "down to jpeg_decoder's"
        );
    }

    #[test]
    fn fourcc_round_trip_and_averaging() {
        for f in [
            PixelFormat::Grey,
            PixelFormat::Y16,
            PixelFormat::Yuyv,
            PixelFormat::Mjpg,
        ] {
            assert_eq!(PixelFormat::from_fourcc(f.fourcc()), Some(f));
        }
        assert_eq!(PixelFormat::from_fourcc(*b"RGB3"), None);
        let mut a = FrameAverager::new();
        a.add(&[1.0, 2.0]).unwrap();
        a.add(&[3.0, 6.0]).unwrap();
        assert_eq!(a.mean(), vec![2.0, 4.0]);
        assert!(a.add(&[1.0]).is_err());
        assert_eq!(a.count(), 2);
    }
}
