//! Gradients fitted on part of a particle's support: next to a jump of the medium, the
//! neighbours on the particle's own side (docs/method.md §5.3).
//!
//! Where the mobility jumps, $p$ has a kink and its gradient a jump: a gradient whose support
//! straddles the interface averages the two sides' gradients (measured: velocity errors larger
//! than the velocity next to the interfaces of a layered medium, and a deviatoric flux that is
//! wrong by the jump of $M_D\nabla p$). Fitted on the neighbours that the interface does not
//! separate from the particle, the corrected gradient stays exact for fields linear on that
//! side, the quadratic one for fields quadratic on it.

use super::{GradientKind, GradientRow, SphOperators, LEBESGUE_LIMIT};
use crate::geometry::{inverse, mat_vec, Vector};

impl<const D: usize> SphOperators<'_, D> {
    /// The gradient of `kind` at `i` on the neighbours `k` of its row with `keep[k]`, or `None`
    /// if that fit is singular or its Lebesgue constant exceeds [`LEBESGUE_LIMIT`] (too few
    /// kept neighbours, or all on one line).
    pub fn one_sided_gradient_row(
        &self,
        kind: GradientKind,
        i: usize,
        keep: &[bool],
    ) -> Option<GradientRow<D>> {
        let kind = match self.quadratic_gradient {
            Some(_) => kind,
            None => GradientKind::Corrected,
        };
        self.one_sided_fit(kind, i, keep)
            .filter(|row| row.lebesgue.is_finite() && row.lebesgue <= LEBESGUE_LIMIT)
    }

    /// The kept neighbours' share of the row's second moment,
    /// $\sum_{\rm kept} V_J F_{IJ} |x_{IJ}|^2 / \sum_J V_J F_{IJ} |x_{IJ}|^2$: at least ½ next to a
    /// plane interface (the particle's own half-support and more), small where the medium
    /// jumps on the scale of the support.
    pub fn kept_share(&self, i: usize, keep: &[bool]) -> f64 {
        let nl = self.neighbours;
        let (row, f) = (nl.row(i), &self.weight[nl.range(i)]);
        let (mut kept, mut total) = (0.0, 0.0);
        for (k, (&j, &fk)) in row.iter().zip(f).enumerate() {
            let x = self.offset(i, j as usize);
            let m = self.cloud.volumes[j as usize] * fk * crate::geometry::dot(&x, &x);
            total += m;
            if keep[k] {
                kept += m;
            }
        }
        kept / total
    }

    /// The fit of `kind` on the kept neighbours, or `None` if it is singular.
    fn one_sided_fit(&self, kind: GradientKind, i: usize, keep: &[bool]) -> Option<GradientRow<D>> {
        let nl = self.neighbours;
        let (row, f) = (nl.row(i), &self.weight[nl.range(i)]);
        assert_eq!(keep.len(), row.len(), "one flag per neighbour");
        let kept: Vec<usize> = (0..row.len()).filter(|&k| keep[k]).collect();
        let columns: Vec<u32> = kept.iter().map(|&k| row[k]).collect();
        let v = &self.cloud.volumes;
        let weights = match kind {
            GradientKind::Quadratic => super::quadratic::fit(self, i, &columns, |k, _| {
                v[columns[k] as usize] * f[kept[k]]
            })?,
            _ => {
                let mut b = [[0.0; D]; D];
                for (&k, &j) in kept.iter().zip(&columns) {
                    let x = self.offset(i, j as usize);
                    let s = v[j as usize] * f[k];
                    for r in 0..D {
                        for c in 0..D {
                            b[r][c] += s * x[r] * x[c];
                        }
                    }
                }
                let a = inverse(&b)?;
                kept.iter()
                    .zip(&columns)
                    .map(|(&k, &j)| {
                        let g = mat_vec(&a, &self.offset(i, j as usize));
                        std::array::from_fn(|d| v[j as usize] * f[k] * g[d])
                    })
                    .collect()
            }
        };
        Some(self.gradient_row_of(i, columns, weights))
    }

    /// The gradient of a flux row at boundary particle `i` next to a jump: the quadratic fit on
    /// the kept neighbours, else the corrected one, whichever first passes the flux row's
    /// tests (see [`SphOperators::flux_gradient_row`]); else the full flux row.
    pub fn one_sided_flux_gradient_row(
        &self,
        i: usize,
        direction: &Vector<D>,
        keep: &[bool],
    ) -> GradientRow<D> {
        let candidates: Vec<GradientRow<D>> = [GradientKind::Quadratic, GradientKind::Corrected]
            .into_iter()
            .filter_map(|kind| self.one_sided_fit(kind, i, keep))
            .collect();
        let ratio = |r: &GradientRow<D>| super::quadratic::flux_diagonal_ratio(r, direction);
        candidates
            .iter()
            .find(|r| super::quadratic::is_acceptable_flux_row(r, direction))
            .or_else(|| {
                candidates
                    .iter()
                    .filter(|r| r.lebesgue <= LEBESGUE_LIMIT && ratio(r) > 0.0)
                    .max_by(|a, b| ratio(a).total_cmp(&ratio(b)))
            })
            .cloned()
            .unwrap_or_else(|| self.flux_gradient_row(i, direction))
    }
}
