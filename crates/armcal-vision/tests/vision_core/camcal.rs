//! Intrinsics files and camera calibration: synthetic views, OpenCV's corners and calibration, the shared photos.

use super::*;

#[test]
fn intrinsics_golden_files_written_by_opencv_and_ros_layout() -> TestResult {
    use armcal_vision::intrinsics::load_intrinsics;
    let expected: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(fixture(
        "intrinsics/expected.json",
    ))?)?;
    let num = |k: &str| expected[k].as_f64().ok_or(format!("expected.json: {k}"));
    let files = [
        "opencv_snake.yml",
        "opencv_camel.yml",
        "opencv_snake.xml",
        "opencv_camel.xml",
        "ros_camera_info.yaml",
        "manus.yml",
    ];
    for name in files {
        let default_size = (name == "manus.yml").then_some((640, 480));
        let cam = load_intrinsics(&fixture(&format!("intrinsics/{name}")), default_size)?;
        assert_eq!((cam.width_px, cam.height_px), (640, 480), "{name}");
        for (got, key) in [
            (cam.fx, "fx"),
            (cam.fy, "fy"),
            (cam.cx, "cx"),
            (cam.cy, "cy"),
        ] {
            assert_eq!(got, num(key)?, "{name}: {key}");
        }
        for (i, got) in cam.dist.iter().enumerate() {
            assert_eq!(
                Some(*got),
                expected["dist"][i].as_f64(),
                "{name}: dist[{i}]"
            );
        }
    }
    let manus = fixture("intrinsics/manus.yml");
    let err = load_intrinsics(&manus, None)
        .err()
        .ok_or("manus.yml has no size")?;
    assert!(
        err.to_string().contains("manus.yml") && err.to_string().contains("image_width"),
        "{err}"
    );
    Ok(())
}

/// Manus's own camera file (`res/calibration.xml` of manus-project/manus, copied unchanged):
/// OpenCV XML with `intrinsic`/`distortion`, four coefficients, floats written `0.` and
/// `6.57591187e+002`, and no image size: read with the size given from elsewhere.
#[test]
fn manus_calibration_xml_reads_with_an_image_size_from_elsewhere() -> TestResult {
    use armcal_vision::intrinsics::load_intrinsics;
    let path = fixture("intrinsics/manus_calibration.xml");
    let cam = load_intrinsics(&path, Some((640, 480)))?;
    assert_eq!((cam.width_px, cam.height_px), (640, 480));
    assert_eq!((cam.fx, cam.fy), (657.591187, 660.952637));
    assert_eq!((cam.cx, cam.cy), (316.504272, 227.605789));
    assert_eq!(
        cam.dist,
        [
            -0.0149060376,
            0.205916256,
            -0.0057680821,
            -0.00843471102,
            0.0
        ]
    );
    let err = load_intrinsics(&path, None)
        .err()
        .ok_or("no size")?
        .to_string();
    assert!(
        err.contains("manus_calibration.xml") && err.contains("image_width"),
        "{err}"
    );
    Ok(())
}

