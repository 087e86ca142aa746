//! Polynomial exactness and zero row sums of every scheme (docs/method.md §12, item 1, and §3–§5).

mod common;

use anisph::assembly::operator;
use anisph::cloud::Distribution;
use anisph::geometry::dot;
use anisph::kernel::KernelKind;
use anisph::operators::SphOperators;
use anisph::scheme::{SchemeContext, SchemeKind};
use common::{cloud, tensor};

const DISTS: [Distribution; 3] = [
    Distribution::Uniform,
    Distribution::Jitter {
        amplitude: 0.3,
        seed: 11,
    },
    Distribution::Smooth { amplitude: 0.05 },
];

/// Row sums vanish for every scheme (exact on constants), and the corrected schemes give
/// $\mathcal{L} p = 0$ for linear $p$ with constant $M$ at every particle, boundary included.
fn check_linear<const D: usize>(n: usize) {
    for dist in DISTS {
        let (c, nl) = cloud::<D>(n, dist);
        let ops = SphOperators::new(&c, &nl, &KernelKind::CubicSpline).unwrap();
        let m = vec![tensor::<D>(); c.len()];
        let mut ctx = SchemeContext::new(&ops, &m).unwrap();
        ctx.prepare(SchemeKind::LvTensor, &m, &[], Default::default())
            .unwrap();
        let a: [f64; D] = std::array::from_fn(|k| 0.4 + 0.9 * k as f64);
        let p: Vec<f64> = c.positions.iter().map(|x| 1.5 + dot(&a, x)).collect();
        // seibold (rows of unknowns only, built by LP) has its own exactness test in monotone.rs
        for kind in SchemeKind::ALL
            .into_iter()
            .filter(|k| *k != SchemeKind::Seibold)
        {
            let l = operator(&kind, &ctx);
            let lp = l.mul_vec(&p);
            for i in 0..c.len() {
                let (_, vals) = l.row(i);
                let scale: f64 = vals.iter().map(|v| v.abs()).fold(0.0, f64::max);
                let rowsum: f64 = vals.iter().sum();
                assert!(
                    rowsum.abs() <= 1e-12 * scale,
                    "{kind} {dist} D={D}: row sum {rowsum:e} at particle {i}"
                );
                if kind != SchemeKind::Brookshaw && kind != SchemeKind::ClearyMonaghan {
                    // |L p| relative to the size of the terms it sums
                    let size: f64 = l
                        .row(i)
                        .1
                        .iter()
                        .zip(l.row(i).0)
                        .map(|(v, &j)| (v * p[j as usize]).abs())
                        .sum();
                    assert!(
                        lp[i].abs() <= 1e-10 * size,
                        "{kind} {dist} D={D}: L p = {:e} (terms {size:e}) at particle {i} {:?}",
                        lp[i],
                        c.positions[i]
                    );
                }
            }
        }
    }
}

#[test]
fn corrected_schemes_are_exact_for_linear_fields_at_every_particle_1d() {
    check_linear::<1>(30);
}

#[test]
fn corrected_schemes_are_exact_for_linear_fields_at_every_particle_2d() {
    check_linear::<2>(14);
}

#[test]
fn corrected_schemes_are_exact_for_linear_fields_at_every_particle_3d() {
    check_linear::<3>(7);
}

/// The full scheme reproduces $M : H$ for quadratic $p$ with constant $M$ at interior particles
/// whose two-ring neighbourhood is complete (distance to the boundary at least twice the
/// support radius), on the uniform lattice.
fn check_quadratic<const D: usize>(n: usize) {
    let (c, nl) = cloud::<D>(n, Distribution::Uniform);
    let ops = SphOperators::new(&c, &nl, &KernelKind::CubicSpline).unwrap();
    let t = tensor::<D>();
    let ctx = SchemeContext::new(&ops, &vec![t; c.len()]).unwrap();
    // p = 1/2 x^T H x + b.x, H symmetric
    let h: [[f64; D]; D] = std::array::from_fn(|i| {
        std::array::from_fn(|j| if i == j { 2.0 + i as f64 } else { -0.7 })
    });
    let p: Vec<f64> = c
        .positions
        .iter()
        .map(|x| {
            let hx = anisph::geometry::mat_vec(&h, x);
            0.5 * dot(x, &hx) + 0.3 * x[0]
        })
        .collect();
    let exact: f64 = (0..D)
        .flat_map(|i| (0..D).map(move |j| (i, j)))
        .map(|(i, j)| t.matrix()[i][j] * h[i][j])
        .sum();
    let l = operator(&SchemeKind::LukyanovVuik, &ctx).mul_vec(&p);
    let reach = 2.0 * nl.radius();
    let mut checked = 0;
    for i in 0..c.len() {
        if c.domain.distance_to_boundary(&c.positions[i]) >= reach - 1e-12 {
            assert!(
                (l[i] - exact).abs() <= 1e-9 * exact.abs(),
                "D={D} particle {i}: {} vs {exact}",
                l[i]
            );
            checked += 1;
        }
    }
    assert!(checked > 0, "no particle with complete two-ring support");
}

