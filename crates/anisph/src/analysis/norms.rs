//! Relative discrete error norms over a set of particles (docs/method.md §10).

/// Relative volume-weighted discrete $L^2$ error
/// $\big(\sum_I V_I |a_I - b_I|^2 / \sum_I V_I |b_I|^2\big)^{1/2}$ over `particles`, for
/// scalar (`D = 1` slices) or vector values given as slices of length `stride`.
pub fn relative_l2(
    approx: &[f64],
    exact: &[f64],
    volumes: &[f64],
    particles: &[usize],
    stride: usize,
) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for &i in particles {
        for k in 0..stride {
            let (a, b) = (approx[i * stride + k], exact[i * stride + k]);
            num += volumes[i] * (a - b) * (a - b);
            den += volumes[i] * b * b;
        }
    }
    if den > 0.0 {
        (num / den).sqrt()
    } else {
        num.sqrt()
    }
}

/// Relative max error $\max_I |a_I - b_I| / \max_I |b_I|$ over `particles` (Euclidean norm of
/// each `stride`-block).
pub fn relative_max(approx: &[f64], exact: &[f64], particles: &[usize], stride: usize) -> f64 {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for &i in particles {
        let (mut d, mut e) = (0.0, 0.0);
        for k in 0..stride {
            let (a, b) = (approx[i * stride + k], exact[i * stride + k]);
            d += (a - b) * (a - b);
            e += b * b;
        }
        num = num.max(d.sqrt());
        den = den.max(e.sqrt());
    }
    if den > 0.0 {
        num / den
    } else {
        num
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn norms_of_known_vectors() {
        let v = [1.0, 1.0, 2.0];
        let e = relative_l2(&[1.1, 1.0, 2.0], &[1.0, 1.0, 2.0], &v, &[0, 1, 2], 1);
        assert!((e - (0.01f64 / 10.0).sqrt()).abs() < 1e-15);
        let m = relative_max(&[1.0, 2.0, 4.0, 4.0], &[1.0, 2.0, 3.0, 4.0], &[0, 1], 2);
        assert!((m - 1.0 / 5.0).abs() < 1e-15);
    }
}
