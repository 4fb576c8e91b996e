//! Directions on the hemisphere above the surface.
//!
//! Conventions (shared by the whole workspace): θ is the polar angle from the surface normal (+z), φ the azimuth
//! measured counter-clockwise from the texture's +x axis (image columns). Texture +y points *up* the image (image row
//! 0 is the top). View directions point from the surface to the camera, light directions from the surface to the
//! light. Angles are radians here; degrees only at the user-facing edges.

use crate::error::{Result, TtError};

/// A direction above the surface, in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Direction {
    /// Polar angle from the normal, in `[0, π/2)`.
    pub theta: f64,
    /// Azimuth counter-clockwise from +x, in `[0, 2π)`.
    pub phi: f64,
}

impl Direction {
    /// A direction from radians, with φ normalised to `[0, 2π)` and θ = 0 given φ = 0.
    ///
    /// Errors when an angle is not finite or θ is outside `[0, π/2)`.
    pub fn new(theta: f64, phi: f64) -> Result<Self> {
        if !theta.is_finite() || !phi.is_finite() {
            return Err(TtError::Invalid {
                arg: "direction",
                detail: format!("angles must be finite numbers, got θ={theta}, φ={phi}"),
            });
        }
        if !(0.0..std::f64::consts::FRAC_PI_2).contains(&theta) {
            return Err(TtError::Invalid {
                arg: "direction",
                detail: format!("θ must be in [0°, 90°), got {:.4}°", theta.to_degrees()),
            });
        }
        Ok(Self::new_unchecked(theta, phi))
    }

    /// A direction from degrees (the command-line and file-name unit); see [`Direction::new`].
    pub fn from_degrees(theta_deg: f64, phi_deg: f64) -> Result<Self> {
        Self::new(theta_deg.to_radians(), phi_deg.to_radians())
    }

    /// Like [`Direction::new`] without the range check (φ is still normalised). θ may reach or pass π/2 here,
    /// which curved-surface rendering uses for directions below the local horizon.
    pub fn new_unchecked(theta: f64, phi: f64) -> Self {
        let tau = std::f64::consts::TAU;
        let mut phi = phi.rem_euclid(tau);
        // Values within rounding of 2π fold back to 0 (rem_euclid can return tau itself for tiny negatives).
        if phi >= tau - 1e-12 {
            phi = 0.0;
        }
        if theta == 0.0 {
            phi = 0.0;
        }
        Self { theta, phi }
    }

    /// The unit vector `(sinθ cosφ, sinθ sinφ, cosθ)` in the surface frame.
    pub fn to_unit(self) -> [f64; 3] {
        let (st, ct) = self.theta.sin_cos();
        let (sp, cp) = self.phi.sin_cos();
        [st * cp, st * sp, ct]
    }

    /// The direction of a (not necessarily normalised) vector in the surface frame; `None` for the zero vector.
    pub fn from_vector(v: [f64; 3]) -> Option<Self> {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if !n.is_finite() || n <= 0.0 {
            return None;
        }
        let z = (v[2] / n).clamp(-1.0, 1.0);
        let theta = z.acos();
        let phi = if v[0] == 0.0 && v[1] == 0.0 { 0.0 } else { v[1].atan2(v[0]) };
        Some(Self::new_unchecked(theta, phi))
    }

    /// θ in degrees.
    pub fn theta_deg(self) -> f64 {
        self.theta.to_degrees()
    }

    /// φ in degrees.
    pub fn phi_deg(self) -> f64 {
        self.phi.to_degrees()
    }

    /// The angle between two directions, in radians.
    pub fn angle_to(self, other: Direction) -> f64 {
        let a = self.to_unit();
        let b = other.to_unit();
        let d = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).clamp(-1.0, 1.0);
        d.acos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_vector_round_trip() {
        let d = Direction::from_degrees(30.0, 120.0).unwrap();
        let back = Direction::from_vector(d.to_unit()).unwrap();
        assert!((back.theta - d.theta).abs() < 1e-12 && (back.phi - d.phi).abs() < 1e-12);
    }

    #[test]
    fn phi_is_counter_clockwise_from_x() {
        let d = Direction::from_degrees(90.0, 90.0);
        assert!(d.is_err());
        let d = Direction::from_degrees(45.0, 90.0).unwrap().to_unit();
        assert!(d[0].abs() < 1e-12 && d[1] > 0.5);
    }

    #[test]
    fn rejects_bad_angles() {
        assert!(Direction::from_degrees(f64::NAN, 0.0).is_err());
        assert!(Direction::from_degrees(-1.0, 0.0).is_err());
        assert!(Direction::from_degrees(90.0, 0.0).is_err());
        let d = Direction::from_degrees(10.0, -30.0).unwrap();
        assert!((d.phi_deg() - 330.0).abs() < 1e-9);
    }
}
