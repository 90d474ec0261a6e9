//! Ray–object intersections in the camera frame (rays start at the camera centre) and
//! conservative image bounding boxes for culling.

use armcal_vision::CameraModel;
use nalgebra::{Isometry3, Point3, Vector3};

use super::scene::Albedo;

/// Samples on a silhouette circle when bounding an object in the image.
const BBOX_SAMPLES: usize = 32;
/// Inflation of the sampled silhouette, so the polygon of samples encloses the true outline.
const BBOX_INFLATE: f64 = 1.08;
/// Extra pixels around every bounding box (anti-aliasing, blur, distortion curvature).
const BBOX_MARGIN_PX: f64 = 3.0;
/// Shadow rays start this far from their surface (metres), so a surface does not shadow itself.
const SHADOW_EPSILON_M: f64 = 1e-6;
/// Objects whose nearest point is closer than this to the camera plane are not culled (metres).
const NEAR_PLANE_M: f64 = 0.02;

/// What an object is, for shading and ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Sphere `i` of the pattern.
    Pattern(usize),
    /// A distractor ball.
    Ball,
    /// A link of the arm body.
    Arm,
    /// A box on the table (the grasping experiment's cube).
    Box,
}

/// A shape in the camera frame.
#[derive(Debug, Clone, Copy)]
pub enum Shape {
    /// A sphere.
    Sphere {
        /// Centre.
        c: Point3<f64>,
        /// Radius.
        r: f64,
    },
    /// A capsule.
    Capsule {
        /// One end.
        a: Point3<f64>,
        /// The other end.
        b: Point3<f64>,
        /// Radius.
        r: f64,
    },
    /// A box: `camera_from_box` and its half extents along the box axes.
    Cuboid {
        /// The box frame (centre, axes) in the camera frame.
        camera_from_box: Isometry3<f64>,
        /// Half extents along the box's x, y, z.
        half: Vector3<f64>,
    },
}

/// One object to render, in the camera frame, with its image bounding box.
#[derive(Debug, Clone, Copy)]
pub struct Object {
    /// The shape.
    pub shape: Shape,
    /// What it is.
    pub kind: Kind,
    /// Reflectance.
    pub albedo: Albedo,
    /// Whether the surface has a specular highlight.
    pub glossy: bool,
    /// Bounding box `[x0, y0, x1, y1]` in pixels (inclusive); empty when `x0 > x1`.
    pub bbox: [i64; 4],
}

impl Object {
    /// Distance along the unit ray `d` to the first intersection, if any.
    pub fn intersect(&self, d: &Vector3<f64>) -> Option<f64> {
        match self.shape {
            Shape::Sphere { c, r } => ray_sphere(d, &c, r),
            Shape::Capsule { a, b, r } => ray_capsule(d, &a, &b, r),
            Shape::Cuboid {
                camera_from_box,
                half,
            } => ray_box(d, &camera_from_box, &half),
        }
    }

    /// Whether the ray from `o` along the unit vector `d` hits the object (shadow rays).
    pub fn blocks(&self, o: &Point3<f64>, d: &Vector3<f64>) -> bool {
        let shift = o.coords;
        let hit = match self.shape {
            Shape::Sphere { c, r } => ray_sphere(d, &(c - shift), r),
            Shape::Capsule { a, b, r } => ray_capsule(d, &(a - shift), &(b - shift), r),
            Shape::Cuboid {
                camera_from_box,
                half,
            } => {
                let moved = Isometry3::from_parts(
                    (camera_from_box.translation.vector - shift).into(),
                    camera_from_box.rotation,
                );
                ray_box(d, &moved, &half)
            }
        };
        hit.is_some_and(|t| t > SHADOW_EPSILON_M)
    }

    /// Outward unit normal at a surface point.
    pub fn normal(&self, p: &Point3<f64>) -> Vector3<f64> {
        match self.shape {
            Shape::Sphere { c, .. } => (p - c).normalize(),
            Shape::Capsule { a, b, .. } => {
                let ba = b - a;
                let h = ((p - a).dot(&ba) / ba.norm_squared()).clamp(0.0, 1.0);
                (p - (a + ba * h)).normalize()
            }
            Shape::Cuboid {
                camera_from_box,
                half,
            } => {
                // The face whose plane the point is nearest, relative to the box's size.
                let local = camera_from_box.inverse_transform_point(p);
                let mut axis = 0;
                for k in 1..3 {
                    if (local[k] / half[k]).abs() > (local[axis] / half[axis]).abs() {
                        axis = k;
                    }
                }
                let mut n = Vector3::zeros();
                n[axis] = local[axis].signum();
                camera_from_box.rotation * n
            }
        }
    }