fn synthetic_views(
    cam: &CameraModel,
    n_views: usize,
    noise_px: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<armcal_vision::camcal::CalibrationView>, Box<dyn std::error::Error>> {
    let grid: Vec<Point3<f64>> = (0..9)
        .flat_map(|j| (0..12).map(move |i| Point3::new(i as f64 * 0.02, j as f64 * 0.02, 0.0)))
        .collect();
    let centre = Vector3::new(0.11, 0.08, 0.0);
    let mut views = Vec::new();
    while views.len() < n_views {
        let tilt = UnitQuaternion::from_euler_angles(
            rng.random_range(-0.6..0.6),
            rng.random_range(-0.6..0.6),
            rng.random_range(-3.0..3.0),
        );
        let t = Vector3::new(
            rng.random_range(-0.08..0.08),
            rng.random_range(-0.06..0.06),
            rng.random_range(0.45..0.8),
        );
        // Rotate the board about its centre, then place the centre at t.
        let pose = Isometry3::from_parts(Translation3::from(t - tilt * centre), tilt);
        let px = project_all(cam, &pose, &grid, noise_px, rng)?;
        if px.iter().all(|p| cam.contains(p, 0.0)) {
            views.push(armcal_vision::camcal::CalibrationView {
                object_points: grid.clone(),
                image_px: px,
            });
        }
    }
    Ok(views)
}

#[test]
fn camcal_recovers_a_known_camera_from_synthetic_views() -> TestResult {
    use armcal_vision::camcal::{CamcalOptions, calibrate_camera};
    let mut truth = CameraModel::pinhole(1280, 1024, 1510.0, 1495.0, 652.0, 498.0);
    truth.dist = [-0.21, 0.12, 0.0012, -0.0007, -0.03];
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // 0.05 px: the corner RMS measured on the rendered board with the saddle-point refiner.
    let views = synthetic_views(&truth, 25, 0.05, &mut rng)?;
    let cal = calibrate_camera(&views, 1280, 1024, &CamcalOptions::default())?;
    let c = &cal.camera;
    let pairs = [
        (c.fx, truth.fx),
        (c.fy, truth.fy),
        (c.cx, truth.cx),
        (c.cy, truth.cy),
    ];
    for (k, (got, want)) in pairs.into_iter().enumerate() {
        let (err, sigma) = (got - want, cal.intrinsics_std[k]);
        assert!(
            err.abs() < 0.5,
            "param {k}: {got} vs {want} (start {:?})",
            cal.initial_fx_fy_cx_cy
        );
        assert!(
            err.abs() < 3.0 * sigma,
            "param {k}: error {err} > 3σ = {}",
            3.0 * sigma
        );
    }
    assert!(cal.used.iter().all(|u| *u));
    assert!(
        (cal.rms_px - 0.05 * 2f64.sqrt()).abs() < 0.015,
        "rms {}",
        cal.rms_px
    );
    // The model over the image area the views cover, not the coefficients: pixel → normalised ray.
    let mut worst = 0.0_f64;
    for px in views.iter().flat_map(|v| v.image_px.iter()) {
        let (a, b) = (truth.pixel_to_normalized(px), c.pixel_to_normalized(px));
        worst = worst.max((a - b).norm() * truth.fx);
    }
    assert!(worst < 1.0, "undistortion differs by {worst} px");
    assert!(
        cal.intrinsics_std[0] > 0.0 && cal.intrinsics_std[0] < 0.5,
        "σ(fx) {}",
        cal.intrinsics_std[0]
    );
    // Too few views is an error, not a guess.
    assert!(calibrate_camera(&views[..2], 1280, 1024, &CamcalOptions::default()).is_err());
    Ok(())
}

pub(super) fn photo_board() -> BoardSpec {
    BoardSpec {
        squares_x: 20,
        squares_y: 20,
        square_length_m: 0.004,
        marker_length_m: 0.0032,
        dictionary: "DICT_4X4_1000".into(),
        legacy: false,
        base_from_board: Isometry3::identity(),
    }
}

pub(super) fn read_json(name: &str) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    Ok(serde_json::from_str(&std::fs::read_to_string(fixture(
        name,
    ))?)?)
}

/// OpenCV's corners of one photo: id → pixel.
pub(super) fn opencv_corners(
    json: &serde_json::Value,
    image: &str,
) -> Result<std::collections::HashMap<u32, Point2<f64>>, Box<dyn std::error::Error>> {
    let views = json["views"].as_array().ok_or("views")?;
    let view = views
        .iter()
        .find(|v| v["image"] == image)
        .ok_or("image not in fixture")?;
    let ids = view["ids"].as_array().ok_or("ids")?;
    let px = view["corners_px"].as_array().ok_or("corners_px")?;
    let mut out = std::collections::HashMap::new();
    for (id, p) in ids.iter().zip(px) {
        let id = u32::try_from(id.as_u64().ok_or("id")?)?;
        out.insert(
            id,
            Point2::new(p[0].as_f64().ok_or("x")?, p[1].as_f64().ok_or("y")?),
        );
    }
    Ok(out)
}

/// Mean offset, RMS difference and count of the corners both detectors found.
fn compare_corners(
    ours: &armcal_vision::board::BoardCorners,
    theirs: &std::collections::HashMap<u32, Point2<f64>>,
) -> (nalgebra::Vector2<f64>, f64, usize) {
    let diffs: Vec<nalgebra::Vector2<f64>> = ours
        .ids
        .iter()
        .zip(&ours.image_px)
        .filter_map(|(id, p)| theirs.get(id).map(|q| p - q))
        .collect();
    let n = diffs.len().max(1) as f64;
    let mean = diffs.iter().sum::<nalgebra::Vector2<f64>>() / n;
    let rms = (diffs.iter().map(|d| d.norm_squared()).sum::<f64>() / n).sqrt();
    (mean, rms, diffs.len())
}

