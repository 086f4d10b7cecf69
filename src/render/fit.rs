//! Fitting a top-down view to a region: the centre and scale that show a
//! whole map (or part of it) in a picture of a given size, north up.

use super::topdown::{TopdownView, MAX_SIDE};
use crate::error::{Error, Result};
use crate::geometry::{Aabb, Vec2};

/// The view of `width` x `height` pixels that shows all of `area` with
/// `margin` blank pixels at least on every side: centred on the area,
/// with the scale (metres per pixel) of the tighter side, so the other
/// side shows more than the area. An area of zero width (or height) is
/// fitted by its other side; a single point is an error (no scale fits it).
pub fn fit_view(area: &Aabb, width: u32, height: u32, margin: u32) -> Result<TopdownView> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(Error::invalid(format!("picture size {width}x{height} is outside 1..={MAX_SIDE}")));
    }
    let (w, h) = (width as i64 - 2 * margin as i64, height as i64 - 2 * margin as i64);
    if w < 1 || h < 1 {
        return Err(Error::invalid(format!("a margin of {margin} px on each side leaves no room in a {width}x{height} picture")));
    }
    if !(area.min.is_finite() && area.max.is_finite()) || area.min.x > area.max.x || area.min.y > area.max.y {
        return Err(Error::invalid(format!(
            "region ({}, {})-({}, {}) is not finite, or its min exceeds its max",
            area.min.x, area.min.y, area.max.x, area.max.y
        )));
    }
    let (ex, ey) = (area.max.x - area.min.x, area.max.y - area.min.y);
    if !(ex.is_finite() && ey.is_finite()) {
        return Err(Error::invalid(format!("region spans {ex} x {ey} m: too large to fit")));
    }
    let meters_per_pixel = (ex / w as f64).max(ey / h as f64);
    if !(meters_per_pixel > 0.0 && meters_per_pixel.is_finite()) {
        return Err(Error::invalid("region is a single point: no scale fits it (give it a width or a height)"));
    }
    let center = Vec2::new(area.min.x + ex * 0.5, area.min.y + ey * 0.5);
    Ok(TopdownView { center, meters_per_pixel, width, height })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(x0: f64, y0: f64, x1: f64, y1: f64) -> Aabb {
        Aabb { min: Vec2::new(x0, y0), max: Vec2::new(x1, y1) }
    }

    /// The area's corners land inside the picture, the margin clear, and
    /// the tighter side touches its margin.
    #[test]
    fn the_area_fits_inside_the_margin() {
        for (a, w, h, m) in [(area(-100.0, 0.0, 300.0, 100.0), 800, 600, 10), (area(0.0, -50.0, 10.0, 450.0), 640, 480, 0)] {
            let v = fit_view(&a, w, h, m).unwrap();
            let px = |p: Vec2| ((p.x - v.center.x) / v.meters_per_pixel + w as f64 / 2.0, h as f64 / 2.0 - (p.y - v.center.y) / v.meters_per_pixel);
            let (c0, c1) = (px(a.min), px(a.max));
            let eps = 1e-9;
            assert!(c0.0 >= m as f64 - eps && c1.0 <= (w - m) as f64 + eps, "{c0:?} {c1:?}");
            assert!(c1.1 >= m as f64 - eps && c0.1 <= (h - m) as f64 + eps, "{c0:?} {c1:?}");
            let touches_x = (c0.0 - m as f64).abs() < 1e-6;
            let touches_y = (c1.1 - m as f64).abs() < 1e-6;
            assert!(touches_x || touches_y);
        }
        let v = fit_view(&area(0.0, 0.0, 400.0, 100.0), 800, 600, 0).unwrap();
        assert_eq!((v.center, v.meters_per_pixel), (Vec2::new(200.0, 50.0), 0.5));
        // A road along x (zero height) is fitted by its length.
        assert_eq!(fit_view(&area(0.0, 5.0, 100.0, 5.0), 200, 50, 0).unwrap().meters_per_pixel, 0.5);
    }

    #[test]
    fn bad_inputs_are_refused() {
        let a = area(0.0, 0.0, 10.0, 10.0);
        let msg = |r: Result<TopdownView>| r.unwrap_err().message;
        assert!(msg(fit_view(&a, 0, 10, 0)).contains("picture size"));
        assert!(msg(fit_view(&a, 10, MAX_SIDE + 1, 0)).contains("picture size"));
        assert!(msg(fit_view(&a, 10, 10, 5)).contains("leaves no room"));
        assert!(msg(fit_view(&area(0.0, 0.0, f64::NAN, 1.0), 10, 10, 0)).contains("not finite"));
        assert!(msg(fit_view(&area(5.0, 0.0, 1.0, 1.0), 10, 10, 0)).contains("min exceeds"));
        assert!(msg(fit_view(&area(1.0, 1.0, 1.0, 1.0), 10, 10, 0)).contains("single point"));
        assert!(msg(fit_view(&area(-1e308, 0.0, 1e308, 1.0), 10, 10, 0)).contains("too large"));
        assert!(fit_view(&a, 11, 11, 5).is_ok());
    }
}
