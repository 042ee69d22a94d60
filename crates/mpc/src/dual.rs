//! Forward-mode dual numbers with a fixed number of tangent directions.
//!
//! Used to get the exact Jacobians `A = ∂f_d/∂x`, `B = ∂f_d/∂u` of the RK4 step in one pass: every
//! state and input component is seeded with its own unit tangent (13 + 4 = 17 directions), the
//! step is evaluated once over [`Dual<17>`], and the tangents of the result are the Jacobian
//! columns. The dynamics are written once, generic over [`Scalar`], so `f64` and duals share code.
//! Hand-written rather than an AD crate (the brief asks for no heavy AD dependency); the arrays are
//! fixed-size so the compiler vectorises the tangent loops.

use core::ops::{Add, Div, Mul, Neg, Sub};

/// Arithmetic needed by the dynamics.
pub trait Scalar:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Mul<f64, Output = Self>
{
    /// A constant (zero tangent).
    fn cst(v: f64) -> Self;
    /// The primal value.
    fn val(&self) -> f64;
}

impl Scalar for f64 {
    #[inline(always)]
    fn cst(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn val(&self) -> f64 {
        *self
    }
}

/// A value with `N` tangent components.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<const N: usize> {
    /// Primal value.
    pub v: f64,
    /// Tangents ∂v/∂(seed i).
    pub d: [f64; N],
}

impl<const N: usize> Dual<N> {
    /// A variable seeded with the unit tangent `i`.
    pub fn var(v: f64, i: usize) -> Self {
        let mut d = [0.0; N];
        d[i] = 1.0;
        Self { v, d }
    }
}

impl<const N: usize> Scalar for Dual<N> {
    #[inline(always)]
    fn cst(v: f64) -> Self {
        Self { v, d: [0.0; N] }
    }
    #[inline(always)]
    fn val(&self) -> f64 {
        self.v
    }
}

impl<const N: usize> Add for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        let mut d = self.d;
        for i in 0..N {
            d[i] += o.d[i];
        }
        Self { v: self.v + o.v, d }
    }
}

impl<const N: usize> Sub for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        let mut d = self.d;
        for i in 0..N {
            d[i] -= o.d[i];
        }
        Self { v: self.v - o.v, d }
    }
}

impl<const N: usize> Mul for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut d = [0.0; N];
        for i in 0..N {
            d[i] = self.d[i] * o.v + self.v * o.d[i];
        }
        Self { v: self.v * o.v, d }
    }
}

impl<const N: usize> Div for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.v;
        let v = self.v * inv;
        let mut d = [0.0; N];
        for i in 0..N {
            d[i] = (self.d[i] - v * o.d[i]) * inv;
        }
        Self { v, d }
    }
}

impl<const N: usize> Neg for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut d = self.d;
        for x in d.iter_mut() {
            *x = -*x;
        }
        Self { v: -self.v, d }
    }
}

impl<const N: usize> Add<f64> for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: f64) -> Self {
        Self { v: self.v + o, d: self.d }
    }
}

impl<const N: usize> Mul<f64> for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        let mut d = self.d;
        for x in d.iter_mut() {
            *x *= o;
        }
        Self { v: self.v * o, d }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn product_and_quotient_rules() {
        let x = Dual::<2>::var(3.0, 0);
        let y = Dual::<2>::var(2.0, 1);
        let f = (x * y + x * 2.0) / (y + 1.0) - (-x);
        // f = (xy + 2x)/(y + 1) + x; ∂f/∂x = (y + 2)/(y + 1) + 1; ∂f/∂y = (x(y+1) - (xy+2x))/(y+1)²
        assert!((f.v - (12.0 / 3.0 + 3.0)).abs() < 1e-14);
        assert!((f.d[0] - (4.0 / 3.0 + 1.0)).abs() < 1e-14);
        assert!((f.d[1] - (9.0 - 12.0) / 9.0).abs() < 1e-14);
    }
}