    /// Whether pixel `(x, y)` lies in the bounding box.
    pub fn covers(&self, x: i64, y: i64) -> bool {
        x >= self.bbox[0] && x <= self.bbox[2] && y >= self.bbox[1] && y <= self.bbox[3]
    }
}

/// Nearest positive root of `|t·d − c|² = r²` for a unit ray `d` from the origin.
pub fn ray_sphere(d: &Vector3<f64>, c: &Point3<f64>, r: f64) -> Option<f64> {
    let b = d.dot(&c.coords);
    let disc = b * b - (c.coords.norm_squared() - r * r);
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    if b - s > 0.0 {
        Some(b - s)
    } else if b + s > 0.0 {
        Some(b + s)
    } else {
        None
    }
}

/// Ray–capsule intersection (after Inigo Quilez) for a unit ray `d` from the origin.
pub fn ray_capsule(d: &Vector3<f64>, pa: &Point3<f64>, pb: &Point3<f64>, r: f64) -> Option<f64> {
    let ba = pb - pa;
    let oa = -pa.coords;
    let baba = ba.dot(&ba);
    let bard = ba.dot(d);
    let baoa = ba.dot(&oa);
    let rdoa = d.dot(&oa);
    let oaoa = oa.dot(&oa);
    let a = baba - bard * bard;
    let b = baba * rdoa - baoa * bard;
    let c = baba * oaoa - baoa * baoa - r * r * baba;
    let h = b * b - a * c;
    if h >= 0.0 && a > 1e-15 {
        let t = (-b - h.sqrt()) / a;
        let y = baoa + t * bard;
        if y > 0.0 && y < baba && t > 0.0 {
            return Some(t);
        }
    }
    // The end caps.
    let mut best: Option<f64> = None;
    for end in [pa, pb] {
        if let Some(t) = ray_sphere(d, end, r) {
            best = Some(best.map_or(t, |b: f64| b.min(t)));
        }
    }
    best
}

