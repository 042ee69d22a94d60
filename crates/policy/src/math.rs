//! `tanh` without `std` (core has no transcendental functions): computed in f64 through a
//! range-reduced exponential, accurate to well below f32 rounding. Only a `tanh` policy needs it;
//! the paper's ReLU network does not.

/// ln 2 split in a high part exact in 32 bits and a low correction (Cody–Waite range reduction).
const LN2_HI: f64 = 6.931_471_803_691_238_2e-1;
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

#[cfg(test)]
mod tests {
    use super::*;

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
