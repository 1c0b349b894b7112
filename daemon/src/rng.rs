//! The project's random numbers: xoshiro256++ seeded through SplitMix64, with uniform and normal
//! draws. Own code rather than `rand`, because the fusion and the simulator must give the same
//! numbers for a seed on every build and architecture (rand's distributions promise no value
//! stability across versions), and because the hot path must not allocate or lock.

/// xoshiro256++ (Blackman & Vigna): fast, 256-bit state, good statistical quality.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
    spare_normal: Option<f64>,
}

impl Rng {
    /// A generator from a seed; equal seeds give equal streams.
    pub fn new(seed: u64) -> Self {
        let mut x = seed;
        let mut next = || {
            // SplitMix64, as the xoshiro authors recommend for seeding.
            x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        Rng { s: [next(), next(), next(), next()], spare_normal: None }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Marsaglia's polar method; the second value is kept for the next call).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        loop {
            let u = 2.0 * self.uniform() - 1.0;
            let v = 2.0 * self.uniform() - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let m = (-2.0 * s.ln() / s).sqrt();
                self.spare_normal = Some(v * m);
                return u * m;
            }
        }
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }
}

/// Standard normal draws by table: the 4096 quantiles of N(0, 1) at (i + 0.5) / 4096, one picked
/// per draw by 12 random bits (so one `u64` gives three draws). About ten times cheaper than the
/// polar method; the distribution is a 4096-level discretisation truncated near 3.5 sigma, which is
/// what a particle filter's diffusion needs (the fusion's hot path draws six normals per particle).
#[derive(Debug, Clone)]
pub struct NormalTable {
    quantiles: Vec<f64>,
}

impl Default for NormalTable {
    fn default() -> Self {
        let n = 4096;
        NormalTable { quantiles: (0..n).map(|i| inverse_normal_cdf((i as f64 + 0.5) / n as f64)).collect() }
    }
}

impl NormalTable {
    /// Three independent standard normal draws.
    #[inline]
    pub fn three(&self, rng: &mut Rng) -> [f64; 3] {
        let r = rng.next_u64();
        let q = &self.quantiles;
        [q[(r & 0xFFF) as usize], q[((r >> 12) & 0xFFF) as usize], q[((r >> 24) & 0xFFF) as usize]]
    }
}

/// The standard normal quantile function (Acklam's rational approximation, relative error below
/// 1.2e-9 on (0, 1)).
pub fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e+01,
        2.209460984245205e+02,
        -2.759285104469687e+02,
        1.38357751867269e+02,
        -3.066479806614716e+01,
        2.506628277459239e+00,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e+01,
        1.615858368580409e+02,
        -1.556989798598866e+02,
        6.680131188771972e+01,
        -1.328068155288572e+01,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e+00,
        -2.549732539343734e+00,
        4.374664141464968e+00,
        2.938163982698783e+00,
    ];
    const D: [f64; 4] = [7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00, 3.754408661907416e+00];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_table_has_unit_moments() {
        assert!((inverse_normal_cdf(0.975) - 1.959963985).abs() < 1e-8);
        assert!(inverse_normal_cdf(0.5).abs() < 1e-12);
        let (t, mut r) = (NormalTable::default(), Rng::new(3));
        let (mut m, mut v, n) = (0.0, 0.0, 100_000);
        for _ in 0..n {
            for z in t.three(&mut r) {
                m += z;
                v += z * z;
            }
        }
        let (m, v) = (m / (3 * n) as f64, v / (3 * n) as f64);
        assert!(m.abs() < 0.01 && (v - 1.0).abs() < 0.02, "{m} {v}");
    }

    #[test]
    fn same_seed_same_stream_and_sane_moments() {
        let (mut a, mut b) = (Rng::new(7), Rng::new(7));
        assert_eq!(a.next_u64(), b.next_u64());
        let n = 200_000;
        let (mut m, mut v, mut u) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let z = a.normal();
            m += z;
            v += z * z;
            u += a.uniform();
        }
        let (m, v, u) = (m / n as f64, v / n as f64, u / n as f64);
        assert!(m.abs() < 0.01 && (v - 1.0).abs() < 0.02 && (u - 0.5).abs() < 0.01, "{m} {v} {u}");
        assert_ne!(Rng::new(1).next_u64(), Rng::new(2).next_u64());
    }
}
