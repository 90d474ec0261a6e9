//! Synthetic camera frames of the calibration scene, with exact ground truth.
//!
//! Rendering is by inverse mapping: for each pixel (and sub-pixel sample at object edges) the
//! distorted pixel is undistorted to a viewing ray, which is intersected with the scene (the table
//! plane with the board texture, the pattern's spheres, the arm body's capsules, distractor balls).
//! Pixels whose four corners see the same surface are shaded once; the others are supersampled
//! (`supersample²` samples), so object boundaries are anti-aliased. Then come defocus and motion
//! blur, exposure, seeded Gaussian noise and 8-bit quantisation (with clipping). On request
//! ([`WebcamEffects`], all off by default) also what a webcam does: vignetting, auto-exposure,
//! a white-balance cast, brightness-dependent (shot) noise and a JPEG round trip at a chosen
//! quality and chroma subsampling; and ([`RenderSettings::shadows`]) shadows of the arm and the
//! spheres on the table and board.
//!
//! Shading is linear: Lambert plus ambient light, and a Blinn–Phong highlight on the balls.
//! The board texture is the exact printed ChArUco layout ([`BoardTexture::Charuco`]) or a plain
//! checkerboard. Shadows only on request; no inter-reflections, no gamma curve.

pub mod geometry;
pub mod post;
pub mod rays;
pub mod scene;

use armcal_vision::{CameraModel, VisionError};
use image::RgbImage;
use nalgebra::{Isometry3, Point2, Point3, Vector3};

use geometry::{Kind, Object, Shape};
pub use post::{ChromaSubsampling, JpegSettings};
pub use scene::{Ball, BoardTexture, Capsule, Cuboid, Light, RenderSettings, Scene, WebcamEffects};

/// Largest supported supersampling factor per pixel side.
const MAX_SUPERSAMPLE: usize = 16;

/// Ground truth of one pattern sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereTruth {
    /// Sphere centre in the camera frame, metres.
    pub centre_in_camera: Point3<f64>,
    /// Exact (distorted) projection of the sphere centre, pixels; `None` behind the camera.
    pub centre_px: Option<Point2<f64>>,
    /// Visible fraction of the sphere's image (0 hidden or outside, 1 fully visible),
    /// measured at pixel centres.
    pub visible_fraction: f64,
    /// Image area of the sphere inside the image as if nothing were in front of it, pixels
    /// (pixel-centre count).
    pub area_px: f64,
}

/// Exact ground truth of a rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    /// Pose of the pattern in the camera frame.
    pub camera_from_pattern: Isometry3<f64>,
    /// Pose of the board in the camera frame.
    pub camera_from_board: Isometry3<f64>,
    /// One entry per pattern sphere, in pattern order.
    pub spheres: Vec<SphereTruth>,
    /// The ChArUco corners (id, exact pixel) inside the image and not hidden by any object, for a
    /// [`BoardTexture::Charuco`] board (empty otherwise).
    pub board_corners: Vec<(u32, Point2<f64>)>,
}

/// Corners closer than this to the image border (pixels) do not count as visible.
const CORNER_BORDER_PX: f64 = 3.0;
/// A corner counts as visible when these board points around it (fractions of a square) are too.
const CORNER_PROBES: [(f64, f64); 5] = [
    (0.0, 0.0),
    (0.25, 0.25),
    (-0.25, 0.25),
    (0.25, -0.25),
    (-0.25, -0.25),
];

fn visible_board_corners(
    tracer: &Tracer<'_>,
    camera: &CameraModel,
    scene: &Scene,
    camera_from_board: &Isometry3<f64>,
) -> Vec<(u32, Point2<f64>)> {
    let BoardTexture::Charuco(spec) = &scene.board else {
        return Vec::new();
    };
    let n = (spec.squares_x.saturating_sub(1)) * (spec.squares_y.saturating_sub(1));
    let (w, h) = (f64::from(camera.width_px), f64::from(camera.height_px));
    let mut out = Vec::new();
    for id in 0..n {
        let Some(c) = spec.corner_position(id) else {
            continue;
        };
        let seen = CORNER_PROBES.iter().all(|(dx, dy)| {
            let p = camera_from_board
                * Point3::new(
                    c.x + dx * spec.square_length_m,
                    c.y + dy * spec.square_length_m,
                    0.0,
                );
            let dist = p.coords.norm();
            let d = p.coords / dist;
            !tracer
                .objects
                .iter()
                .any(|o| o.intersect(&d).is_some_and(|t| t < dist))
        });
        let Some(px) = camera.project(&(camera_from_board * c)) else {
            continue;
        };
        let inside = px.x >= CORNER_BORDER_PX
            && px.y >= CORNER_BORDER_PX
            && px.x <= w - 1.0 - CORNER_BORDER_PX
            && px.y <= h - 1.0 - CORNER_BORDER_PX;
        if seen && inside {
            out.push((id, px));
        }
    }
    out
}

