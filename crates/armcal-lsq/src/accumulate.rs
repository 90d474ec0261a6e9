//! Adding one whitened, robustly weighted block to the upper triangle of JᵀWJ and to JᵀWr.
//!
//! Every entry is `ρ'·Σ_t J[t][a]·J[t][b]` summed over the block's rows in order (and `ρ'·Σ_t J[t][a]·r[t]`),
//! whatever the path; the fast path walks contiguous runs of free columns so that the inner loop runs
//! along a row of JᵀWJ, with the block height a compile-time constant.

/// A run of block columns whose free positions are consecutive: `len` columns from local index `local`,
/// at free positions from `global`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Run {
    local: usize,
    global: usize,
    len: usize,
}

/// One block's contribution.
pub(crate) struct Accumulator<'a> {
    /// Upper triangle of JᵀWJ, row-major `nf × nf`.
    pub(crate) jtj: &'a mut [f64],
    pub(crate) jtr: &'a mut [f64],
    pub(crate) nf: usize,
    /// Free position of each of the block's free columns.
    pub(crate) cols: &'a [usize],
    /// The whitened free Jacobian, row-major `m × cols.len()`.
    pub(crate) jf: &'a [f64],
    /// The whitened residual (`m` values).
    pub(crate) r: &'a [f64],
    /// ρ'(s) of the block.
    pub(crate) drho: f64,
}

impl Accumulator<'_> {
    /// Any block height, any column order.
    pub(crate) fn add_any(self, m: usize) {
        let k = self.cols.len();
        for a in 0..k {
            let ia = self.cols[a];
            let mut g = 0.0;
            for t in 0..m {
                g += self.jf[t * k + a] * self.r[t];
            }
            self.jtr[ia] += self.drho * g;
            for b in a..k {
                let mut h = 0.0;
                for t in 0..m {
                    h += self.jf[t * k + a] * self.jf[t * k + b];
                }
                let ib = self.cols[b];
                let (lo, hi) = if ia <= ib { (ia, ib) } else { (ib, ia) };
                self.jtj[lo * self.nf + hi] += self.drho * h;
            }
        }
    }

    /// A block of `M` rows: runs of consecutive free columns when the columns ascend, else [`Self::add_any`].
    pub(crate) fn add<const M: usize>(self, runs: &mut Vec<Run>) {
        let k = self.cols.len();
        if self.r.len() != M || self.jf.len() != M * k || !split_runs(self.cols, runs) {
            let m = self.r.len();
            self.add_any(m);
            return;
        }
        let rows: [&[f64]; M] = std::array::from_fn(|t| &self.jf[t * k..(t + 1) * k]);
        let r: [f64; M] = std::array::from_fn(|t| self.r[t]);
        for (i, ra) in runs.iter().enumerate() {
            for la in ra.local..ra.local + ra.len {
                let ga = ra.global + la - ra.local;
                let ja: [f64; M] = std::array::from_fn(|t| rows[t][la]);
                let mut g = 0.0;
                for t in 0..M {
                    g += ja[t] * r[t];
                }
                self.jtr[ga] += self.drho * g;
                let row = &mut self.jtj[ga * self.nf..(ga + 1) * self.nf];
                // The rest of its own run (from the diagonal), then every later run.
                let own = Run {
                    local: la,
                    global: ga,
                    len: ra.local + ra.len - la,
                };
                for rb in std::iter::once(&own).chain(&runs[i + 1..]) {
                    let out = &mut row[rb.global..rb.global + rb.len];
                    let n = out.len();
                    let cols: [&[f64]; M] = std::array::from_fn(|t| &rows[t][rb.local..][..n]);
                    for j in 0..n {
                        let mut h = 0.0;
                        for t in 0..M {
                            h += ja[t] * cols[t][j];
                        }
                        out[j] += self.drho * h;
                    }
                }
            }
        }
    }
}

/// Splits ascending free positions into runs of consecutive ones; `false` if they do not ascend.
fn split_runs(cols: &[usize], runs: &mut Vec<Run>) -> bool {
    runs.clear();
    for (local, &global) in cols.iter().enumerate() {
        match runs.last_mut() {
            Some(last) if global == last.global + last.len => last.len += 1,
            Some(last) if global < last.global + last.len => return false,
            _ => runs.push(Run {
                local,
                global,
                len: 1,
            }),
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(cols: &[usize], m: usize, fast: bool) -> (Vec<f64>, Vec<f64>) {
        let nf = 12;
        let k = cols.len();
        let jf: Vec<f64> = (0..m * k)
            .map(|i| ((i * 7919) % 101) as f64 / 17.0 - 2.5)
            .collect();
        let r: Vec<f64> = (0..m).map(|t| 0.3 * t as f64 - 0.4).collect();
        let (mut jtj, mut jtr) = (vec![0.0; nf * nf], vec![0.0; nf]);
        let acc = Accumulator {
            jtj: &mut jtj,
            jtr: &mut jtr,
            nf,
            cols,
            jf: &jf,
            r: &r,
            drho: 0.7,
        };
        let mut runs = Vec::new();
        match (fast, m) {
            (true, 2) => acc.add::<2>(&mut runs),
            (true, 3) => acc.add::<3>(&mut runs),
            (true, 6) => acc.add::<6>(&mut runs),
            _ => acc.add_any(m),
        }
        (jtj, jtr)
    }

    #[test]
    fn runs_give_exactly_the_entries_of_the_plain_loop() {
        for cols in [
            vec![0, 1, 2, 3, 4, 5],
            vec![0, 1, 2, 6, 7, 8, 9, 11],
            vec![3],
            vec![2, 4, 6, 8],
            vec![5, 1, 3],
            vec![],
        ] {
            for m in [2, 3, 6] {
                assert_eq!(run(&cols, m, true), run(&cols, m, false), "{cols:?} m={m}");
            }
        }
    }

    #[test]
    fn descending_columns_are_not_runs() {
        let mut runs = Vec::new();
        assert!(split_runs(&[0, 1, 2, 7, 8], &mut runs));
        assert_eq!(runs.len(), 2);
        assert!(!split_runs(&[3, 2], &mut runs));
    }
}
