//! The physically sensible ranges every input is held to when it is read
//! (rig and scene files, calibration files, manifests, camera YAML): wide
//! enough for any tank, lens or sensor, narrow enough that no value inside
//! them overflows the model or an allocation. One place, so that a reader
//! and its tests agree.

/// Largest coordinate or distance anywhere in a scene, m (a tank is a few m).
pub const LENGTH_MAX_M: f64 = 1.0e3;
/// Smallest size of a generated shape, m (below it its faces degenerate).
pub const SIZE_MIN_M: f64 = 1.0e-6;
/// Largest extinction coefficient, 1/m (milk-dense water is ~100 /m).
pub const BETA_MAX_PER_M: f64 = 1.0e3;
/// Largest light constant C0, e- m^2/sr (the default LED gives ~1e4).
pub const C0_MAX: f64 = 1.0e15;
/// Largest sensor gain, e- per DN.
pub const GAIN_MAX_E_PER_DN: f64 = 1.0e4;
/// Largest read noise, e-.
pub const READ_NOISE_MAX_E: f64 = 1.0e5;
/// Largest full well, e-.
pub const FULL_WELL_MAX_E: f64 = 1.0e9;
/// Largest image side, pixels.
pub const IMAGE_SIDE_MAX_PX: u32 = 32_768;
/// Most pixels in one image (a 100-megapixel sensor).
pub const IMAGE_PIXELS_MAX: u64 = 100_000_000;
/// Largest focal length or principal-point coordinate, pixels.
pub const FOCAL_MAX_PX: f64 = 1.0e7;
/// Largest exposure, s.
pub const EXPOSURE_MAX_S: f64 = 3600.0;
/// Most frames averaged into one.
pub const FRAMES_AVERAGED_MAX: usize = 10_000;
/// Most cells of a generated mesh (plane cells, box subdivisions squared).
pub const MESH_CELLS_MAX: usize = 4_000_000;

/// `v` if it is finite and in `(0, max]`, else why not.
pub fn positive(v: f64, max: f64) -> Result<f64, String> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(v)
    } else {
        Err(format!("must be a number in (0, {max:e}], got {v}"))
    }
}

/// `v` if it is finite and in `[min, max]`, else why not.
pub fn within(v: f64, min: f64, max: f64) -> Result<f64, String> {
    if v.is_finite() && (min..=max).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be a number in [{min:e}, {max:e}], got {v}"))
    }
}

/// `v` if it is a size in [[`SIZE_MIN_M`], [`LENGTH_MAX_M`]], else why not.
pub fn size_m(v: f64) -> Result<f64, String> {
    within(v, SIZE_MIN_M, LENGTH_MAX_M)
}

/// `p` if every coordinate is finite and within [`LENGTH_MAX_M`], else why not.
pub fn point_m(p: [f64; 3]) -> Result<[f64; 3], String> {
    for v in p {
        within(v, -LENGTH_MAX_M, LENGTH_MAX_M).map_err(|_| {
            format!("coordinates must be finite and within {LENGTH_MAX_M} m, got {p:?}")
        })?;
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_refuse_the_non_finite_and_the_absurd() {
        assert!(positive(1.0, 10.0).is_ok());
        for v in [0.0, -1.0, f64::NAN, f64::INFINITY, 11.0, 1e300] {
            assert!(positive(v, 10.0).is_err(), "{v}");
        }
        assert!(within(-1.0, -2.0, 2.0).is_ok());
        assert!(within(f64::NEG_INFINITY, -2.0, 2.0).is_err());
        assert!(point_m([0.0, 1.0, -2.0]).is_ok());
        assert!(point_m([0.0, f64::NAN, 0.0]).is_err());
        assert!(point_m([1e300, 0.0, 0.0]).is_err());
    }
}
