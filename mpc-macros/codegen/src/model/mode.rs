//! The `solver` section: the mode and the settings that belong to it.

use syn::Ident;

use super::{Errors, Mode, WarmStart};
use crate::parse::Setting;
use mpc_runtime::mpc::{Hessian, Shooting};

/// The mode `mode(options)` declares; a mistake is reported and the mode read as far as it
/// goes.
pub(super) fn mode(mode: &Ident, options: &[Setting], errors: &mut Errors) -> Mode {
    let name = mode.to_string();
    match name.as_str() {
        "qp" => {
            if let Some(o) = options.first() {
                let message = if o.name == "warm_start" {
                    "`qp` takes no options: a linear model's QP does not depend on where its solve starts"
                } else {
                    "`qp` takes no options"
                };
                errors.push(o.name.span(), message);
            }
            Mode::Qp
        }
        "ltv" | "rti" => {
            let (mut warm_start, mut shooting) = (WarmStart::Shift, Shooting::Single);
            for o in options {
                if o.name == "warm_start" {
                    warm_start = read_warm_start(o, errors);
                } else if o.name == "shooting" {
                    shooting = read_shooting(o, errors);
                } else {
                    errors.push(
                        o.name.span(),
                        format!(
                            "unknown option `{}`: `{name}` takes `warm_start` and `shooting`",
                            o.name
                        ),
                    );
                }
            }
            if name == "ltv" {
                Mode::Ltv {
                    warm_start,
                    shooting,
                }
            } else {
                Mode::Rti {
                    warm_start,
                    shooting,
                }
            }
        }
        "sqp" => sqp(options, errors),
        other => {
            errors.push(mode.span(), format!("unknown solver `{other}`: use `qp`, `ltv`, `rti` or `sqp(max_iter = .., tol = .., hessian = ..)`"));
            Mode::Qp
        }
    }
}

/// `sqp(max_iter = .., tol = .., hessian = .., warm_start = .., shooting = ..)`.
fn sqp(options: &[Setting], errors: &mut Errors) -> Mode {
    let (mut max_iter, mut tol) = (20, 1e-6);
    let (mut hessian, mut warm_start) = (Hessian::GaussNewton, WarmStart::Shift);
    let (mut shooting, mut shooting_span) = (Shooting::Single, None);
    for o in options {
        let v = o.value.value;
        let word = o.word.as_ref().map(|w| w.to_string());
        match o.name.to_string().as_str() {
            "warm_start" => warm_start = read_warm_start(o, errors),
            "shooting" => {
                shooting = read_shooting(o, errors);
                shooting_span = Some(o.value.span);
            }
            "hessian" => match word.as_deref() {
                Some("exact") => hessian = Hessian::Exact,
                Some("gauss_newton") => hessian = Hessian::GaussNewton,
                _ => errors.push(o.value.span, "`hessian` is `exact` or `gauss_newton`"),
            },
            _ if word.is_some() => {
                errors.push(o.value.span, format!("expected a number for `{}`", o.name))
            }
            "max_iter" if v >= 1.0 && v.fract() == 0.0 => max_iter = v as usize,
            "tol" if v > 0.0 && v.is_finite() => tol = v,
            "max_iter" => errors.push(o.value.span, "`max_iter` must be a positive integer"),
            "tol" => errors.push(o.value.span, "`tol` must be positive"),
            other => errors.push(
                o.name.span(),
                format!(
                    "unknown option `{other}`: `sqp` takes `max_iter`, `tol`, `hessian`, `warm_start` and `shooting`"
                ),
            ),
        }
    }
    if let (Some(span), Shooting::Multiple, Hessian::Exact) = (shooting_span, shooting, hessian) {
        errors.push(
            span,
            "the exact Hessian shoots singly: its second-order sensitivities follow the \
             simulated trajectory; multiple shooting takes `hessian = gauss_newton`",
        );
    }
    Mode::Sqp {
        max_iter,
        tol,
        hessian,
        warm_start,
        shooting,
    }
}

fn read_shooting(o: &Setting, errors: &mut Errors) -> Shooting {
    match o.word.as_ref().map(|w| w.to_string()).as_deref() {
        Some("single") => Shooting::Single,
        Some("multiple") => Shooting::Multiple,
        _ => {
            errors.push(o.value.span, "`shooting` is `single` or `multiple`");
            Shooting::Single
        }
    }
}

fn read_warm_start(o: &Setting, errors: &mut Errors) -> WarmStart {
    match o.word.as_ref().map(|w| w.to_string()).as_deref() {
        Some("shift") => WarmStart::Shift,
        Some("previous") => WarmStart::Previous,
        _ => {
            errors.push(o.value.span, "`warm_start` is `shift` or `previous`");
            WarmStart::Shift
        }
    }
}
