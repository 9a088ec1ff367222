//! 8- and 16-bit PNG files (grey and RGB) and a tone-mapped 8-bit preview of
//! float data.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use ::png::{BitDepth, ColorType, Decoder, Encoder, Transformations};

use super::{check_dimensions, OutputError};

/// A decoded PNG: samples widened to u16 (8-bit files keep values 0..=255),
/// row-major, row 0 at the top, channels interleaved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PngImage {
    pub width: usize,
    pub height: usize,
    /// Samples per pixel: 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA.
    pub channels: usize,
    /// Bits per sample: 8 or 16 (palette and sub-byte files are expanded to 8).
    pub bit_depth: u8,
    pub samples: Vec<u16>,
}

fn encode(
    path: &Path,
    width: usize,
    height: usize,
    color: ColorType,
    depth: BitDepth,
    bytes: &[u8],
) -> Result<(), OutputError> {
    let too_big = |what: &str| OutputError::invalid(path, format!("{what} too large for PNG"));
    let w = u32::try_from(width).map_err(|_| too_big("width"))?;
    let h = u32::try_from(height).map_err(|_| too_big("height"))?;
    let file = File::create(path).map_err(|e| OutputError::io(path, "create the file", e))?;
    let png_err = |source| OutputError::PngEncode {
        path: path.to_path_buf(),
        source,
    };
    let mut encoder = Encoder::new(BufWriter::new(file), w, h);
    encoder.set_color(color);
    encoder.set_depth(depth);
    let mut writer = encoder.write_header().map_err(png_err)?;
    writer.write_image_data(bytes).map_err(png_err)?;
    writer.finish().map_err(png_err)
}

/// Write an 8-bit grey PNG of `width * height` samples.
pub fn write_png_gray8(
    path: impl AsRef<Path>,
    width: usize,
    height: usize,
    data: &[u8],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    check_dimensions(path, "the data", width, height, 1, data.len())?;
    encode(
        path,
        width,
        height,
        ColorType::Grayscale,
        BitDepth::Eight,
        data,
    )
}

/// Write a 16-bit grey PNG of `width * height` samples.
pub fn write_png_gray16(
    path: impl AsRef<Path>,
    width: usize,
    height: usize,
    data: &[u16],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    check_dimensions(path, "the data", width, height, 1, data.len())?;
    // PNG stores 16-bit samples big endian.
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_be_bytes()).collect();
    encode(
        path,
        width,
        height,
        ColorType::Grayscale,
        BitDepth::Sixteen,
        &bytes,
    )
}

/// Write an 8-bit RGB PNG; `data` holds `width * height` interleaved
/// `[r, g, b]` triples.
pub fn write_png_rgb8(
    path: impl AsRef<Path>,
    width: usize,
    height: usize,
    data: &[u8],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    check_dimensions(path, "the RGB data", width, height, 3, data.len())?;
    encode(path, width, height, ColorType::Rgb, BitDepth::Eight, data)
}

/// Read a PNG (any colour type; palette and sub-byte depths are expanded).
pub fn read_png(path: impl AsRef<Path>) -> Result<PngImage, OutputError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|e| OutputError::io(path, "open the file", e))?;
    let png_err = |source| OutputError::PngDecode {
        path: path.to_path_buf(),
        source,
    };
    let mut decoder = Decoder::new(BufReader::new(file));
    decoder.set_transformations(Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(png_err)?;
    let (color, depth) = reader.output_color_type();
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).map_err(png_err)?;
    let (width, height) = (info.width as usize, info.height as usize);
    let channels = color.samples();
    let row_samples = width * channels;
    let mut samples = Vec::with_capacity(row_samples * height);
    for row in buf.chunks(info.line_size).take(height) {
        match depth {
            BitDepth::Sixteen => samples.extend(
                row[..2 * row_samples]
                    .chunks_exact(2)
                    .map(|b| u16::from_be_bytes([b[0], b[1]])),
            ),
            _ => samples.extend(row[..row_samples].iter().map(|&b| b as u16)),
        }
    }
    Ok(PngImage {
        width,
        height,
        channels,
        bit_depth: if depth == BitDepth::Sixteen { 16 } else { 8 },
        samples,
    })
}

