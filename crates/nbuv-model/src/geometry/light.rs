//! The spot light: a point source with a hard-edged cone, uniform inside it
//! ("no lateral falloff", as in the paper).

use crate::math::Vec3;

/// A spot light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpotLight {
    /// Position of the source, metres.
    pub position: Vec3,
    /// Unit aim direction (cone axis).
    pub direction: Vec3,
    /// Cone half-angle, radians, in (0, 80 deg]. Uniform radiant intensity
    /// inside, zero outside.
    pub half_angle_rad: f64,
    /// Radiant intensity C0 with the camera constant k folded in, e- m^2 per
    /// steradian: a white Lambertian patch facing the light at distance r in
    /// clear water, seen by a camera beside the light, records
    /// `c0 / (pi r^2)` e-. The same constant multiplies the backscatter, so
    /// the ratio of surface signal to backscatter is physical.
    pub c0: f64,
}

impl SpotLight {
    /// Largest supported cone half-angle (the light's distance map is a
    /// gnomonic projection).
    pub const MAX_HALF_ANGLE_RAD: f64 = 80.0 * std::f64::consts::PI / 180.0;

    pub fn new(position: Vec3, direction: Vec3, half_angle_rad: f64, c0: f64) -> Self {
        SpotLight {
            position,
            direction: direction.normalized(),
            half_angle_rad,
            c0,
        }
    }

    /// A light at `position` aimed at `target`.
    pub fn aimed_at(position: Vec3, target: Vec3, half_angle_rad: f64, c0: f64) -> Self {
        SpotLight::new(position, target - position, half_angle_rad, c0)
    }

    #[inline]
    pub fn cos_half_angle(&self) -> f64 {
        self.half_angle_rad.cos()
    }

    /// Whether world point `p` lies inside the (one-sided) cone.
    #[inline]
    pub fn in_cone(&self, p: Vec3) -> bool {
        let v = p - self.position;
        let along = v.dot(self.direction);
        along > 0.0 && along * along >= self.cos_half_angle().powi(2) * v.norm2()
    }

    /// Check the parameters; the message names the offending field.
    pub fn validate(&self) -> Result<(), String> {
        let max = crate::limits::LENGTH_MAX_M;
        if !(self.position.is_finite() && self.position.norm() <= max) {
            return Err(format!(
                "light position must be finite and within {max} m, got {:?}",
                self.position
            ));
        }
        if !self.direction.is_finite() || (self.direction.norm() - 1.0).abs() > 1e-6 {
            return Err("light direction must be a non-zero finite vector".into());
        }
        if !(self.half_angle_rad > 0.0 && self.half_angle_rad <= Self::MAX_HALF_ANGLE_RAD) {
            return Err(format!(
                "light half_angle must be in (0, 80] degrees, got {:.3} degrees",
                self.half_angle_rad.to_degrees()
            ));
        }
        let c0_max = crate::limits::C0_MAX;
        if !(self.c0.is_finite() && (0.0..=c0_max).contains(&self.c0)) {
            return Err(format!(
                "light c0 must be in [0, {c0_max:e}] e- m^2/sr, got {}",
                self.c0
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cone_membership() {
        let l = SpotLight::new(Vec3::new(0.0, 0.0, 1.0), -Vec3::Z, 30f64.to_radians(), 1.0);
        assert!(l.in_cone(Vec3::new(0.0, 0.0, 0.0)));
        // tan 30 deg = 0.577
        assert!(l.in_cone(Vec3::new(0.57, 0.0, 0.0)));
        assert!(!l.in_cone(Vec3::new(0.58, 0.0, 0.0)));
        assert!(!l.in_cone(Vec3::new(0.0, 0.0, 2.0)), "behind the light");
        assert!(l.validate().is_ok());
        assert!(SpotLight::new(Vec3::ZERO, Vec3::Z, 1.5, 1.0)
            .validate()
            .is_err());
    }
}
