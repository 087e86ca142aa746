//! [`SchemeContext`]'s construction and its pair mobilities.

use super::SchemeContext;
use crate::error::{Error, Result};
use crate::geometry::{Matrix, SymTensor, Vector};
use crate::operators::{GradientKind, GradientRow, SphOperators};
use rayon::prelude::*;

impl<'a, const D: usize> SchemeContext<'a, D> {
    /// Splits the mobility and computes the corrected moments; parallel over particles.
    ///
    /// # Errors
    /// [`Error::SingularRenormalisation`] if $\Gamma^*_I$ is singular at a particle.
    pub fn new(ops: &'a SphOperators<'a, D>, mobility: &[SymTensor<D>]) -> Result<Self> {
        assert_eq!(mobility.len(), ops.len(), "one tensor per particle");
        let spherical: Vec<f64> = mobility.iter().map(SymTensor::spherical).collect();
        let deviatoric: Vec<Matrix<D>> = mobility.iter().map(SymTensor::deviatoric).collect();
        let anisotropic = deviatoric
            .iter()
            .zip(&spherical)
            .any(|(d, s)| d.iter().flatten().any(|v| v.abs() > 1e-14 * s));
        // F*_IJ itself is not stored (SphOperators::corrected_weights recomputes it)
        let moments: Vec<(Vector<D>, Option<f64>)> = (0..ops.len())
            .into_par_iter()
            .map_init(Vec::new, |fs, i| ops.corrected_moments(i, fs))
            .collect();
        let mut boundary_vector = Vec::with_capacity(ops.len());
        let mut normalisation = Vec::with_capacity(ops.len());
        for (i, (n, tau)) in moments.into_iter().enumerate() {
            boundary_vector.push(n);
            normalisation.push(tau.ok_or_else(|| Error::SingularRenormalisation {
                particle: i,
                position: ops.cloud.positions[i].to_vec(),
                neighbours: ops.neighbours.row(i).len(),
            })?);
        }
        Ok(Self {
            ops,
            spherical,
            deviatoric,
            boundary_vector,
            normalisation,
            seibold: None,
            tensor_normalisation: None,
            gradient: crate::operators::GradientKind::default(),
            pair_spherical: None,
            interface_gradient: None,
            anisotropic,
        })
    }

    /// Row `k` of the gradient the schemes and the velocity use: the one-sided row where `k`
    /// is next to a jump (see [`SchemeContext::with_line_harmonic_mobility`]), else row `k` of
    /// the operators' gradient of kind [`SchemeContext::gradient`].
    #[inline]
    pub fn gradient_row(&self, k: usize) -> (&[u32], &[Vector<D>]) {
        if let Some(g) = &self.interface_gradient {
            if let Some(&r) = g.of.get(k).filter(|&&r| r != u32::MAX) {
                let row = &g.rows[r as usize];
                return (&row.columns, &row.weights);
            }
        }
        self.ops.gradient_row(self.gradient, k)
    }

    /// The gradient of the flux row at boundary particle `i` in `direction` ($M n$): fitted on
    /// its side where `i` is next to a jump ([`SphOperators::one_sided_flux_gradient_row`]),
    /// else [`SphOperators::flux_gradient_row`].
    pub fn flux_gradient_row(&self, i: usize, direction: &Vector<D>) -> GradientRow<D> {
        let keep = self.interface_gradient.as_ref().and_then(|g| {
            let k = g.flux.binary_search_by_key(&(i as u32), |f| f.0).ok()?;
            Some(&g.flux[k].1)
        });
        match keep {
            Some(keep) => self.ops.one_sided_flux_gradient_row(i, direction, keep),
            None => self.ops.flux_gradient_row(i, direction),
        }
    }

    /// [`SchemeContext::gradient_row`] applied to `f` at every particle.
    pub fn gradient_of(&self, f: &[f64]) -> Vec<Vector<D>> {
        self.ops.gradient_by_rows(f, |i| self.gradient_row(i))
    }

    /// True if $M_D \ne 0$ somewhere.
    pub fn is_anisotropic(&self) -> bool {
        self.anisotropic
    }