/// The 99.5th percentile of the finite values of `data` (nearest rank: the
/// smallest value that at least 99.5 % of the finite values do not exceed),
/// or `None` if there is no finite value.
pub fn percentile_995(data: &[f32]) -> Option<f32> {
    let mut finite: Vec<f32> = data.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return None;
    }
    let n = finite.len();
    // rank = ceil(0.995 n), in integers to avoid rounding surprises.
    let rank = (n * 995).div_ceil(1000).max(1);
    let (_, v, _) = finite.select_nth_unstable_by(rank - 1, f32::total_cmp);
    Some(*v)
}

/// The sRGB transfer curve (linear [0, 1] to encoded [0, 1]).
#[inline]
pub fn srgb_encode(linear: f64) -> f64 {
    if linear <= 0.003_130_8 {
        12.92 * linear
    } else {
        1.055 * linear.powf(1.0 / 2.4) - 0.055
    }
}

/// A tone-mapped 8-bit preview of float data for display: scaled so that
/// the 99.5th percentile of the finite values maps to 1.0 (the maximum if
/// that percentile is not positive), clamped to [0, 1], sRGB-encoded. NaN
/// and infinities show as 0; an image with no positive finite value is
/// black.
///
/// # Panics
/// If `data.len() != width * height`.
pub fn preview_gray8(data: &[f32], width: usize, height: usize) -> Vec<u8> {
    assert_eq!(
        data.len(),
        width * height,
        "preview_gray8: {} samples for a {width} x {height} image",
        data.len()
    );
    let p = percentile_995(data).unwrap_or(0.0) as f64;
    let max = data
        .iter()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, &v| m.max(v as f64));
    let white = if p > 0.0 { p } else { max };
    if white <= 0.0 {
        return vec![0; data.len()];
    }
    data.iter()
        .map(|&v| {
            if !v.is_finite() {
                return 0;
            }
            let x = (v as f64 / white).clamp(0.0, 1.0);
            (255.0 * srgb_encode(x)).round() as u8
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gray8_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g8.png");
        let data: Vec<u8> = (0..12).map(|i| (i * 20) as u8).collect();
        write_png_gray8(&path, 4, 3, &data).unwrap();
        let img = read_png(&path).unwrap();
        assert_eq!(
            (img.width, img.height, img.channels, img.bit_depth),
            (4, 3, 1, 8)
        );
        let want: Vec<u16> = (0..12).map(|i| i * 20).collect();
        assert_eq!(img.samples, want);
    }

    #[test]
    fn gray16_round_trip_keeps_full_range() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g16.png");
        let data = [0u16, 1, 256, 4095, 40000, 65535];
        write_png_gray16(&path, 3, 2, &data).unwrap();
        let img = read_png(&path).unwrap();
        assert_eq!(
            (img.width, img.height, img.channels, img.bit_depth),
            (3, 2, 1, 16)
        );
        assert_eq!(img.samples, data);
    }

    #[test]
    fn rgb8_round_trip_is_interleaved() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rgb.png");
        // 2 x 1: a red pixel, then a blue one.
        let data = [255u8, 0, 0, 0, 0, 255];
        write_png_rgb8(&path, 2, 1, &data).unwrap();
        let img = read_png(&path).unwrap();
        assert_eq!(
            (img.width, img.height, img.channels, img.bit_depth),
            (2, 1, 3, 8)
        );
        assert_eq!(img.samples, [255, 0, 0, 0, 0, 255]);
    }

    #[test]
    fn writers_reject_dimension_mismatch() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.png");
        let e = write_png_gray8(&path, 3, 3, &[0; 10]).unwrap_err();
        assert!(matches!(
            e,
            OutputError::DimensionMismatch {
                len: 10,
                expected: 9,
                ..
            }
        ));
        assert!(e.to_string().contains("bad.png"));
        let e = write_png_gray16(&path, 2, 2, &[0; 3]).unwrap_err();
        assert!(matches!(
            e,
            OutputError::DimensionMismatch {
                len: 3,
                expected: 4,
                ..
            }
        ));
        // RGB needs three samples per pixel: 4 pixels = 12 samples.
        let e = write_png_rgb8(&path, 2, 2, &[0; 4]).unwrap_err();
        assert!(matches!(
            e,
            OutputError::DimensionMismatch {
                len: 4,
                expected: 12,
                ..
            }
        ));
        assert!(write_png_gray8(&path, 0, 3, &[]).is_err());
        assert!(!path.exists(), "nothing written on error");
        let e = read_png(dir.path().join("missing.png"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.png"), "{e}");
        std::fs::write(&path, b"not a png").unwrap();
        assert!(matches!(
            read_png(&path),
            Err(OutputError::PngDecode { .. })
        ));
    }

    #[test]
    fn percentile_is_nearest_rank_over_finite_values() {
        // 1000 values: 500 x 0.25, 495 x 0.5 and 5 outliers of 100 (0.5 %).
        // Nearest rank ceil(0.995 * 1000) = 995 is the last 0.5.
        let mut d = vec![0.25f32; 500];
        d.extend(vec![0.5f32; 495]);
        d.extend(vec![100.0f32; 5]);
        assert_eq!(percentile_995(&d), Some(0.5));
        // One more outlier (6 > 0.5 %) moves the percentile to 100.
        d[0] = 100.0;
        assert_eq!(percentile_995(&d), Some(100.0));
        // Non-finite values are ignored, not ranked.
        let mut e = vec![1.0f32; 199];
        e.push(2.0);
        e.extend([f32::NAN, f32::INFINITY, f32::INFINITY]);
        // rank ceil(0.995 * 200) = 199: the last of the 1.0s.
        assert_eq!(percentile_995(&e), Some(1.0));
        assert_eq!(percentile_995(&[f32::NAN]), None);
        assert_eq!(percentile_995(&[3.0]), Some(3.0));
    }

    #[test]
    fn preview_maps_percentile_to_white_with_srgb_curve() {
        // 1000 finite values: 0, -1, 0.001, 497 x 0.25, 495 x 0.5, 5 x 100;
        // nearest rank 995 (0-based 994 in sorted order) is the last 0.5.
        // Then NaN and -inf, which are not ranked. 1002 = 2 x 501 pixels.
        let mut d = vec![0.0f32, -1.0, 0.001];
        d.extend(vec![0.25f32; 497]);
        d.extend(vec![0.5f32; 495]);
        d.extend(vec![100.0f32; 5]);
        d.extend([f32::NAN, f32::NEG_INFINITY]);
        let p = preview_gray8(&d, 2, 501);
        assert_eq!(p.len(), 1002);
        assert_eq!(p[0], 0);
        assert_eq!(p[1], 0, "negative clamps to 0");
        // linear 0.001 / 0.5 = 0.002 < 0.0031308: 12.92 * 0.002 * 255 = 6.59
        assert_eq!(p[2], 7);
        // 0.25 / 0.5 = linear 0.5: 1.055 * 0.5^(1/2.4) - 0.055 = 0.73536, * 255 = 187.5
        assert_eq!(p[3], 188);
        assert_eq!(p[700], 255, "the percentile maps to white");
        assert_eq!(p[999], 255, "outliers clamp to white");
        assert_eq!(p[1000], 0, "NaN shows as 0");
        assert_eq!(p[1001], 0, "-inf shows as 0");
    }

    #[test]
    fn preview_of_degenerate_images() {
        assert_eq!(preview_gray8(&[0.0, 0.0, -3.0, f32::NAN], 2, 2), vec![0; 4]);
        // Infinity alone is not a white point: the finite values set the scale.
        assert_eq!(preview_gray8(&[f32::INFINITY, 2.0], 2, 1), vec![0, 255]);
        // Percentile not positive but some positive values: scale to the maximum.
        let mut d = vec![0.0f32; 999];
        d.push(4.0);
        let p = preview_gray8(&d, 1000, 1);
        assert_eq!((p[0], p[999]), (0, 255));
    }

    #[test]
    #[should_panic(expected = "preview_gray8")]
    fn preview_checks_dimensions() {
        preview_gray8(&[1.0; 5], 2, 2);
    }
}
