//! The ChArUco board: its drawing and layout (against OpenCV), detection and the board pose.

use super::*;

#[test]
fn svg_is_true_scale_and_marks_the_base() -> TestResult {
    let svg = board_svg(&small()?)?;
    assert!(svg.starts_with("<svg") && svg.contains("mm\"") && svg.contains("robot base"));
    // 7×5 board: 17 black squares + 17 marker squares.
    assert!(svg.matches("<rect").count() > 17 + 17 * 12);
    Ok(())
}

#[test]
fn rendered_board_is_detected_at_the_true_pose_even_half_hidden() -> TestResult {
    let spec = small()?;
    let camera = CameraModel::manus_default();
    let camera_from_board = Isometry3::from_parts(
        Translation3::new(-0.1, -0.06, 0.45),
        UnitQuaternion::from_euler_angles(0.35, -0.2, 0.1),
    );
    let mut img = render_board(&spec, &camera, &camera_from_board, 3, 1.0)?;
    let corners = detect_corners(&spec, &img)?.map_err(|r| format!("{r:?}"))?;
    assert!(
        corners.ids.len() >= 20,
        "found {} of 24 corners",
        corners.ids.len()
    );
    let mut bias = nalgebra::Vector2::zeros();
    let mut rms = 0.0;
    for (p, obj) in corners.image_px.iter().zip(&corners.object_points) {
        let truth = camera.project(&(camera_from_board * obj)).ok_or("behind")?;
        let e = p - truth;
        assert!(e.norm() < 0.3, "corner error {e:?}");
        rms += e.norm_squared() / corners.ids.len() as f64;
        bias += e / corners.ids.len() as f64;
    }
    assert!(
        bias.norm() < 0.05,
        "systematic offset {bias:?}: pixel convention"
    );
    assert!(rms.sqrt() < 0.15, "corner RMS {} px", rms.sqrt());
    let BoardDetection::Found(pose) = board_pose_from_corners(&spec, &camera, corners) else {
        return Err("no pose".into());
    };
    let dt =
        (pose.camera_from_board.translation.vector - camera_from_board.translation.vector).norm();
    eprintln!(
        "rendered board: {} corners, PnP rms {:.3} px, translation error {:.3} mm",
        pose.n_corners,
        pose.rms_px,
        dt * 1e3
    );
    assert!(dt < 1e-3, "translation error {dt} m");
    let expected_base = camera_from_board * spec.base_from_board.inverse();
    assert!(
        (pose.camera_from_base.translation.vector - expected_base.translation.vector).norm() < 2e-3
    );
    // An "arm" hides the right half of the image: still a pose from the rest.
    for (u, _, px) in img.enumerate_pixels_mut() {
        if u > 330 {
            px.0 = [60];
        }
    }
    match detect_board(&spec, &camera, &img)? {
        BoardDetection::Found(pose) => {
            assert!(pose.n_corners >= MIN_BOARD_CORNERS && pose.n_corners < 24)
        }
        BoardDetection::Rejected(r) => {
            return Err(format!("half-hidden board rejected: {r:?}").into());
        }
    }
    // Nothing to see: a rejection, not an error.
    let blank = GrayImage::from_pixel(640, 480, image::Luma([128]));
    assert!(matches!(
        detect_board(&spec, &camera, &blank)?,
        BoardDetection::Rejected(_)
    ));
    Ok(())
}

#[test]
fn toml_round_trip_and_errors_name_the_key() -> TestResult {
    let spec = small()?;
    assert!(
        (spec.base_from_board.translation.vector - Vector3::new(0.15, -0.1, 0.005)).norm() < 1e-12
    );
    let again = BoardSpec::from_toml_str(&spec.to_toml()?, &PathBuf::from("again.toml"))?;
    assert_eq!(again.squares_x, 7);
    assert!(
        again
            .base_from_board
            .rotation
            .angle_to(&spec.base_from_board.rotation)
            < 1e-9
    );
    let bad_dict = SMALL.replace("DICT_4X4_50", "DICT_9X9_7");
    let err = BoardSpec::from_toml_str(&bad_dict, &PathBuf::from("b.toml"))
        .err()
        .ok_or("must fail")?;
    assert!(
        err.to_string().contains("b.toml") && err.to_string().contains("dictionary"),
        "{err}"
    );
    let typo = SMALL.replace("squares_y", "squares_yy");
    let err = BoardSpec::from_toml_str(&typo, &PathBuf::from("t.toml"))
        .err()
        .ok_or("must fail")?;
    assert!(
        err.to_string().contains("t.toml") && err.to_string().contains("line"),
        "{err}"
    );
    let too_big = SMALL.replace("marker_length_m = 0.022", "marker_length_m = 0.04");
    assert!(BoardSpec::from_toml_str(&too_big, &PathBuf::from("m.toml")).is_err());
    Ok(())
}

