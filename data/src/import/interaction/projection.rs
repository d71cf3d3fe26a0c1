//! The dataset's projection: WGS84 latitude/longitude to UTM zone 31 minus the origin's own UTM
//! coordinates.

/// WGS84 semi-major axis, metres.
const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// UTM scale on the central meridian.
const UTM_K0: f64 = 0.9996;
/// UTM false easting, metres.
const UTM_FALSE_EASTING: f64 = 500_000.0;

/// UTM (zone 31, northern-hemisphere convention, no false northing) easting and northing of a
/// WGS84 latitude/longitude in degrees, by the Krüger series to third order in n (sub-millimetre
/// within the zone and well beyond it).
pub fn utm_zone31(lat_deg: f64, lon_deg: f64) -> (f64, f64) {
    let lon0 = 3.0f64.to_radians(); // zone 31: 0° E to 6° E
    let n = WGS84_F / (2.0 - WGS84_F);
    let (n2, n3) = (n * n, n * n * n);
    let a_rect = WGS84_A / (1.0 + n) * (1.0 + n2 / 4.0 + n2 * n2 / 64.0);
    let alpha = [n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0, 13.0 * n2 / 48.0 - 3.0 * n3 / 5.0, 61.0 * n3 / 240.0];
    let e = 2.0 * n.sqrt() / (1.0 + n);
    let phi = lat_deg.to_radians();
    let dlon = lon_deg.to_radians() - lon0;
    let t = (phi.sin().atanh() - e * (e * phi.sin()).atanh()).sinh();
    let xi_p = t.atan2(dlon.cos());
    let eta_p = (dlon.sin() / (1.0 + t * t).sqrt()).atanh();
    let (mut xi, mut eta) = (xi_p, eta_p);
    for (j, a) in alpha.iter().enumerate() {
        let k = 2.0 * (j + 1) as f64;
        xi += a * (k * xi_p).sin() * (k * eta_p).cosh();
        eta += a * (k * xi_p).cos() * (k * eta_p).sinh();
    }
    (UTM_FALSE_EASTING + UTM_K0 * a_rect * eta, UTM_K0 * a_rect * xi)
}

/// Map coordinates of a node as the dataset made them: UTM zone 31 minus the UTM coordinates of
/// the origin (0°, 0°).
pub fn project(lat_deg: f64, lon_deg: f64) -> [f64; 2] {
    let (e0, n0) = utm_zone31(0.0, 0.0);
    let (e, n) = utm_zone31(lat_deg, lon_deg);
    [e - e0, n - n0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_origin_of_zone_31_is_where_utm_puts_it() {
        // (0°, 0°) lies 3° west of zone 31's central meridian: easting 166,021.443 m, northing 0.
        let (e, n) = utm_zone31(0.0, 0.0);
        assert!((e - 166_021.443).abs() < 1e-3, "{e}");
        assert!(n.abs() < 1e-9, "{n}");
        // On the central meridian the easting is the false easting and the northing k0 times
        // the meridian arc: 1° of latitude at the equator is 110,574.4 m of arc.
        let (e, n) = utm_zone31(1.0, 3.0);
        assert!((e - 500_000.0).abs() < 1e-6);
        assert!((n - 0.9996 * 110_574.389).abs() < 0.01, "{n}");
    }
}