#[test]
fn photo_corners_agree_with_opencv() -> TestResult {
    use armcal_vision::board::{CornerRefiner, detect_corners_with};
    let json = read_json("opencv/charuco_corners.json")?;
    let spec = photo_board();
    for image in ["cal01.jpg", "cal12.jpg"] {
        let gray = image::open(fixture(&format!("photos/{image}")))?.to_luma8();
        let theirs = opencv_corners(&json, image)?;
        for refiner in [CornerRefiner::SaddlePoint, CornerRefiner::CenterOfMass] {
            let ours = detect_corners_with(&spec, &gray, refiner)?
                .map_err(|r| format!("{image}: {r:?}"))?;
            let (mean, rms, common) = compare_corners(&ours, &theirs);
            eprintln!(
                "{image} {refiner:?}: ours {} opencv {} common {common}, mean offset ({:+.3}, {:+.3}) px, rms diff {rms:.3} px",
                ours.ids.len(),
                theirs.len(),
                mean.x,
                mean.y
            );
            assert!(
                common * 10 >= theirs.len() * 8,
                "{image}: only {common} of OpenCV's {} corners",
                theirs.len()
            );
            assert!(
                mean.norm() < 0.15,
                "{image} {refiner:?}: systematic offset {mean:?} (pixel convention)"
            );
            assert!(rms < 0.5, "{image} {refiner:?}: rms difference {rms} px");
        }
    }
    Ok(())
}

fn views_from_opencv(
    json: &serde_json::Value,
    spec: &BoardSpec,
) -> Result<(Vec<String>, Vec<armcal_vision::camcal::CalibrationView>), Box<dyn std::error::Error>>
{
    let mut names = Vec::new();
    let mut views = Vec::new();
    for v in json["views"].as_array().ok_or("views")? {
        let image = v["image"].as_str().ok_or("image")?;
        let corners = opencv_corners(json, image)?;
        let mut ids: Vec<u32> = corners.keys().copied().collect();
        ids.sort_unstable();
        let object_points = ids
            .iter()
            .map(|id| spec.corner_position(*id).ok_or("id"))
            .collect::<Result<_, _>>()?;
        let image_px = ids.iter().map(|id| corners[id]).collect();
        names.push(image.to_string());
        views.push(armcal_vision::camcal::CalibrationView {
            object_points,
            image_px,
        });
    }
    Ok((names, views))
}

#[test]
fn camcal_on_opencv_corners_matches_cv_calibrate_camera() -> TestResult {
    use armcal_vision::camcal::{CamcalOptions, calibrate_camera};
    let corners = read_json("opencv/charuco_corners.json")?;
    let reference = read_json("opencv/charuco_calibration.json")?;
    let (names, views) = views_from_opencv(&corners, &photo_board())?;
    let options = CamcalOptions {
        reject_outlier_views: false,
        reject_outlier_points: false,
        ..CamcalOptions::default()
    };
    let cal = calibrate_camera(&views, 1280, 1024, &options)?;
    let cv = &reference["calibrations"]["k1k2p1p2k3"];
    let num = |k: &str| cv[k].as_f64().ok_or(format!("fixture: {k}"));
    let used: Vec<&String> = names
        .iter()
        .zip(&cal.used)
        .filter(|(_, u)| **u)
        .map(|(n, _)| n)
        .collect();
    let cv_views: Vec<&str> = reference["views"]
        .as_array()
        .ok_or("views")?
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert_eq!(used, cv_views, "the same views must be used as by OpenCV");
    let c = &cal.camera;
    eprintln!(
        "ours: rms {:.4} fx {:.2} fy {:.2} cx {:.2} cy {:.2} dist {:?}\nopencv: rms {:.4} fx {:.2} fy {:.2} cx {:.2} cy {:.2}",
        cal.rms_px,
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.dist,
        num("rms_px")?,
        num("fx")?,
        num("fy")?,
        num("cx")?,
        num("cy")?
    );
    assert!(
        (cal.rms_px - num("rms_px")?).abs() < 0.005 * num("rms_px")?,
        "rms {} vs OpenCV {}",
        cal.rms_px,
        num("rms_px")?
    );
    // The two models over the image: normalised rays of a pixel grid, in pixels (× fx).
    let grid = reference["grid_px"].as_array().ok_or("grid_px")?;
    let und = cv["undistorted_normalized"]
        .as_array()
        .ok_or("undistorted_normalized")?;
    let mut worst = 0.0_f64;
    for (g, u) in grid.iter().zip(und) {
        let px = Point2::new(g[0].as_f64().ok_or("g")?, g[1].as_f64().ok_or("g")?);
        let theirs = Point2::new(u[0].as_f64().ok_or("u")?, u[1].as_f64().ok_or("u")?);
        worst = worst.max((c.pixel_to_normalized(&px) - theirs).norm() * c.fx);
    }
    eprintln!("undistortion over the image: worst difference {worst:.3} px");
    assert!(
        worst < 1.0,
        "undistortion differs from OpenCV's by {worst} px"
    );
    for (k, key) in ["fx", "fy", "cx", "cy"].iter().enumerate() {
        let diff = [c.fx, c.fy, c.cx, c.cy][k] - num(key)?;
        assert!(diff.abs() < 0.1, "{key}: ours − OpenCV = {diff}");
    }
    Ok(())
}

