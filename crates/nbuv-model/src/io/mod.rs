//! Writers (and readers, for tests and later use) of image and array files:
//! single- and multi-channel 32-bit float OpenEXR, NumPy `.npy` arrays and
//! 8/16-bit PNG, plus a tone-mapped 8-bit preview of float data; grey
//! frames of any of these types and 16-bit TIFF ([`image`]).
//!
//! Every image is row-major with row 0 at the top; `data[y * width + x]` is
//! the sample at column `x`, row `y`.

pub mod exr;
pub mod frame;
pub mod image;
pub mod npy;
pub mod pathtraced;
pub mod plot;
pub mod png;
pub mod time;

use std::path::{Path, PathBuf};

pub use self::exr::{read_exr_f32, read_exr_layers, write_exr_f32, write_exr_layers};
pub use self::image::{read_gray_image, write_tiff_gray16, GrayImage};
pub use self::npy::{read_npy, read_npy_as_f32, write_npy, NpyElement};
pub use self::png::{
    preview_gray8, read_png, write_png_gray16, write_png_gray8, write_png_rgb8, PngImage,
};

/// Why writing (or reading) an output file failed. Every variant names the
/// path and what failed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{}: cannot {action}: {source}", .path.display())]
    Io {
        path: PathBuf,
        /// What was attempted, e.g. "create the file".
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: OpenEXR {action} failed: {source}", .path.display())]
    Exr {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: ::exr::error::Error,
    },
    #[error("{}: PNG encoding failed: {source}", .path.display())]
    PngEncode {
        path: PathBuf,
        #[source]
        source: ::png::EncodingError,
    },
    #[error("{}: PNG decoding failed: {source}", .path.display())]
    PngDecode {
        path: PathBuf,
        #[source]
        source: ::png::DecodingError,
    },
    #[error("{}: cannot decode the image: {source}", .path.display())]
    Image {
        path: PathBuf,
        #[source]
        source: ::image::ImageError,
    },
    #[error(
        "{}: {what} has {len} samples, but a {width} x {height} image{per_pixel} needs {expected}",
        .path.display(),
        per_pixel = if *.channels == 1 { String::new() } else { format!(" with {} channels", .channels) }
    )]
    DimensionMismatch {
        path: PathBuf,
        /// Which buffer, e.g. "the data" or "channel \"E\"".
        what: String,
        width: usize,
        height: usize,
        channels: usize,
        len: usize,
        /// `width * height * channels`, or `usize::MAX` on overflow.
        expected: usize,
    },
    #[error("{}: {message}", .path.display())]
    Invalid { path: PathBuf, message: String },
}

impl OutputError {
    pub fn io(path: &Path, action: &'static str, source: std::io::Error) -> Self {
        OutputError::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }

    pub fn invalid(path: &Path, message: impl Into<String>) -> Self {
        OutputError::Invalid {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// Check that `len` samples fill a `width` x `height` image with `channels`
/// samples per pixel, and that the image is not empty.
pub(crate) fn check_dimensions(
    path: &Path,
    what: &str,
    width: usize,
    height: usize,
    channels: usize,
    len: usize,
) -> Result<(), OutputError> {
    if width == 0 || height == 0 {
        return Err(OutputError::invalid(
            path,
            format!("cannot write an empty {width} x {height} image"),
        ));
    }
    let expected = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(channels))
        .unwrap_or(usize::MAX);
    if len != expected {
        return Err(OutputError::DimensionMismatch {
            path: path.to_path_buf(),
            what: what.to_string(),
            width,
            height,
            channels,
            len,
            expected,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dimension_errors_name_path_and_sizes() {
        let p = Path::new("/tmp/out/e.exr");
        let e = check_dimensions(p, "the data", 4, 3, 1, 11)
            .unwrap_err()
            .to_string();
        assert!(e.contains("/tmp/out/e.exr"), "{e}");
        assert!(
            e.contains("11") && e.contains("4 x 3") && e.contains("12"),
            "{e}"
        );
        let e = check_dimensions(p, "the data", 2, 2, 3, 4)
            .unwrap_err()
            .to_string();
        assert!(e.contains("3 channels") && e.contains("needs 12"), "{e}");
        let e = check_dimensions(p, "the data", 0, 5, 1, 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("empty"), "{e}");
        assert!(check_dimensions(p, "d", usize::MAX, 2, 1, 3).is_err());
        assert!(check_dimensions(p, "d", 3, 2, 1, 6).is_ok());
    }
}
