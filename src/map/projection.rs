//! UTM (transverse Mercator on WGS84) forward projection, and a projector that
//! gives the same local x, y as lanelet2's
//! `lanelet::projection::UtmProjector(Origin(lat, lon))` (useOffset = true,
//! throwInPaddingArea = false).
//!
//! The series is Krüger's to 6th order in n, as in Karney (2011), "Transverse
//! Mercator with an accuracy of a few nanometers", eq. 35, which is what
//! GeographicLib's `TransverseMercator::UTM()` (used by lanelet2) evaluates.
//! Within a UTM zone and its padding the truncation error is far below 1 mm.
//!
//! What lanelet2 does (lanelet2_projection/src/UTM.cpp):
//! - the constructor projects the origin with `UTMUPS::Forward`, which picks
//!   `UTMUPS::StandardZone(lat, lon)` (Norway and Svalbard exceptions
//!   included) and the hemisphere `lat >= 0` (sign bit), and stores that
//!   zone, hemisphere and the origin's easting/northing as the offset;
//! - `forward(p)` projects p in p's own standard zone and, when the zone or
//!   hemisphere differs from the origin's, `UTMUPS::Transfer`s it into the
//!   origin's zone and hemisphere (a re-projection with the origin zone's
//!   central meridian, plus the 10 000 km false-northing shift), then
//!   subtracts the offset.
//!
//! The net effect, which we compute directly: project every point with the
//! origin zone's central meridian, subtract the origin's projection. The
//! false northing cancels, so the result is continuous across the equator.
//! GeographicLib refuses a point whose longitude is more than 60 degrees from
//! the central meridian, or whose easting/northing falls outside the zone's
//! range plus 100 km of padding; we refuse the same. An origin in the polar
//! (UPS) regions (lat >= 84 or < -80) is refused: lanelet2 would use polar
//! stereographic there, which we do not implement.

use crate::error::{Error, Result};
use crate::geometry::Vec2;

/// WGS84 semi-major axis, metres.
const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// UTM central scale factor.
const UTM_K0: f64 = 0.9996;
const UTM_FALSE_EASTING: f64 = 500_000.0;
const UTM_FALSE_NORTHING_SOUTH: f64 = 10_000_000.0;
/// GeographicLib's padding around the MGRS limits of a zone (one 100 km tile).
const ZONE_PADDING: f64 = 100_000.0;

/// A geographic origin, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Origin {
    pub lat: f64,
    pub lon: f64,
}

/// The constants of the series, computed once per projection.
struct Series {
    /// Ellipsoid eccentricity.
    e: f64,
    /// k0 times the rectifying radius A (Karney eq. 14).
    k0_a: f64,
    /// Krüger's alpha_1..alpha_6 (Karney eq. 35).
    alpha: [f64; 6],
}

fn series() -> Series {
    let f = WGS84_F;
    let n = f / (2.0 - f);
    let (n2, n3) = (n * n, n * n * n);
    let (n4, n5, n6) = (n2 * n2, n2 * n3, n3 * n3);
    let rect = WGS84_A / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0 + n6 / 256.0);
    let alpha = [
        n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0 + 41.0 * n4 / 180.0 - 127.0 * n5 / 288.0 + 7891.0 * n6 / 37800.0,
        13.0 * n2 / 48.0 - 3.0 * n3 / 5.0 + 557.0 * n4 / 1440.0 + 281.0 * n5 / 630.0 - 1983433.0 * n6 / 1935360.0,
        61.0 * n3 / 240.0 - 103.0 * n4 / 140.0 + 15061.0 * n5 / 26880.0 + 167603.0 * n6 / 181440.0,
        49561.0 * n4 / 161280.0 - 179.0 * n5 / 168.0 + 6601661.0 * n6 / 7257600.0,
        34729.0 * n5 / 80640.0 - 3418889.0 * n6 / 1995840.0,
        212378941.0 * n6 / 319334400.0,
    ];
    Series { e: (f * (2.0 - f)).sqrt(), k0_a: UTM_K0 * rect, alpha }
}

