//! `V<L>`: `L` f64 lanes with lane-wise arithmetic, the building block of the batched step.
//!
//! Every operation is a plain loop over the lanes, so each lane performs exactly the IEEE
//! operation the scalar code would (no fused multiply–add, no reassociation: Rust never
//! contracts or reorders float arithmetic), and `V<1>` *is* the scalar code. LLVM turns the loops
//! for `L = 4` or `8` into packed AVX instructions, which is where the batched speed comes from
//! (hand-written kernel: measured 1245 → 393 instructions per vehicle-step in `Batch::step_ctbr`,
//! see docs/SIM.md "Throughput"). `max`/`min` keep `f64::max`/`f64::min` semantics lane by lane.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// `L` lanes of f64.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct V<const L: usize>(pub [f64; L]);

/// `L` lane flags (the result of a lane-wise comparison): all ones for true, zero for false
/// (the layout of a SIMD compare, so comparisons and selects stay in vector registers; `bool`
/// arrays cost byte shuffles).
pub type M<const L: usize> = [u64; L];

/// Lane flags from `bool`s.
#[inline(always)]
pub fn mask<const L: usize>(b: [bool; L]) -> M<L> {
    b.map(|x| if x { !0 } else { 0 })
}

/// Whether lane `l` of `m` is set.
#[inline(always)]
pub fn is_set<const L: usize>(m: &M<L>, l: usize) -> bool {
    m[l] != 0
}

impl<const L: usize> Default for V<L> {
    #[inline(always)]
    fn default() -> Self {
        Self([0.0; L])
    }
}

impl<const L: usize> V<L> {
    /// Every lane `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        Self([x; L])
    }

    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut r = [0.0; L];
        for l in 0..L {
            r[l] = f(self.0[l]);
        }
        Self(r)
    }

    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut r = [0.0; L];
        for l in 0..L {
            r[l] = f(self.0[l], o.0[l]);
        }
        Self(r)
    }

    /// Lane-wise `f64::max`.
    #[inline(always)]
    pub fn max(self, o: Self) -> Self {
        self.zip(o, f64::max)
    }

    /// Lane-wise `f64::min`.
    #[inline(always)]
    pub fn min(self, o: Self) -> Self {
        self.zip(o, f64::min)
    }

    /// Lane-wise `f64::sqrt`.
    #[inline(always)]
    pub fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }

    /// Lane-wise `self > o`.
    #[inline(always)]
    pub fn gt(self, o: Self) -> M<L> {
        let mut m = [0; L];
        for l in 0..L {
            m[l] = (self.0[l] > o.0[l]) as u64 * !0;
        }
        m
    }

    /// Lane-wise "finite" (`|x| <= f64::MAX` is false for NaN and ±inf).
    #[inline(always)]
    pub fn finite(self) -> M<L> {
        let mut m = [0; L];
        for l in 0..L {
            m[l] = (self.0[l].abs() <= f64::MAX) as u64 * !0;
        }
        m
    }

    /// Lane-wise `if m { a } else { b }` (on the bits: exact whatever the values).
    #[inline(always)]
    pub fn select(m: M<L>, a: Self, b: Self) -> Self {
        let mut r = [0.0; L];
        for l in 0..L {
            r[l] = f64::from_bits((a.0[l].to_bits() & m[l]) | (b.0[l].to_bits() & !m[l]));
        }
        Self(r)
    }
}

/// Lane-wise `a && b`.
#[inline(always)]
pub fn and<const L: usize>(a: M<L>, b: M<L>) -> M<L> {
    let mut m = [0; L];
    for l in 0..L {
        m[l] = a[l] & b[l];
    }
    m
}

macro_rules! binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const L: usize> $tr for V<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                self.zip(o, |a, b| a $op b)
            }
        }
        impl<const L: usize> $tr<f64> for V<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: f64) -> Self {
                self.map(|a| a $op o)
            }
        }
        impl<const L: usize> $tr<V<L>> for f64 {
            type Output = V<L>;
            #[inline(always)]
            fn $f(self, o: V<L>) -> V<L> {
                o.map(|b| self $op b)
            }
        }
    };
}
binop!(Add, add, +);
binop!(Sub, sub, -);
binop!(Mul, mul, *);
binop!(Div, div, /);

impl<const L: usize> Neg for V<L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|a| -a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_ops_match_scalar_ops_bit_for_bit() {
        let a = V([1.5, -0.0, f64::NAN, 3.0]);
        let b = V([0.25, 0.0, 2.0, -7.0]);
        let bits = |v: V<4>| v.0.map(f64::to_bits);
        for l in 0..4 {
            let (x, y) = (a.0[l], b.0[l]);
            assert_eq!(bits(a + b)[l], (x + y).to_bits());
            assert_eq!(bits(a - b)[l], (x - y).to_bits());
            assert_eq!(bits(a * b)[l], (x * y).to_bits());
            assert_eq!(bits(a / b)[l], (x / y).to_bits());
            assert_eq!(bits(2.0 - a)[l], (2.0 - x).to_bits());
            assert_eq!(bits(a.max(b))[l], x.max(y).to_bits());
            assert_eq!(bits(a.min(b))[l], x.min(y).to_bits());
            assert_eq!(bits(b.sqrt())[l], y.sqrt().to_bits());
            assert_eq!(bits(-a)[l], (-x).to_bits());
        }
        assert_eq!(a.gt(b), mask([true, false, false, true]));
        assert_eq!(a.finite(), mask([true, true, false, true]));
        let s = V::select(mask([true, false, true, false]), a, b);
        assert_eq!(s.0[0], 1.5);
        assert_eq!(s.0[1].to_bits(), 0.0f64.to_bits());
        assert!(s.0[2].is_nan());
        assert_eq!(s.0[3], -7.0);
        assert!(is_set(&mask([false, true]), 1) && !is_set(&mask([false, true]), 0));
    }
}
