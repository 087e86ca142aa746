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
    l2_sums(approx, exact, volumes, particles, stride).ratio_l2()
}

/// The numerator and denominator of a relative error, summed ([`relative_l2`]: squares) or
/// maximised ([`relative_max`]) over some particles: parts computed on different ranks
/// combine with [`ErrorParts::sum`] or [`ErrorParts::max`] into the error over all of them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorParts {
    /// $\sum V |a - b|^2$ or $\max |a - b|$.
    pub num: f64,
    /// $\sum V |b|^2$ or $\max |b|$.
    pub den: f64,
}

impl ErrorParts {
    /// The parts of an $L^2$ error over the union of two sets of particles.
    pub fn sum(self, o: Self) -> Self {
        Self {
            num: self.num + o.num,
            den: self.den + o.den,
        }
    }

    /// The parts of a max error over the union of two sets of particles.
    pub fn max(self, o: Self) -> Self {
        Self {
            num: self.num.max(o.num),
            den: self.den.max(o.den),
        }
    }

    /// The relative $L^2$ error of summed parts (the absolute one where the exact is zero).
    pub fn ratio_l2(self) -> f64 {
        if self.den > 0.0 {
            (self.num / self.den).sqrt()
        } else {
            self.num.sqrt()
        }
    }

    /// The relative max error of maximised parts (the absolute one where the exact is zero).
    pub fn ratio_max(self) -> f64 {
        if self.den > 0.0 {
            self.num / self.den
        } else {
            self.num
        }
    }
}

/// The parts of [`relative_l2`] over `particles`.
pub fn l2_sums(
    approx: &[f64],
    exact: &[f64],
    volumes: &[f64],
    particles: &[usize],
    stride: usize,
) -> ErrorParts {
    let (mut num, mut den) = (0.0, 0.0);
    for &i in particles {
        for k in 0..stride {
            let (a, b) = (approx[i * stride + k], exact[i * stride + k]);
            num += volumes[i] * (a - b) * (a - b);
            den += volumes[i] * b * b;
        }
    }
    ErrorParts { num, den }
}

/// Relative max error $\max_I |a_I - b_I| / \max_I |b_I|$ over `particles` (Euclidean norm of
/// each `stride`-block).
pub fn relative_max(approx: &[f64], exact: &[f64], particles: &[usize], stride: usize) -> f64 {
    max_parts(approx, exact, particles, stride).ratio_max()
}

/// The parts of [`relative_max`] over `particles`.
pub fn max_parts(approx: &[f64], exact: &[f64], particles: &[usize], stride: usize) -> ErrorParts {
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
    ErrorParts { num, den }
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
