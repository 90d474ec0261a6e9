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
        let Walked {
            frames,
            axes,
            trig,
        } = walked;
        let from = from.min(frames.len());
        frames.resize(n, Frame::identity());
        axes.resize(n, (Vector3::zeros(), Vector3::zeros()));
        trig.resize(n, UNKNOWN);
        for i in from..n {
            let e = &self.elems[i];
            let mut f = match e.parent {
                Some(p) if p < i => frames[p],
                _ => Frame::identity(),
            };
            let k = match e.motion {
                Motion::Trans(k) | Motion::Rot(k) => k,
            };
            axes[i] = (f.col(k), f.origin);
            let x = v[i];
            match e.motion {
                // A translation needs no sine; a zero angle leaves the frame as it is.
                Motion::Trans(_) => f.apply(e.motion, x, 1.0, 0.0),
                Motion::Rot(_) if x == 0.0 => {}
                Motion::Rot(_) => {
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
                    f.apply(e.motion, x, t.1, t.2);
                }
            }
            frames[i] = f;
        }
    }
}