/// Difference lon - lon0 reduced to [-180, 180] degrees.
fn ang_diff(lon0: f64, lon: f64) -> f64 {
    let d = (lon - lon0).rem_euclid(360.0);
    if d > 180.0 {
        d - 360.0
    } else {
        d
    }
}

/// Transverse Mercator with central meridian `lon0`, scale k0 = 0.9996, no
/// false easting/northing: (x east of the meridian, y north of the equator).
/// `lat` must be in [-90, 90] and |lon - lon0| <= 90 (checked by callers).
pub fn transverse_mercator(lon0: f64, lat: f64, lon: f64) -> Vec2 {
    let s = series();
    let dlon = ang_diff(lon0, lon).to_radians();
    let phi = lat.to_radians();
    let (xip, etap) = if lat.abs() >= 90.0 {
        (std::f64::consts::FRAC_PI_2.copysign(lat), 0.0)
    } else {
        // Conformal latitude as tau' = tan(chi) (Karney eqs. 7-9): stable
        // near the poles, unlike the textbook atanh form.
        let tau = phi.tan();
        let sig = (s.e * (s.e * tau / tau.hypot(1.0)).atanh()).sinh();
        let taup = tau * sig.hypot(1.0) - sig * tau.hypot(1.0);
        let (slam, clam) = dlon.sin_cos();
        (taup.atan2(clam), (slam / taup.hypot(clam)).asinh())
    };
    let mut xi = xip;
    let mut eta = etap;
    for (j, a) in s.alpha.iter().enumerate() {
        let k = 2.0 * (j as f64 + 1.0);
        xi += a * (k * xip).sin() * (k * etap).cosh();
        eta += a * (k * xip).cos() * (k * etap).sinh();
    }
    Vec2::new(s.k0_a * eta, s.k0_a * xi)
}

/// GeographicLib's `UTMUPS::StandardZone`: the UTM zone 1..=60 for a point,
/// or None in the polar (UPS) regions or for NaN input.
pub fn standard_zone(lat: f64, lon: f64) -> Option<u32> {
    if !(lat >= -80.0 && lat < 84.0) || !lon.is_finite() {
        return None;
    }
    // Longitude reduced to [-180, 180), as whole degrees.
    let mut ilon = ang_diff(0.0, lon).floor() as i64;
    if ilon >= 180 {
        ilon -= 360;
    }
    let mut zone = (ilon + 186) / 6;
    // MGRS latitude band index: 7 = band V (56..64 N), 9 = band X (72..84 N).
    let band = ((lat.floor() as i64 + 80) / 8 - 10).clamp(-10, 9);
    if band == 7 && zone == 31 && ilon >= 3 {
        zone = 32; // Norway: zone 32V is widened westwards.
    } else if band == 9 && (0..42).contains(&ilon) {
        zone = 2 * ((ilon + 183) / 12) + 1; // Svalbard: zones 31X, 33X, 35X, 37X.
    }
    u32::try_from(zone).ok().filter(|z| (1..=60).contains(z))
}

/// Longitude of the central meridian of UTM zone `zone`, degrees.
pub fn central_meridian(zone: u32) -> f64 {
    6.0 * zone as f64 - 183.0
}

/// UTM easting and northing of a point in a given zone (false northing of
/// the southern hemisphere applied when `lat` is negative, as GeographicLib
/// decides it: by the sign bit). Errors like GeographicLib's outside the
/// zone's range with padding.
pub fn utm_forward(lat: f64, lon: f64, zone: u32) -> Result<(f64, f64, bool)> {
    let (tm, north) = tm_in_zone(lat, lon, zone)?;
    let northing = if north { tm.y } else { tm.y + UTM_FALSE_NORTHING_SOUTH };
    Ok((tm.x + UTM_FALSE_EASTING, northing, north))
}