#[test]
fn full_scheme_is_exact_for_quadratics_with_complete_support() {
    check_quadratic::<1>(40);
    check_quadratic::<2>(24);
    check_quadratic::<3>(14);
}

/// Brookshaw and Cleary–Monaghan give Z-matrices (M-matrix structure, docs/method.md §12).
#[test]
fn two_point_uncorrected_schemes_have_nonnegative_couplings() {
    let (c, nl) = cloud::<2>(
        12,
        Distribution::Jitter {
            amplitude: 0.3,
            seed: 2,
        },
    );
    let ops = SphOperators::new(&c, &nl, &KernelKind::CubicSpline).unwrap();
    let m: Vec<_> = (0..c.len())
        .map(|i| anisph::geometry::SymTensor::isotropic(1.0 + 0.5 * c.positions[i][0]))
        .collect();
    let ctx = SchemeContext::new(&ops, &m).unwrap();
    for kind in [SchemeKind::Brookshaw, SchemeKind::ClearyMonaghan] {
        let l = operator(&kind, &ctx);
        for i in 0..c.len() {
            let (cols, vals) = l.row(i);
            for (&j, &v) in cols.iter().zip(vals) {
                if j as usize != i {
                    assert!(v > 0.0, "{kind}: L[{i}][{j}] = {v}");
                }
            }
        }
    }
}

/// `lv-tensor` (docs/method.md §5) reproduces $m\,\mathrm{tr}H$ for quadratic $p$ and constant isotropic
/// $M$ at every interior particle of distorted clouds, where `lv-spherical` does not.
#[test]
fn lv_tensor_is_exact_for_quadratics_on_distorted_clouds() {
    use anisph::analysis::{with_discretisation, Setup};
    for dist in [
        Distribution::Jitter {
            amplitude: 0.3,
            seed: 4,
        },
        Distribution::Smooth { amplitude: 0.1 },
    ] {
        let problem = anisph::problem::Problem::<2>::manufactured(
            "x^2 - x*y + 2*y^2",
            &[["0.7", "0"], ["0", "0.7"]],
        )
        .unwrap();
        let mut worst = [0.0f64; 2];
        for (k, scheme) in [SchemeKind::LvTensor, SchemeKind::LvSpherical]
            .into_iter()
            .enumerate()
        {
            let setup = Setup {
                scheme,
                distribution: dist,
                ..Setup::new(problem.clone())
            };
            with_discretisation(&setup, 14, |d| {
                let l = operator(&d.scheme, d.ctx);
                let p = d.problem.dirichlet.clone();
                let lp = l.mul_vec(&p);
                // div(M grad p) = 0.7 * (2 + 4) = 4.2
                for i in d.cloud.interior() {
                    worst[k] = worst[k].max((lp[i] - 4.2).abs() / 4.2);
                }
                if k == 0 {
                    assert_eq!(
                        d.ctx.tensor_normalisation.as_ref().unwrap().fallback_rows(),
                        0
                    );
                }
                Ok(())
            })
            .unwrap();
        }
        assert!(
            worst[0] < 1e-9,
            "{dist}: lv-tensor relative error {:e}",
            worst[0]
        );
        assert!(
            worst[1] > 1e-3,
            "{dist}: lv-spherical should not be exact here ({:e})",
            worst[1]
        );
    }
}

/// With the quadratic gradient in its deviatoric part, `lv-tensor` is exact for quadratics with a
/// constant anisotropic $M$ at every interior particle of a distorted cloud.
#[test]
fn lv_tensor_with_quadratic_gradient_is_exact_for_quadratics_with_anisotropic_m() {
    use anisph::analysis::{with_discretisation, Setup};
    use anisph::operators::GradientKind;
    let problem = anisph::problem::Problem::<2>::manufactured(
        "x^2 - x*y + 2*y^2",
        &[["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]],
    )
    .unwrap();
    // M : H = 13/16 * 2 + 2 * (3 sqrt 3/16) * (-1) + 7/16 * 4
    let exact = 13.0 / 8.0 - 3.0 * 3f64.sqrt() / 8.0 + 7.0 / 4.0;
    for gradient in [GradientKind::Quadratic, GradientKind::Corrected] {
        let setup = Setup {
            scheme: SchemeKind::LvTensor,
            gradient,
            distribution: Distribution::Jitter {
                amplitude: 0.3,
                seed: 4,
            },
            ..Setup::new(problem.clone())
        };
        let worst = with_discretisation(&setup, 14, |d| {
            assert_eq!(
                d.ctx
                    .ops
                    .quadratic_gradient
                    .as_ref()
                    .map_or(0, |q| q.fallbacks),
                0
            );
            let lp = operator(&d.scheme, d.ctx).mul_vec(&d.problem.dirichlet);
            Ok(d.cloud
                .interior()
                .iter()
                .map(|&i| (lp[i] - exact).abs() / exact)
                .fold(0.0, f64::max))
        })
        .unwrap();
        match gradient {
            GradientKind::Quadratic => assert!(worst < 1e-9, "quadratic gradient: {worst:e}"),
            GradientKind::Corrected => assert!(
                worst > 1e-3,
                "corrected gradient should not be exact: {worst:e}"
            ),
        }
    }
}