    /// The pair's effective spherical mobility and the mobility that multiplies the
    /// first-moment (boundary-vector) term of the corrected schemes: $m_S(I)$, except for a
    /// pair across a jump, where it is the pair's line-harmonic mean $2M^{\rm eff}_S$, so that
    /// the term estimates the continuous normal flux $m\nabla p$ instead of $m_I$ times a
    /// gradient taken across the kink of $p$.
    #[inline]
    pub fn pair_mobilities(&self, i: usize, j: usize) -> (f64, f64) {
        if let Some(p) = &self.pair_spherical {
            let row = self.ops.neighbours.row(i);
            if let Ok(k) = row.binary_search(&(j as u32)) {
                return p[self.ops.neighbours.range(i).start + k];
            }
        }
        two_point_mobilities(self.spherical[i], self.spherical[j])
    }

    /// [`SchemeContext::pair_mobilities`] for every neighbour of `i`, in row order, each pair's
    /// slot read directly rather than searched for in the row.
    pub fn row_pair_mobilities(&self, i: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        let nl = self.ops.neighbours;
        let pairs = self.pair_spherical.as_deref().map(|p| &p[nl.range(i)]);
        let (m, a) = (&self.spherical, self.spherical[i]);
        nl.row(i)
            .iter()
            .enumerate()
            .map(move |(k, &j)| match pairs {
                Some(p) => p[k],
                None => two_point_mobilities(a, m[j as usize]),
            })
    }

    /// True if the spherical mobility of some pair's ends differ by more than
    /// [`STEEP_CHANGE`]: a smooth medium that may change faster than the particles resolve
    /// (its pairs are then examined as a medium with jumps is, [`PairScreen::Steep`]).
    pub fn has_steep_pairs(&self) -> bool {
        let m = &self.spherical;
        (0..self.ops.len()).into_par_iter().any(|i| {
            self.ops.neighbours.row(i).iter().any(|&j| {
                let (a, b) = (m[i], m[j as usize]);
                (a - b).abs() > STEEP_CHANGE * a.max(b)
            })
        })
    }

    /// For a medium whose mobility jumps (layers): replaces the two-point harmonic mean of
    /// each pair whose end values differ by more than 1 % with half the harmonic mean along the
    /// segment, $\tfrac12\big(\int_0^1 ds / m_S(r_I + s\,r_{JI})\big)^{-1}$, the series
    /// resistance of the layers the segment crosses. Each jump is located by bisection on
    /// `spherical_at` (8 sub-intervals, 40 halvings) and the smooth pieces are integrated by
    /// 3-point Gauss–Legendre. For smooth fields it agrees with the two-point mean to $O(h^2)$,
    /// and where the interface sits at the midpoint of the pair it equals it. The same pairs get
    /// the flux-consistent first-moment mobility of [`SchemeContext::pair_mobilities`]; without
    /// it the corrected schemes do not converge across a jump on jittered clouds (measured:
    /// errors that stall or grow from n = 60 to 140).
    ///
    /// A pair crosses a jump where the bisection ends on a step of more than 1 %, or the step
    /// sits at an end of the segment (a particle on the interface). If the median side share
    /// of the particles with such a pair reaches [`MIN_SIDE_SHARE`], each gets a one-sided
    /// gradient row (of kind [`SchemeContext::gradient`]: set it first), fitted on the
    /// neighbours no jump separates it from (see [`SphOperators::one_sided_gradient_row`]),
    /// for the deviatoric part and the velocity, and flux particles a one-sided flux row
    /// ([`SchemeContext::flux_gradient_row`]); where no fit is well posed the particle keeps
    /// its full row and is counted (docs/method.md §5.3).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `problem.tensor` where $m_S$ is not positive (or not
    /// finite) at a point the segment samples: M must be positive definite everywhere in the
    /// domain, not only at the particles.
    pub fn with_line_harmonic_mobility(
        mut self,
        spherical_at: impl Fn(&[f64; D]) -> f64 + Sync,
        screen: PairScreen,
    ) -> Result<Self> {
        let examined = screen.relative_difference();
        let ops = self.ops;
        let x = &ops.cloud.positions;
        // where m_S is not positive: the first pair (i, j) in order, whatever the threads did
        let bad = std::sync::Mutex::new(None::<((usize, usize), [f64; D], f64)>);
        let per_row: Vec<Vec<((f64, f64), bool)>> = (0..ops.len())
            .into_par_iter()
            .map(|i| {
                ops.neighbours
                    .row(i)
                    .iter()
                    .map(|&j| {
                        let j = j as usize;
                        let (a, b) = (self.spherical[i], self.spherical[j]);
                        if (a - b).abs() <= examined * a.max(b) {
                            return (two_point_mobilities(a, b), false);
                        }
                        let at = |s: f64| -> f64 {
                            let p: [f64; D] =
                                std::array::from_fn(|k| x[i][k] + s * (x[j][k] - x[i][k]));
                            let m = spherical_at(&p);
                            if !(m.is_finite() && m > 0.0) {
                                let mut first = bad.lock().unwrap_or_else(|e| e.into_inner());
                                if first.as_ref().is_none_or(|f| (i, j) < f.0) {
                                    *first = Some(((i, j), p, m));
                                }
                            }
                            m
                        };
                        let length = crate::geometry::norm(&crate::geometry::sub(&x[j], &x[i]));
                        let resolution = 0.1 * ops.cloud.pair_smoothing_length(i, j) / length;
                        let (resistance, inside) = line_resistance(&at, resolution);
                        // a jump at an end (a particle on the interface) is one too
                        let jump = inside || differ(a, at(1e-12)) || differ(at(1.0 - 1e-12), b);
                        let harmonic = 1.0 / resistance;
                        ((0.5 * harmonic, harmonic), jump)
                    })
                    .collect()
            })
            .collect();
        if let Some((_, p, m)) = bad.into_inner().unwrap_or_else(|e| e.into_inner()) {
            return Err(Error::parameter(
                "problem.tensor",
                format!(
                    "its spherical part tr M / D is {m:.3e} at {} (between two particles; the harmonic mean across a jump samples the segment): M must be positive definite everywhere in the domain, not only at the particles",
                    crate::error::fmt_point(&p)
                ),
            ));
        }
        self.interface_gradient = Some(InterfaceGradient::new(
            ops,
            self.gradient,
            &per_row,
            screen == PairScreen::Steep,
        ));
        self.pair_spherical = Some(per_row.into_iter().flatten().map(|(m, _)| m).collect());
        Ok(self)
    }
}