/// A rendered frame.
#[derive(Debug, Clone)]
pub struct RenderedFrame {
    /// The 8-bit RGB image (after the JPEG round trip when [`WebcamEffects::jpeg`] is set: what
    /// the product decodes).
    pub image: RgbImage,
    /// The JPEG file the camera sent, when [`WebcamEffects::jpeg`] is set.
    pub encoded: Option<Vec<u8>>,
    /// What is in it.
    pub truth: GroundTruth,
}

/// The surface a ray hits, for the decision whether a pixel needs supersampling.
#[derive(Debug, Clone, Copy, PartialEq)]
enum HitId {
    /// An object, by index.
    Object(usize),
    /// The table plane, with a texture class (0 table, 1 black, 2 white, 3 grey).
    Plane(u8),
    /// Nothing.
    Sky,
}

struct Tracer<'a> {
    scene: &'a Scene,
    /// The ChArUco layout resolved once (when the board is one).
    layout: Option<armcal_vision::board::BoardLayout<'a>>,
    objects: Vec<Object>,
    /// Table plane in the camera frame: unit normal and offset (`n·p = offset`).
    plane_n: Vector3<f64>,
    plane_offset: f64,
    board_from_camera: Isometry3<f64>,
    light: Vector3<f64>,
    /// Whether the arm and the spheres cast shadows on the table.
    shadows: bool,
}

impl Tracer<'_> {
    fn plane_hit(&self, d: &Vector3<f64>) -> Option<(f64, Option<f64>)> {
        let denom = self.plane_n.dot(d);
        if denom.abs() < 1e-12 {
            return None;
        }
        let t = self.plane_offset / denom;
        if t <= 0.0 {
            return None;
        }
        let p = self.board_from_camera * Point3::from(d * t);
        let q = Point2::new(p.x, p.y);
        let tex = match &self.layout {
            Some(layout) => layout.intensity_at(q),
            None => self.scene.board.intensity_at(q),
        };
        Some((t, tex))
    }

    /// Nearest hit among the objects listed in `cand`, then the plane.
    fn trace(&self, d: &Vector3<f64>, cand: &[usize]) -> (HitId, f64, Option<f64>) {
        let mut best = (HitId::Sky, f64::INFINITY, None);
        for &i in cand {
            if let Some(t) = self.objects[i].intersect(d)
                && t < best.1
            {
                best = (HitId::Object(i), t, None);
            }
        }
        if let Some((t, tex)) = self.plane_hit(d)
            && t < best.1
        {
            let class = match tex {
                None => 0,
                Some(v) if v <= 0.0 => 1,
                Some(v) if v >= 1.0 => 2,
                Some(_) => 3,
            };
            best = (HitId::Plane(class), t, tex);
        }
        best
    }

    fn shade(&self, d: &Vector3<f64>, hit: (HitId, f64, Option<f64>)) -> [f64; 3] {
        let l = &self.scene.light;
        match hit.0 {
            HitId::Sky => [0.0; 3],
            HitId::Plane(_) => {
                let albedo = match hit.2 {
                    Some(v) => {
                        let g = scene::BOARD_BLACK + (scene::BOARD_WHITE - scene::BOARD_BLACK) * v;
                        [g, g, g]
                    }
                    None => self.scene.table_albedo,
                };
                let n = if self.plane_n.dot(d) > 0.0 {
                    -self.plane_n
                } else {
                    self.plane_n
                };
                let mut direct = n.dot(&self.light).max(0.0);
                if self.shadows && direct > 0.0 {
                    let p = Point3::from(d * hit.1);
                    if self.objects.iter().any(|o| o.blocks(&p, &self.light)) {
                        direct = 0.0;
                    }
                }
                let k = l.ambient + l.diffuse * direct;
                albedo.map(|a| a * k)
            }
            HitId::Object(i) => {
                let obj = &self.objects[i];
                let p = Point3::from(d * hit.1);
                let n = obj.normal(&p);
                let k = l.ambient + l.diffuse * n.dot(&self.light).max(0.0);
                let mut c = obj.albedo.map(|a| a * k);
                if obj.glossy {
                    let h = (self.light - d).normalize();
                    let s = l.specular * n.dot(&h).max(0.0).powf(l.shininess);
                    c = c.map(|v| v + s);
                }
                c
            }
        }
    }
}

