//! A frame's image (and dark frame) from disk, checked and turned into e-.

use super::{FrameSet, FrameSetError, Units};
use crate::fuse::SATURATION_FRACTION;
use crate::io::{read_gray_image, GrayImage};

/// A frame ready for the estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedFrame {
    /// Image minus dark frame (or minus the black level), e-, row-major.
    pub image_e: Vec<f32>,
    /// Pixels at the full well (or at the file type's largest value) in
    /// the image: no information.
    pub saturated: Vec<bool>,
}

impl FrameSet {
    /// Read frame `k`: its image and dark frame must have the camera's
    /// size and finite pixels. With a dark frame, e- = (image - dark) x
    /// scale; without one, e- = (image - black level) x scale. A pixel is
    /// saturated where the image (in e-, black level off) reaches
    /// [`SATURATION_FRACTION`] of the full well, or where an integer file
    /// holds its type's largest value.
    pub fn read_frame(&self, k: usize) -> Result<LoadedFrame, FrameSetError> {
        let spec = &self.frames[k];
        let lit = self.read_checked(k, "image", &spec.image)?;
        let dark = match &spec.dark {
            Some(p) => Some(self.read_checked(k, "dark", p)?),
            None => None,
        };
        let (scale, black) = match self.units {
            Units::Linear { e_per_unit } => (e_per_unit, 0.0),
            Units::Dn {
                gain_e_per_dn,
                black_level_dn,
            } => (gain_e_per_dn, black_level_dn),
        };
        let full = SATURATION_FRACTION * self.full_well_e;
        let clip = lit.integer_max;
        let saturated = lit
            .data
            .iter()
            .map(|&v| clip.is_some_and(|m| v >= m) || (v as f64 - black) * scale >= full)
            .collect();
        let image_e = match &dark {
            Some(d) => lit
                .data
                .iter()
                .zip(&d.data)
                .map(|(&l, &d)| ((l - d) as f64 * scale) as f32)
                .collect(),
            None => lit
                .data
                .iter()
                .map(|&l| ((l as f64 - black) * scale) as f32)
                .collect(),
        };
        Ok(LoadedFrame { image_e, saturated })
    }

    /// Every frame, read and checked ([`FrameSet::read_frame`]).
    pub fn read_all(&self) -> Result<Vec<LoadedFrame>, FrameSetError> {
        (0..self.frames.len()).map(|k| self.read_frame(k)).collect()
    }

    /// One image of frame `k`: the camera's size, finite pixels.
    fn read_checked(
        &self,
        k: usize,
        field: &str,
        path: &std::path::Path,
    ) -> Result<GrayImage, FrameSetError> {
        let img = read_gray_image(path).map_err(|source| FrameSetError::Image {
            at: self.place(Some(k), field),
            source: Box::new(source),
        })?;
        let bad = |message: String| FrameSetError::Invalid {
            at: self.place(Some(k), field),
            message,
        };
        let (w, h) = (
            self.intrinsics.width as usize,
            self.intrinsics.height as usize,
        );
        if (img.width, img.height) != (w, h) {
            return Err(bad(format!(
                "{}: {} x {} pixels, but the camera is {w} x {h} (camera.width x camera.height)",
                path.display(),
                img.width,
                img.height
            )));
        }
        if let Some(p) = img.data.iter().position(|v| !v.is_finite()) {
            let n = img.data.iter().filter(|v| !v.is_finite()).count();
            return Err(bad(format!(
                "{}: pixel (column {}, row {}) is {} ({n} pixels not finite): frames must hold finite values",
                path.display(),
                p % w,
                p / w,
                img.data[p]
            )));
        }
        Ok(img)
    }
}
