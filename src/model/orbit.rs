//! Circular-orbit constants and the orbit rate.

/// Earth's gravitational parameter μ (m³/s²).
pub const EARTH_MU_M3_S2: f64 = 3.986_004_418e14;
/// Earth's equatorial radius R (km).
pub const EARTH_RADIUS_KM: f64 = 6378.137;

/// Orbit rate `n = sqrt(μ / (R + h)³)` (rad/s) of a circular orbit at
/// altitude `altitude_km` (km) above the equatorial radius.
pub fn circular_orbit_rate_rad_s(altitude_km: f64) -> f64 {
    let r_m = (EARTH_RADIUS_KM + altitude_km) * 1e3;
    (EARTH_MU_M3_S2 / (r_m * r_m * r_m)).sqrt()
}