/// The least median share of a near-jump row's support on the particle's side (see
/// [`SphOperators::kept_share`]) for which one-sided gradients are used. Next to a plane
/// interface every row keeps at least half; below it the medium jumps on the scale of the
/// support (measured: median 0.80–0.96 in resolved layers, 0.13 and 0.41 for cells of 1.25 and
/// 2.5 spacings, 0.63 at 5), where one-sided fits on a few particles are worse than the
/// straddling ones.
pub const MIN_SIDE_SHARE: f64 = 0.5;

/// One-sided gradient rows at the particles next to a jump (see
/// [`SchemeContext::with_line_harmonic_mobility`]).
#[derive(Clone, Debug)]
pub struct InterfaceGradient<const D: usize> {
    /// Per particle, its index in `rows`, or `u32::MAX`.
    of: Vec<u32>,
    rows: Vec<GradientRow<D>>,
    /// The flux particles next to a jump, ascending, with the neighbours no jump separates
    /// them from (their rows are fitted when the flux direction is known).
    flux: Vec<(u32, Vec<bool>)>,
    /// What was done, for the summary.
    pub report: InterfaceReport,
}

/// The one-sided gradients next to jumps, as the summary reports them.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct InterfaceReport {
    /// Particles with a neighbour across a jump.
    pub near: usize,
    /// The median over them of the support's share on the particle's side.
    pub median_side_share: f64,
    /// True if the share reached [`MIN_SIDE_SHARE`] and one-sided rows are used.
    pub one_sided: bool,
    /// Near particles whose one-sided fit was not well posed (they keep their full row).
    pub fallbacks: usize,
    /// True for a smooth medium examined for steep stretches ([`PairScreen::Steep`]): its
    /// "jumps" are changes of more than [`STEEP_CHANGE`] the cloud does not resolve.
    pub steep: bool,
}

impl InterfaceReport {
    /// True if a smooth medium has stretches steeper than the cloud resolves: its answer's
    /// error is not controlled there (the CLI warns).
    pub fn has_unresolved_steep_stretches(&self) -> bool {
        self.steep && self.near > 0
    }
}