#[test]
fn a_board_for_the_camera_alone_needs_no_base_pose() -> TestResult {
    let start = SMALL
        .find("[base_from_board]")
        .ok_or("SMALL has a base pose")?;
    let bare = &SMALL[..start];
    let err = BoardSpec::from_toml_str(bare, &PathBuf::from("bare.toml"))
        .err()
        .ok_or("the robot's board needs its pose in the base frame")?;
    assert!(
        err.to_string().contains("bare.toml") && err.to_string().contains("base_from_board"),
        "{err}"
    );
    let spec = BoardSpec::from_toml_str_for_intrinsics(bare, &PathBuf::from("bare.toml"))?;
    assert_eq!((spec.squares_x, spec.squares_y), (7, 5));
    assert_eq!(spec.base_from_board, nalgebra::Isometry3::identity());
    // With the pose given, both read the same board.
    assert_eq!(
        BoardSpec::from_toml_str_for_intrinsics(SMALL, &PathBuf::from("s.toml"))?,
        small()?
    );
    Ok(())
}

#[test]
fn marker_ids_match_calib_targets_layout() -> TestResult {
    for (sx, sy, dict) in [
        (7, 5, "DICT_4X4_50"),
        (20, 20, "DICT_4X4_1000"),
        (5, 8, "DICT_4X4_50"),
    ] {
        let spec = BoardSpec {
            squares_x: sx,
            squares_y: sy,
            dictionary: dict.into(),
            ..small()?
        };
        let dictionary = spec.resolved_dictionary()?;
        let theirs = calib_targets::charuco::CharucoBoard::new(
            calib_targets::charuco::CharucoBoardSpec::new(sy, sx, 1.0, 0.75, dictionary),
        )?;
        assert_eq!(spec.marker_count(), theirs.marker_count());
        for j in 0..sy {
            for i in 0..sx {
                let coord = calib_targets::core::Coord::new(i as i32, j as i32);
                assert_eq!(
                    spec.marker_id_at(i, j),
                    theirs.marker_id_at(coord),
                    "square ({i},{j}) of {sx}x{sy}"
                );
            }
        }
    }
    Ok(())
}

#[test]
fn intensity_layout() -> TestResult {
    let spec = small()?;
    let s = spec.square_length_m;
    let at = |x: f64, y: f64| board_intensity_at(&spec, Point2::new(x * s, y * s));
    assert_eq!(
        at(0.5, 0.5),
        Some(0.0),
        "top-left square is black (current layout)"
    );
    assert_eq!(
        at(1.02, 0.5),
        Some(1.0),
        "white margin of the marker square"
    );
    assert_eq!(at(1.5, 0.5 - 0.35), Some(0.0), "marker border is black");
    assert_eq!(at(-0.01, 0.5), None);
    assert_eq!(at(7.01, 0.5), None);
    let legacy = BoardSpec {
        squares_y: 6,
        legacy: true,
        ..spec.clone()
    };
    assert_eq!(
        board_intensity_at(&legacy, Point2::new(0.5 * s, 0.5 * s)).map(|v| v > 0.5),
        Some(true)
    );
    assert_eq!(legacy.marker_id_at(0, 0), Some(0));
    // Marker 0 of DICT_4X4_50 decodes from the drawn bits.
    let dict = spec.resolved_dictionary()?;
    let bits = dict.marker_size();
    let cell = spec.marker_length_m / (bits + 2) as f64;
    let origin = Point2::new(
        s + 0.5 * (s - spec.marker_length_m),
        0.5 * (s - spec.marker_length_m),
    );
    let mut code = 0_u64;
    for by in 0..bits {
        for bx in 0..bits {
            let p =
                origin + nalgebra::Vector2::new((bx as f64 + 1.5) * cell, (by as f64 + 1.5) * cell);
            if board_intensity_at(&spec, p) == Some(0.0) {
                code |= 1 << (by * bits + bx);
            }
        }
    }
    assert_eq!(code, dict.codes()[0]);
    Ok(())
}

