//! The transcendental functions the evaluator needs without `std` (core has none): `tanh` and
//! `asinh` computed in f64 (range-reduced exponential and logarithm, Newton square root), accurate
//! to well below f32 rounding; `sin`/`cos` in f64 for the goal-frame turn, accurate to within an
//! f64 ulp so that rounded to f32 they are the values std gives; and `round_ties_even` for the
//! heading wrap. Only a `tanh` policy needs `tanh`, and only a policy with observation compression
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

/// Largest |x| [`sin_cos`] reduces exactly: 2^20·π/2 (the medium range of fdlibm's
/// `__rem_pio2`, whose three-step Cody–Waite reduction is exact to 151 bits there).
pub const SIN_COS_MAX_ARG: f64 = 1_647_099.329_165_285_5;

/// 2/π and π/2 in three parts of 33 bits (each `k·part` exact for k < 2^20) with their tails, as
/// in fdlibm's `__rem_pio2`.
const INV_PIO2: f64 = f64::from_bits(0x3fe4_5f30_6dc9_c883);
const PIO2_1: f64 = f64::from_bits(0x3ff9_21fb_5440_0000);
const PIO2_1T: f64 = f64::from_bits(0x3dd0_b461_1a62_6331);
const PIO2_2: f64 = f64::from_bits(0x3dd0_b461_1a60_0000);
const PIO2_2T: f64 = f64::from_bits(0x3ba3_198a_2e03_7073);
const PIO2_3: f64 = f64::from_bits(0x3ba3_198a_2e00_0000);
const PIO2_3T: f64 = f64::from_bits(0x397b_839a_2520_49c1);
/// 1.5·2^52: adding and subtracting it rounds an f64 below 2^51 to the nearest integer.
const TO_INT: f64 = 6_755_399_441_055_744.0;

/// fdlibm's minimax polynomials of sin and cos on [−π/4, π/4] (error below 2^-58).
const S1: f64 = f64::from_bits(0xbfc5_5555_5555_5549);
const S2: f64 = f64::from_bits(0x3f81_1111_1110_f8a6);
const S3: f64 = f64::from_bits(0xbf2a_01a0_19c1_61d5);
const S4: f64 = f64::from_bits(0x3ec7_1de3_57b1_fe7d);
const S5: f64 = f64::from_bits(0xbe5a_e5e6_8a2b_9ceb);
const S6: f64 = f64::from_bits(0x3de5_d93a_5acf_d57c);
const C1: f64 = f64::from_bits(0x3fa5_5555_5555_554c);
const C2: f64 = f64::from_bits(0xbf56_c16c_16c1_5177);
const C3: f64 = f64::from_bits(0x3efa_01a0_19cb_1590);
const C4: f64 = f64::from_bits(0xbe92_7e4f_809c_52ad);
const C5: f64 = f64::from_bits(0x3e21_ee9e_bdb4_b1c4);
const C6: f64 = f64::from_bits(0xbda8_fae9_be88_38d4);

/// Biased exponent of an f64.
fn exponent(x: f64) -> i64 {
    ((x.to_bits() >> 52) & 0x7ff) as i64
}

/// `x = n·π/2 + (y0 + y1)` with |y0 + y1| ≤ π/4 (up to rounding) for |x| ≤ [`SIN_COS_MAX_ARG`]:
/// fdlibm's medium-range reduction, one, two or three Cody–Waite steps as cancellation requires.
fn rem_pio2(x: f64) -> (i64, f64, f64) {
    let pio4 = core::f64::consts::FRAC_PI_4;
    let mut f = x * INV_PIO2 + TO_INT - TO_INT;
    let mut r = x - f * PIO2_1;
    let mut w = f * PIO2_1T;
    // Only reachable with other rounding modes; kept as fdlibm has it.
    if r - w < -pio4 {
        f -= 1.0;
        r = x - f * PIO2_1;
        w = f * PIO2_1T;
    } else if r - w > pio4 {
        f += 1.0;
        r = x - f * PIO2_1;
        w = f * PIO2_1T;
    }
    let mut y0 = r - w;
    let ex = exponent(x);
    if ex - exponent(y0) > 16 {
        // Second step, good to 118 bits.
        let t = r;
        w = f * PIO2_2;
        r = t - w;
        w = f * PIO2_2T - ((t - r) - w);
        y0 = r - w;
        if ex - exponent(y0) > 49 {
            // Third step, good to 151 bits: covers every x in range.
            let t = r;
            w = f * PIO2_3;
            r = t - w;
            w = f * PIO2_3T - ((t - r) - w);
            y0 = r - w;
        }
    }
    let y1 = (r - y0) - w;
    (f as i64, y0, y1)
}

/// sin(x + y) on [−π/4, π/4], `y` the tail of a reduced argument (fdlibm's `__kernel_sin`; the
/// shorter form without a tail when `tail` is false).
fn kernel_sin(x: f64, y: f64, tail: bool) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    if tail {
        x - ((z * (0.5 * y - v * r) - y) - v * S1)
    } else {
        x + v * (S1 + z * r)
    }
}