/// Transverse Mercator in `zone` after the range checks; returns the point
/// and whether it is in the northern hemisphere.
fn tm_in_zone(lat: f64, lon: f64, zone: u32) -> Result<(Vec2, bool)> {
    if !(lat.abs() <= 90.0) || !lon.is_finite() {
        return Err(Error::invalid(format!("latitude {lat}, longitude {lon} is not a valid position")));
    }
    if !(1..=60).contains(&zone) {
        return Err(Error::invalid(format!("UTM zone {zone} does not exist")));
    }
    let lon0 = central_meridian(zone);
    if ang_diff(lon0, lon).abs() > 60.0 {
        return Err(Error::invalid(format!("longitude {lon} is more than 60 degrees from the centre of UTM zone {zone}")));
    }
    let tm = transverse_mercator(lon0, lat, lon);
    let north = !lat.is_sign_negative();
    let easting = tm.x + UTM_FALSE_EASTING;
    // GeographicLib's limits: MGRS columns 100..900 km, rows 0..9500 km
    // (north) or 1000..10000 km (south), each widened by 100 km.
    let northing = if north { tm.y } else { tm.y + UTM_FALSE_NORTHING_SOUTH };
    let (nmin, nmax) = if north { (0.0, 9_500_000.0) } else { (1_000_000.0, 10_000_000.0) };
    let easting_ok = easting >= 100_000.0 - ZONE_PADDING && easting <= 900_000.0 + ZONE_PADDING;
    let northing_ok = northing >= nmin - ZONE_PADDING && northing <= nmax + ZONE_PADDING;
    if !(easting_ok && northing_ok) {
        return Err(Error::invalid(format!(
            "latitude {lat}, longitude {lon} is outside UTM zone {zone} and its padding (easting {easting:.0} m, northing {northing:.0} m)"
        )));
    }
    Ok((tm, north))
}

/// lanelet2's `UtmProjector(Origin(lat, lon))` with `useOffset = true`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtmProjector {
    pub origin: Origin,
    /// The origin's standard zone, used for every point.
    pub zone: u32,
    /// The origin's transverse-Mercator position, subtracted from every point.
    offset: Vec2,
}

impl UtmProjector {
    pub fn new(origin: Origin) -> Result<UtmProjector> {
        let zone = standard_zone(origin.lat, origin.lon).ok_or_else(|| {
            Error::invalid(format!(
                "projection origin latitude {}, longitude {} is not in a UTM zone (polar regions are not supported)",
                origin.lat, origin.lon
            ))
        })?;
        let (offset, _) = tm_in_zone(origin.lat, origin.lon, zone)?;
        Ok(UtmProjector { origin, zone, offset })
    }