impl<const D: usize> InterfaceGradient<D> {
    /// The rows of `kind` for the particles with a pair flagged in `pairs` (per row, per
    /// neighbour: whether the pair crosses a jump), if the median side share reaches
    /// [`MIN_SIDE_SHARE`].
    fn new(
        ops: &SphOperators<'_, D>,
        kind: GradientKind,
        pairs: &[Vec<((f64, f64), bool)>],
        steep: bool,
    ) -> Self {
        let keeps: Vec<Option<Vec<bool>>> = pairs
            .par_iter()
            .map(|row| {
                let keep: Vec<bool> = row.iter().map(|&(_, jump)| !jump).collect();
                (!keep.iter().all(|&k| k)).then_some(keep)
            })
            .collect();
        let mut shares: Vec<f64> = (keeps.par_iter().enumerate())
            .filter_map(|(i, k)| k.as_ref().map(|k| ops.kept_share(i, k)))
            .collect();
        shares.sort_by(f64::total_cmp);
        let median = shares.get(shares.len() / 2).copied().unwrap_or(1.0);
        let mut g = Self {
            of: vec![u32::MAX; ops.len()],
            rows: Vec::new(),
            flux: Vec::new(),
            report: InterfaceReport {
                near: shares.len(),
                median_side_share: median,
                one_sided: median >= MIN_SIDE_SHARE,
                fallbacks: 0,
                steep,
            },
        };
        if !g.report.one_sided {
            return g;
        }
        // a layer too thin for the quadratic fit may still hold a linear one
        let fitted: Vec<Option<GradientRow<D>>> = (keeps.par_iter().enumerate())
            .map(|(i, keep)| {
                let keep = keep.as_ref()?;
                ops.one_sided_gradient_row(kind, i, keep)
                    .or_else(|| ops.one_sided_gradient_row(GradientKind::Corrected, i, keep))
            })
            .collect();
        for (i, (row, keep)) in fitted.into_iter().zip(keeps).enumerate() {
            let Some(keep) = keep else { continue };
            match row {
                Some(row) => {
                    g.of[i] = g.rows.len() as u32;
                    g.rows.push(row);
                }
                None => g.report.fallbacks += 1,
            }
            // a flux particle's flux row is fitted when its direction is known
            if ops.cloud.kinds[i] == crate::cloud::ParticleKind::Flux {
                g.flux.push((i as u32, keep));
            }
        }
        g
    }
}

/// Which pairs [`SchemeContext::with_line_harmonic_mobility`] examines along their segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PairScreen {
    /// A medium with jumps (`step`, `sign`, regions, cell data): the pairs whose end values
    /// differ by more than 1 %.
    Jumps,
    /// A smooth medium that changes by more than [`STEEP_CHANGE`] between neighbours
    /// ([`SchemeContext::has_steep_pairs`]): the pairs whose end values differ by that much.
    Steep,
}

impl PairScreen {
    fn relative_difference(self) -> f64 {
        match self {
            PairScreen::Jumps => JUMP_STEP,
            PairScreen::Steep => STEEP_CHANGE,
        }
    }
}

/// The relative step of the mobility that a pair's ends or a bisection's last interval must
/// exceed to count as a (possible) jump.
const JUMP_STEP: f64 = 0.01;

/// The deck's harmonic mean $m_I m_J / (m_I + m_J)$ of a pair and its first-moment mobility
/// $m_I$ (see [`SchemeContext::pair_mobilities`]).
#[inline]
fn two_point_mobilities(a: f64, b: f64) -> (f64, f64) {
    (a * b / (a + b), a)
}

/// True if two mobilities differ by more than 1 %: a pair that may cross a jump, and a
/// bisection that ended on a step.
fn differ(a: f64, b: f64) -> bool {
    (a - b).abs() > JUMP_STEP * a.max(b)
}

/// True if two mobilities are within 1 % of each other (false for NaN, so that a value that
/// is not a number goes on to the segment's checks).
fn within_one_percent(a: f64, b: f64) -> bool {
    (a - b).abs() <= JUMP_STEP * a.max(b)
}

/// The relative change of the mobility across a stretch of a segment shorter than the
/// resolution (a tenth of the pair's smoothing length) beyond which
/// a smooth but steep change counts as a jump: the particles cannot resolve the kink of p it
/// makes (measured: a tanh from 1 to 10 of width 0.003 across a layered box, e_p 7.0 at
/// Δx = 0.0125 straddled, docs/method.md §5.3).
pub const STEEP_CHANGE: f64 = 0.25;

/// Three-point Gauss–Legendre of $\int_{lo}^{hi} ds / m(s)$.
fn gauss_resistance(m: &impl Fn(f64) -> f64, lo: f64, hi: f64) -> f64 {
    const GAUSS: [(f64, f64); 3] = [
        (-0.774_596_669_241_483_4, 5.0 / 9.0),
        (0.0, 8.0 / 9.0),
        (0.774_596_669_241_483_4, 5.0 / 9.0),
    ];
    let (c, r) = (0.5 * (lo + hi), 0.5 * (hi - lo));
    GAUSS.iter().map(|(t, w)| w * r / m(c + r * t)).sum()
}