/// Largest difference (pixels, × fx) between a model's normalised rays and OpenCV's on the reference grid,
/// over all grid points and over those within `COVERED_PX` of a corner used in the calibration.
fn undistortion_difference(
    camera: &CameraModel,
    reference: &serde_json::Value,
    label: &str,
    corners: &[Point2<f64>],
) -> Result<(f64, f64), Box<dyn std::error::Error>> {
    const COVERED_PX: f64 = 40.0;
    let grid = reference["grid_px"].as_array().ok_or("grid_px")?;
    let und = reference["calibrations"][label]["undistorted_normalized"]
        .as_array()
        .ok_or("undistorted")?;
    let (mut all, mut covered) = (0.0_f64, 0.0_f64);
    for (g, u) in grid.iter().zip(und) {
        let px = Point2::new(g[0].as_f64().ok_or("g")?, g[1].as_f64().ok_or("g")?);
        let theirs = Point2::new(u[0].as_f64().ok_or("u")?, u[1].as_f64().ok_or("u")?);
        let d = (camera.pixel_to_normalized(&px) - theirs).norm() * camera.fx;
        all = all.max(d);
        if corners.iter().any(|c| (c - px).norm() < COVERED_PX) {
            covered = covered.max(d);
        }
    }
    Ok((all, covered))
}

#[test]
#[ignore = "needs the shared photos: ARMCAL_CHARUCO_PHOTOS, by default ../shared/data/charuco-photos/images from the repository root"]
fn calibrate_the_shared_photos_and_compare_with_opencv() -> TestResult {
    use armcal_vision::board::detect_corners;
    use armcal_vision::camcal::{CalibrationView, CamcalOptions, calibrate_camera};
    // Relative paths are taken from the repository root.
    let repo_root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = repo_root.join(
        std::env::var("ARMCAL_CHARUCO_PHOTOS")
            .unwrap_or_else(|_| "../shared/data/charuco-photos/images".into()),
    );
    let reference = read_json("opencv/charuco_calibration.json")?;
    let cv_corners = read_json("opencv/charuco_corners.json")?;
    let spec = photo_board();
    let mut views = Vec::new();
    for i in 1..=22 {
        let name = format!("cal{i:02}.jpg");
        let gray = image::open(PathBuf::from(&dir).join(&name))?.to_luma8();
        match detect_corners(&spec, &gray)? {
            Ok(c) => {
                let (mean, rms, common) = compare_corners(&c, &opencv_corners(&cv_corners, &name)?);
                eprintln!(
                    "{name}: {} corners, {common} shared with OpenCV: offset ({:+.3}, {:+.3}), rms diff {rms:.3} px",
                    c.ids.len(),
                    mean.x,
                    mean.y
                );
                views.push(CalibrationView {
                    object_points: c.object_points,
                    image_px: c.image_px,
                });
            }
            Err(r) => {
                eprintln!("{name}: rejected: {r:?}");
                views.push(CalibrationView {
                    object_points: vec![],
                    image_px: vec![],
                });
            }
        }
    }
    for (fix_k3, label) in [(false, "clean_k1k2p1p2k3"), (true, "clean_fix_k3")] {
        let cal = calibrate_camera(
            &views,
            1280,
            1024,
            &CamcalOptions {
                fix_k3,
                ..CamcalOptions::default()
            },
        )?;
        let c = &cal.camera;
        let used_px: Vec<Point2<f64>> = views
            .iter()
            .zip(&cal.used)
            .filter(|(_, u)| **u)
            .flat_map(|(v, _)| v.image_px.clone())
            .collect();
        let (all, covered) = undistortion_difference(c, &reference, label, &used_px)?;
        let cv = &reference["calibrations"][label];
        let f = |k: &str| cv[k].as_f64().unwrap_or(f64::NAN);
        let per_view: Vec<String> = cal
            .per_view_rms_px
            .iter()
            .map(|r| r.map_or("-".into(), |r| format!("{r:.2}")))
            .collect();
        eprintln!(
            "fix_k3={fix_k3}: views {}/22, rms {:.4} px, per view {per_view:?}\n  ours   fx {:.2} fy {:.2} cx {:.2} cy {:.2} dist {:.4?}\n  σ {:.3?}\n  OpenCV {label}: rms {:.4} fx {:.2} fy {:.2} cx {:.2} cy {:.2} dist {:.4?}\n  undistortion difference: {covered:.2} px where corners were seen, {all:.2} px over the whole image",
            cal.used.iter().filter(|u| **u).count(),
            cal.rms_px,
            c.fx,
            c.fy,
            c.cx,
            c.cy,
            c.dist,
            cal.intrinsics_std,
            f("rms_px"),
            f("fx"),
            f("fy"),
            f("cx"),
            f("cy"),
            cv["dist"]
        );
        let mut theirs = c.clone();
        (theirs.fx, theirs.fy, theirs.cx, theirs.cy) = (f("fx"), f("fy"), f("cx"), f("cy"));
        for (k, d) in theirs.dist.iter_mut().enumerate() {
            *d = cv["dist"][k].as_f64().ok_or("dist")?;
        }
        let aligned = aligned_ray_difference(c, &theirs, &used_px);
        let cross = cross_reprojection_rms(&theirs, &views, &cal.used)?;
        eprintln!(
            "  after the best rotation between the two ray bundles: max {:.3} px, rms {:.3} px over the seen corners; OpenCV's model on our corners (poses refitted): rms {cross:.4} px vs ours {:.4}",
            aligned.0, aligned.1, cal.rms_px
        );
        assert!(cal.rms_px < 1.5, "rms {}", cal.rms_px);
        assert!(
            cross < cal.rms_px * 1.2,
            "OpenCV's model fits our corners much worse: {cross}"
        );
    }
    // Same experiment with only the corners OpenCV also found.
    let mut restricted = Vec::new();
    for (i, v) in views.iter().enumerate() {
        let theirs = opencv_corners(&cv_corners, &format!("cal{:02}.jpg", i + 1))?;
        let keep: Vec<usize> = (0..v.image_px.len())
            .filter(|&k| theirs.values().any(|q| (q - v.image_px[k]).norm() < 3.0))
            .collect();
        restricted.push(CalibrationView {
            object_points: keep.iter().map(|&k| v.object_points[k]).collect(),
            image_px: keep.iter().map(|&k| v.image_px[k]).collect(),
        });
    }
    let cal = calibrate_camera(&restricted, 1280, 1024, &CamcalOptions::default())?;
    let c = &cal.camera;
    eprintln!(
        "our corners at OpenCV's ids only: views {}, rms {:.4}, fx {:.2} fy {:.2} cx {:.2} cy {:.2}",
        cal.used.iter().filter(|u| **u).count(),
        cal.rms_px,
        c.fx,
        c.fy,
        c.cx,
        c.cy
    );
    Ok(())
}

