//! The elementary motion (a translation along or a rotation about an axis of the current frame) and
//! the frame a walk along a chain or tree carries from one motion to the next.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// An elementary motion along or about axis `k` (0, 1, 2: x, y, z) of the current frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Motion {
    Trans(usize),
    Rot(usize),
}

/// A frame during the walk: rotation columns and origin, in the world.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame {
    pub(crate) cols: [Vector3<f64>; 3],
    pub(crate) origin: Vector3<f64>,
}

impl Frame {
    pub(crate) fn identity() -> Self {
        Frame {
            cols: [Vector3::x(), Vector3::y(), Vector3::z()],
            origin: Vector3::zeros(),
        }
    }

    /// Column `k` (an axis of the frame). Constant indices in each arm let the compiler keep a frame
    /// in registers (an index known only at run time sends it through memory).
    #[inline(always)]
    pub(crate) fn col(&self, k: usize) -> Vector3<f64> {
        match k {
            0 => self.cols[0],
            1 => self.cols[1],
            _ => self.cols[2],
        }
    }

    #[inline(always)]
    pub(crate) fn apply(&mut self, motion: Motion, v: f64, c: f64, s: f64) {
        #[inline(always)]
        fn rotate(a: &mut Vector3<f64>, b: &mut Vector3<f64>, c: f64, s: f64) {
            let (ci, cj) = (*a, *b);
            *a = ci * c + cj * s;
            *b = cj * c - ci * s;
        }
        let [c0, c1, c2] = &mut self.cols;
        match motion {
            Motion::Trans(0) => self.origin += *c0 * v,
            Motion::Trans(1) => self.origin += *c1 * v,
            Motion::Trans(_) => self.origin += *c2 * v,
            Motion::Rot(0) => rotate(c1, c2, c, s),
            Motion::Rot(1) => rotate(c2, c0, c, s),
            Motion::Rot(_) => rotate(c0, c1, c, s),
        }
    }

    pub(crate) fn to_isometry(self) -> Isometry3<f64> {
        let m = Matrix3::from_columns(&self.cols);
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        Isometry3::from_parts(Translation3::from(self.origin), rot)
    }
}