/// Renders the scene seen by `camera` placed at `camera_from_world`; `seed` drives the noise.
pub fn render(
    camera: &CameraModel,
    camera_from_world: &Isometry3<f64>,
    scene: &Scene,
    settings: &RenderSettings,
    seed: u64,
) -> Result<RenderedFrame, VisionError> {
    camera.validate()?;
    let ss = settings.supersample.clamp(1, MAX_SUPERSAMPLE);
    let (w, h) = (camera.width_px as usize, camera.height_px as usize);
    let camera_from_pattern = camera_from_world * scene.world_from_pattern;
    let camera_from_board = camera_from_world * scene.world_from_board;

    let mut objects = Vec::new();
    let glossy_sphere = |c: Point3<f64>, r: f64, kind, albedo| Object {
        shape: Shape::Sphere { c, r },
        kind,
        albedo,
        glossy: true,
        bbox: geometry::sphere_bbox(camera, &c, r),
    };
    for (i, c) in scene.sphere_centres.iter().enumerate() {
        objects.push(glossy_sphere(
            camera_from_pattern * c,
            scene.sphere_radius,
            Kind::Pattern(i),
            scene.sphere_albedo,
        ));
    }
    for b in &scene.distractors {
        objects.push(glossy_sphere(
            camera_from_world * b.centre,
            b.radius,
            Kind::Ball,
            b.albedo,
        ));
    }
    for cap in &scene.capsules {
        let (a, b) = (camera_from_world * cap.a, camera_from_world * cap.b);
        objects.push(Object {
            shape: Shape::Capsule {
                a,
                b,
                r: cap.radius,
            },
            kind: Kind::Arm,
            albedo: cap.albedo,
            glossy: false,
            bbox: geometry::capsule_bbox(camera, &a, &b, cap.radius),
        });
    }
    for b in &scene.boxes {
        let camera_from_box = camera_from_world * b.world_from_box;
        objects.push(Object {
            shape: Shape::Cuboid {
                camera_from_box,
                half: b.half_extents_m,
            },
            kind: Kind::Box,
            albedo: b.albedo,
            glossy: false,
            bbox: geometry::box_bbox(camera, &camera_from_box, &b.half_extents_m),
        });
    }
    let plane_n = camera_from_board.rotation * Vector3::z();
    let layout = match &scene.board {
        BoardTexture::Charuco(spec) => Some(spec.layout()?),
        _ => None,
    };
    let tracer = Tracer {
        scene,
        layout,
        plane_offset: plane_n.dot(&camera_from_board.translation.vector),
        plane_n,
        board_from_camera: camera_from_board.inverse(),
        light: (camera_from_world.rotation * scene.light.towards_light_in_world)
            .try_normalize(1e-12)
            .unwrap_or_else(Vector3::z),
        shadows: settings.shadows,
        objects,
    };

    // Undistorted normalised coordinates at the pixel corners (x − 0.5, y − 0.5).
    let corners = rays::corner_grid(camera);
    let ray_at = |x: usize, y: usize, fx: f64, fy: f64| -> Vector3<f64> {
        let c00 = corners[y * (w + 1) + x];
        let c10 = corners[y * (w + 1) + x + 1];
        let c01 = corners[(y + 1) * (w + 1) + x];
        let c11 = corners[(y + 1) * (w + 1) + x + 1];
        let lerp = |k: usize| {
            (c00[k] * (1.0 - fx) + c10[k] * fx) * (1.0 - fy)
                + (c01[k] * (1.0 - fx) + c11[k] * fx) * fy
        };
        Vector3::new(lerp(0), lerp(1), 1.0).normalize()
    };

    let n_spheres = scene.sphere_centres.len();
    let mut visible_area = vec![0.0f64; n_spheres];
    let mut total_area = vec![0.0f64; n_spheres];
    let mut img = post::FloatImage {
        width: w,
        height: h,
        data: vec![0.0; w * h * 3],
    };
    let mut cand = Vec::with_capacity(tracer.objects.len());
    let mut prev_row: Vec<HitId> = Vec::with_capacity(w + 1);
    let mut row: Vec<HitId> = Vec::with_capacity(w + 1);
    let corner_cands = |x: i64, y: i64, cand: &mut Vec<usize>| {
        cand.clear();
        for (i, o) in tracer.objects.iter().enumerate() {
            // A corner belongs to the four pixels around it.
            if o.covers(x, y) || o.covers(x - 1, y) || o.covers(x, y - 1) || o.covers(x - 1, y - 1)
            {
                cand.push(i);
            }
        }
    };
    for y in 0..=h {
        row.clear();
        for x in 0..=w {
            corner_cands(x as i64, y as i64, &mut cand);
            let d = ray_at(
                x.min(w - 1),
                y.min(h - 1),
                if x == w { 1.0 } else { 0.0 },
                if y == h { 1.0 } else { 0.0 },
            );
            row.push(tracer.trace(&d, &cand).0);
        }
        if y > 0 {
            let py = y - 1;
            for px in 0..w {
                cand.clear();
                for (i, o) in tracer.objects.iter().enumerate() {
                    if o.covers(px as i64, py as i64) {
                        cand.push(i);
                    }
                }
                let ids = [prev_row[px], prev_row[px + 1], row[px], row[px + 1]];
                let uniform =
                    ids.iter().all(|&id| id == ids[0]) && !matches!(ids[0], HitId::Plane(3));
                let mut acc = [0.0f64; 3];
                if uniform {
                    let d = ray_at(px, py, 0.5, 0.5);
                    let hit = tracer.trace(&d, &cand);
                    acc = tracer.shade(&d, hit);
                } else {
                    for sy in 0..ss {
                        for sx in 0..ss {
                            let fx = (sx as f64 + 0.5) / ss as f64;
                            let fy = (sy as f64 + 0.5) / ss as f64;
                            let d = ray_at(px, py, fx, fy);
                            let hit = tracer.trace(&d, &cand);
                            let c = tracer.shade(&d, hit);
                            for k in 0..3 {
                                acc[k] += c[k];
                            }
                        }
                    }
                    let inv = 1.0 / (ss * ss) as f64;
                    acc = acc.map(|v| v * inv);
                }
                let base = (py * w + px) * 3;
                for k in 0..3 {
                    img.data[base + k] = acc[k] as f32;
                }
                // Ground truth visibility at the pixel centre.
                if cand
                    .iter()
                    .any(|&i| matches!(tracer.objects[i].kind, Kind::Pattern(_)))
                {
                    let d = ray_at(px, py, 0.5, 0.5);
                    let hit = tracer.trace(&d, &cand).0;
                    for &i in &cand {
                        if let Kind::Pattern(s) = tracer.objects[i].kind
                            && tracer.objects[i].intersect(&d).is_some()
                        {
                            total_area[s] += 1.0;
                            if hit == HitId::Object(i) {
                                visible_area[s] += 1.0;
                            }
                        }
                    }
                }
            }
        }
        std::mem::swap(&mut prev_row, &mut row);
    }

    post::gaussian_blur(&mut img, settings.defocus_sigma_px);
    post::motion_blur(&mut img, settings.motion_blur_px);
    post::vignette(&mut img, camera, settings.webcam.vignetting);
    let exposure =
        post::auto_exposure(&img, settings.exposure, settings.webcam.auto_exposure_level);
    let image = post::to_rgb8(
        &img,
        exposure,
        settings.webcam.white_balance,
        settings.noise_sigma,
        settings.webcam.shot_noise_levels,
        seed,
    );
    let (image, encoded) = match settings.webcam.jpeg {
        Some(jpeg) => post::jpeg_round_trip(&image, jpeg)?,
        None => (image, None),
    };
    let board_corners = visible_board_corners(&tracer, camera, scene, &camera_from_board);

    let spheres = scene
        .sphere_centres
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let centre_in_camera = camera_from_pattern * c;
            SphereTruth {
                centre_in_camera,
                centre_px: camera.project(&centre_in_camera),
                visible_fraction: if total_area[i] > 0.0 {
                    visible_area[i] / total_area[i]
                } else {
                    0.0
                },
                area_px: total_area[i],
            }
        })
        .collect();
    Ok(RenderedFrame {
        image,
        encoded,
        truth: GroundTruth {
            camera_from_pattern,
            camera_from_board,
            spheres,
            board_corners,
        },
    })
}
