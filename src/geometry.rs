//! Plane geometry shared by maps, scenes and the renderer: points, oriented
//! boxes, polygons and the overlap tests the infraction checks need.

use std::ops::{Add, Mul, Sub};

/// A point or vector in the map frame (metres, x east, y north).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl Vec2 {
    pub const fn new(x: f64, y: f64) -> Self {
        Vec2 { x, y }
    }
    pub fn dot(self, o: Vec2) -> f64 {
        self.x * o.x + self.y * o.y
    }
    /// z component of the 3-D cross product.
    pub fn cross(self, o: Vec2) -> f64 {
        self.x * o.y - self.y * o.x
    }
    pub fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
    /// Unit vector at `angle` radians counter-clockwise from +x.
    pub fn from_angle(angle: f64) -> Vec2 {
        Vec2::new(angle.cos(), angle.sin())
    }
    /// Rotated 90 degrees counter-clockwise.
    pub fn perp(self) -> Vec2 {
        Vec2::new(-self.y, self.x)
    }
    pub fn normalized(self) -> Vec2 {
        let n = self.norm();
        if n > 0.0 {
            Vec2::new(self.x / n, self.y / n)
        } else {
            Vec2::new(0.0, 0.0)
        }
    }
}

impl Add for Vec2 {
    type Output = Vec2;
    fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }
}
impl Sub for Vec2 {
    type Output = Vec2;
    fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }
}
impl Mul<f64> for Vec2 {
    type Output = Vec2;
    fn mul(self, s: f64) -> Vec2 {
        Vec2::new(self.x * s, self.y * s)
    }
}

/// Axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: Vec2,
    pub max: Vec2,
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: Vec2::new(f64::INFINITY, f64::INFINITY),
        max: Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
    };
    pub fn of_points(points: &[Vec2]) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in points {
            b.include(*p);
        }
        b
    }
    pub fn include(&mut self, p: Vec2) {
        self.min.x = self.min.x.min(p.x);
        self.min.y = self.min.y.min(p.y);
        self.max.x = self.max.x.max(p.x);
        self.max.y = self.max.y.max(p.y);
    }
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: Vec2::new(self.min.x.min(o.min.x), self.min.y.min(o.min.y)),
            max: Vec2::new(self.max.x.max(o.max.x), self.max.y.max(o.max.y)),
        }
    }
    pub fn is_empty(&self) -> bool {
        !(self.min.x <= self.max.x && self.min.y <= self.max.y)
    }
    pub fn expanded(&self, margin: f64) -> Aabb {
        Aabb {
            min: Vec2::new(self.min.x - margin, self.min.y - margin),
            max: Vec2::new(self.max.x + margin, self.max.y + margin),
        }
    }
    pub fn intersects(&self, o: &Aabb) -> bool {
        self.min.x <= o.max.x && o.min.x <= self.max.x && self.min.y <= o.max.y && o.min.y <= self.max.y
    }
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }
}

/// An oriented rectangle: an agent's footprint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    pub center: Vec2,
    pub heading: f64,
    pub length: f64,
    pub width: f64,
}

impl OrientedBox {
    /// Corners in counter-clockwise order: front-right, front-left,
    /// rear-left, rear-right.
    pub fn corners(&self) -> [Vec2; 4] {
        let f = Vec2::from_angle(self.heading);
        let l = f.perp();
        let hl = self.length * 0.5;
        let hw = self.width * 0.5;
        let c = self.center;
        [
            c + f * hl - l * hw,
            c + f * hl + l * hw,
            c - f * hl + l * hw,
            c - f * hl - l * hw,
        ]
    }
    pub fn aabb(&self) -> Aabb {
        Aabb::of_points(&self.corners())
    }
    /// Separating-axis test between two oriented boxes (touching counts as overlap).
    pub fn overlaps(&self, other: &OrientedBox) -> bool {
        let a = self.corners();
        let b = other.corners();
        for axis in [
            Vec2::from_angle(self.heading),
            Vec2::from_angle(self.heading).perp(),
            Vec2::from_angle(other.heading),
            Vec2::from_angle(other.heading).perp(),
        ] {
            let (amin, amax) = project(&a, axis);
            let (bmin, bmax) = project(&b, axis);
            if amax < bmin || bmax < amin {
                return false;
            }
        }
        true
    }
    /// Whether the segment p-q touches the box.
    pub fn intersects_segment(&self, p: Vec2, q: Vec2) -> bool {
        let c = self.corners();
        let f = Vec2::from_angle(self.heading);
        let axes = [f, f.perp(), (q - p).perp()];
        for axis in axes {
            if axis.norm() == 0.0 {
                continue;
            }
            let (amin, amax) = project(&c, axis);
            let (smin, smax) = project(&[p, q], axis);
            if amax < smin || smax < amin {
                return false;
            }
        }
        true
    }
}