/// cos(x + y) on [−π/4, π/4] (fdlibm's `__kernel_cos`).
fn kernel_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// `(sin x, cos x)` in f64 for |x| ≤ [`SIN_COS_MAX_ARG`], within one f64 ulp of the exact values
/// (fdlibm's algorithm, as musl's `sin`/`cos`); NaN beyond that range and for non-finite x.
pub fn sin_cos(x: f64) -> (f64, f64) {
    if !(x.abs() <= SIN_COS_MAX_ARG) {
        return (f64::NAN, f64::NAN);
    }
    if x.abs() <= core::f64::consts::FRAC_PI_4 {
        // sin x = x and cos x = 1 to f64 rounding below 2^-27.
        if x.abs() < 7.450_580_596_923_828e-9 {
            return (x, 1.0);
        }
        return (kernel_sin(x, 0.0, false), kernel_cos(x, 0.0));
    }
    let (n, y0, y1) = rem_pio2(x);
    let (s, c) = (kernel_sin(y0, y1, true), kernel_cos(y0, y1));
    match n & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// `x` rounded to the nearest integer, halves to even (`f32::round_ties_even` of std, which core
/// lacks): below 2^23 adding and subtracting 2^23 rounds in the default rounding mode; from 2^23 on
/// every f32 is an integer. The sign is kept (−0.4 → −0); NaN stays NaN.
pub fn round_ties_even_f32(x: f32) -> f32 {
    const TWO_23: f32 = 8_388_608.0;
    let sign = x.to_bits() & 0x8000_0000;
    let a = f32::from_bits(x.to_bits() & 0x7fff_ffff);
    if !(a < TWO_23) {
        return x;
    }
    let r = (a + TWO_23) - TWO_23;
    f32::from_bits(r.to_bits() | sign)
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
    /// Deterministic f32 arguments: 400 000 uniform in [−8, 8] (a SplitMix64 stream), multiples
    /// of π/4 and their f32 neighbours out to ±3142, and a logarithmic sweep from 1e-8 to 1.3e6.
    fn sin_cos_arguments() -> std::vec::Vec<f32> {
        let mut v = std::vec::Vec::new();
        let mut z = 0x1234_5678_9abc_def0u64;
        for _ in 0..400_000 {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut y = z;
            y = (y ^ (y >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            y = (y ^ (y >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            y ^= y >> 31;
            v.push(((y >> 40) as f32 / (1u64 << 24) as f32) * 16.0 - 8.0);
        }
        for k in -4000..=4000 {
            let q = (k as f64 * core::f64::consts::FRAC_PI_4) as f32;
            v.push(q);
            if k != 0 {
                v.extend([f32::from_bits(q.to_bits() + 1), f32::from_bits(q.to_bits() - 1)]);
            }
        }
        for i in 0..=3000 {
            let x = 10f64.powf(-8.0 + i as f64 * 0.0047) as f32; // 1e-8 … ~1.1e6
            if (x as f64) <= SIN_COS_MAX_ARG {
                v.extend([x, -x]);
            }
        }
        v.extend([0.0, -0.0, core::f32::consts::PI, -core::f32::consts::PI, 1.6e6]);
        v
    }

    #[test]
    fn sin_cos_match_std_in_f64_and_after_rounding_to_f32() {
        let (mut worst_ulps, mut f32_differ, mut f32_worst_ulps) = (0u64, 0usize, 0u32);
        let ulps64 = |a: f64, b: f64| (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs();
        let args = sin_cos_arguments();
        for &x in &args {
            let g = x as f64;
            let (s, c) = sin_cos(g);
            for (got, want) in [(s, g.sin()), (c, g.cos())] {
                // Both are within an ulp of the exact value, so within 2 of each other; on the
                // same side of zero they compare by their bits.
                if got != want {
                    assert!(got.signum() == want.signum(), "x = {x}: {got} vs {want}");
                    worst_ulps = worst_ulps.max(ulps64(got, want));
                }
                let (a, b) = (got as f32, want as f32);
                if a.to_bits() != b.to_bits() {
                    f32_differ += 1;
                    f32_worst_ulps =
                        f32_worst_ulps.max((a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs() as u32);
                }
            }
        }
        std::eprintln!(
            "sin_cos: {} arguments, worst {worst_ulps} f64 ulps from std, {f32_differ} f32 results differ \
             (worst {f32_worst_ulps} ulp)",
            args.len()
        );
        assert!(worst_ulps <= 1, "worst {worst_ulps} f64 ulps from std");
        assert!(f32_worst_ulps <= 1);
        // Rounded to f32 a difference needs std's value within an f64 ulp of an f32 rounding
        // boundary (about 1 in 2^28 values): none in this set.
        assert_eq!(f32_differ, 0, "{f32_differ} of {} f32 results differ from std", 2 * args.len());
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        assert_eq!(sin_cos(-0.0).0.to_bits(), (-0.0f64).to_bits());
        assert!(sin_cos(f64::NAN).0.is_nan() && sin_cos(f64::INFINITY).1.is_nan());
        assert!(sin_cos(SIN_COS_MAX_ARG * 1.01).0.is_nan());
    }

    #[test]
    fn round_ties_even_matches_std() {
        let mut xs: std::vec::Vec<f32> = (-4000..=4000).map(|k| k as f32 * 0.25).collect();
        xs.extend((-400..=400).map(|k| k as f32 * 0.37 + 0.013));
        for e in [8_388_607.5f32, 8_388_608.0, 8_388_609.0, 4_194_303.5, 1e9, 3.4e38, 1e-40, 0.5, 1.5, 2.5] {
            xs.extend([e, -e]);
        }
        xs.extend([0.0, -0.0, f32::INFINITY, f32::NEG_INFINITY, 0.49999997, -0.49999997]);
        for x in xs {
            assert_eq!(round_ties_even_f32(x).to_bits(), x.round_ties_even().to_bits(), "{x}");
        }
        assert!(round_ties_even_f32(f32::NAN).is_nan());
    }
}
