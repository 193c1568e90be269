//! Unit conversions. Everything inside softctl is SI; these constants convert the
//! units the sources use (psi, bar, pounds, degrees) at the boundary.

/// Pascals per pound-force per square inch (exact by definition of the inch and the
/// pound-force: 4.4482216152605 N / 0.0254² m²).
pub const PA_PER_PSI: f64 = 6_894.757_293_168_361;
/// Pascals per bar (exact).
pub const PA_PER_BAR: f64 = 100_000.0;
/// Kilograms per avoirdupois pound (exact).
pub const KG_PER_LB: f64 = 0.453_592_37;
/// Standard gravity, m/s² (exact, CGPM 1901).
pub const STANDARD_GRAVITY: f64 = 9.806_65;

/// Degrees to radians.
pub fn deg_to_rad(deg: f64) -> f64 {
    deg * core::f64::consts::PI / 180.0
}

/// Radians to degrees.
pub fn rad_to_deg(rad: f64) -> f64 {
    rad * 180.0 / core::f64::consts::PI
}
