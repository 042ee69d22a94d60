//! `tanh` and `asinh` without `std` (core has no transcendental functions): computed in f64
//! (range-reduced exponential and logarithm, Newton square root), accurate to well below f32
//! rounding. Only a `tanh` policy needs `tanh`, and only a policy with observation compression
//! (`obs_asinh_scale`) needs `asinh`; the paper's ReLU network needs neither.

/// ln 2 split in a high part exact in 32 bits and a low correction (Cody–Waite range reduction).
const LN2_HI: f64 = 6.931_471_803_691_238e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
const LOG2_E: f64 = core::f64::consts::LOG2_E;

/// e^x for 0 ≤ x ≤ 40 (the only range `tanh` needs): x = k·ln2 + r with |r| ≤ ln2/2, e^r by its
/// Taylor series to degree 12 (truncation error ≤ 0.347¹³/13! ≈ 1e-16 relative), then scaled by 2^k
/// through the exponent bits.
fn exp_nonneg(x: f64) -> f64 {
    let k = (x * LOG2_E + 0.5) as i64; // x ≥ 0: truncation is floor
    let kf = k as f64;
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    let mut p = 1.0;
    let mut term = 1.0;
    for n in 1..=12 {
        term *= r / n as f64;
        p += term;
    }
    // 0 ≤ k ≤ 58 here, so 2^k is a normal f64.
    p * f64::from_bits(((k + 1023) as u64) << 52)
}

/// tanh(x) = sign(x) · (1 − 2 / (e^{2|x|} + 1)); ±1 beyond |x| = 20 (where it is 1 in f64 too),
/// NaN stays NaN.
pub fn tanh_f32(x: f32) -> f32 {
    if x.is_nan() {
        return x;
    }
    let ax = (x as f64).abs();
    let t = if ax >= 20.0 { 1.0 } else { 1.0 - 2.0 / (exp_nonneg(2.0 * ax) + 1.0) };
    (if x < 0.0 { -t } else { t }) as f32
}

/// √x for finite x ≥ 0: an exponent-halving first guess, then Newton steps (quadratic
/// convergence from within a factor 2: six steps reach f64 rounding).
fn sqrt_f64(x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let mut r = f64::from_bits((x.to_bits() >> 1) + (1023u64 << 51));
    for _ in 0..6 {
        r = 0.5 * (r + x / r);
    }
    r
}

/// ln x for finite x > 0: x = 2^k·m with m in [√½, √2), ln m = 2 atanh(s), s = (m − 1)/(m + 1),
/// |s| ≤ 0.172, by its series to s²¹ (truncation ≤ 0.172²³/23 ≈ 1e-19).
fn ln_pos(x: f64) -> f64 {
    let bits = x.to_bits();
    let (mut k, mut m) = if (bits >> 52) & 0x7ff == 0 {
        // Subnormal: scale into the normal range first.
        let y = x * f64::from_bits((1023u64 + 64) << 52);
        (
            ((y.to_bits() >> 52) & 0x7ff) as i64 - 1023 - 64,
            f64::from_bits((y.to_bits() & ((1u64 << 52) - 1)) | (1023u64 << 52)),
        )
    } else {
        (((bits >> 52) & 0x7ff) as i64 - 1023, f64::from_bits((bits & ((1u64 << 52) - 1)) | (1023u64 << 52)))
    };
    if m > core::f64::consts::SQRT_2 {
        m *= 0.5;
        k += 1;
    }
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let mut term = s;
    let mut sum = 0.0;
    let mut n = 1.0;
    while n <= 21.0 {
        sum += term / n;
        term *= s2;
        n += 2.0;
    }
    let kf = k as f64;
    2.0 * sum + kf * LN2_HI + kf * LN2_LO
}

/// asinh(x) = sign(x)·ln(|x| + √(x² + 1)), written as ln(1 + u) with u = |x| + x²/(1 + √(x² + 1))
/// so that small arguments keep their relative accuracy; x itself below 1e-9 (where asinh(x) = x
/// to f64 rounding); NaN stays NaN.
pub fn asinh_f32(x: f32) -> f32 {
    if x.is_nan() || x.is_infinite() {
        return x;
    }
    let ax = (x as f64).abs();
    let y = if ax < 1e-9 {
        ax
    } else if ax > 1e8 {
        ln_pos(ax) + core::f64::consts::LN_2
    } else {
        let r = sqrt_f64(ax * ax + 1.0);
        let u = ax + ax * ax / (1.0 + r);
        // ln(1 + u), with the rounding of 1 + u corrected to first order.
        let w = 1.0 + u;
        ln_pos(w) + (u - (w - 1.0)) / w
    };
    (if x < 0.0 { -y } else { y }) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn asinh_matches_std_to_f32_rounding() {
        let mut worst_rel = 0.0f64;
        for i in -4000..=4000 {
            // Logarithmic sweep from 1e-12 to 1e12, both signs.
            let e = i as f64 * 0.006;
            for sign in [-1.0f64, 1.0] {
                let x = (sign * 10f64.powf(e)) as f32;
                let want = (x as f64).asinh();
                let got = asinh_f32(x) as f64;
                worst_rel = worst_rel.max((got - want).abs() / want.abs());
            }
        }
        assert!(worst_rel < 1.2e-7, "worst relative error {worst_rel}");
        assert_eq!(asinh_f32(0.0), 0.0);
        assert!(asinh_f32(f32::NAN).is_nan());
        assert_eq!(asinh_f32(f32::INFINITY), f32::INFINITY);
        assert!((sqrt_f64(2.0) - core::f64::consts::SQRT_2).abs() < 5e-16);
        assert!((ln_pos(10.0) - core::f64::consts::LN_10).abs() < 1e-15);
    }

    #[test]
    fn tanh_matches_std_to_f32_rounding() {
        let mut worst = 0.0f64;
        let mut x = -25.0f32;
        while x <= 25.0 {
            let want = (x as f64).tanh();
            let got = tanh_f32(x) as f64;
            worst = worst.max((got - want).abs());
            x += 0.001_37;
        }
        assert!(worst < 1.2e-7, "worst abs error {worst}");
        assert_eq!(tanh_f32(0.0), 0.0);
        assert_eq!(tanh_f32(f32::INFINITY), 1.0);
        assert_eq!(tanh_f32(f32::NEG_INFINITY), -1.0);
        assert!(tanh_f32(f32::NAN).is_nan());
        // Small arguments keep their relative accuracy well enough for an absolute 1e-7 budget.
        assert!((tanh_f32(1e-6) as f64 - 1e-6).abs() < 1e-12);
    }

    #[test]
    fn exp_is_accurate_over_its_range() {
        for i in 0..=400 {
            let x = i as f64 * 0.1;
            let rel = (exp_nonneg(x) / x.exp() - 1.0).abs();
            assert!(rel < 1e-14, "x = {x}: rel {rel}");
        }
    }
}