#[test]
fn board_layout_matches_opencv_generate_image() -> TestResult {
    // cv2.aruco.CharucoBoard(...).generateImage at 40 px per square, no margin (tools/opencv/charuco_reference.py).
    for (file, squares_y, legacy) in [
        ("board_7x5_4x4_50.png", 5, false),
        ("board_7x6_legacy.png", 6, true),
    ] {
        let spec = BoardSpec {
            squares_y,
            legacy,
            ..small()?
        };
        let layout = spec.layout()?;
        let img = image::open(fixture(&format!("opencv/{file}")))?.to_luma8();
        assert_eq!((img.width(), img.height()), (7 * 40, squares_y * 40));
        let px_m = spec.square_length_m / 40.0;
        let (mut interior, mut mismatches) = (0, 0);
        for v in 1..img.height() - 1 {
            for u in 1..img.width() - 1 {
                let value = img.get_pixel(u, v).0[0];
                // Pixels on an edge are rasterisation choices; compare the ones inside a uniform 3×3 patch.
                let uniform = (0..3)
                    .all(|dv| (0..3).all(|du| img.get_pixel(u + du - 1, v + dv - 1).0[0] == value));
                if !uniform {
                    continue;
                }
                interior += 1;
                let p = Point2::new((f64::from(u) + 0.5) * px_m, (f64::from(v) + 0.5) * px_m);
                let ours = layout.intensity_at(p).ok_or("inside the board")?;
                if (ours > 0.5) != (value > 127) {
                    mismatches += 1;
                }
            }
        }
        assert!(interior > 40_000, "{file}: only {interior} interior pixels");
        assert_eq!(
            mismatches, 0,
            "{file}: {mismatches} of {interior} interior pixels differ from OpenCV"
        );
    }
    Ok(())
}

#[test]
fn a_wrong_corner_is_dropped_before_the_board_pose() -> TestResult {
    let spec = small()?;
    let camera = CameraModel::manus_default();
    let truth = Isometry3::from_parts(
        Translation3::new(-0.1, -0.06, 0.45),
        UnitQuaternion::from_euler_angles(0.35, -0.2, 0.1),
    );
    let img = render_board(&spec, &camera, &truth, 3, 1.0)?;
    let mut corners = detect_corners(&spec, &img)?.map_err(|r| format!("{r:?}"))?;
    let n = corners.ids.len();
    corners.image_px[3].x += 8.0; // e.g. the arm's edge taken for a corner
    let BoardDetection::Found(pose) = board_pose_from_corners(&spec, &camera, corners) else {
        return Err("no pose".into());
    };
    assert_eq!(
        pose.n_corners,
        n - 1,
        "the displaced corner must be dropped"
    );
    assert!(pose.rms_px < 0.15, "rms {}", pose.rms_px);
    let dt = (pose.camera_from_board.translation.vector - truth.translation.vector).norm();
    assert!(dt < 1e-3, "translation error {dt} m");
    Ok(())
}

#[test]
fn camera_from_base_covariance_matches_the_scatter() -> TestResult {
    // Noisy corners → many board poses: the Mahalanobis² of the camera_from_base error averages 6 only if the
    // PnP covariance and its propagation through board_from_base (a 0.18 m lever arm here) are right.
    use armcal_vision::board::BoardCorners;
    let spec = small()?;
    let camera = camera();
    let camera_from_board = Isometry3::from_parts(
        Translation3::new(-0.1, -0.06, 0.5),
        UnitQuaternion::from_euler_angles(0.4, -0.25, 0.3),
    );
    let truth = camera_from_board * spec.base_from_board.inverse();
    let ids: Vec<u32> = (0..24).collect();
    let object_points: Vec<Point3<f64>> = ids
        .iter()
        .map(|i| spec.corner_position(*i).ok_or("id"))
        .collect::<Result<_, _>>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut sum_d2, trials) = (0.0, 300);
    for _ in 0..trials {
        let image_px = project_all(&camera, &camera_from_board, &object_points, 0.3, &mut rng)?;
        let corners = BoardCorners {
            ids: ids.clone(),
            image_px,
            object_points: object_points.clone(),
        };
        let BoardDetection::Found(pose) = board_pose_from_corners(&spec, &camera, corners) else {
            return Err("no pose".into());
        };
        let dt = pose.camera_from_base.translation.vector - truth.translation.vector;
        let dw = (pose.camera_from_base.rotation * truth.rotation.inverse()).scaled_axis();
        let e = Vector6::new(dt.x, dt.y, dt.z, dw.x, dw.y, dw.z);
        let info = pose.covariance.try_inverse().ok_or("singular covariance")?;
        sum_d2 += (e.transpose() * info * e)[(0, 0)];
    }
    let mean = sum_d2 / f64::from(trials);
    assert!(
        (4.8..7.5).contains(&mean),
        "mean Mahalanobis² {mean}, expected ≈ 6"
    );
    Ok(())
}

#[test]
fn legacy_board_with_even_rows_cannot_be_detected_and_says_so() -> TestResult {
    let spec = BoardSpec {
        squares_y: 6,
        legacy: true,
        ..small()?
    };
    let img = GrayImage::from_pixel(64, 64, image::Luma([128]));
    let err = detect_corners(&spec, &img)
        .err()
        .ok_or("legacy even-row detection must be refused")?;
    assert!(
        matches!(err, VisionError::InvalidBoard { ref key, .. } if key == "legacy"),
        "{err}"
    );
    // Odd rows: the legacy layout equals the current one and is detected normally.
    let odd = BoardSpec {
        legacy: true,
        ..small()?
    };
    assert!(detect_corners(&odd, &img).is_ok());
    Ok(())
}