/// Nearest positive intersection of the unit ray `d` from the origin with a box (slab method in
/// the box frame).
pub fn ray_box(
    d: &Vector3<f64>,
    camera_from_box: &Isometry3<f64>,
    half: &Vector3<f64>,
) -> Option<f64> {
    let o = camera_from_box.inverse_transform_point(&Point3::origin());
    let dir = camera_from_box.inverse_transform_vector(d);
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        if dir[k].abs() < 1e-15 {
            if o[k].abs() > half[k] {
                return None;
            }
            continue;
        }
        let (a, b) = ((-half[k] - o[k]) / dir[k], (half[k] - o[k]) / dir[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    if t0 > t1 || t1 <= 0.0 {
        None
    } else if t0 > 0.0 {
        Some(t0)
    } else {
        Some(t1)
    }
}

/// Conservative pixel bounding box of a box: the union of spheres round its corners.
pub fn box_bbox(
    camera: &CameraModel,
    camera_from_box: &Isometry3<f64>,
    half: &Vector3<f64>,
) -> [i64; 4] {
    let mut out = empty();
    let r = 0.05 * half.norm();
    for k in 0..8 {
        let corner = Point3::new(
            if k & 1 == 0 { -half.x } else { half.x },
            if k & 2 == 0 { -half.y } else { half.y },
            if k & 4 == 0 { -half.z } else { half.z },
        );
        out = union(out, sphere_bbox(camera, &(camera_from_box * corner), r));
    }
    out
}

/// Conservative pixel bounding box of a sphere, or the whole image if it is near the camera.
pub fn sphere_bbox(camera: &CameraModel, c: &Point3<f64>, r: f64) -> [i64; 4] {
    let full = full_image(camera);
    if c.z - r < NEAR_PLANE_M {
        return if c.z + r < NEAR_PLANE_M {
            empty()
        } else {
            full
        };
    }
    let dist = c.coords.norm();
    let axis = c.coords / dist;
    // Tangent circle of the cone from the camera to the sphere.
    let centre = c.coords * (1.0 - r * r / (dist * dist));
    let radius = BBOX_INFLATE * r * (dist * dist - r * r).max(0.0).sqrt() / dist;
    let u = axis
        .cross(&Vector3::x())
        .try_normalize(1e-9)
        .unwrap_or_else(|| axis.cross(&Vector3::y()).normalize());
    let v = axis.cross(&u);
    let (mut x0, mut y0, mut x1, mut y1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for k in 0..BBOX_SAMPLES {
        let ang = std::f64::consts::TAU * k as f64 / BBOX_SAMPLES as f64;
        let p = Point3::from(centre + (u * ang.cos() + v * ang.sin()) * radius);
        let Some(px) = camera.project(&p) else {
            return full;
        };
        x0 = x0.min(px.x);
        y0 = y0.min(px.y);
        x1 = x1.max(px.x);
        y1 = y1.max(px.y);
    }
    clip(
        camera,
        [
            x0 - BBOX_MARGIN_PX,
            y0 - BBOX_MARGIN_PX,
            x1 + BBOX_MARGIN_PX,
            y1 + BBOX_MARGIN_PX,
        ],
    )
}

/// Conservative bounding box of a capsule: the union of boxes of spheres along its axis.
pub fn capsule_bbox(camera: &CameraModel, a: &Point3<f64>, b: &Point3<f64>, r: f64) -> [i64; 4] {
    let len = (b - a).norm();
    let steps = ((len / r).ceil() as usize).clamp(1, 64);
    let mut out = empty();
    for k in 0..=steps {
        let p = a + (b - a) * (k as f64 / steps as f64);
        // A slightly larger sphere covers the capsule between samples.
        let bb = sphere_bbox(camera, &p, r * 1.2);
        out = union(out, bb);
    }
    out
}

fn full_image(camera: &CameraModel) -> [i64; 4] {
    [
        0,
        0,
        i64::from(camera.width_px) - 1,
        i64::from(camera.height_px) - 1,
    ]
}

fn empty() -> [i64; 4] {
    [0, 0, -1, -1]
}

fn union(a: [i64; 4], b: [i64; 4]) -> [i64; 4] {
    if a[0] > a[2] {
        return b;
    }
    if b[0] > b[2] {
        return a;
    }
    [
        a[0].min(b[0]),
        a[1].min(b[1]),
        a[2].max(b[2]),
        a[3].max(b[3]),
    ]
}

fn clip(camera: &CameraModel, b: [f64; 4]) -> [i64; 4] {
    let w = f64::from(camera.width_px) - 1.0;
    let h = f64::from(camera.height_px) - 1.0;
    if !b.iter().all(|v| v.is_finite()) || b[2] < 0.0 || b[3] < 0.0 || b[0] > w || b[1] > h {
        return empty();
    }
    [
        b[0].max(0.0).floor() as i64,
        b[1].max(0.0).floor() as i64,
        b[2].min(w).ceil() as i64,
        b[3].min(h).ceil() as i64,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capsule_hit_matches_its_sphere_ends_and_side() {
        let a = Point3::new(-0.1, 0.0, 1.0);
        let b = Point3::new(0.1, 0.0, 1.0);
        let t = ray_capsule(&Vector3::z(), &a, &b, 0.05);
        assert!(t.is_some_and(|t| (t - 0.95).abs() < 1e-12));
        let d = Vector3::new(0.1, 0.0, 1.0).normalize();
        let t_end = ray_capsule(&d, &a, &b, 0.05);
        let t_sphere = ray_sphere(&d, &b, 0.05);
        assert!(t_end.is_some() && t_sphere.is_some());
        assert!(ray_capsule(&Vector3::new(0.0, 0.2, 1.0).normalize(), &a, &b, 0.05).is_none());
    }

    #[test]
    fn box_hits_its_near_face_with_that_face_normal() {
        let pose = Isometry3::translation(0.0, 0.0, 1.0);
        let half = Vector3::new(0.01, 0.02, 0.03);
        let t = ray_box(&Vector3::z(), &pose, &half);
        assert!(t.is_some_and(|t| (t - 0.97).abs() < 1e-12), "{t:?}");
        let obj = Object {
            shape: Shape::Cuboid {
                camera_from_box: pose,
                half,
            },
            kind: Kind::Box,
            albedo: [0.1, 0.2, 0.8],
            glossy: false,
            bbox: [0, 0, 1, 1],
        };
        let n = obj.normal(&Point3::new(0.0, 0.0, 0.97));
        assert!((n - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!(ray_box(&Vector3::new(0.1, 0.0, 1.0).normalize(), &pose, &half).is_none());
        let cam = CameraModel::manus_default();
        let bb = box_bbox(&cam, &pose, &half);
        let px = cam.project(&Point3::new(0.0, 0.0, 1.0)).unwrap_or_default();
        assert!(
            px.x > bb[0] as f64
                && px.x < bb[2] as f64
                && px.y > bb[1] as f64
                && px.y < bb[3] as f64
        );
    }

    #[test]
    fn sphere_bbox_contains_its_projection() {
        let cam = CameraModel::manus_default();
        let c = Point3::new(0.05, -0.02, 0.5);
        let bb = sphere_bbox(&cam, &c, 0.01);
        let px = cam.project(&c).unwrap_or_default();
        assert!(px.x > bb[0] as f64 + 10.0 && px.x < bb[2] as f64 - 10.0);
        assert!(px.y > bb[1] as f64 + 10.0 && px.y < bb[3] as f64 - 10.0);
    }
}
