//! The number types a model's equations run in.
//!
//! The model functions `mpc!` emits are generic over [`Scalar`], so one set of declared
//! equations runs in `f64` and `f32` (the controller), in [`Dual`] numbers (forward-mode
//! derivatives: the witness's Jacobians, independent of the macro's symbolic ones) and in
//! counting types. Branches (`abs`, `min`, `max`) decide on the value alone, which gives the
//! one-sided derivatives the symbolic differentiation uses too: `d|x|/dx = 1` at 0, and
//! `min`/`max` follow their first argument on a tie.

use core::ops::{Add, Div, Mul, Neg, Sub};

use crate::real::Real;

/// A number the model equations can be evaluated in.
pub trait Scalar:
    Copy
    + core::fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// A constant.
    fn constant(x: f64) -> Self;
    /// The value (for a dual number, its real part), as `f64`.
    fn value(self) -> f64;
    /// Square root.
    fn sqrt(self) -> Self;
    /// `e^x`.
    fn exp(self) -> Self;
    /// Natural logarithm.
    fn ln(self) -> Self;
    /// Sine.
    fn sin(self) -> Self;
    /// Cosine.
    fn cos(self) -> Self;
    /// Tangent.
    fn tan(self) -> Self;
    /// Hyperbolic tangent.
    fn tanh(self) -> Self;
    /// `atan2(self, x)`: the angle of the point `(x, self)`.
    fn atan2(self, x: Self) -> Self;
    /// Integer power.
    fn powi(self, n: i32) -> Self {
        let mut base = if n < 0 {
            Self::constant(1.0) / self
        } else {
            self
        };
        let mut e = n.unsigned_abs();
        let mut acc = Self::constant(1.0);
        while e > 0 {
            if e & 1 == 1 {
                acc = acc * base;
            }
            base = base * base;
            e >>= 1;
        }
        acc
    }
    /// Absolute value, with derivative +1 at 0.
    fn abs(self) -> Self {
        if self.value() >= 0.0 { self } else { -self }
    }
    /// The smaller; the first on a tie.
    fn min(self, other: Self) -> Self {
        if self.value() <= other.value() {
            self
        } else {
            other
        }
    }
    /// The larger; the first on a tie.
    fn max(self, other: Self) -> Self {
        if self.value() >= other.value() {
            self
        } else {
            other
        }
    }
}

macro_rules! impl_scalar {
    ($t:ty, $sqrt:path, $exp:path, $ln:path, $sin:path, $cos:path, $tan:path, $tanh:path, $atan2:path) => {
        impl Scalar for $t {
            #[inline]
            fn constant(x: f64) -> Self {
                x as $t
            }
            #[inline]
            fn value(self) -> f64 {
                self as f64
            }
            #[inline]
            fn sqrt(self) -> Self {
                $sqrt(self)
            }
            #[inline]
            fn exp(self) -> Self {
                $exp(self)
            }
            #[inline]
            fn ln(self) -> Self {
                $ln(self)
            }
            #[inline]
            fn sin(self) -> Self {
                $sin(self)
            }
            #[inline]
            fn cos(self) -> Self {
                $cos(self)
            }
            #[inline]
            fn tan(self) -> Self {
                $tan(self)
            }
            #[inline]
            fn tanh(self) -> Self {
                $tanh(self)
            }
            #[inline]
            fn atan2(self, x: Self) -> Self {
                $atan2(self, x)
            }
        }
    };
}

impl_scalar!(
    f64,
    libm::sqrt,
    libm::exp,
    libm::log,
    libm::sin,
    libm::cos,
    libm::tan,
    libm::tanh,
    libm::atan2
);
impl_scalar!(
    f32,
    libm::sqrtf,
    libm::expf,
    libm::logf,
    libm::sinf,
    libm::cosf,
    libm::tanf,
    libm::tanhf,
    libm::atan2f
);

/// A forward-mode dual number `re + eps * d`: evaluating a function on `Dual::variable(x)`
/// gives its value and its derivative along one direction.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Dual<T> {
    /// Value.
    pub re: T,
    /// Derivative along the seeded direction.
    pub eps: T,
}

impl<T: Real> Dual<T> {
    /// A constant (zero derivative).
    pub fn constant(re: T) -> Self {
        Self { re, eps: T::ZERO }
    }
    /// The seeded variable (derivative one).
    pub fn variable(re: T) -> Self {
        Self { re, eps: T::ONE }
    }
    fn chain(self, re: T, slope: T) -> Self {
        Self {
            re,
            eps: slope * self.eps,
        }
    }
}

impl<T: Real> Add for Dual<T> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            re: self.re + o.re,
            eps: self.eps + o.eps,
        }
    }
}
impl<T: Real> Sub for Dual<T> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self {
            re: self.re - o.re,
            eps: self.eps - o.eps,
        }
    }
}
impl<T: Real> Mul for Dual<T> {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self {
            re: self.re * o.re,
            eps: self.eps * o.re + self.re * o.eps,
        }
    }
}
impl<T: Real> Div for Dual<T> {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        let re = self.re / o.re;
        Self {
            re,
            eps: (self.eps - re * o.eps) / o.re,
        }
    }
}
impl<T: Real> Neg for Dual<T> {
    type Output = Self;
    fn neg(self) -> Self {
        Self {
            re: -self.re,
            eps: -self.eps,
        }
    }
}

impl<T: Real + Scalar> Scalar for Dual<T> {
    fn constant(x: f64) -> Self {
        Dual::constant(T::from_f64(x))
    }
    fn value(self) -> f64 {
        self.re.to_f64()
    }
    fn sqrt(self) -> Self {
        let s = Scalar::sqrt(self.re);
        self.chain(s, T::ONE / (s + s))
    }
    fn exp(self) -> Self {
        let e = self.re.exp();
        self.chain(e, e)
    }
    fn ln(self) -> Self {
        self.chain(self.re.ln(), T::ONE / self.re)
    }
    fn sin(self) -> Self {
        self.chain(self.re.sin(), self.re.cos())
    }
    fn cos(self) -> Self {
        self.chain(self.re.cos(), -self.re.sin())
    }
    fn tan(self) -> Self {
        let t = self.re.tan();
        self.chain(t, T::ONE + t * t)
    }
    fn tanh(self) -> Self {
        let t = self.re.tanh();
        self.chain(t, T::ONE - t * t)
    }
    fn atan2(self, x: Self) -> Self {
        let r2 = x.re * x.re + self.re * self.re;
        Self {
            re: self.re.atan2(x.re),
            eps: (x.re * self.eps - self.re * x.eps) / r2,
        }
    }
}
