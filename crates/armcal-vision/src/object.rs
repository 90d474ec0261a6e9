//! A coloured object on the table (the grasping experiment's cube): colour segmentation, the largest
//! blob of the colour, and its centre on the table through W.
//!
//! The silhouette of a cube seen from above and aside is its top face plus the sides facing the
//! camera, and its centroid is close to the image of the cube's centre; the ray through it meets the
//! plane half the object's height above the table (base frame, z up) at the estimated centre.

use image::RgbImage;
use nalgebra::{Isometry3, Point2, Point3};

use crate::CameraModel;
use crate::pattern::HsvRange;
use crate::spheres::segment::{colour_mask_balanced, connected_components};

/// Blobs smaller than this are not the object (pixels).
pub const MIN_OBJECT_AREA_PX: usize = 40;

/// An object found on the table.
#[derive(Debug, Clone, PartialEq)]
pub struct TableObject {
    /// Estimated centre, base frame, metres.
    pub centre_in_base: Point3<f64>,
    /// Centroid of its blob, pixels.
    pub centroid_px: Point2<f64>,
    /// Blob area, pixels.
    pub area_px: usize,
}

/// Why no object was located.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectRejection {
    /// No blob of the colour large enough.
    NotFound,
    /// The blob touches the image border: part of the object is outside the frame.
    CutByBorder,
    /// The sight line through the blob does not meet the table plane in front of the camera.
    NotOnTable,
}

/// The largest blob of `colour` in `image`, located on the table plane `height_m / 2` above it
/// through `camera_from_base` (W).
pub fn locate_on_table(
    image: &RgbImage,
    camera: &CameraModel,
    camera_from_base: &Isometry3<f64>,
    colour: &HsvRange,
    height_m: f64,
) -> Result<TableObject, ObjectRejection> {
    let mask = colour_mask_balanced(image, colour);
    let blobs = connected_components(&mask, image.width(), image.height(), MIN_OBJECT_AREA_PX);
    let blob = blobs.first().ok_or(ObjectRejection::NotFound)?;
    if blob.touches_border {
        return Err(ObjectRejection::CutByBorder);
    }
    let centroid_px = Point2::new(blob.centroid[0], blob.centroid[1]);
    let base_from_camera = camera_from_base.inverse();
    let eye = base_from_camera * Point3::origin();
    let dir = base_from_camera * camera.unproject(&centroid_px);
    let plane_z = 0.5 * height_m;
    if dir.z.abs() < 1e-9 {
        return Err(ObjectRejection::NotOnTable);
    }
    let t = (plane_z - eye.z) / dir.z;
    if t <= 0.0 {
        return Err(ObjectRejection::NotOnTable);
    }
    Ok(TableObject {
        centre_in_base: eye + dir * t,
        centroid_px,
        area_px: blob.area_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn a_blue_disc_below_a_downward_camera_is_found_where_its_ray_meets_the_plane() {
        let camera = CameraModel::manus_default();
        // Camera 0.5 m above the base origin looking straight down (camera z = −base z).
        let base_from_camera = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.5),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        );
        let mut image = RgbImage::from_pixel(640, 480, image::Rgb([120, 118, 112]));
        let (cx, cy) = (400.0, 300.0);
        for y in 0..480u32 {
            for x in 0..640u32 {
                if (f64::from(x) - cx).hypot(f64::from(y) - cy) < 12.0 {
                    image.put_pixel(x, y, image::Rgb([30, 60, 200]));
                }
            }
        }
        let blue = HsvRange {
            hue_min_deg: 200.0,
            hue_max_deg: 250.0,
            saturation_min: 0.4,
            value_min: 0.1,
        };
        let o = locate_on_table(&image, &camera, &base_from_camera.inverse(), &blue, 0.02)
            .expect("found");
        let ray = camera.unproject(&Point2::new(cx, cy));
        let expected = base_from_camera * Point3::from(ray * (0.49 / ray.z));
        assert!(
            (o.centre_in_base - expected).norm() < 2e-4,
            "{o:?} vs {expected}"
        );
        assert!((o.centre_in_base.z - 0.01).abs() < 1e-12);
        let grey = RgbImage::from_pixel(640, 480, image::Rgb([120, 118, 112]));
        assert_eq!(
            locate_on_table(&grey, &camera, &base_from_camera.inverse(), &blue, 0.02),
            Err(ObjectRejection::NotFound)
        );
    }
}
