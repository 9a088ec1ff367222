//! Reading one-channel images recorded by a camera or written by a
//! renderer, whatever the file type: NumPy `.npy` (float32, float64,
//! uint16, uint8), PNG and TIFF (8- or 16-bit grey, read with the `image`
//! crate) and OpenEXR (float; the channel "Y" or the only channel).
//!
//! Samples come back as f32, row-major with row 0 at the top of the image
//! (`data[y * width + x]`), with the value range of the file: no scaling.

use std::path::Path;

use super::OutputError;

/// A one-channel image read from disk.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    pub width: usize,
    pub height: usize,
    /// Samples as stored (DN for integer files), row 0 at the top.
    pub data: Vec<f32>,
    /// The largest value the file's integer type can hold (65535 for 16
    /// bits: a pixel there is clipped); `None` for float files.
    pub integer_max: Option<f32>,
}

/// The image file types [`read_gray_image`] reads, by extension.
pub const GRAY_IMAGE_EXTENSIONS: &[&str] = &["npy", "png", "tif", "tiff", "exr"];

/// Read a one-channel image, choosing the reader by the (case-insensitive)
/// extension: `.npy`, `.png`, `.tif` / `.tiff`, `.exr`. Colour images are
/// refused (the error says to save one grey channel).
pub fn read_gray_image(path: impl AsRef<Path>) -> Result<GrayImage, OutputError> {
    let path = path.as_ref();
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "npy" => {
            let (width, height, data, integer_max) = super::npy::read_npy_as_f32(path)?;
            Ok(GrayImage {
                width,
                height,
                data,
                integer_max,
            })
        }
        "exr" => {
            let (width, height, data) = super::exr::read_exr_f32(path)?;
            Ok(GrayImage {
                width,
                height,
                data,
                integer_max: None,
            })
        }
        "png" | "tif" | "tiff" => read_with_image_crate(path),
        _ => Err(OutputError::invalid(
            path,
            format!(
                "unsupported image type {ext:?}: use one of {}",
                GRAY_IMAGE_EXTENSIONS.join(", ")
            ),
        )),
    }
}

fn read_with_image_crate(path: &Path) -> Result<GrayImage, OutputError> {
    if let Err(e) = std::fs::metadata(path) {
        return Err(OutputError::io(path, "open the file", e));
    }
    let decoded = image::ImageReader::open(path)
        .map_err(|e| OutputError::io(path, "open the file", e))?
        .with_guessed_format()
        .map_err(|e| OutputError::io(path, "read the file", e))?
        .decode()
        .map_err(|source| OutputError::Image {
            path: path.to_path_buf(),
            source,
        })?;
    let (width, height) = (decoded.width() as usize, decoded.height() as usize);
    match decoded {
        image::DynamicImage::ImageLuma16(b) => Ok(GrayImage {
            width,
            height,
            data: b.into_raw().into_iter().map(f32::from).collect(),
            integer_max: Some(65535.0),
        }),
        image::DynamicImage::ImageLuma8(b) => Ok(GrayImage {
            width,
            height,
            data: b.into_raw().into_iter().map(f32::from).collect(),
            integer_max: Some(255.0),
        }),
        other => Err(OutputError::invalid(
            path,
            format!(
                "a {:?} image: frames must have one grey channel (8 or 16 bits); \
                 save the raw sensor values as a grey image",
                other.color()
            ),
        )),
    }
}

/// Write a 16-bit grey TIFF (as cameras' SDKs write raw frames), row-major,
/// row 0 at the top.
pub fn write_tiff_gray16(
    path: impl AsRef<Path>,
    width: usize,
    height: usize,
    data: &[u16],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    super::check_dimensions(path, "the data", width, height, 1, data.len())?;
    let buf: image::ImageBuffer<image::Luma<u16>, Vec<u16>> =
        image::ImageBuffer::from_raw(width as u32, height as u32, data.to_vec()).ok_or_else(
            || OutputError::invalid(path, format!("{width} x {height} is too large")),
        )?;
    buf.save_with_format(path, image::ImageFormat::Tiff)
        .map_err(|source| OutputError::Image {
            path: path.to_path_buf(),
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp_u16(w: usize, h: usize) -> Vec<u16> {
        (0..w * h).map(|k| (k * 997 % 65536) as u16).collect()
    }

    #[test]
    fn every_file_type_reads_back_the_same_samples_top_down() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (5usize, 3usize);
        let raw = ramp_u16(w, h);
        let want: Vec<f32> = raw.iter().map(|&v| f32::from(v)).collect();
        // 16-bit TIFF and PNG, uint16 and float32 .npy, float EXR
        let tif = dir.path().join("a.tiff");
        write_tiff_gray16(&tif, w, h, &raw).unwrap();
        let png = dir.path().join("a.png");
        crate::io::write_png_gray16(&png, w, h, &raw).unwrap();
        let npy16 = dir.path().join("a16.npy");
        crate::io::write_npy(&npy16, w, h, &raw).unwrap();
        let npy32 = dir.path().join("a32.npy");
        crate::io::write_npy(&npy32, w, h, &want).unwrap();
        let exr = dir.path().join("a.EXR");
        crate::io::write_exr_f32(&exr, w, h, &want).unwrap();
        for (p, max) in [
            (&tif, Some(65535.0)),
            (&png, Some(65535.0)),
            (&npy16, Some(65535.0)),
            (&npy32, None),
            (&exr, None),
        ] {
            let g = read_gray_image(p).unwrap();
            assert_eq!((g.width, g.height), (w, h), "{}", p.display());
            assert_eq!(g.data, want, "{}", p.display());
            assert_eq!(g.integer_max, max, "{}", p.display());
        }
        // the first row is the top: sample (x = 1, y = 0) is raw[1]
        assert_eq!(read_gray_image(&tif).unwrap().data[1], 997.0);
    }

    #[test]
    fn colour_unknown_and_missing_files_are_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let rgb = dir.path().join("rgb.png");
        crate::io::write_png_rgb8(&rgb, 2, 2, &[0u8; 12]).unwrap();
        let e = read_gray_image(&rgb).unwrap_err().to_string();
        assert!(e.contains("rgb.png") && e.contains("grey"), "{e}");
        let e = read_gray_image(dir.path().join("a.jpg"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.jpg") && e.contains("unsupported"), "{e}");
        let e = read_gray_image(dir.path().join("none.tiff"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("none.tiff"), "{e}");
        let bad = dir.path().join("i32.npy");
        crate::io::write_npy(&bad, 2, 1, &[1i32, 2]).unwrap();
        let e = read_gray_image(&bad).unwrap_err().to_string();
        assert!(e.contains("i32.npy") && e.contains("<i4"), "{e}");
    }
}
