//! Walking the tree: the frame after every motion, and the world axis and origin of each, at given
//! motion values. The sines and cosines of the rotations are kept: those of the motions whose value is
//! a parameter alone from the last [`Tree::refresh`], and those of the last walk for a walk redone from
//! a motion on (after the deflections), so that only the rotations whose value changed are recomputed.

use nalgebra::Vector3;

use super::{Drive, Tree};
use crate::chain::{Frame, Motion};

/// The frames and axes of one walk, and the value, cosine and sine each rotation was walked at.
#[derive(Debug, Clone, Default)]
pub(crate) struct Walked {
    pub(crate) frames: Vec<Frame>,
    pub(crate) axes: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// `(value, cos, sin)` per motion (`value` NaN when not known).
    trig: Vec<(f64, f64, f64)>,
}

/// A `(value, cos, sin)` that matches no value.
const UNKNOWN: (f64, f64, f64) = (f64::NAN, 1.0, 0.0);

impl Tree {
    /// Keeps the sines and cosines of the rotations whose value is a parameter alone (`p` are the
    /// parameter values the tree will be evaluated at; a walk at other values recomputes them).
    pub(crate) fn refresh(&mut self, p: &[f64]) {
        let fixed = self
            .elems
            .iter()
            .map(|e| {
                let constant = matches!(e.drive, Drive::None) && e.compliant.is_none();
                match (e.motion, constant) {
                    (Motion::Rot(_), true) => {
                        // The value as `values` makes it (0 + the parameter).
                        let v = 0.0 + e.param.and_then(|k| p.get(k)).copied().unwrap_or(0.0);
                        let (s, c) = v.sin_cos();
                        (v, c, s)
                    }
                    _ => UNKNOWN,
                }
            })
            .collect();
        self.fixed_trig = fixed;
    }

    /// Continues (or redoes) a walk from motion `from` on: `walked` keeps the frames and axes of the
    /// motions before it, which must not depend on the motions from `from` on (motions are in
    /// topological order, parents first).
    pub(crate) fn walk_on(&self, v: &[f64], from: usize, walked: &mut Walked) {
        let n = self.elems.len().min(v.len());
        let Walked { frames, axes, trig } = walked;
        let from = from.min(frames.len());
        frames.resize(n, Frame::identity());
        axes.resize(n, (Vector3::zeros(), Vector3::zeros()));
        trig.resize(n, UNKNOWN);
        let id = Frame::identity();
        for i in from..n {
            let e = &self.elems[i];
            let x = v[i];
            // The sine and cosine of a rotation (none for a translation; a zero angle leaves the frame
            // as it is).
            let (c, sn) = match e.motion {
                Motion::Rot(_) if x != 0.0 => {
                    let t = &mut trig[i];
                    if t.0 != x {
                        *t = match self.fixed_trig.get(i) {
                            Some(&fixed) if fixed.0 == x => fixed,
                            _ => {
                                let (s, c) = x.sin_cos();
                                (x, c, s)
                            }
                        };
                    }
                    (t.1, t.2)
                }
                _ => (1.0, 0.0),
            };
            // The parent's frame, read and written field by field (a whole-frame copy through the
            // stack stalls on mismatched store and load widths), each arm with constant indices.
            let parent = match e.parent {
                Some(p) if p < i => &frames[p],
                _ => &id,
            };
            let (c0, c1, c2, o) = (
                parent.cols[0],
                parent.cols[1],
                parent.cols[2],
                parent.origin,
            );
            let (axis, cols, origin) = match e.motion {
                Motion::Trans(0) => (c0, [c0, c1, c2], o + c0 * x),
                Motion::Trans(1) => (c1, [c0, c1, c2], o + c1 * x),
                Motion::Trans(_) => (c2, [c0, c1, c2], o + c2 * x),
                Motion::Rot(_) if x == 0.0 => {
                    let k = match e.motion {
                        Motion::Trans(k) | Motion::Rot(k) => k,
                    };
                    ([c0, c1, c2][k.min(2)], [c0, c1, c2], o)
                }
                Motion::Rot(0) => (c0, [c0, c1 * c + c2 * sn, c2 * c - c1 * sn], o),
                Motion::Rot(1) => (c1, [c0 * c - c2 * sn, c1, c2 * c + c0 * sn], o),
                Motion::Rot(_) => (c2, [c0 * c + c1 * sn, c1 * c - c0 * sn, c2], o),
            };
            let a = &mut axes[i];
            a.0 = axis;
            a.1 = o;
            let out = &mut frames[i];
            out.cols[0] = cols[0];
            out.cols[1] = cols[1];
            out.cols[2] = cols[2];
            out.origin = origin;
        }
    }
}