fn project(points: &[Vec2], axis: Vec2) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for p in points {
        let d = p.dot(axis);
        lo = lo.min(d);
        hi = hi.max(d);
    }
    (lo, hi)
}

/// Even-odd point-in-polygon test; the polygon is closed implicitly.
pub fn point_in_polygon(p: Vec2, poly: &[Vec2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let a = poly[i];
        let b = poly[j];
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Distance from p to the segment a-b.
pub fn distance_to_segment(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = b - a;
    let len2 = ab.dot(ab);
    let t = if len2 > 0.0 { ((p - a).dot(ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}

/// Distance from p to the boundary of a closed polygon.
pub fn distance_to_polygon_boundary(p: Vec2, poly: &[Vec2]) -> f64 {
    let n = poly.len();
    let mut best = f64::INFINITY;
    for i in 0..n {
        best = best.min(distance_to_segment(p, poly[i], poly[(i + 1) % n]));
    }
    best
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bx(x: f64, y: f64, h: f64) -> OrientedBox {
        OrientedBox { center: Vec2::new(x, y), heading: h, length: 4.0, width: 2.0 }
    }

    #[test]
    fn boxes_overlap_and_separate() {
        assert!(bx(0.0, 0.0, 0.0).overlaps(&bx(3.9, 0.0, 0.0)));
        assert!(!bx(0.0, 0.0, 0.0).overlaps(&bx(4.1, 0.0, 0.0)));
        assert!(!bx(0.0, 0.0, 0.0).overlaps(&bx(0.0, 2.1, 0.0)));
        // Rotated 90 degrees: the other box is 2 long along x now.
        assert!(!bx(0.0, 0.0, 0.0).overlaps(&bx(3.1, 0.0, std::f64::consts::FRAC_PI_2)));
        assert!(bx(0.0, 0.0, 0.0).overlaps(&bx(2.9, 0.0, std::f64::consts::FRAC_PI_2)));
        // Diagonal near miss that axis-aligned boxes would call a hit.
        let a = bx(0.0, 0.0, std::f64::consts::FRAC_PI_4);
        let b = bx(2.6, -2.6, std::f64::consts::FRAC_PI_4);
        assert!(a.aabb().intersects(&b.aabb()));
        assert!(!a.overlaps(&b));
    }

    #[test]
    fn corners_follow_heading() {
        let c = bx(1.0, 1.0, std::f64::consts::FRAC_PI_2).corners();
        // Front is +y now: front-right corner at (2, 3).
        assert!((c[0].x - 2.0).abs() < 1e-12 && (c[0].y - 3.0).abs() < 1e-12);
    }

    #[test]
    fn segment_against_box() {
        let b = bx(0.0, 0.0, 0.0);
        assert!(b.intersects_segment(Vec2::new(1.0, -5.0), Vec2::new(1.0, 5.0)));
        assert!(!b.intersects_segment(Vec2::new(2.5, -5.0), Vec2::new(2.5, 5.0)));
        assert!(!b.intersects_segment(Vec2::new(-5.0, 3.0), Vec2::new(5.0, 3.5)));
    }

    #[test]
    fn polygon_queries() {
        let sq = [Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0), Vec2::new(10.0, 10.0), Vec2::new(0.0, 10.0)];
        assert!(point_in_polygon(Vec2::new(5.0, 5.0), &sq));
        assert!(!point_in_polygon(Vec2::new(15.0, 5.0), &sq));
        assert!((distance_to_polygon_boundary(Vec2::new(12.0, 5.0), &sq) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn angles_wrap() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
    }
}