    /// Local x (east), y (north) in metres of a point, relative to the origin.
    pub fn forward(&self, lat: f64, lon: f64) -> Result<Vec2> {
        // Projecting in the origin's zone is what lanelet2's Transfer amounts
        // to; the hemisphere shift cancels against the origin's.
        let (tm, _) = tm_in_zone(lat, lon, self.zone)?;
        Ok(tm - self.offset)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn central_meridian_on_equator() {
        let (e, n, north) = utm_forward(0.0, 3.0, 31).unwrap();
        assert!(close(e, 500_000.0, 1e-9) && close(n, 0.0, 1e-9) && north);
        assert_eq!(standard_zone(0.0, 3.0), Some(31));
        // On the equator the northing is zero for any longitude.
        let (e, n, _) = utm_forward(0.0, 6.0, 31).unwrap();
        assert!(close(n, 0.0, 1e-6) && e > 800_000.0);
    }

    #[test]
    fn published_reference_points() {
        // GeographicLib's UTMUPS example: Baghdad 33.3 N 44.4 E -> 38n 444140.54 3684706.36.
        assert_eq!(standard_zone(33.3, 44.4), Some(38));
        let (e, n, _) = utm_forward(33.3, 44.4, 38).unwrap();
        assert!(close(e, 444_140.54, 0.005) && close(n, 3_684_706.36, 0.005), "{e} {n}");
        // Values below were computed with GeographicLib (through lanelet2 1.2.3's
        // UtmProjector with useOffset=false), see scripts/check_lanelet2_projection.py.
        // Karlsruhe (lanelet2's example origin) 49 N 8.4 E -> 32U.
        let (e, n, _) = utm_forward(49.0, 8.4, 32).unwrap();
        assert!(close(e, 456_114.595_862, 0.0005) && close(n, 5_427_629.203_925, 0.0005), "{e} {n}");
        // Southern hemisphere: Sydney Opera House area 33.8568 S 151.2153 E -> 56H.
        assert_eq!(standard_zone(-33.8568, 151.2153), Some(56));
        let (e, n, north) = utm_forward(-33.8568, 151.2153, 56).unwrap();
        assert!(!north);
        assert!(close(e, 334_900.569_652, 0.0005) && close(n, 6_252_288.752_888, 0.0005), "{e} {n}");
        // Norway (32V) and Svalbard (33X) exception zones.
        let (e, n, _) = utm_forward(60.0, 5.0, 32).unwrap();
        assert!(close(e, 276_979.926_401, 0.0005) && close(n, 6_658_157.202_407, 0.0005), "{e} {n}");
        let (e, n, _) = utm_forward(78.0, 10.0, 33).unwrap();
        assert!(close(e, 384_085.475_123, 0.0005) && close(n, 8_663_320.201_404, 0.0005), "{e} {n}");
    }

    #[test]
    fn zone_exceptions() {
        assert_eq!(standard_zone(60.0, 5.0), Some(32)); // Norway
        assert_eq!(standard_zone(60.0, 2.9), Some(31));
        assert_eq!(standard_zone(55.9, 5.0), Some(31)); // south of band V
        assert_eq!(standard_zone(78.0, 10.0), Some(33)); // Svalbard
        assert_eq!(standard_zone(78.0, 8.9), Some(31));
        assert_eq!(standard_zone(78.0, 21.0), Some(35));
        assert_eq!(standard_zone(78.0, 42.0), Some(38)); // outside the exception
        assert_eq!(standard_zone(0.0, -180.0), Some(1));
        assert_eq!(standard_zone(0.0, 180.0), Some(1));
        assert_eq!(standard_zone(0.0, 179.9), Some(60));
        assert_eq!(standard_zone(84.0, 0.0), None);
        assert_eq!(standard_zone(-80.1, 0.0), None);
        assert_eq!(standard_zone(f64::NAN, 0.0), None);
    }

    #[test]
    fn projector_offsets_and_crosses_equator() {
        let p = UtmProjector::new(Origin { lat: 0.0, lon: 0.0 }).unwrap();
        assert_eq!(p.zone, 31);
        let o = p.forward(0.0, 0.0).unwrap();
        assert!(o.norm() < 1e-9);
        // Continuous across the equator: a point just south is just below y = 0.
        let s = p.forward(-0.0001, 0.0).unwrap();
        assert!(close(s.y, -11.068_276, 0.0005) && close(s.x, 0.0, 1e-5), "{s:?}");
        // Points in zone 30 (west of 0) are projected in zone 31, as lanelet2's Transfer does.
        let w = p.forward(0.0, -0.001).unwrap();
        assert!(close(w.x, -111.428_753, 0.0005) && close(w.y, 0.0, 1e-6), "{w:?}");
    }

    #[test]
    fn refuses_what_geographiclib_refuses() {
        assert!(UtmProjector::new(Origin { lat: 85.0, lon: 0.0 }).is_err());
        let p = UtmProjector::new(Origin { lat: 0.0, lon: 0.0 }).unwrap();
        assert!(p.forward(91.0, 0.0).is_err());
        assert!(p.forward(f64::NAN, 0.0).is_err());
        assert!(p.forward(0.0, f64::INFINITY).is_err());
        assert!(p.forward(0.0, 70.0).is_err()); // more than 60 degrees off
        assert!(p.forward(0.0, 10.0).is_err()); // easting beyond 1000 km
        assert!(p.forward(0.0, 7.0).is_ok());
    }
}