/// Max and RMS difference (pixels, × fx) of the rays of two models at the given pixels after the best rotation (Kabsch).
fn aligned_ray_difference(a: &CameraModel, b: &CameraModel, pixels: &[Point2<f64>]) -> (f64, f64) {
    let ra: Vec<Vector3<f64>> = pixels.iter().map(|p| a.unproject(p)).collect();
    let rb: Vec<Vector3<f64>> = pixels.iter().map(|p| b.unproject(p)).collect();
    let h = ra
        .iter()
        .zip(&rb)
        .fold(nalgebra::Matrix3::zeros(), |h, (x, y)| {
            h + y * x.transpose()
        });
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return (f64::INFINITY, f64::INFINITY);
    };
    let mut fix = nalgebra::Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        fix[(2, 2)] = -1.0;
    }
    let r = u * fix * v_t;
    let d: Vec<f64> = ra
        .iter()
        .zip(&rb)
        .map(|(x, y)| (r * x - y).norm() * a.fx)
        .collect();
    let rms = (d.iter().map(|v| v * v).sum::<f64>() / d.len().max(1) as f64).sqrt();
    (d.iter().copied().fold(0.0, f64::max), rms)
}

/// RMS reprojection error of `camera` on the used views, each pose refitted by PnP.
fn cross_reprojection_rms(
    camera: &CameraModel,
    views: &[armcal_vision::camcal::CalibrationView],
    used: &[bool],
) -> Result<f64, Box<dyn std::error::Error>> {
    let (mut sq, mut n) = (0.0, 0);
    for (v, _) in views.iter().zip(used).filter(|(_, u)| **u) {
        let sol = solve_pnp(camera, &v.object_points, &v.image_px, None)?;
        sq += sol.rms_px * sol.rms_px * v.image_px.len() as f64;
        n += v.image_px.len();
    }
    Ok((sq / n.max(1) as f64).sqrt())
}