/// $\int_{lo}^{hi} ds / m(s)$ on intervals that halve towards `at` (from both sides), for a
/// smooth $m$ whose steepest stretch is at `at`.
fn graded_resistance(m: &impl Fn(f64) -> f64, lo: f64, hi: f64, at: f64) -> f64 {
    let (mut total, mut left, mut right) = (0.0, lo, hi);
    for _ in 0..24 {
        let (l, r) = (0.5 * (left + at), 0.5 * (right + at));
        total += gauss_resistance(m, left, l) + gauss_resistance(m, r, right);
        (left, right) = (l, r);
    }
    total + gauss_resistance(m, left, right)
}

/// $\int_0^1 ds / m(s)$ for a piecewise smooth $m > 0$ with jumps, and whether a jump was
/// found: a bisection that ends on a step of more than 1 %, or a change of more than
/// [`STEEP_CHANGE`] across a stretch of `resolution` (a fraction of the segment) or less.
fn line_resistance(m: &impl Fn(f64) -> f64, resolution: f64) -> (f64, bool) {
    let pieces = 8;
    let (mut total, mut jump) = (0.0, false);
    let mut previous_end = None;
    for k in 0..pieces {
        let (lo, hi) = (k as f64 / pieces as f64, (k + 1) as f64 / pieces as f64);
        // sample just inside the ends so a jump exactly at an end is not split (and is seen
        // as the step between this piece's start and the previous piece's end)
        let (ml, mh) = (m(lo + 1e-12), m(hi - 1e-12));
        jump |= previous_end.is_some_and(|e| differ(e, ml));
        previous_end = Some(mh);
        if within_one_percent(ml, mh) {
            total += gauss_resistance(m, lo, hi);
            continue;
        }
        // bisect for the jump, or on a smooth stretch for where m is half-way
        let (mut a, mut b) = (lo, hi);
        let mut steep = None;
        for _ in 0..40 {
            if steep.is_none() && b - a <= resolution {
                let (ma, mb) = (m(a), m(b));
                steep = Some((ma - mb).abs() > STEEP_CHANGE * ma.max(mb));
            }
            let c = 0.5 * (a + b);
            let mc = m(c);
            if (mc - ml).abs() < (mc - mh).abs() {
                a = c;
            } else {
                b = c;
            }
        }
        if differ(m(a), m(b)) {
            jump = true;
            total += gauss_resistance(m, lo, a) + gauss_resistance(m, b, hi);
        } else {
            // a smooth stretch: Gauss on its two halves would miss a steep one's shape
            jump |= steep == Some(true);
            total += graded_resistance(m, lo, hi, 0.5 * (a + b));
        }
    }
    (total, jump)
}

#[cfg(test)]
mod tests {
    use super::line_resistance;

    /// $\int_0^1 ds / (A + B\tanh((s - c)/w))$ in closed form.
    fn tanh_resistance(a: f64, b: f64, c: f64, w: f64) -> f64 {
        let f = |s: f64| {
            let u = (s - c) / w;
            w * (a * u - b * (a * u.cosh() + b * u.sinh()).ln()) / (a * a - b * b)
        };
        f(1.0) - f(0.0)
    }

    #[test]
    fn a_step_is_a_jump_and_its_series_resistance_is_exact() {
        let m = |s: f64| if s < 0.3 { 1.0 } else { 10.0 };
        let (r, jump) = line_resistance(&m, 0.1);
        assert!(jump);
        assert!((r - (0.3 + 0.07)).abs() < 1e-12, "{r}");
        let (r, jump) = line_resistance(&|s: f64| 1.0 + s, 0.1);
        assert!(!jump);
        assert!((r - 2f64.ln()).abs() < 1e-6, "{r}");
    }

    /// A tanh from 1 to 10 of width 1e-3 (in units of the segment): a jump where the
    /// resolution is coarser than it, smooth where finer, and integrated to 1e-6 either way.
    #[test]
    fn a_steep_smooth_stretch_is_a_jump_only_below_the_resolution() {
        let (a, b, c, w) = (5.5, 4.5, 0.37, 1e-3);
        let m = |s: f64| a + b * ((s - c) / w).tanh();
        let exact = tanh_resistance(a, b, c, w);
        for (resolution, steep) in [(0.1, true), (1e-2, true), (1e-4, false)] {
            let (r, jump) = line_resistance(&m, resolution);
            assert_eq!(jump, steep, "resolution {resolution}");
            assert!((r - exact).abs() < 1e-6 * exact, "{r} vs {exact}");
        }
    }
}
